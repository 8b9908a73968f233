"""Replicas: combining runs with other seeds into error bars that cover a rerun."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from granjet.studies.replicas import combine


def _summary(run_dir, seed, psi0, err):
    run_dir.mkdir(parents=True)
    (run_dir / "summary.json").write_text(json.dumps({
        "seed": seed, "config": {}, "versions": {},
        "simulation": {"flux_balance": 1.0, "flux_in": 1.0},
        "analysis": {"psi0_deg": psi0, "psi0_err_deg": err,
                     "exit_speed": 0.7, "exit_speed_err": 0.01}}))
    return run_dir


def test_seed_scatter_and_block_errors_combine(tmp_path):
    values = [49.0, 50.0, 51.5]
    dirs = [_summary(tmp_path / f"seed-{k}", k, v, 0.2) for k, v in enumerate(values)]
    c = combine(dirs)
    assert c["replicas"] == 3 and c["seeds"] == [0, 1, 2]
    assert c["psi0_deg"] == pytest.approx(np.mean(values))
    # the scatter of one run is the sample standard deviation over seeds: here it is
    # larger than the block errors, so it sets the error of the mean
    sd = float(np.std(values, ddof=1))
    assert c["psi0_deg_seed_sd"] == pytest.approx(sd)
    assert c["psi0_deg_err"] == pytest.approx(sd / math.sqrt(3))
    # identical replicas have no scatter: the block error (/ sqrt n) remains
    assert c["exit_speed_seed_sd"] == pytest.approx(0.0, abs=1e-12)  # round-off of 0.7
    assert c["exit_speed_err"] == pytest.approx(0.01 / math.sqrt(3))


def test_an_unanalysed_replica_is_named(tmp_path):
    from granjet.errors import InputFileError

    with pytest.raises(InputFileError, match="seed-9: no summary.json"):
        combine([tmp_path / "seed-9"])


@pytest.mark.parametrize("args, message", [
    (["--replicas", "1"], "--replicas = 1: must be at least 2"),
    (["--replicas", "2", "--np", "2"], "--replicas = 2: must not be combined with --np"),
    (["--jobs", "2"], "--jobs = 2: only with --replicas"),
])
def test_bad_replica_commands_give_one_line(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "granjet.cli", "run", *args, "--out",
                           str(tmp_path / "r")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "r" / "seed-12347").exists()  # the default seed
