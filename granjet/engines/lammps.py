"""LAMMPS as an :class:`~granjet.engines.base.Engine`: the driver of
:mod:`granjet.engines.lammps_driver`, in this process (one rank, or one of the ranks a
site's launcher started: every one of them calls :meth:`LammpsEngine.run`) or under the
wheel's ``mpiexec``, which this process starts (one copy of the driver per rank)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from granjet.deck.render import DECOMPOSITION_VARIABLE, decomposition
from granjet.errors import EngineError, Stopped
from granjet.runtime.mpi import world
from granjet.rundir.lock import die_with_parent, held_fd
from granjet.engines.base import Engine
from granjet.runtime.lammps import lammps_version
from granjet.engines.lammps_driver import LammpsDriver
from granjet.runtime.lammps import mpiexec


class LammpsEngine(Engine):
    """LAMMPS through its Python module; MPI through the launcher that started granjet, or
    the wheel's MPICH ``mpiexec``."""

    name = "lammps"
    supports_mpi = True

    def version(self) -> str:
        return lammps_version()

    def run(self, run_dir: str | Path, ranks: int = 1, resume: bool = False) -> None:
        run_dir = Path(run_dir)
        # a bad GRANJET_DECOMPOSITION is refused here, before any rank starts
        decomposition(ranks, os.environ.get(DECOMPOSITION_VARIABLE))
        if ranks == world().size:  # this process alone, or as one rank of a site's launcher

            LammpsDriver(run_dir, resume=resume).run()
            return

        cmd = [mpiexec(), "-n", str(ranks), sys.executable, "-m",
               "granjet.engines.lammps_driver", str(run_dir)] + (["--resume"] if resume else [])
        # the ranks keep the run directory's lock (its descriptor) while they live, and
        # mpiexec gets SIGTERM if this process dies: the ranks then checkpoint and stop
        lock = held_fd(run_dir)
        returncode = _wait_for_ranks(subprocess.Popen(
            cmd, pass_fds=() if lock is None else (lock,), preexec_fn=die_with_parent))
        if returncode - 128 in (signal.SIGINT, signal.SIGTERM):
            raise Stopped(returncode - 128, told=True)  # rank 0 said where and how to resume
        if returncode != 0:
            raise EngineError("run", " ".join(cmd), "the MPI driver failed (its message is "
                              f"above; LAMMPS's log is {run_dir / 'log.lammps'})",
                              run_dir=run_dir, returncode=returncode)


def _wait_for_ranks(proc: subprocess.Popen) -> int:
    """Wait for mpiexec, passing it a Ctrl-C or SIGTERM that reaches this process.

    The ranks stop after their current chunk, with a checkpoint; this process waits for
    that instead of killing them (as ``subprocess.run`` would, 0.25 s after a Ctrl-C).
    """
    def forward(signum, frame):
        if proc.poll() is None:
            proc.send_signal(signum)

    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return proc.wait()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
