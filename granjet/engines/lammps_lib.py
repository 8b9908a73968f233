"""The one place that loads the ``lammps`` Python module and its MPI library.

The PyPI wheel's ``liblammps.so`` needs ``libmpi.so.12`` from the ``mpich`` wheel, which
lives in ``<venv>/lib`` and is not on the loader path; preloading it globally before
LAMMPS opens fixes that without LD_LIBRARY_PATH. A LAMMPS built on a site's MPI finds its
own MPI library (RPATH, or the site's environment modules), and then nothing is preloaded:
the wheel's library is loaded only when ``liblammps.so`` cannot be loaded without it.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
from functools import lru_cache
from pathlib import Path

from ..errors import GranjetError

#: what to read when no LAMMPS can be loaded
HOW_TO_INSTALL = ("install the LAMMPS wheel (./setup.sh, or pip install 'lammps[mpi]'), or a "
                  "LAMMPS built as a shared library with the GRANULAR package and installed "
                  "with `make install-python` (README: Running on a cluster)")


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
        from ..launcher import world as launcher_world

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
            "`mpiexec -n N granjet run ...` or `srun granjet run ...` (README: Running on a "
            "cluster)")
    return path
