"""One process per run directory (granjet.lock), tested with real processes.

A second ``granjet run --resume``, ``granjet analyze`` or ``run --overwrite`` on a run
directory that a live process holds refuses with one line naming the holder's pid; after
the holder is SIGKILLed the kernel has released its ``flock``, so the stale ``.lock``
file does not block a resume. The engine's processes (mpiexec and its ranks, LIGGGHTS)
inherit the lock: it is free only when they are gone too.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import write_record
from granjet import config, rundir
from granjet.rundir import lock
from granjet.errors import GranjetError
from granjet.rundir.lock import RunDirBusy, RunLock

SMALL = config.EXAMPLES / "small.toml"

HOLD = """
import sys, time
from granjet.rundir.lock import RunLock
RunLock(sys.argv[1], "test holder").acquire()
print("locked", flush=True)
time.sleep(600)
"""


def granjet(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "granjet.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=600)


def _holder(run_dir: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(run_dir)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def _fake_run_dir(path: Path) -> Path:
    """A run directory as far as the commands read it before they take the lock."""
    path.mkdir()
    (path / "config.toml").write_text(config.load(SMALL).to_toml())
    write_record(path, config.load(SMALL), status="running")
    return path


def test_a_second_process_is_refused_with_the_holders_pid(tmp_path):
    run_dir = _fake_run_dir(tmp_path / "run")
    holder = _holder(run_dir)
    try:
        for args in (("run", "--resume", run_dir), ("analyze", run_dir),
                     ("run", SMALL, "--out", run_dir, "--overwrite")):
            out = granjet(*args)
            assert out.returncode == RunDirBusy.exit_code, (args, out.stderr)
            assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
            assert f"in use by pid {holder.pid} (test holder)" in out.stderr, out.stderr
        assert lock.holder(run_dir) == f"pid {holder.pid} (test holder)"
        with pytest.raises(RunDirBusy):
            RunLock(run_dir, "this test").acquire()
    finally:
        holder.kill()
        holder.wait()
    # SIGKILL: the kernel released the flock; the stale file names a dead pid, blocks nothing
    assert (run_dir / ".lock").read_text().startswith(f"{holder.pid} ")
    assert lock.holder(run_dir) is None
    with RunLock(run_dir, "this test"):
        assert lock.holder(run_dir) == f"pid {os.getpid()} (this process)"
        with RunLock(run_dir, "nested"):  # re-entrant: run() analyses while it holds it
            pass
        assert lock.holder(run_dir) == f"pid {os.getpid()} (this process)"
    assert lock.holder(run_dir) is None


@pytest.mark.lammps
def test_resume_during_a_live_run_is_refused_and_after_sigkill_it_goes_on(
        tmp_path, lammps_available):
    cfg = tmp_path / "short.toml"
    cfg.write_text(config.load(SMALL).replace(**{
        # long enough that two commands' start-ups fit in it on a fast, idle machine
        "time.transient": 4.0, "time.average": 1.0, "output.checkpoint_interval": 0.5,
    }).to_toml())
    run_dir = tmp_path / "short"
    with open(tmp_path / "first.log", "w") as log:
        first = subprocess.Popen([sys.executable, "-m", "granjet.cli", "run", str(cfg),
                                  "--out", str(run_dir), "--no-analyze"],
                                 stdout=log, stderr=log, start_new_session=True)
    try:
        deadline = time.monotonic() + 300  # the packing, if not cached: ~20 s
        while not (run_dir / "ledger.csv").exists():
            assert first.poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, "the first run never started its engine"
            time.sleep(0.2)
        for args in (("run", "--resume", run_dir), ("analyze", run_dir)):
            out = granjet(*args)
            assert first.poll() is None, "the first run ended before the test was done"
            assert out.returncode == RunDirBusy.exit_code, (args, out.stderr)
            assert out.stderr.strip() == (
                f"granjet: error: {run_dir}: in use by pid {first.pid} (granjet run); one "
                "granjet process at a time per run directory: wait for it to finish, or "
                f"stop it (Ctrl-C or kill PID) and then `granjet run --resume {run_dir}`")
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    out = granjet("run", "--resume", run_dir, "--no-analyze")
    assert out.returncode == 0, out.stderr
    steps = rundir.read_ledger(run_dir)["step"]
    assert (steps[1:] > steps[:-1]).all(), "the ledger has duplicate or unordered rows"


def _descendants(pid: int) -> list[int]:
    """Every live descendant of ``pid`` (Linux /proc)."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                kids = [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
            found += kids
            todo += kids
    return found


def _rows(run_dir: Path) -> int:
    try:
        return len(rundir.read_ledger(run_dir)["step"])
    except GranjetError:  # not written yet, or only its header
        return 0


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.lammps
@pytest.mark.mpi
def test_sigkill_of_the_holder_alone_leaves_its_ranks_locking_until_they_stop(
        tmp_path, lammps_available):
    """``granjet run --np 2`` holds the lock; its mpiexec and ranks inherit the lock's
    descriptor, and mpiexec gets SIGTERM when granjet dies. SIGKILL granjet alone: the
    directory stays locked while a rank lives, the ranks checkpoint and stop by themselves,
    and then the lock is free."""
    cfg = tmp_path / "short.toml"
    cfg.write_text(config.load(SMALL).replace(**{"time.transient": 4.0,
                                                 "time.average": 1.0}).to_toml())
    run_dir, children = tmp_path / "short", []
    with open(tmp_path / "first.log", "w") as log:
        first = subprocess.Popen([sys.executable, "-m", "granjet.cli", "run", str(cfg),
                                  "--out", str(run_dir), "--np", "2", "--no-analyze"],
                                 stdout=log, stderr=log, start_new_session=True)
    try:
        deadline = time.monotonic() + 300  # the packing, if not cached: ~20 s
        while _rows(run_dir) < 2:
            assert first.poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, "the run never started its engine"
            time.sleep(0.2)
        children = _descendants(first.pid)
        assert len(children) >= 3, children  # mpiexec, its proxy, 2 ranks
        os.kill(first.pid, signal.SIGKILL)
        first.wait()
        held = lock.holder(run_dir)
        alive = [pid for pid in children if _alive(pid)]
        assert alive and held == f"pid {first.pid} (granjet run)", (alive, held)
        deadline = time.monotonic() + 120
        while any(_alive(pid) for pid in children):
            assert time.monotonic() < deadline, "the ranks went on without their holder"
            time.sleep(0.2)
    finally:
        for pid in [first.pid, *children]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert lock.holder(run_dir) is None
    text = (tmp_path / "first.log").read_text()
    assert "stopped by SIGTERM at step" in text, text  # the ranks' own checkpoint
    state = json.loads((run_dir / "checkpoints" / "state.json").read_text())
    assert state["step"] == rundir.read_ledger(run_dir)["step"][-1]
