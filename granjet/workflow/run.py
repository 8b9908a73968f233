"""``granjet run``: from a config to a finished, summarised run directory.

This module is engine-agnostic: it prepares the run directory
(:func:`granjet.deck.prepare.prepare`: resolved config, packing, rendered decks, the run
record), hands it to the engine ``run.engine`` names (:func:`granjet.engines.engine`, an
:class:`~granjet.engines.base.Engine`), summarises the ledger the engine wrote
(:func:`granjet.rundir.summary.simulation_summary`) into ``summary.json``, and analyses
the result (:func:`granjet.analysis.pipeline.analyze`).
"""

from __future__ import annotations

import resource
import shutil
import time
from pathlib import Path

import numpy as np

from granjet import config as config_mod
from granjet import engines, log, rundir
from granjet.config.plan import (DUMP_BYTES_PER_GRAIN, engine_key, estimate, record_throughput,
                                 throughput)
from granjet.deck.prepare import prepare
from granjet.engines import contact_probe
from granjet.engines.checkpoint import has_checkpoint
from granjet.errors import ConfigError, EngineError, GranjetError, InputFileError, arg
from granjet.rundir import ANALYSIS, CONFIG_FILE, RUN_FILE, SIMULATION, RunRecord
from granjet.rundir import provenance
from granjet.rundir.lock import RunLock
from granjet.rundir.summary import simulation_summary
from granjet.runtime import mpi as launcher
from granjet.analysis.pipeline import analyze as run_analysis


def run(config: str | Path | config_mod.Config | None = None, out: str | Path | None = None,
        ranks: int | None = None, engine: str | None = None, resume: str | Path | None = None,
        overwrite: bool = False, analyze: bool = True, prepare_only: bool = False) -> Path:
    """Simulate a jet end to end and return its run directory.

    Started by a site's MPI launcher (``srun granjet run``, ``mpiexec -n N granjet
    run``), every process calls it and takes part as one LAMMPS rank of the same run
    (:func:`_run_launched`).

    Parameters
    ----------
    config : path, Config or None
        The config; None runs the built-in default (``inputs/examples/default.toml``).
    out : path, optional
        Run directory (default ``runs/<config name>``).
    ranks, engine : optional
        Override ``run.ranks`` and ``run.engine``.
    resume : path, optional
        Continue the run in this directory from its last checkpoint instead.
    prepare_only : bool
        Make the packing (one core: hours for the largest jets), the tiles and the decks,
        and stop; ``run(resume=run_dir)`` runs it later, on any number of ranks (a
        cluster's pack job before its MPI job: the ranks do not wait for the packing).
    """
    world = launcher.world()
    if prepare_only:
        if resume is not None or (ranks or 1) > 1 or (world.launched and world.size > 1):
            raise ConfigError(f"{arg('prepare_only')}: prepares a new run on one process; "
                              f"not with {arg('resume')}, {arg('ranks')} > 1 or an MPI "
                              "launcher's ranks (resume the prepared run on those)")
        run_dir, _cfg, lock = _open(config, out, ranks, engine, None, overwrite)
        lock.release()
        log.info(f"{run_dir}: prepared (packing, tiles, decks); run it with `granjet run "
                 f"--resume {run_dir}`, on any number of ranks")
        return run_dir
    if world.launched:
        return _run_launched(world, config, out, ranks, engine, resume, overwrite, analyze)
    started = time.perf_counter()
    run_dir, cfg, lock = _open(config, out, ranks, engine, resume, overwrite)
    try:
        engine_ = engines.engine(cfg.run.engine)
        ranks = ranks or cfg.run.ranks
        task = _engine_task(run_dir, cfg, ranks, resume)
        cpu = _cpu_seconds()
        if task is not None:
            engine_.run(run_dir, ranks=ranks, resume=task)
            if task is False and ranks == 1:  # a whole serial run: what a core does
                _record_core_throughput(run_dir, cfg, _cpu_seconds() - cpu)
        _finish(run_dir, cfg, ranks, engine_, task is not None, analyze, started)
        return run_dir
    finally:
        lock.release()


