"""Shared fixtures: engine gates that say why they skip, a private packing cache, and a
one-node Slurm cluster."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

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


def agree(a: dict, b: dict, key: str, err_key: str | None = None, slack: float = 0.0,
          sigmas: float = 3.0) -> bool:
    """Two runs' numbers ``a[key]`` and ``b[key]`` agree within ``sigmas`` combined errors
    (``err_key``, by default ``key + "_err"``) plus ``slack`` (an engine tolerance)."""
    err_key = err_key or f"{key}_err"
    err = (a[err_key] ** 2 + b[err_key] ** 2) ** 0.5
    return abs(a[key] - b[key]) <= sigmas * err + slack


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


#: starts and stops the one-node Slurm cluster of the `slurm` tests
CLUSTER = Path(__file__).parent / "slurm" / "cluster.sh"


@pytest.fixture(scope="session")
def slurm_cluster(tmp_path_factory):
    """A one-node Slurm (munged, slurmctld, slurmd: tests/slurm/cluster.sh) for the
    session, its ``SLURM_CONF`` in os.environ, so sbatch and squeue (and the jobs, which
    inherit the environment) talk to it; stopped afterwards, whatever the tests did. Its
    daemons, hence its jobs, run at nice 5 (the machine is shared)."""
    missing = [exe for exe in ("munged", "slurmctld", "slurmd", "sbatch")
               if shutil.which(exe) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed: apt-get install slurm-wlm munge "
                    "(setup.sh does)")
    if os.geteuid() != 0:
        pytest.skip("the test cluster's slurmd must run as root")
    where = tmp_path_factory.mktemp("slurm")
    previous = os.environ.get("SLURM_CONF")
    try:
        proc = subprocess.run(["nice", "-n", "5", "bash", str(CLUSTER), "start", str(where)],
                              capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            pytest.fail(f"the test cluster did not start: {proc.stdout}{proc.stderr}")
        os.environ["SLURM_CONF"] = str(where / "slurm.conf")
        yield where
    finally:
        subprocess.run(["bash", str(CLUSTER), "stop", str(where)], timeout=120)
        if previous is None:
            os.environ.pop("SLURM_CONF", None)
        else:
            os.environ["SLURM_CONF"] = previous
