"""Psi0's error bar against what other seeds give (issue 20, item 9): six seeds of the small
jet, each run long enough to measure its own error; and the region estimator's short
windows, which cannot, saying so.

Too long for the suite (six runs of 30 D_tar/U0, ~10 min on a free core; marker `long`,
deselected by default): ``pytest -m long tests/test_psi0_errors.py`` runs it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granjet.fields.dumps import DumpSeries
from granjet.fields.ejecta import ejecta_margin, ejecta_results, stream_sums

#: the small jet (D_jet = 12 d, the small example's physics and packing period) run for a
#: 24 D_tar/U0 window after its 6 D_tar/U0 transient
LONG_SMALL = """
seed = 7
[jet]
width = 12.0
repeat_length = 36.0
[time]
transient = 6.0
average = 24.0
[output]
dump_interval = 0.1
"""
SEEDS = 6


def _frame_sums(run_dir):
    """Per-frame stream sums of a run's window, shape (frames, 2, k), and the margin."""
    info = json.loads((run_dir / "run.json").read_text())
    margin = ejecta_margin(info["jet_width"])
    series = DumpSeries(run_dir / "dumps", dt=info["dt"], first_step=info["avg_start_step"],
                        last_step=info["end_step"], reader="numpy")
    return np.array([stream_sums(f.pos, f.vel, f.mass, f.types, info["target_width"], margin)
                     for f in series]), margin


@pytest.mark.lammps
@pytest.mark.long
def test_six_seeds_scatter_as_their_runs_errors_say(tmp_path, lammps_available):
    from granjet.studies.replicas import run_replicas

    cfg = tmp_path / "long_small.toml"
    cfg.write_text(LONG_SMALL)
    out = tmp_path / "seeds"
    run_replicas(cfg, SEEDS, out, jobs=1, progress=lambda *_: None)
    psi, err, windows = [], [], []
    for seed in range(7, 7 + SEEDS):
        run_dir = out / f"seed-{seed}"
        a = json.loads((run_dir / "summary.json").read_text())["analysis"]
        psi.append(a["psi0_deg"])
        err.append(a["psi0_err_deg"])
        sums, margin = _frame_sums(run_dir)
        for w in np.array_split(sums, 8):   # the small example's 3 D_tar/U0 windows
            blocks = np.array([b.sum(axis=0) for b in np.array_split(w, 4)])
            windows.append(ejecta_results(blocks, margin, len(w), frame_sums=w))
    psi, err = np.array(psi), np.array(err)
    assert np.all(np.isfinite(err)) and np.all(err > 0)
    # The spread of (Psi0_i - mean) / err_i (Psi0 by the sheets' momentum flux), made
    # unbiased for the mean's subtraction: 1 if the errors are right; over six seeds it
    # scatters by 1/sqrt(2 x 5) = 0.32 (a chi with 5 dof): 0.45-1.65 is 1.7 sd either
    # way. Measured by hand 2026-12-17 on the dumps of these runs of seeds 7-11 and of
    # seed 7 with a 288 d packing (one busy core): 1.28 (sd 0.44 deg, rms error 0.51).
    pull = math.sqrt(SEEDS / (SEEDS - 1)) * np.sqrt(np.mean(((psi - psi.mean()) / err) ** 2))
    assert 0.45 < pull < 1.65, (psi, err, pull)
    # The region estimator's 3 D_tar/U0 windows (the small example's) are too short to
    # measure their own error (its correlation time is 12-13 frames; 45 of 48 windows of
    # those six runs said so) and must say so
    flagged = np.mean([w.psi0_err_lower_bound for w in windows])
    assert flagged > 0.75, flagged
