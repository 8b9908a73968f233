"""``granjet run`` started by an MPI launcher, by hand, the way a cluster starts it.

``mpiexec -n 2 python -m granjet.cli run CFG`` (the wheel's MPICH, as a batch script runs
``srun granjet run``) starts two granjet processes, and they must make one run on two
ranks: rank 0 prepares and reports, both drive LAMMPS, both stop together on SIGTERM.
Such a run is the run granjet makes when it starts the two ranks itself (``--np 2``),
byte for byte: same ranks, same domain decomposition, same command sequence (the
project's same-rank-count reproducibility). A bad config under the launcher gives its
one message, once, and no rank is left waiting. The jet is tiny (D_jet = 10 d,
0.4 + 0.4 D_tar/U0, 5 frames): these tests compare the two ways of launching;
test_run.py checks the physics of 2 ranks.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granjet import config
from granjet.runtime import mpi as launcher
from granjet.workflow import run
from granjet import rundir

pytestmark = [pytest.mark.lammps, pytest.mark.mpi]

TINY = {"jet.width": 10.0, "time.transient": 0.4, "time.average": 0.4,
        "output.checkpoint_interval": 0.2, "analysis.blocks": 2}
# seconds after which a launch counts as hung (a tiny run takes a few)
HUNG = 300
# ledger columns that measure this machine's speed, not the run
COST = ("wall_seconds", "atom_steps")
# summary.json's timings, which differ between any two runs
TIMINGS = {"engine_seconds", "atom_steps_per_second", "atom_steps",
           "wall_seconds_this_invocation"}


def mpiexec() -> str:
    path = Path(sys.prefix) / "bin" / "mpiexec"
    if not path.exists():
        pytest.skip(f"no mpiexec at {path} (the mpich wheel); run ./setup.sh")
    return str(path)


def launch(*args, n: int = 2) -> subprocess.CompletedProcess:
    """``mpiexec -n N python -m granjet.cli ARGS``: N granjet processes, as a cluster."""
    return subprocess.run([mpiexec(), "-n", str(n), sys.executable, "-m", "granjet.cli",
                           *map(str, args)], capture_output=True, text=True, timeout=HUNG)


def frames(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run_dir / "dumps").glob("dump.*.txt"))}


@pytest.fixture(scope="module")
def tiny_toml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("launcher") / "tiny.toml"
    path.write_text(config.load(config.EXAMPLES / "small.toml").replace(**TINY).to_toml())
    return path


@pytest.fixture(scope="module")
def own_ranks(tiny_toml, tmp_path_factory, lammps_available):
    """The tiny jet on 2 ranks that granjet starts itself (``--np 2``)."""
    return run.run(tiny_toml, out=tmp_path_factory.mktemp("launcher") / "np2", ranks=2,
                   analyze=False)


@pytest.fixture(scope="module")
def launched(tiny_toml, tmp_path_factory, lammps_available):
    """The tiny jet under ``mpiexec -n 2 granjet run``: (run directory, process)."""
    out = tmp_path_factory.mktemp("launcher") / "mpiexec"
    return out, launch("run", tiny_toml, "--out", out, "--no-analyze")


def test_launched_run_is_one_run_on_two_ranks(launched, own_ranks):
    out, proc = launched
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    # rank 0 alone speaks: one plan line, one report
    assert proc.stderr.count("granjet: plan:") == 1, proc.stderr
    assert len(re.findall(r"^run directory *:", proc.stdout, re.M)) == 1, proc.stdout
    assert "on 2 rank(s)" in proc.stdout
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "complete" and meta["ranks"] == 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulation"]["ranks"] == 2
    assert config.load(out / "config.toml").run.ranks == 2
    grids = re.findall(r"(\d+) by (\d+) by (\d+) MPI processor grid",
                       (out / "log.lammps").read_text())
    assert grids and all(math.prod(map(int, g)) == 2 for g in grids), grids
    # the run granjet's own --np 2 makes, byte for byte
    ours, theirs = frames(out), frames(own_ranks)
    assert ours and ours.keys() == theirs.keys()
    for name in ours:
        assert ours[name] == theirs[name], f"dumps/{name} differs from the --np 2 run's"
    a, b = rundir.read_ledger(out), rundir.read_ledger(own_ranks)
    for column in a:
        if column not in COST:
            np.testing.assert_array_equal(a[column], b[column], err_msg=column)
    reference = json.loads((own_ranks / "summary.json").read_text())
    for key in set(summary["simulation"]) - TIMINGS:
        assert summary["simulation"][key] == reference["simulation"][key], key
    assert summary["config"] == reference["config"] and summary["seed"] == reference["seed"]


def test_sigterm_stops_every_rank_and_the_launcher_resumes(tiny_toml, own_ranks, tmp_path):
    """SIGTERM (what a scheduler sends at its time limit) after the first checkpoint: the
    ranks stop together with a checkpoint, exit 143, and ``mpiexec -n 2 granjet run
    --resume`` finishes the run, byte-equal to the unstopped 2-rank run: every dump frame,
    the ledger (but for its timings) and target.csv. The stop falls off the checkpoint
    cadence (the chunk after the first checkpoint, or a later one), where the stop's own
    checkpoint used to store some contact histories on the wrong pairs
    (granjet.deck.render.RESTART_SETUP): before that fix the frames differed from the
    first one after the stop on (seen stopped at step 8450, the chunk after the first
    checkpoint)."""
    out, log = tmp_path / "stopped", tmp_path / "first.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen([mpiexec(), "-n", "2", sys.executable, "-m", "granjet.cli",
                                 "run", str(tiny_toml), "--out", str(out), "--no-analyze"],
                                stdout=fh, stderr=fh)
    try:
        t0 = time.monotonic()
        while not list((out / "checkpoints").glob("restart.*.bin")):
            assert proc.poll() is None, f"ended before its first checkpoint: {log.read_text()}"
            assert time.monotonic() - t0 < HUNG, "no checkpoint: hung?"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)  # mpiexec passes it on to both ranks
        assert proc.wait(timeout=HUNG) == 128 + signal.SIGTERM, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
    first = log.read_text()
    assert first.count("stopped by SIGTERM") == 1 and "Traceback" not in first, first
    stopped_at = json.loads((out / "checkpoints" / "state.json").read_text())["step"]
    assert 0 < stopped_at < json.loads((out / "run.json").read_text())["end_step"]
    resumed = launch("run", "--resume", out, "--no-analyze")
    assert resumed.returncode == 0, resumed.stderr
    assert len(re.findall(r"^run directory *:", resumed.stdout, re.M)) == 1
    assert "on 2 rank(s)" in resumed.stdout
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "complete" and meta["ranks"] == 2
    ours, theirs = frames(out), frames(own_ranks)
    assert ours.keys() == theirs.keys()
    assert [name for name in ours if ours[name] != theirs[name]] == [], \
        f"frames differ from the unstopped run's (stopped at step {stopped_at})"
    a, b = rundir.read_ledger(out), rundir.read_ledger(own_ranks)
    for column in a:
        if column not in COST:
            np.testing.assert_array_equal(a[column], b[column], err_msg=column)
    assert (out / "target.csv").read_bytes() == (own_ranks / "target.csv").read_bytes()


def test_launched_resume_of_a_complete_run_only_says_so(launched):
    out, _ = launched
    proc = launch("run", "--resume", out, "--no-analyze")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("the run was already complete") == 1, proc.stderr


def test_bad_config_under_a_launcher_gives_one_message(tmp_path, lammps_available):
    bad = tmp_path / "bad.toml"
    bad.write_text("[jet]\nwidth = -1.0\n")
    proc = launch("run", bad, "--out", tmp_path / "bad")
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines == [f"granjet: error: jet.width = -1.0: {config.allowed('jet.width')}"], \
        proc.stderr
    assert not (tmp_path / "bad").exists()
    # asking for other ranks than the launcher started: one message naming --np
    proc = launch("run", bad, "--np", "3", "--out", tmp_path / "bad")
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("granjet: error: --np = 3: "), proc.stderr
    assert "2 processes" in lines[0] and "Traceback" not in proc.stderr


def test_launcher_hints(monkeypatch):
    assert launcher.hint({}) is None
    assert launcher.hint({"PMI_SIZE": "4", "PMI_RANK": "1"}) == ("PMI_SIZE", 4)
    assert launcher.hint({"OMPI_COMM_WORLD_SIZE": "8"}) == ("OMPI_COMM_WORLD_SIZE", 8)
    assert launcher.hint({"SLURM_STEP_NUM_TASKS": "64", "SLURM_PROCID": "3"}) == \
        ("SLURM_STEP_NUM_TASKS", 64)
    assert launcher.hint({"PMIX_RANK": "0"}) == ("PMIX_RANK", None)
    # a Slurm batch script has SLURM_NTASKS and SLURM_PROCID = 0 but is no launched task:
    # a plain `granjet run` in it stays a plain run
    assert launcher.hint({"SLURM_NTASKS": "64", "SLURM_PROCID": "0", "SLURM_JOB_ID": "7"}) \
        is None
    # a launcher of one process (an interactive `srun --pty bash`) is no launch: world()
    # does not even load MPI for it
    monkeypatch.setenv("SLURM_STEP_NUM_TASKS", "1")
    launcher.world.cache_clear()
    assert launcher.world() == launcher.World(hint="SLURM_STEP_NUM_TASKS=1")
    monkeypatch.delenv("SLURM_STEP_NUM_TASKS")
    launcher.world.cache_clear()
    # the test process itself was started by no launcher
    assert not launcher.world().launched


# -- a LAMMPS that is not the wheel's ---------------------------------------------------

def test_without_the_wheels_mpi_the_message_says_what_to_install():
    """A liblammps.so that cannot find an MPI library, and no wheel MPI to load for it:
    one message naming the library and the ways to install LAMMPS (run in a fresh
    process: this one has loaded the wheel's MPI already)."""
    code = ("import sys; from pathlib import Path; import granjet.runtime.lammps as m; "
            "import granjet.runtime.mpi as mpi; "
            "mpi.wheel_libmpi = lambda: Path('/nonexistent/libmpi.so.12'); "
            "from granjet.errors import GranjetError\n"
            "try:\n    m.lammps_module()\nexcept GranjetError as e:\n    print(e)\n")
    # the wheel's `import lammps` puts <venv>/lib on LD_LIBRARY_PATH of this process (its
    # executable.py), which would let the child find the wheel's MPI anyway
    env = {k: v for k, v in os.environ.items() if k != "LD_LIBRARY_PATH"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "liblammps.so cannot be loaded" in proc.stdout and "libmpi.so.12" in proc.stdout, \
        proc.stdout + proc.stderr
    assert "make install-python" in proc.stdout and "docs/cluster.md" in proc.stdout


def test_np_without_the_wheels_mpiexec_says_to_use_the_sites_launcher(monkeypatch, tmp_path):
    from granjet.runtime import lammps as lammps_lib
    from granjet.errors import GranjetError

    monkeypatch.setattr(sys, "prefix", str(tmp_path))
    with pytest.raises(GranjetError, match=r"run.ranks > 1 \(or --np N\).*srun granjet run"):
        lammps_lib.mpiexec()
