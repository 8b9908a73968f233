"""Killed, interrupted and starved runs lose nothing; the same seed gives the same numbers.

Every test here compares with ``small_run`` (tests/conftest.py), one uninterrupted run of
inputs/examples/small.toml. "Equivalent" is the strongest thing that holds in serial:
**identical**. A serial LAMMPS run is deterministic, and the driver starts every chunk
with a full set-up (``run N pre yes``), so a run resumed from any checkpoint starts its
next chunk exactly as the uninterrupted run did. The tests therefore ask for byte-equal
dump frames, equal ledgers (but for wall-clock time) and equal science numbers in
summary.json and fields.h5 (but for timings and paths). The same holds under MPI for
the same number of ranks (seen here); across rank counts results agree statistically.
"""

from __future__ import annotations

import json
import logging
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from granjet import config
from granjet.workflow import run
from granjet.errors import InputFileError
from granjet import rundir

pytestmark = [pytest.mark.lammps]

SMALL = config.EXAMPLES / "small.toml"

# summary.json keys that measure the cost of this machine or invocation, not results
# (atom_steps is a trapezoid estimate of the work done, which a stop shifts by a few
# atoms x one chunk: LAMMPS counts grains that left the box only at the next set-up)
COST = ("wall_seconds", "atom_steps")
VOLATILE = {"simulation": {"engine_seconds", "atom_steps_per_second", "atom_steps",
                           "wall_seconds_this_invocation"},
            "analysis": {"fields_file", "figures"}}


def launch(args, log):
    """``granjet ARGS`` in its own process group (as a shell job), output to ``log``."""
    with open(log, "ab") as fh:
        return subprocess.Popen([sys.executable, "-m", "granjet.cli", *map(str, args)],
                                stdout=fh, stderr=fh, start_new_session=True)


def science(summary: dict) -> dict:
    """summary.json without the keys in VOLATILE."""
    return {section: ({k: v for k, v in body.items() if k not in VOLATILE.get(section, ())}
                      if isinstance(body, dict) else body)
            for section, body in summary.items()}


def datasets(path) -> dict:
    with h5py.File(path) as f:
        return {name: f[name][()] for name in f}


def assert_same_run(run_dir, reference, why=""):
    """Byte-equal dumps, equal ledgers (but for COST) and equal science numbers."""
    ref_dir, ref_summary = reference
    ours = sorted(p.name for p in (run_dir / "dumps").iterdir())
    assert ours == sorted(p.name for p in (ref_dir / "dumps").iterdir()), why
    for name in ours:
        assert (run_dir / "dumps" / name).read_bytes() == \
            (ref_dir / "dumps" / name).read_bytes(), f"dumps/{name} differs {why}"
    a, b = rundir.read_ledger(run_dir), rundir.read_ledger(ref_dir)
    for column in a:
        if column not in COST:
            np.testing.assert_array_equal(a[column], b[column], err_msg=f"{column} {why}")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert science(summary) == science(ref_summary), why
    ours, theirs = datasets(run_dir / "fields.h5"), datasets(ref_dir / "fields.h5")
    assert ours.keys() == theirs.keys()
    for name in ours:
        np.testing.assert_array_equal(ours[name], theirs[name], err_msg=f"{name} {why}")


def assert_consistent(run_dir, why=""):
    """What any stop must leave: a readable checkpoint and whole output files."""
    state_path = run_dir / "checkpoints" / "state.json"
    if state_path.exists():
        state = json.loads(state_path.read_text())
        assert (run_dir / "checkpoints" / state["restart"]).stat().st_size > 0, why
    if (run_dir / "summary.json").exists():
        json.loads((run_dir / "summary.json").read_text())
    if (run_dir / "fields.h5").exists():
        datasets(run_dir / "fields.h5")


def test_same_seed_gives_the_same_summary(small_run, tmp_path):
    again = run.run(SMALL, out=tmp_path / "again")
    assert_same_run(again, small_run)


