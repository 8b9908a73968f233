"""When an MPI launcher started granjet: which rank this process is, of how many.

``mpiexec -n N granjet run ...`` or ``srun granjet run ...`` starts N granjet processes;
:func:`granjet.workflow.run.run` makes them the N LAMMPS ranks of one run (rank 0 prepares,
every rank drives LAMMPS, rank 0 analyses). A plain ``granjet run`` has no launcher, and
then nothing here imports MPI: :func:`world` is a world of one, from the environment alone.

A launcher is recognised by what it puts in the environment of each process it starts
(:data:`HINTS`); MPI itself (mpi4py's ``COMM_WORLD``, on the MPI library LAMMPS uses) then
says how many processes there are. The variables are hints only: when a launcher says
N > 1 and MPI says 1, mpi4py and LAMMPS are built on another MPI than the launcher's, and
each of the N processes would run the whole jet; :func:`world` says so instead.

The ranks wait for one another without spinning a core (:func:`share`, :func:`agree`):
a blocking MPI wait busy-polls in MPICH, and rank 0's packing or analysis can take
minutes.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
import signal
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from granjet.errors import GranjetError
import threading

#: environment variables a launcher sets in every process it starts, with the number of
#: processes when it has one: MPICH/Intel MPI hydra and Slurm's PMI (PMI_SIZE), Open MPI
#: (OMPI_COMM_WORLD_SIZE), MVAPICH (MV2_COMM_WORLD_SIZE), a Slurm job step, i.e. srun
#: (SLURM_STEP_NUM_TASKS; not SLURM_NTASKS, which the batch script itself has too), and
#: PMIx launchers (PMIX_RANK, no size)
HINTS = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MV2_COMM_WORLD_SIZE", "SLURM_STEP_NUM_TASKS",
         "PMIX_RANK")
#: seconds a rank that failed alone waits for the others before it aborts them all
ALONE_TIMEOUT = 30.0
#: seconds between two looks at a pending MPI request
POLL = 0.05


@dataclass(frozen=True)
class World:
    """The processes a launcher started: this one's ``rank`` of ``size``."""

    rank: int = 0
    size: int = 1
    #: a duplicate of mpi4py's ``COMM_WORLD`` (same ranks, its own messages) when
    #: ``size > 1``
    comm: object = None
    #: the environment variable that said a launcher started this process (``PMI_SIZE=2``)
    hint: str = ""

    @property
    def launched(self) -> bool:
        """Whether this process is one of several a launcher started."""
        return self.size > 1


def hint(environ=None) -> tuple[str, int | None] | None:
    """``(variable, processes or None)`` of the first launcher variable set, or None."""
    environ = os.environ if environ is None else environ
    for name in HINTS:
        value = environ.get(name)
        if value is None:
            continue
        if name == "PMIX_RANK":
            return name, None
        try:
            return name, int(value)
        except ValueError:
            return name, None
    return None


#: what to read when no LAMMPS can be loaded
HOW_TO_INSTALL = ("install the LAMMPS wheel (./setup.sh, or pip install 'lammps[mpi]'), or a "
                  "LAMMPS built as a shared library with the GRANULAR package and installed "
                  "with `make install-python` (docs/cluster.md)")


def wheel_libmpi() -> Path:
    """Where the ``mpich`` wheel puts its MPI library (it may not be there)."""
    return Path(sys.prefix) / "lib" / "libmpi.so.12"


@lru_cache(maxsize=None)
def load_mpi() -> None:
    """Load the LAMMPS library of the ``lammps`` module with its MPI library, globally.

    Done before mpi4py is imported under a launcher, so that mpi4py uses the same MPI
    library as LAMMPS. A module whose library is not in its package folder (an in-place
    build on LD_LIBRARY_PATH) loads it itself.
    """
    spec = importlib.util.find_spec("lammps")
    if spec is None or not spec.submodule_search_locations:
        raise GranjetError(f"the lammps Python module is not installed; {HOW_TO_INSTALL}")
    lib = Path(list(spec.submodule_search_locations)[0]) / "liblammps.so"
    if not lib.exists():
        return
    try:
        ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
        return
    except OSError as exc:
        first = exc
    if "libmpi" in str(first) and wheel_libmpi().exists():
        ctypes.CDLL(str(wheel_libmpi()), mode=ctypes.RTLD_GLOBAL)
        try:
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
            return
        except OSError as exc:
            first = exc
    raise GranjetError(f"the LAMMPS library {lib} cannot be loaded ({first}); "
                       f"{HOW_TO_INSTALL}")


