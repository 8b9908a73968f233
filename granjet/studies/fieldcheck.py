"""Does a numerical knob change a field, not only a statistic of it?

A median of |curl u| over the bins near the target is a poor judge of convergence: where
the flow is irrotational its bins' |curl| is noise, and the median, sitting between those
bins and the shear layers' large values, moves with the noise's amplitude (a slow
fluctuation that the blocks under-count) while the signed field stays put
(docs/results.md, the time step's vorticity median). This compares the signed fields
themselves, bin by bin over the statistics' region (``near_region`` in fields.h5), with
each bin's block error (``<name>_err``):

    chi2/dof = mean over bins of (f_knob - f_default)^2 / (err_knob^2 + err_default^2),

f the mean over a point's seeds (err^2 = sum err_seed^2 / seeds^2). Block errors are low
by the slow fluctuations, so the same statistic between seeds of one point (every pair of
seeds of every point of the study: the same knob, another packing) is the yardstick: a
knob value changes the field when its chi2/dof exceeds the seed pairs' mean by more than
:data:`RESOLVED` of their standard deviation.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from granjet.errors import InputFileError
from granjet.fields.h5io import read_fields
from granjet.rundir import FIELDS_FILE

#: the fields compared, with their labels (their medians are in the convergence table)
FIELDS = (("divergence", "divergence field"), ("curl", "curl field"))
#: a knob value changes a field when its chi2/dof exceeds the seed pairs' mean by more
#: than this many of their standard deviations
RESOLVED = 2.0


def _near(run_dir, name: str) -> dict | None:
    """{(x, y): (value, error)} over a run's near region, None if its fields.h5 lacks them
    (analysed before they were stored, or not analysed)."""
    try:
        x, y, f, _ = read_fields(Path(run_dir) / FIELDS_FILE)
    except InputFileError:
        return None
    if "near_region" not in f or f"{name}_err" not in f:
        return None
    X, Y = np.meshgrid(x, y)
    m = f["near_region"] & np.isfinite(f[name]) & np.isfinite(f[f"{name}_err"])
    return {(round(float(a), 6), round(float(b), 6)): (float(v), float(e))
            for a, b, v, e in zip(X[m], Y[m], f[name][m], f[f"{name}_err"][m])}


def _mean(maps: list[dict]) -> dict:
    """The seeds' mean field and its error, on the bins all of them have."""
    common = set.intersection(*(set(m) for m in maps))
    n = len(maps)
    return {k: (sum(m[k][0] for m in maps) / n,
                math.sqrt(sum(m[k][1] ** 2 for m in maps)) / n) for k in common}


def chi2_dof(a: dict, b: dict) -> tuple[float, int]:
    """chi2/dof of two fields' difference on their common bins, and the bins."""
    common = [k for k in a if k in b]
    z2 = [(a[k][0] - b[k][0]) ** 2 / (a[k][1] ** 2 + b[k][1] ** 2) for k in common
          if a[k][1] ** 2 + b[k][1] ** 2 > 0]
    return (float(np.mean(z2)) if z2 else math.nan), len(z2)


def field_changes(rows, key: str, default: float) -> dict:
    """Per field: the seed pairs' yardstick and, per knob value, its field's chi2/dof
    against the default's.

    ``rows``: a sweep table's per-run rows (with ``key``, ``run_dir``). Returns
    ``{name: {"seed_pairs": [chi2/dof, ...], "yardstick": mean, "yardstick_sd": sd,
    "changes": [{key: value, "chi2_dof", "bins", "resolved"}]}}``; a field is left out
    when the default's runs did not store it or fewer than two seed pairs did, and a
    value whose bins are not the default's (another bin size) has no change listed.
    """
    by_value: dict[float, list] = {}
    for r in rows:
        if r.get("run_dir") and r.get(key) is not None:
            by_value.setdefault(float(r[key]), []).append(r["run_dir"])
    at = next((v for v in by_value if math.isclose(v, default)), None)
    out = {}
    for name, _ in FIELDS:
        maps = {v: [m for m in (_near(d, name) for d in dirs) if m]
                for v, dirs in by_value.items()}
        pairs = [chi2_dof(p, q)[0] for runs in maps.values()
                 for p, q in itertools.combinations(runs, 2)]
        pairs = [c for c in pairs if math.isfinite(c)]
        if at is None or not maps.get(at) or len(pairs) < 2:
            continue
        mean, sd = float(np.mean(pairs)), float(np.std(pairs, ddof=1))
        ref = _mean(maps[at])
        changes = []
        for v in sorted(maps):
            if v == at or not maps[v]:
                continue
            c, bins = chi2_dof(_mean(maps[v]), ref)
            if not bins:  # another grid (the bin-size knob): no bin to compare
                continue
            changes.append({key: v, "chi2_dof": c, "bins": bins,
                            "resolved": bool(math.isfinite(c) and c > mean + RESOLVED * sd)})
        out[name] = {"seed_pairs": pairs, "yardstick": mean, "yardstick_sd": sd,
                     "changes": changes}
    return out