def test_sigkill_at_random_moments_then_resume(small_run, tmp_path):
    """SIGKILL a run (process group) up to three times at random moments, resume each time.

    The moments are uniform over a whole invocation (set-up, packing, engine, analysis):
    the first within 6 s, most often before the first checkpoint, so that resume must
    start again from step 0; later ones within 25 s. The seed is printed on failure.
    """
    seed = int(os.environ.get("GRANJET_KILL_SEED", random.SystemRandom().randrange(10**6)))
    rng = random.Random(seed)
    out, log = tmp_path / "killed", tmp_path / "killed.log"
    history = []
    for attempt in range(3):
        started = (out / "run.json").exists()
        args = ["run", "--resume", out] if started else ["run", SMALL, "--out", out]
        delay = rng.uniform(0.0, 6.0 if attempt == 0 else 25.0)
        proc = launch(args, log)
        try:
            rc = proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            rc = proc.wait()
        history.append(f"{args[1]} killed after {delay:.2f} s: rc {rc}")
        why = f"(GRANJET_KILL_SEED={seed}: {'; '.join(history)})"
        if not (out / "run.json").exists():
            assert not out.exists(), f"a half-prepared run directory {why}"
        assert_consistent(out, why) if out.exists() else None
        if rc == 0:
            break
    started = (out / "run.json").exists()
    proc = launch(["run", "--resume", out] if started else ["run", SMALL, "--out", out], log)
    assert proc.wait(timeout=600) == 0, log.read_text()[-2000:] + why
    assert not list(tmp_path.glob(".killed.preparing.*")), why
    assert not list(out.rglob(".*.tmp")), why  # resume removed what the kills left
    assert_same_run(out, small_run, why)


def interrupt(out, log, *extra, rows=50, sig=signal.SIGINT):
    """Start ``granjet run SMALL --out OUT`` and, once the ledger has ``rows`` rows, send
    ``sig`` to its process group (as a terminal's Ctrl-C, or a scheduler, does); return
    its exit code and output."""
    proc = launch(["run", SMALL, "--out", out, *extra], log)
    ledger, deadline = out / "ledger.csv", time.monotonic() + 300
    while not (ledger.exists() and len(ledger.read_text().splitlines()) > rows):
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)
    os.killpg(proc.pid, sig)
    return proc.wait(timeout=120), log.read_text()


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory, lammps_available):
    """A run stopped by Ctrl-C mid-way through its engine phase, past its first
    checkpoint (every 40 rows), not on a checkpoint step: (run directory, rc, output)."""
    base = tmp_path_factory.mktemp("interrupted")
    rc, text = interrupt(base / "run", base / "run.log", rows=50)
    return base / "run", rc, text


def test_ctrl_c_checkpoints_and_says_how_to_resume(interrupted):
    out, rc, text = interrupted
    assert rc == 130, text
    assert f"stopped by SIGINT at step {rundir.read_ledger(out)['step'][-1]:.0f}, checkpoint " \
           f"written; resume with: granjet run --resume {out}" in text
    assert len([ln for ln in text.splitlines() if ln.startswith("granjet: stopped")]) == 1
    assert "Traceback" not in text
    state = json.loads((out / "checkpoints" / "state.json").read_text())
    last = int(rundir.read_ledger(out)["step"][-1])
    assert state["step"] == state["checkpoint_step"] == last  # stopped where it checkpointed
    assert (out / "checkpoints" / state["restart"]).exists()
    assert json.loads((out / "run.json").read_text())["status"] == "running"
    assert not (out / "summary.json").exists()


