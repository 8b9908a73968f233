"""The one place that loads the ``lammps`` Python module and opens LAMMPS instances.

The PyPI wheel's ``liblammps.so`` needs ``libmpi.so.12`` from the ``mpich`` wheel, which
lives in ``<venv>/lib`` and is not on the loader path; preloading it globally before
LAMMPS opens fixes that without LD_LIBRARY_PATH. A LAMMPS built on a site's MPI finds its
own MPI library (RPATH, or the site's environment modules), and then nothing is preloaded:
the wheel's library is loaded only when ``liblammps.so`` cannot be loaded without it.
"""

from __future__ import annotations

import os
import sys
from functools import lru_cache

from granjet.errors import GranjetError
from granjet.runtime.mpi import HOW_TO_INSTALL, load_mpi, world as launcher_world

@lru_cache(maxsize=None)
def lammps_module():
    """The ``lammps`` module, with its MPI library loaded."""
    load_mpi()
    try:
        import lammps
    except ImportError as exc:
        raise GranjetError(
            f"the lammps Python module cannot be loaded ({exc}); {HOW_TO_INSTALL}") from None
    return lammps


def open_lammps(args=("-log", "none", "-screen", "none"), world: bool = False):
    """A new LAMMPS instance.

    ``world``: shared by every rank of MPI's world (the driver's, under ``mpiexec``);
    otherwise this process's alone, which is the same thing without a launcher and
    ``MPI_COMM_SELF`` when a launcher started several granjet processes (rank 0's packing
    and version check while the other ranks wait).
    """
    lammps = lammps_module()
    comm = None
    if not world:
        if launcher_world().launched:
            from mpi4py import MPI

            comm = MPI.COMM_SELF
    try:
        if comm is None:
            return lammps.lammps(cmdargs=list(args))
        return lammps.lammps(cmdargs=list(args), comm=comm)
    except OSError as exc:  # the shared library (or one it needs) cannot be loaded
        raise GranjetError(f"LAMMPS cannot be opened ({exc}); {HOW_TO_INSTALL}") from None


@lru_cache(maxsize=None)
def lammps_version() -> str:
    lmp = open_lammps()
    try:
        return f"LAMMPS {lmp.version()}"
    finally:
        lmp.close()


def mpiexec() -> str:
    """The MPICH ``mpiexec`` that comes with the wheel (for ``--np N`` without a launcher)."""
    path = os.path.join(sys.prefix, "bin", "mpiexec")
    if not os.path.exists(path):
        raise GranjetError(
            f"run.ranks > 1 (or --np N): granjet starts the ranks itself with the LAMMPS "
            f"wheel's mpiexec, which is not at {path} (./setup.sh installs it); with a LAMMPS "
            "built on your site's MPI, start granjet under the site's launcher instead: "
            "`mpiexec -n N granjet run ...` or `srun granjet run ...` (docs/cluster.md)")
    return path