def _cpu_seconds() -> float:
    """CPU seconds of this process and of the children it has waited for (the engine runs
    in one or the other)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def _record_core_throughput(run_dir: Path, cfg: config_mod.Config, cpu: float) -> None:
    """Keep the atom-steps per CPU second of a whole serial run for later predictions: per
    CPU second, not per wall second, so that what shared the machine does not count."""
    atom_steps = float(rundir.read_ledger(run_dir)["atom_steps"][-1])
    if cpu > 0:
        record_throughput(atom_steps / cpu, cpu, 1, engine_key(cfg))


def _open(config, out, ranks, engine, resume, overwrite) -> tuple[Path, config_mod.Config,
                                                                  RunLock]:
    """Check the request, prepare the run directory (a new run) and lock it: the run
    directory (resolved), its config and the lock, held."""
    if resume is not None:
        given = [arg(name) for name, value in (("config", config), ("engine", engine),
                                               ("overwrite", overwrite)) if value]
        if given:
            raise ConfigError(
                f"{arg('resume')} {resume}: must not be combined with {', '.join(given)}; a "
                "resumed run keeps its own config.toml and engine")
        run_dir = Path(resume)
        if not (run_dir / RUN_FILE).exists():
            raise InputFileError(f"{arg('resume')} {run_dir}: not a granjet run directory "
                                 "(no run.json)")
        if rundir.read_run(run_dir).deck is not None:
            raise InputFileError(
                f"{arg('resume')} {run_dir}: written by `granjet deck` for the engine alone; "
                "resume it "
                "with the engine (`lmp -in in.resume.lmp -log log.resume.lammps`, or its "
                "run.sh), then `granjet analyze` it")
        cfg = config_mod.load(run_dir / CONFIG_FILE)
        if out is not None and Path(out).resolve() != run_dir.resolve():
            raise InputFileError(f"{arg('out')} {out}: {arg('resume')} continues the run in "
                                 f"{run_dir}; it cannot move it elsewhere (leave out "
                                 f"{arg('out')})")
        lock = RunLock(run_dir, "granjet run --resume").acquire()
        try:
            for tmp in run_dir.rglob(".*.tmp"):  # half-written files of a killed run
                tmp.unlink()
        except BaseException:
            lock.release()
            raise
    else:
        if isinstance(config, config_mod.Config):
            cfg, name = config, "run"
        else:
            cfg = config_mod.load(config)
            name = config_mod.config_name(config)
        changes = {}
        if ranks is not None:
            changes["run.ranks"] = ranks
        if engine is not None:
            changes["run.engine"] = engine
        cfg = cfg.replace(**changes) if changes else cfg
        run_dir = Path(out) if out else Path("runs") / name
        lock = RunLock(run_dir, "granjet run")
        prepare(cfg, run_dir, overwrite=overwrite, lock=lock)
    return run_dir.resolve(), cfg, lock


def _engine_task(run_dir: Path, cfg: config_mod.Config, ranks: int, resume) -> bool | None:
    """Before the engine: None if the run is simulated already; else whether the engine
    resumes from a checkpoint (False: from step 0), and run.json says ``running``."""
    meta = rundir.read_run(run_dir)
    if meta.status == "complete":
        return None
    # a run killed before its first checkpoint starts again from step 0, in place
    fresh = resume is None or not has_checkpoint(run_dir)
    if resume is not None and fresh:
        log.info(f"{run_dir}: no checkpoint yet, starting again from step 0")
    if cfg.output.fields != "insitu":  # in-situ sums take a few MiB, whatever the run
        warn_if_disk_short(run_dir, meta, cfg.output.dump_format)
    if fresh:
        per_rank, source = throughput(engine_key(cfg))
        est = estimate(cfg, per_rank, ranks)
        log.info(
            f"plan: about {est['grains']} grains, {est['steps']} steps, "
            f"{est['atom_steps']:.3g} atom-steps, {est['dump_bytes'] / 2**20:.0f} MiB of "
            f"dumps; predicted {est['predicted_seconds'] / 60:.1f} min on {ranks} rank(s) "
            f"at {per_rank / 1e6:.1f} M atom-steps/s per rank, {source}"
            + (f"; speed-up {est['speedup']:.1f} from granjet's scaling model "
               "(granjet.config.scaling), not perfect scaling" if ranks > 1 else ""))
    meta.status, meta.ranks = "running", ranks
    rundir.write_run(run_dir, meta)
    return not fresh


def _finish(run_dir: Path, cfg: config_mod.Config, ranks: int, engine: engines.Engine,
            simulated_now: bool, analyze: bool, started: float) -> None:
    """After the engine: run.json's status, summary.json's simulation part, the analysis."""
    meta = rundir.read_run(run_dir)
    if simulated_now:
        meta.status, meta.ranks = "complete", ranks
        rundir.write_run(run_dir, meta)
    summary = rundir.read_summary(run_dir)
    if simulated_now or SIMULATION not in summary:
        sim = simulation_summary(run_dir)
        sim["wall_seconds_this_invocation"] = time.perf_counter() - started
        sim["ranks"] = meta.ranks or ranks
        summary = rundir.merge_summary(
            run_dir, {SIMULATION: sim, **provenance.record(cfg, engine.version())})
    if analyze and (simulated_now or ANALYSIS not in summary):
        if simulated_now or not (run_dir / rundir.ENERGY_PROBE_FILE).exists():
            _probe_energy(run_dir, cfg)  # (also a probe a kill interrupted)
        log.info("analysing the dumps")
        run_analysis(run_dir)
    elif not simulated_now:
        log.info(f"{run_dir}: the run was already complete"
                        + (" and analysed" if ANALYSIS in summary else ""))


def _probe_energy(run_dir: Path, cfg: config_mod.Config) -> None:
    """The contacts' dissipation sampled after the run (seconds to minutes;
    :mod:`granjet.engines.contact_probe`), for the analysis to divide by the box's energy
    inflow: planar LAMMPS runs on a slip target. A probe that fails costs only its
    numbers."""
    if (cfg.run.engine != "lammps" or cfg.target.kind != "slip" or cfg.jet.geometry != "planar"
            or not has_checkpoint(run_dir)):
        return
    log.info(f"energy probe: {contact_probe.RUN_SPAN:g} D_tar/U0 (or what the feed allows), "
             "a sample a collision time")
    try:
        contact_probe.probe(run_dir)
    except GranjetError as exc:
        log.warning(f"energy probe failed, the run is unharmed: {exc}")


def _run_launched(world: launcher.World, config, out, ranks, engine, resume, overwrite,
                  analyze) -> Path:
    """:func:`run` in each of the processes a site's MPI launcher started.

    Rank 0 alone checks the request and prepares (or locks) the run directory, and tells
    the others the outcome; every rank drives LAMMPS in the launcher's world; rank 0 alone
    writes the summary and analyses while the others wait, and they all leave with rank
    0's exit code. A failure on rank 0 (a bad config) is raised there, once; the others
    raise :class:`granjet.runtime.mpi.OnRankZero` with its exit code.
    """
    started = time.perf_counter()
    lock = None
    try:
        if world.rank == 0:
            try:
                _check_launched_ranks(world, config, ranks, resume)
                run_dir, cfg, lock = _open(config, out, world.size, engine, resume, overwrite)
                task = _engine_task(run_dir, cfg, world.size, resume)
            except BaseException as exc:
                launcher.share(world, (launcher.exit_code(exc), None, None, None))
                raise
            code, path, name, task = launcher.share(
                world, (0, str(run_dir), cfg.run.engine, task))
        else:
            code, path, name, task = launcher.share(world)
            if code:
                raise launcher.OnRankZero(code)
        run_dir, engine_ = Path(path), engines.engine(name)
        if task is not None:
            error = None
            try:
                engine_.run(run_dir, ranks=world.size, resume=task)
            except BaseException as exc:
                error = exc
            outcomes = launcher.agree(world, launcher.exit_code(error) if error else 0,
                                      str(error) if error else "")
            failed = [(rank, c, m) for rank, (c, m) in enumerate(outcomes) if c]
            if failed:
                if error is not None and world.rank == 0:
                    raise error
                if world.rank == 0:  # another rank failed, rank 0 did not: say why
                    rank, c, message = failed[0]
                    exc = EngineError("run", f"rank {rank} of {world.size}", message,
                                      run_dir=run_dir)
                    exc.exit_code = c
                    raise exc
                raise launcher.OnRankZero(failed[0][1])
        if world.rank != 0:
            code = launcher.share(world)
            if code:
                raise launcher.OnRankZero(code)
            return run_dir
        try:
            _finish(run_dir, cfg, world.size, engine_, task is not None, analyze, started)
        except BaseException as exc:
            launcher.share(world, launcher.exit_code(exc))
            raise
        launcher.share(world, 0)
        return run_dir
    finally:
        if lock is not None:
            lock.release()


def _check_launched_ranks(world: launcher.World, config, ranks, resume) -> None:
    """A clear error if a launched run is asked for other ranks than the launcher's
    processes (``--np``, or a new run's ``run.ranks`` other than 1)."""
    said = f"granjet was started by an MPI launcher with {world.size} processes ({world.hint})"
    if ranks is not None and ranks != world.size:
        raise ConfigError(f"{arg('ranks')} = {ranks}: {said}; give {arg('ranks')} {world.size} "
                          "or leave it out "
                          "(the launcher sets the ranks)")
    if resume is not None:
        return  # a resumed run continues on the launcher's ranks, as with --np
    cfg = config if isinstance(config, config_mod.Config) else config_mod.load(config)
    if cfg.run.ranks not in (1, world.size):
        raise ConfigError(f"run.ranks = {cfg.run.ranks}: {said}; launch {cfg.run.ranks} "
                          f"processes, or set run.ranks = {world.size} (or 1)")


def estimated_output_bytes(meta: RunRecord, fmt: str = "text") -> float:
    """A generous estimate of what a run writes: its dump frames (in dump format ``fmt``),
    at half the box packed."""
    xlo, xhi, ylo, yhi = meta.box
    grains = 0.5 * (xhi - xlo) * (yhi - ylo) * meta.packing_fraction / (np.pi / 4)
    frames = (meta.end_step - meta.avg_start_step) // meta.dump_every + 1
    return frames * grains * DUMP_BYTES_PER_GRAIN[fmt]


def warn_if_disk_short(run_dir: Path, meta: RunRecord, fmt: str = "text") -> None:
    """Say so before starting if the run's dumps (in format ``fmt``) may not fit."""
    need = estimated_output_bytes(meta, fmt)
    free = shutil.disk_usage(run_dir).free
    if need > free:
        log.warning(f"this run may write about {need / 2**20:.0f} MiB of dumps "
                        f"and {run_dir} has {free / 2**20:.0f} MiB free; if the disk fills, the "
                        "run stops and keeps its last checkpoint")
