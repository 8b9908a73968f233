"""Shared fixtures: engine gates that say why they skip, and a private packing cache."""

from __future__ import annotations

import os
import shutil

import pytest


@pytest.fixture(autouse=True, scope="session")
def _packing_cache(tmp_path_factory):
    # Tests never touch the user's cache (~/.cache/granjet); one cache per session.
    os.environ["GRANJET_CACHE"] = str(tmp_path_factory.mktemp("granjet-cache"))


@pytest.fixture(scope="session")
def lammps_available():
    try:
        from granjet.engines.lammps_lib import lammps_module

        lammps_module()
    except Exception as exc:  # noqa: BLE001 - any failure to load means: no engine
        pytest.skip(f"the lammps Python module does not load ({exc}); run ./setup.sh")


@pytest.fixture(scope="session")
def liggghts_available():
    if shutil.which("liggghts") is None:
        pytest.skip("liggghts is not installed (apt-get install -y liggghts; ./setup.sh does it)")


@pytest.fixture(scope="session")
def small_run(tmp_path_factory, lammps_available):
    """One uninterrupted, analysed run of the small jet, shared by the run and reliability
    tests (about 20 s on one core): (run directory, summary dict)."""
    import json

    from granjet import config, run

    out = tmp_path_factory.mktemp("runs") / "small"
    run_dir = run.run(config.EXAMPLES / "small.toml", out=out)
    return run_dir, json.loads((run_dir / "summary.json").read_text())


@pytest.fixture(scope="session")
def small_mpi_run(tmp_path_factory, lammps_available):
    """The small jet of ``small_run`` on 2 MPI ranks: (run directory, summary dict)."""
    import json

    from granjet import config, run

    out = tmp_path_factory.mktemp("runs") / "small-mpi"
    run_dir = run.run(config.EXAMPLES / "small.toml", out=out, ranks=2)
    return run_dir, json.loads((run_dir / "summary.json").read_text())
