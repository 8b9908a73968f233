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
