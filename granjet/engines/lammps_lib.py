"""The one place that loads the ``lammps`` Python module.

The PyPI wheel's ``liblammps.so`` needs ``libmpi.so.12`` from the ``mpich`` wheel, which
lives in ``<venv>/lib`` and is not on the loader path; preloading it globally before
``import lammps`` fixes that without LD_LIBRARY_PATH.
"""

from __future__ import annotations

import ctypes
import os
import sys
from functools import lru_cache

from ..errors import GranjetError


@lru_cache(maxsize=None)
def lammps_module():
    """The ``lammps`` module, with its MPI library preloaded."""
    libmpi = os.path.join(sys.prefix, "lib", "libmpi.so.12")
    if os.path.exists(libmpi):
        ctypes.CDLL(libmpi, mode=ctypes.RTLD_GLOBAL)
    try:
        import lammps
    except ImportError as exc:
        raise GranjetError(
            f"the lammps Python module cannot be loaded ({exc}); run ./setup.sh") from None
    return lammps


def open_lammps(args=("-log", "none", "-screen", "none"), comm=None):
    """A new LAMMPS instance (``comm``: an mpi4py communicator, or None for the world)."""
    lammps = lammps_module()
    if comm is None:
        return lammps.lammps(cmdargs=list(args))
    return lammps.lammps(cmdargs=list(args), comm=comm)


@lru_cache(maxsize=None)
def lammps_version() -> str:
    lmp = open_lammps()
    try:
        return f"LAMMPS {lmp.version()}"
    finally:
        lmp.close()


def mpiexec() -> str:
    """The MPICH ``mpiexec`` that comes with the wheel."""
    path = os.path.join(sys.prefix, "bin", "mpiexec")
    if not os.path.exists(path):
        raise GranjetError(f"mpiexec not found at {path}; run ./setup.sh")
    return path
