"""Replicas: the same jet with other seeds, so that error bars cover what a rerun changes.

The blocks of one run share its start-up, its dead zones and (over the repeat length)
its packing; a rerun with another seed draws another packing (and with it everything the
engine does after). :func:`run_replicas` runs a config with ``n`` seeds, ``seed``,
``seed + 1``, ..., each in its own run directory ``OUT/seed-<s>/`` (resumable like any
run: running the same command again finishes what a kill left), up to ``jobs`` at once,
and :func:`combine` turns their summaries into one table: for every headline number the
mean over replicas, the scatter of a single run (sample standard deviation over seeds,
``_seed_sd``), the mean within-run block error (``_block_err``), and the error of the mean
(``_err`` = seed scatter / sqrt(n), never below the block error / sqrt(n)). It is written
to ``OUT/replicas.json``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granjet import config as config_mod
from granjet import log, rundir
from granjet.analysis.numbers import as_float, in_table
from granjet.errors import ConfigError, EngineError, InputFileError, arg
from granjet.files import write_json_atomic
from granjet.studies.sweep import grid, run_points

def seed_dirs(out: Path, seeds) -> list[Path]:
    return [Path(out) / f"seed-{s}" for s in seeds]


def run_replicas(config=None, n: int = 3, out=None, jobs: int = 1,
                 progress=log.info) -> dict:
    """Run ``config`` with ``n`` seeds into ``out`` and combine them (see the module).

    A sweep that varies nothing (:mod:`granjet.studies.sweep`), then :func:`combine`.

    Parameters
    ----------
    config : path, Config or None
        None: the built-in default.
    n : int
        Replicas (>= 2: one run has no seed scatter).
    out : path
        Directory of the replicas; default ``runs/<config name>-replicas``.
    jobs : int
        Replicas run at once, each on one core.

    Returns
    -------
    dict
        What :func:`combine` returns; also written to ``OUT/replicas.json``.
    """
    if n < 2:
        raise ConfigError(f"{arg('n')} = {n}: must be at least 2 (one run has no seed "
                          "scatter)")
    if isinstance(config, config_mod.Config):
        cfg, name = config, "run"
    else:
        cfg = config_mod.load(config)
        name = config_mod.config_name(config)
    out = Path(out) if out else Path("runs") / f"{name}-replicas"
    seeds = [cfg.seed + k for k in range(n)]
    failed = run_points(cfg, grid({}, seeds), out, jobs=jobs, progress=progress,
                        label="replica")
    if failed:
        point, log_file = failed[0]
        raise EngineError("replicas", f"granjet run (seed {point.seed})",
                          f"{len(failed)} replica(s) failed; see {log_file}; run the same "
                          "command again to resume them", run_dir=out, returncode=1)
    result = combine(seed_dirs(out, seeds))
    write_json_atomic(out / "replicas.json", result)
    return result


def combine(run_dirs) -> dict:
    """One table of the headline numbers of analysed replicas (see the module docstring).

    Raises
    ------
    InputFileError
        If a run directory has no analysed summary.json.
    """
    summaries = []
    for run_dir in run_dirs:
        path = Path(run_dir) / rundir.SUMMARY_FILE
        if not path.exists():
            raise InputFileError(f"replica {run_dir}: no summary.json (not run yet?)")
        s = rundir.read_summary(run_dir)
        if rundir.ANALYSIS not in s:
            raise InputFileError(f"replica {run_dir}: not analysed")
        summaries.append(s)
    n = len(summaries)
    out = {"replicas": n, "seeds": [s.get("seed") for s in summaries],
           "run_dirs": [str(Path(d).resolve()) for d in run_dirs],
           "config": summaries[0].get("config"),
           "versions": summaries[0].get("versions"),
           "definitions": {
               "mean": "mean over replicas",
               "_seed_sd": "sample standard deviation over replicas: how far one run "
                           "may lie from another",
               "_block_err": "mean within-run block error",
               "_err": "error of the mean: max(seed sd, block err) / sqrt(replicas)"}}
    for num in in_table("replicas"):
        key = num.name
        values = np.array([as_float(s[num.section].get(key)) for s in summaries])
        errs = np.array([as_float(s[num.section].get(num.err_key)) if num.err_key
                         else math.nan for s in summaries])
        if not np.isfinite(values).all():
            continue
        sd = float(np.std(values, ddof=1))
        block = float(np.nanmean(errs)) if np.isfinite(errs).any() else math.nan
        out[key] = float(values.mean())
        out[f"{key}_seed_sd"] = sd
        out[f"{key}_block_err"] = block
        out[f"{key}_err"] = max(sd, block if math.isfinite(block) else 0.0) / math.sqrt(n)
        out[f"{key}_values"] = values.tolist()
    return out

