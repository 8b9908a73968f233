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
:data:`RESOLVED` of their standard deviation, or when the weighted mean of its difference
(a coherent shift over the region, which chi2 dilutes over the bins) is more than
:data:`SHIFT_RESOLVED` of its error away from zero, that error scaled up by what the seed
pairs show the blocks miss.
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
#: ... or when its mean shift exceeds this many of its scaled errors: 3, not 2, since
#: the scale comes from a few seed pairs and each knob value is tested twice (two fields)
SHIFT_RESOLVED = 3.0


def _near(run_dir) -> dict | None:
    """Per field of :data:`FIELDS`, {(bin size, x, y): (value, error)} over a run's near
    region (the bin size in the key: grids of other bins share no bin, even where their
    centres coincide); None if its fields.h5 lacks them (analysed before they were
    stored, or not analysed). One read of the file for both fields."""
    try:
        x, y, f, _ = read_fields(Path(run_dir) / FIELDS_FILE)
    except InputFileError:
        return None
    if "near_region" not in f or any(f"{name}_err" not in f for name, _ in FIELDS):
        return None
    h = round(float(y[1] - y[0]), 6) if len(y) > 1 else 0.0
    X, Y = np.meshgrid(x, y)
    out = {}
    for name, _ in FIELDS:
        m = f["near_region"] & np.isfinite(f[name]) & np.isfinite(f[f"{name}_err"])
        out[name] = {(h, round(float(a), 6), round(float(b), 6)): (float(v), float(e))
                     for a, b, v, e in zip(X[m], Y[m], f[name][m], f[f"{name}_err"][m])}
    return out


def _done_runs(rows, key: str) -> dict[float, list[str]]:
    """The finished runs' directories of a sweep table's rows, by their ``key`` value."""
    by_value: dict[float, list] = {}
    for r in rows:
        if r.get("status") == "done" and r.get("run_dir") and r.get(key) is not None:
            by_value.setdefault(float(r[key]), []).append(r["run_dir"])
    return by_value


def _mean(maps: list[dict]) -> dict:
    """The seeds' mean field and its error, on the bins all of them have."""
    common = set.intersection(*(set(m) for m in maps))
    n = len(maps)
    return {k: (sum(m[k][0] for m in maps) / n,
                math.sqrt(sum(m[k][1] ** 2 for m in maps)) / n) for k in common}


def compare(a: dict, b: dict) -> dict:
    """Two fields' difference on their common bins: ``chi2_dof`` (bin by bin), ``shift``
    and ``shift_err`` (its weighted mean, which a coherent change of the whole region
    moves while chi2 dilutes it over the bins) and ``bins``."""
    common = [k for k in a if k in b and a[k][1] ** 2 + b[k][1] ** 2 > 0]
    if not common:
        return {"chi2_dof": math.nan, "shift": math.nan, "shift_err": math.nan, "bins": 0}
    d = np.array([a[k][0] - b[k][0] for k in common])
    var = np.array([a[k][1] ** 2 + b[k][1] ** 2 for k in common])
    w = 1.0 / var
    return {"chi2_dof": float(np.mean(d ** 2 * w)), "shift": float(np.sum(w * d) / w.sum()),
            "shift_err": float(1.0 / math.sqrt(w.sum())), "bins": len(common)}


def field_changes(rows, key: str, default: float) -> tuple[dict, int]:
    """Per field: the seed pairs' yardsticks and, per knob value, its field against the
    default's; and how many finished runs have no stored fields to test (re-analyse them).

    ``rows``: a sweep table's per-run rows (with ``key``, ``run_dir``, ``status``; the
    finished ones count). Returns ``(fields, missing)``, fields
    ``{name: {"seed_pairs": [chi2/dof, ...], "yardstick": mean, "yardstick_sd": sd,
    "shift_scale": the larger of sqrt(yardstick) and the rms of the pairs' shift /
    shift_err (at least 1), "changes": [{key:
    value, "chi2_dof", "shift", "shift_err", "shift_pull", "bins", "resolved"}]}}``, with
    ``shift_pull`` = shift / shift_err / shift_scale; a value is resolved when its chi2/dof
    exceeds the yardstick by :data:`RESOLVED` sd or its |shift_pull| exceeds
    :data:`SHIFT_RESOLVED`. A field is left out when the default's runs did not store it or
    fewer than two seed pairs did, and a value whose bins are not the default's (another
    bin size) has no change listed.
    """
    stored = {v: [_near(d) for d in dirs] for v, dirs in _done_runs(rows, key).items()}
    missing = sum(m is None for runs in stored.values() for m in runs)
    at = next((v for v in stored if np.isclose(v, default)), None)
    out = {}
    for name, _ in FIELDS:
        maps = {v: [m[name] for m in runs if m and m[name]] for v, runs in stored.items()}
        pairs = [compare(p, q) for runs in maps.values()
                 for p, q in itertools.combinations(runs, 2)]
        pairs = [c for c in pairs if c["bins"]]
        if at is None or not maps.get(at) or len(pairs) < 2:
            continue
        chi2 = [c["chi2_dof"] for c in pairs]
        mean, sd = float(np.mean(chi2)), float(np.std(chi2, ddof=1))
        # the slow noise, measured by the pairs bin by bin (well determined) and by their
        # mean shifts (which also see noise coherent over the region, from few pairs)
        scale = max(1.0, math.sqrt(mean), math.sqrt(np.mean(
            [(c["shift"] / c["shift_err"]) ** 2 for c in pairs])))
        ref = _mean(maps[at])
        changes = []
        for v in sorted(maps):
            if v == at or not maps[v]:
                continue
            c = compare(_mean(maps[v]), ref)
            if not c["bins"]:  # another grid (the bin-size knob): no bin to compare
                continue
            c["shift_pull"] = c["shift"] / c["shift_err"] / scale
            c["resolved"] = bool(c["chi2_dof"] > mean + RESOLVED * sd
                                 or abs(c["shift_pull"]) > SHIFT_RESOLVED)
            changes.append({key: v, **c})
        out[name] = {"seed_pairs": chi2, "yardstick": mean, "yardstick_sd": sd,
                     "shift_scale": scale, "changes": changes}
    return out, missing
