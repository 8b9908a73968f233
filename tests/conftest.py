"""Shared fixtures: engine gates that say why they skip, and a private packing cache."""

from __future__ import annotations

import os
import shutil

import pytest


def write_record(run_dir, cfg=None, **changes) -> None:
    """A run.json as prepare writes it, without making a packing (one made-up piece of
    the configured length), with ``changes`` to its fields (``status="complete"``)."""
    import dataclasses

    from granjet import config
    from granjet.deck.prepare import run_record
    from granjet.rundir import write_run

    cfg = cfg or config.load()
    record = run_record(cfg, {}, 0.84, cfg.tile_length,
                        [dict(file="tile.0.data", n=1, mass=1.0)])
    write_run(run_dir, dataclasses.replace(record, **changes))


@pytest.fixture(autouse=True, scope="session")
def _packing_cache(tmp_path_factory):
    # Tests never touch the user's cache (~/.cache/granjet); one cache per session.
    os.environ["GRANJET_CACHE"] = str(tmp_path_factory.mktemp("granjet-cache"))


@pytest.fixture(scope="session")
def lammps_available():
    try:
        from granjet.runtime.lammps import lammps_module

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

    from granjet import config
    from granjet.workflow import run

    out = tmp_path_factory.mktemp("runs") / "small"
    run_dir = run.run(config.EXAMPLES / "small.toml", out=out)
    return run_dir, json.loads((run_dir / "summary.json").read_text())


@pytest.fixture(scope="session")
def small_mpi_run(tmp_path_factory, lammps_available):
    """The small jet of ``small_run`` on 2 MPI ranks: (run directory, summary dict)."""
    import json

    from granjet import config
    from granjet.workflow import run

    out = tmp_path_factory.mktemp("runs") / "small-mpi"
    run_dir = run.run(config.EXAMPLES / "small.toml", out=out, ranks=2)
    return run_dir, json.loads((run_dir / "summary.json").read_text())