def test_a_broken_checkpoint_is_named(interrupted, tmp_path):
    src = interrupted[0]
    state = json.loads((src / "checkpoints" / "state.json").read_text())

    copy = shutil.copytree(src, tmp_path / "truncated")
    restart = copy / "checkpoints" / state["restart"]
    restart.write_bytes(restart.read_bytes()[: restart.stat().st_size // 2])
    with pytest.raises(InputFileError, match=rf"checkpoint {restart}: LAMMPS cannot read it"):
        run.run(resume=copy)

    copy = shutil.copytree(src, tmp_path / "state")
    (copy / "checkpoints" / "state.json").write_text('{"step": 12')
    with pytest.raises(InputFileError, match=r"checkpoint state .*state.json: unreadable"):
        run.run(resume=copy)

    copy = shutil.copytree(src, tmp_path / "gone")
    (copy / "checkpoints" / state["restart"]).unlink()
    with pytest.raises(InputFileError, match=rf"checkpoint {state['restart']} named by .* is "
                                             "missing"):
        run.run(resume=copy)


def test_resume_after_ctrl_c_is_identical_to_never_stopping(interrupted, small_run):
    out = interrupted[0]
    run.run(resume=out)
    assert_same_run(out, small_run, "(resumed after Ctrl-C)")


@pytest.mark.mpi
def test_mpi_run_stopped_by_sigterm_resumes_identical_to_never_stopping(small_mpi_run,
                                                                         tmp_path):
    """A scheduler's SIGTERM stops an MPI run as Ctrl-C does: a checkpoint, exit 143.

    With the same number of ranks, MPI runs repeat bitwise here too (seen with the
    wheel's MPICH on 2 ranks): the ranks split the box the same way and sum in the same
    order. Across rank counts they agree only statistically (tests/test_run.py)."""
    out = tmp_path / "mpi"
    rc, text = interrupt(out, tmp_path / "mpi.log", "--np", "2", rows=70, sig=signal.SIGTERM)
    assert rc == 143, text
    assert f"stopped by SIGTERM at step {rundir.read_ledger(out)['step'][-1]:.0f}, checkpoint " \
           f"written; resume with: granjet run --resume {out}" in text
    run.run(resume=out, ranks=2)
    assert_same_run(out, small_mpi_run, "(2 ranks, resumed after SIGTERM)")


def test_resume_of_a_finished_run_only_redoes_what_is_missing(small_run, tmp_path, caplog):
    copy = shutil.copytree(small_run[0], tmp_path / "copy")
    summary = json.loads((copy / "summary.json").read_text())
    del summary["analysis"]  # as if killed during the analysis
    (copy / "summary.json").write_text(json.dumps(summary))
    (copy / "fields.h5").unlink()
    ledger = (copy / "ledger.csv").read_bytes()
    run.run(resume=copy)
    assert (copy / "ledger.csv").read_bytes() == ledger  # the engine did not run again
    assert_same_run(copy, small_run)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="granjet"):  # granjet's messages are logged
        run.run(resume=copy)
    assert "the run was already complete and analysed" in caplog.text


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs (the run writes 4 MiB): needs root, as on the CI machine."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2M", "tmpfs", str(mnt)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({proc.stderr.strip()}); needs root")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_full_disk_stops_the_run_and_keeps_the_last_checkpoint(small_disk, small_run):
    out = small_disk / "run"
    proc = subprocess.run([sys.executable, "-m", "granjet.cli", "run", str(SMALL), "--out",
                           str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 4, proc.stderr  # OutputError
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("granjet: error:")]
    assert len(errors) == 1 and "Traceback" not in proc.stderr, proc.stderr
    state = json.loads((out / "checkpoints" / "state.json").read_text())
    assert f"the disk holding {out} is full" in errors[0]
    assert (f"the last good checkpoint, step {state['checkpoint_step']} "
            f"(checkpoints/{state['restart']}), is kept") in errors[0]
    assert f"granjet run --resume {out}" in errors[0]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == sorted(
        [state["restart"], "state.json"])  # no half-written restart beside it
    # make room, resume: the result is the uninterrupted run's
    subprocess.run(["mount", "-o", "remount,size=32M", str(small_disk)], check=True)
    proc = subprocess.run([sys.executable, "-m", "granjet.cli", "run", "--resume", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert_same_run(out, small_run, "(resumed after the disk filled)")


def test_the_disk_space_estimate_is_generous_but_not_wild(small_run):
    """The warning before a run that may not fit uses an estimate of its dump bytes: it
    must not be below what the run really writes, nor so far above that it cries wolf."""
    run_dir = small_run[0]
    meta = rundir.read_run(run_dir)
    written = sum(p.stat().st_size for p in (run_dir / "dumps").iterdir())
    estimate = run.estimated_output_bytes(meta)
    assert written <= estimate <= 3 * written, (written, estimate)
