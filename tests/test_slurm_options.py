"""The Slurm settings of a submitted sweep without a scheduler (granjet.config.slurm):
the ``[slurm]`` section is read and checked and is no part of the run's config; a
submission without sbatch says so. (The submission itself: tests/test_slurm.py.)"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from granjet import config
from granjet.config import slurm
from granjet.errors import ConfigError

JET = Path(__file__).parent / "data" / "slurm_jet.toml"


def test_slurm_section_is_read_checked_and_no_part_of_the_run(tmp_path):
    path = tmp_path / "jet.toml"
    path.write_text(JET.read_text() + '\naccount = "proj-1"\nextra = ["--mem=2G", "qos=low"]\n')
    options = slurm.from_file(path)
    assert (options.time, options.signal, options.max_requeues, options.account) == \
        ("1", 20, 20, "proj-1")
    assert options.sbatch_lines() == ["--account=proj-1", "--mem=2G", "--qos=low"]
    assert config.load(path) == config.load("small").replace(**{"time.average": 12.0,
                                                               "output.dump_interval": 0.25})
    # flags win over the file; a bad value names the setting and what is allowed
    assert slurm.merged(options, time="2:00:00", ntasks=None).time == "2:00:00"
    for name, value, message in (("time", "soon", "[slurm] time = 'soon': must be a Slurm "
                                  "time limit"),
                                 ("ntasks", 0, "[slurm] ntasks = 0: must be an integer >= 1"),
                                 ("walltime", "1", "[slurm] walltime: unknown setting")):
        path.write_text(f"[slurm]\n{name} = {value!r}\n".replace("'", '"'))
        with pytest.raises(ConfigError, match=re.escape(message)):
            slurm.from_file(path)


def test_submit_without_sbatch_says_so(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no sbatch, no squeue
    proc = subprocess.run([sys.executable, "-m", "granjet.cli", "sweep", "small", "--set",
                           "jet.width=12", "--out", str(tmp_path / "s"), "--submit", "slurm"],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "sbatch not found on PATH" in proc.stderr, proc.stderr
    assert not (tmp_path / "s").exists()  # nothing written