@lru_cache(maxsize=None)
def world() -> World:
    """This process's place among the processes an MPI launcher started (cached).

    Without a launcher variable in the environment, or with one that says one process:
    ``World()`` (rank 0 of 1), and MPI is not touched. With one: the LAMMPS library and
    its MPI are loaded, then mpi4py, which initialises MPI, before any LAMMPS instance
    opens.

    Raises
    ------
    GranjetError
        If mpi4py cannot be loaded under a launcher, or MPI sees one process where the
        launcher started several.
    """
    found = hint()
    if found is None:
        return World()
    name, expected = found
    if expected == 1:  # a launcher of one process (an `srun --pty bash`): a plain granjet
        return World(hint=f"{name}=1")
    load_mpi()  # mpi4py must use the MPI library LAMMPS uses: load it first
    try:
        from mpi4py import MPI
    except ImportError as exc:
        raise GranjetError(
            f"{name} is set: an MPI launcher started granjet, but mpi4py cannot be loaded "
            f"({exc}); install mpi4py built on the launcher's MPI (docs/cluster.md)") from None
    comm = MPI.COMM_WORLD
    size = comm.Get_size()
    said = f"{name}={os.environ[name]}"
    if size == 1 and expected is not None and expected > 1:
        library = MPI.Get_library_version().strip().splitlines()[0]
        raise GranjetError(
            f"{said}: the launcher started {expected} processes, but MPI ({library}) sees "
            "this one alone, so each would run the whole jet: mpi4py and LAMMPS are built on "
            "another MPI than the launcher's. Launch with that MPI's own mpiexec, or build "
            "both on the site's MPI (docs/cluster.md)")
    if size == 1:
        return World(hint=said)
    # granjet's own messages between ranks go on a copy of the world: on COMM_WORLD
    # itself, a rank waiting in share() or agree() could match a collective LAMMPS runs
    return World(comm.Get_rank(), size, comm.Dup(), said)


class OnRankZero(GranjetError):
    """Raised on the other ranks when rank 0 failed or stopped; rank 0 has said why."""

    def __init__(self, code: int):
        super().__init__(f"the run failed or stopped on rank 0 (exit code {code}); rank 0 "
                         "printed why")
        self.exit_code = code


def exit_code(exc: BaseException) -> int:
    """The exit code the ``granjet`` command gives for ``exc``."""
    if isinstance(exc, GranjetError):
        return exc.exit_code
    if isinstance(exc, KeyboardInterrupt):
        return 128 + getattr(exc, "signum", signal.SIGINT)
    return 1


class _Deferred:
    """Ignore SIGINT and SIGTERM while a rank waits for rank 0: a launcher signals every
    rank, rank 0 too, and rank 0's outcome decides for all."""

    def __enter__(self):
        self.previous = {}
        if threading.current_thread() is threading.main_thread():
            self.previous = {s: signal.signal(s, signal.SIG_IGN)
                             for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)


def _wait(request, give_up=None) -> bool:
    """Wait for ``request`` idly; False if ``give_up()`` says to stop waiting first."""
    while not request.Test():
        if give_up is not None and give_up():
            return False
        time.sleep(POLL)
    return True


def share(w: World, value=None):
    """Rank 0's ``value`` on every rank, once rank 0 has it; the others wait idly.

    Every rank calls it at the same point; a waiting rank ignores SIGINT and SIGTERM
    (:class:`_Deferred`).
    """
    if w.rank == 0:
        _wait(w.comm.Ibarrier())
        return w.comm.bcast(value, root=0)
    with _Deferred():
        _wait(w.comm.Ibarrier())
        return w.comm.bcast(None, root=0)


def agree(w: World, code: int, message: str = "") -> list[tuple[int, str]]:
    """Every rank's ``(exit code, message)``, once all ranks have finished the same step.

    A rank that failed while the others went on (a LAMMPS error on one rank, a disk full
    on rank 0) would wait for them for ever: they wait inside LAMMPS for it. If the others
    do not arrive within :data:`ALONE_TIMEOUT`, it prints its message and aborts them all
    with its exit code.
    """
    t0 = time.monotonic()

    def alone() -> bool:
        return code != 0 and time.monotonic() - t0 > ALONE_TIMEOUT

    if not _wait(w.comm.Ibarrier(), give_up=alone):
        print(f"granjet: error: rank {w.rank} of {w.size}: {message or 'failed'}; the other "
              "ranks went on without it: aborting them all", file=sys.stderr, flush=True)
        w.comm.Abort(code)
    return w.comm.allgather((code, message))
