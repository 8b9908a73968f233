"""The interface every DEM engine implements (ASE's calculator split, in small).

An engine takes a run directory prepared by :func:`granjet.deck.prepare.prepare` (``config.toml``,
``run.json``, the packing pieces, ``in.jet.lmp``) and simulates it from step 0 or from its
last checkpoint, writing the run directory's contract (:mod:`granjet.rundir`): the
ledger, the dump frames and the checkpoints. Nothing else in granjet needs to know which
engine ran.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path


class Engine(ABC):
    """One DEM engine: its name, version, whether it runs under MPI, run and resume."""

    #: the name ``run.engine`` selects it by
    name: str = ""
    #: whether ``run.ranks > 1`` is supported
    supports_mpi: bool = False

    @abstractmethod
    def version(self) -> str:
        """The engine and its version, as recorded in ``summary.json`` (``LAMMPS 2Aug2023``)."""

    @abstractmethod
    def run(self, run_dir: str | Path, ranks: int = 1, resume: bool = False) -> None:
        """Simulate the prepared ``run_dir`` on ``ranks`` MPI ranks.

        When a site's launcher started ``ranks`` granjet processes
        (:func:`granjet.runtime.mpi.world`), every one of them calls it, as one rank.

        ``resume``: continue from the last checkpoint (``checkpoints/state.json``) instead
        of step 0. Raises :class:`granjet.errors.EngineError` if the engine fails and
        :class:`granjet.errors.Stopped` if a signal stopped it (with a checkpoint).
        """

    def resume(self, run_dir: str | Path, ranks: int = 1) -> None:
        """Continue ``run_dir`` from its last checkpoint."""
        self.run(run_dir, ranks=ranks, resume=True)

    def __repr__(self) -> str:
        return f"<granjet engine {self.name!r}>"
