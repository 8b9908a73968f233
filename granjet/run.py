"""``granjet run``: from a config to a finished, summarised run directory.

This module is engine-agnostic: it prepares the run directory (resolved config, packing,
rendered decks, ``run.json``), hands it to the engine ``run.engine`` names
(:func:`granjet.engines.engine`, an :class:`~granjet.engines.base.Engine`), and summarises
the ledger the engine wrote (mass flux in and out, overlaps, throughput) into
``summary.json``.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

from . import config as config_mod
from . import decks, engines, launcher, log, provenance, rundir
from .engines.checkpoint import has_checkpoint
from .errors import ConfigError, EngineError, InputFileError
from .lock import RunLock, check_free
from .rundir import ANALYSIS, CONFIG_FILE, RUN_FILE, SIMULATION, SUMMARY_FILE, read_ledger


def _progress_print(msg: str) -> None:
    log.info(msg)


def prepare(cfg: config_mod.Config, run_dir: Path, overwrite: bool = False,
            lock: RunLock | None = None) -> Path:
    """Create ``run_dir`` with everything the engine needs, or refuse if it holds a run.

    Writes ``config.toml``, ``run.json``, ``tile.data`` and the rendered deck. The
    directory is assembled under a temporary name and renamed at the end, so a failure
    never leaves a half-prepared run behind. ``lock``, if given, is taken in the
    temporary directory, so the run directory is locked from the moment it appears.
    """
    from .packing import check_not_jammed, packing_for, pieces, write_lammps_data
    from .target import strip_edges

    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise InputFileError(f"--out {run_dir}: is a file, not a directory; pick another --out")
    if run_dir.exists():
        if (run_dir / CONFIG_FILE).exists() or (run_dir / RUN_FILE).exists():
            check_free(run_dir)  # never overwrite, nor advise on, a run another process drives
            if not overwrite:
                raise InputFileError(_holds_a_run(run_dir))
        elif any(run_dir.iterdir()):
            raise InputFileError(f"--out {run_dir}: exists and is not empty (and holds no "
                                 "granjet run); pick another --out")
    parent = run_dir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_preparations(parent, run_dir.name)
    tmp = parent / f".{run_dir.name}.preparing.{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    done = False
    try:
        if lock is not None:
            lock.acquire(tmp)
        packing = packing_for(cfg, progress=_progress_print)
        stats = packing.stats()
        check_not_jammed(stats["max_overlap"], cfg.jet.packing_fraction)
        # The jet is fed in pieces of the periodic packing, in turn (decks.Feed)
        tiles = []
        for k, piece in enumerate(pieces(packing, cfg.tile_length)):
            write_lammps_data(piece, tmp / decks.tile_file(k))
            mass = decks.GRAIN_DENSITY * np.pi * (0.5 * piece.diameter) ** 2
            tiles.append(dict(file=decks.tile_file(k), n=piece.n, mass=float(mass.sum())))
        tile_length = packing.length / len(tiles)
        contact = decks.contact(cfg)
        steps = decks.steps(cfg)
        flux_line = cfg.domain.gap + cfg.domain.upstream * cfg.jet.width
        meta = dict(
            engine=cfg.run.engine, status="prepared", dt=contact.dt,
            time_unit=cfg.time_unit, steps=steps,
            # the analysis reads these three by name (the run-directory contract)
            avg_start_step=steps["avg_start"], end_step=steps["end"],
            dump_every=steps["dump_every"],
            grain_density=decks.GRAIN_DENSITY, u0=decks.U0,
            packing=stats, packing_fraction=packing.packing_fraction,
            jet_density=decks.GRAIN_DENSITY * packing.packing_fraction,
            jet_width=cfg.jet.width, target_width=cfg.target_width,
            target_thickness=cfg.target.thickness, box=list(decks.box(cfg)),
            flux_line=flux_line,
            # what the rigid feed should not disturb: the Euler pressure at the flux line
            euler_pressure_at_flux_line=_euler_centre_pressure(cfg, flux_line),
            tiles=tiles, tile_length=tile_length, repeat_length=packing.length,
            # edges (d) of the strips of target.csv, the target's pressure profile
            target_strips=strip_edges(cfg.target_width, cfg.analysis.bin_size,
                                      folded=False).tolist(),
            contact=contact.to_dict(), provenance=provenance.record(cfg),
        )
        (tmp / CONFIG_FILE).write_text(cfg.to_toml())
        (tmp / "in.jet.lmp").write_text(decks.lammps_deck(cfg))
        rundir.write_run(tmp, meta)
        if run_dir.exists():
            shutil.rmtree(run_dir)
        os.replace(tmp, run_dir)
        done = True
    finally:
        if lock is not None and not done:
            lock.release()
        shutil.rmtree(tmp, ignore_errors=True)
    return run_dir


def _holds_a_run(run_dir: Path) -> str:
    """What to say when ``--out`` already holds a run: what state it is in, what to do."""
    try:
        status = rundir.read_run(run_dir).get("status")
        summary = rundir.read_summary(run_dir)
    except InputFileError:
        status, summary = None, {}
    if status == "complete":
        if ANALYSIS in summary:
            return (f"--out {run_dir}: already holds a complete, analysed run (its numbers "
                    f"are in {run_dir / SUMMARY_FILE}); analyse it again with `granjet "
                    f"analyze {run_dir}`, or simulate it again with --overwrite, or pick "
                    "another --out")
        return (f"--out {run_dir}: already holds a complete run, not yet analysed; analyse "
                f"it with `granjet analyze {run_dir}`, or simulate it again with --overwrite, "
                "or pick another --out")
    return (f"--out {run_dir}: already holds a run that has not finished; continue it with "
            f"`granjet run --resume {run_dir}`, or pass --overwrite, or pick another --out")


def _euler_centre_pressure(cfg: config_mod.Config, y: float) -> float:
    """Euler pressure on the jet's axis at height ``y`` (d), over p_max = rho U0^2/2."""
    from .euler import JetImpact

    jet = JetImpact(cfg.target.width_ratio)
    return float(jet.pressure(0.0, y / cfg.jet.width)) / 0.5


def _remove_stale_preparations(parent: Path, name: str) -> None:
    """Remove what a ``prepare`` killed before its final rename left behind."""
    for old in parent.glob(f".{name}.preparing.*"):
        pid = old.name.rsplit(".", 1)[-1]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(old, ignore_errors=True)
        except PermissionError:
            pass  # another user's live process


def simulation_summary(run_dir: Path) -> dict:
    """Headline numbers of the simulation, from the ledger and run.json.

    Mass flux in is the mass that crossed the flux line (inserted mass minus the mass
    still above the line), flux out the mass that left the box (inserted minus present);
    each is the slope of a straight-line fit over the averaging window, in units of
    rho_jet U0 D_jet (so 1 means the jet's nominal flux).
    """
    run_dir = Path(run_dir)
    meta = rundir.read_run(run_dir)
    led = read_ledger(run_dir)
    window = led["step"] >= meta["avg_start_step"]
    t = led["step"] * meta["dt"]
    m_in = led["inserted_mass"] - led["mass_above"]
    m_out = led["inserted_mass"] - led["mass"]
    nominal = meta["jet_density"] * decks.U0 * meta["jet_width"]
    flux = {}
    if window.sum() >= 3:
        flux_in = np.polyfit(t[window], m_in[window], 1)[0]
        flux_out = np.polyfit(t[window], m_out[window], 1)[0]
        flux = dict(flux_in=flux_in / nominal, flux_out=flux_out / nominal,
                    flux_balance=flux_out / flux_in)
    wall = float(led["wall_seconds"][-1])
    steady = window if window.any() else slice(None)
    return dict(
        steps=int(led["step"][-1]), simulated_time=float(led["time"][-1]),
        grains_max=int(led["atoms"].max()), grains_steady_mean=float(led["atoms"][steady].mean()),
        grains_inserted=_grains_inserted(meta, led["inserted_mass"][-1]),
        # LIGGGHTS fills pair overlaps from the dumps, so rows without a frame are NaN
        max_pair_overlap=float(np.nanmax(led["pair_overlap"])),
        max_wall_overlap=float(led["wall_overlap"].max()),
        max_pair_overlap_steady=float(np.nanmax(led["pair_overlap"][steady])),
        max_wall_overlap_steady=float(led["wall_overlap"][steady].max()),
        max_overlap_bound=meta["provenance"]["config"]["grains"]["max_overlap"],
        grains_inside_target_max=int(led["in_target"].max()),
        engine_seconds=wall, atom_steps=float(led["atom_steps"][-1]),
        atom_steps_per_second=float(led["atom_steps"][-1]) / wall if wall > 0 else float("nan"),
        packing=meta["packing"], **flux,
    )


def _grains_inserted(meta: dict, inserted_mass: float) -> int:
    """Grains the feed inserted, from the mass it inserted (pieces are fed in turn)."""
    tiles = meta["tiles"]
    cycle_mass = sum(t["mass"] for t in tiles)
    cycles, rest = divmod(float(inserted_mass), cycle_mass)
    n = int(cycles) * sum(t["n"] for t in tiles)
    for t in tiles:
        if rest < 0.5 * t["mass"]:
            break
        n += t["n"]
        rest -= t["mass"]
    return n


#: merge a section into summary.json (the run directory's contract owns how)
write_summary = rundir.merge_summary


def run(config: str | Path | config_mod.Config | None = None, out: str | Path | None = None,
        ranks: int | None = None, engine: str | None = None, resume: str | Path | None = None,
        overwrite: bool = False, analyze: bool = True) -> Path:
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
    """
    world = launcher.world()
    if world.launched:
        return _run_launched(world, config, out, ranks, engine, resume, overwrite, analyze)
    started = time.perf_counter()
    run_dir, cfg, lock = _open(config, out, ranks, engine, resume, overwrite)
    try:
        engine_ = engines.engine(cfg.run.engine)
        ranks = ranks or cfg.run.ranks
        task = _engine_task(run_dir, cfg, ranks, resume)
        if task is not None:
            engine_.run(run_dir, ranks=ranks, resume=task)
        _finish(run_dir, cfg, ranks, engine_, task is not None, analyze, started)
        return run_dir
    finally:
        lock.release()


def _open(config, out, ranks, engine, resume, overwrite) -> tuple[Path, config_mod.Config,
                                                                  RunLock]:
    """Check the request, prepare the run directory (a new run) and lock it: the run
    directory (resolved), its config and the lock, held."""
    if resume is not None:
        given = [name for name, value in (("CONFIG", config), ("--engine", engine),
                                          ("--overwrite", overwrite)) if value]
        if given:
            raise ConfigError(
                f"--resume {resume}: must not be combined with {', '.join(given)}; a "
                "resumed run keeps its own config.toml and engine")
        run_dir = Path(resume)
        if not (run_dir / RUN_FILE).exists():
            raise InputFileError(f"--resume {run_dir}: not a granjet run directory "
                                 "(no run.json)")
        if "deck" in rundir.read_run(run_dir):
            raise InputFileError(
                f"--resume {run_dir}: written by `granjet deck` for the engine alone; resume it "
                "with the engine (`lmp -in in.resume.lmp -log log.resume.lammps`, or its "
                "run.sh), then `granjet analyze` it")
        cfg = config_mod.load(run_dir / CONFIG_FILE)
        if out is not None and Path(out).resolve() != run_dir.resolve():
            raise InputFileError(f"--out {out}: --resume continues the run in {run_dir}; "
                                 "it cannot move it elsewhere (leave out --out)")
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
    if meta.get("status") == "complete":
        return None
    # a run killed before its first checkpoint starts again from step 0, in place
    fresh = resume is None or not has_checkpoint(run_dir)
    if resume is not None and fresh:
        _progress_print(f"{run_dir}: no checkpoint yet, starting again from step 0")
    if cfg.output.fields != "insitu":  # in-situ sums take a few MiB, whatever the run
        warn_if_disk_short(run_dir, meta, cfg.output.dump_format)
    if fresh:
        from .plan import THROUGHPUT, estimate

        est = estimate(cfg, THROUGHPUT * ranks)
        _progress_print(
            f"plan: about {est['grains']} grains, {est['steps']} steps, "
            f"{est['atom_steps']:.3g} atom-steps, {est['dump_bytes'] / 2**20:.0f} MiB of "
            f"dumps; predicted {est['predicted_seconds'] / 60:.1f} min on {ranks} rank(s) "
            "(`granjet plan` says how)")
    meta.update(status="running", ranks=ranks)
    rundir.write_run(run_dir, meta)
    return not fresh


def _finish(run_dir: Path, cfg: config_mod.Config, ranks: int, engine: engines.Engine,
            simulated_now: bool, analyze: bool, started: float) -> None:
    """After the engine: run.json's status, summary.json's simulation part, the analysis."""
    meta = rundir.read_run(run_dir)
    if simulated_now:
        meta.update(status="complete", ranks=ranks)
        rundir.write_run(run_dir, meta)
    summary = rundir.read_summary(run_dir)
    if simulated_now or SIMULATION not in summary:
        sim = simulation_summary(run_dir)
        sim["wall_seconds_this_invocation"] = time.perf_counter() - started
        sim["ranks"] = meta.get("ranks", ranks)
        summary = rundir.merge_summary(
            run_dir, {SIMULATION: sim, **provenance.record(cfg, engine.version())})
    if analyze and (simulated_now or ANALYSIS not in summary):
        from .analysis import analyze as run_analysis

        _progress_print("analysing the dumps")
        run_analysis(run_dir)
    elif not simulated_now:
        _progress_print(f"{run_dir}: the run was already complete"
                        + (" and analysed" if ANALYSIS in summary else ""))


def _run_launched(world: launcher.World, config, out, ranks, engine, resume, overwrite,
                  analyze) -> Path:
    """:func:`run` in each of the processes a site's MPI launcher started.

    Rank 0 alone checks the request and prepares (or locks) the run directory, and tells
    the others the outcome; every rank drives LAMMPS in the launcher's world; rank 0 alone
    writes the summary and analyses while the others wait, and they all leave with rank
    0's exit code. A failure on rank 0 (a bad config) is raised there, once; the others
    raise :class:`granjet.launcher.OnRankZero` with its exit code.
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
        raise ConfigError(f"--np = {ranks}: {said}; give --np {world.size} or leave it out "
                          "(the launcher sets the ranks)")
    if resume is not None:
        return  # a resumed run continues on the launcher's ranks, as with --np
    cfg = config if isinstance(config, config_mod.Config) else config_mod.load(config)
    if cfg.run.ranks not in (1, world.size):
        raise ConfigError(f"run.ranks = {cfg.run.ranks}: {said}; launch {cfg.run.ranks} "
                          f"processes, or set run.ranks = {world.size} (or 1)")


#: bytes per grain per dump frame of the dump columns of jet.lmp.j2, by
#: output.dump_format (measured: text 98 B on the default jet, 114 B on test_deck's tiny
#: one; gzip 40 B there, LAMMPS's custom/gz at zlib's default level; binary 16 doubles,
#: 128 B and a header)
DUMP_BYTES_PER_GRAIN = {"text": 110, "gzip": 45, "binary": 130}


def estimated_output_bytes(meta: dict, fmt: str = "text") -> float:
    """A generous estimate of what a run writes: its dump frames (in dump format ``fmt``),
    at half the box packed."""
    xlo, xhi, ylo, yhi = meta["box"]
    grains = 0.5 * (xhi - xlo) * (yhi - ylo) * meta["packing_fraction"] / (np.pi / 4)
    frames = (meta["end_step"] - meta["avg_start_step"]) // meta["dump_every"] + 1
    return frames * grains * DUMP_BYTES_PER_GRAIN[fmt]


def warn_if_disk_short(run_dir: Path, meta: dict, fmt: str = "text") -> None:
    """Say so before starting if the run's dumps (in format ``fmt``) may not fit."""
    need = estimated_output_bytes(meta, fmt)
    free = shutil.disk_usage(run_dir).free
    if need > free:
        log.warning(f"this run may write about {need / 2**20:.0f} MiB of dumps "
                        f"and {run_dir} has {free / 2**20:.0f} MiB free; if the disk fills, the "
                        "run stops and keeps its last checkpoint")


def run_cli(args) -> int:
    """``granjet run``: print where things went and the headline numbers."""
    if getattr(args, "replicas", None):
        return _replicas_cli(args)
    if getattr(args, "jobs", None):
        raise ConfigError(f"--jobs = {args.jobs}: only with --replicas (one run uses --np "
                          "for its MPI ranks)")
    run_dir = run(args.config, out=args.out, ranks=args.np, engine=args.engine,
                  resume=args.resume, overwrite=getattr(args, "overwrite", False),
                  analyze=not args.no_analyze)
    if launcher.world().rank != 0:  # under an MPI launcher rank 0 alone reports
        return 0
    summary = rundir.read_summary(run_dir)
    sim = summary[SIMULATION]
    print(f"run directory: {run_dir}")
    print(f"  grains: {sim['grains_inserted']} inserted, {sim['grains_max']} at most at once")
    if "flux_balance" in sim:
        print(f"  mass flux out/in (steady): {sim['flux_balance']:.4f}")
    print(f"  largest overlap in the window: {sim['max_pair_overlap_steady']:.2e} d between "
          f"grains, {sim['max_wall_overlap_steady']:.2e} d with the target (bound "
          f"{sim['max_overlap_bound']:g} d; in the start-up impact {sim['max_pair_overlap']:.2e}"
          f" and {sim['max_wall_overlap']:.2e} d)")
    print(f"  engine: {sim['engine_seconds']:.1f} s, "
          f"{sim['atom_steps_per_second'] / 1e6:.1f} M atom-steps/s on {sim['ranks']} rank(s)")
    if not args.no_analyze:
        from .analysis import print_numbers

        analysis = summary[ANALYSIS]
        print_numbers(analysis)
        print(f"  fields: {analysis.get('fields_file', run_dir / 'fields.h5')}")
        for fig in analysis.get("figures", []):
            print(f"  figure: {fig}")
    return 0


def _replicas_cli(args) -> int:
    """``granjet run CONFIG --replicas N [--jobs J] [--out DIR]``."""
    from .replicas import NUMBERS, SIM_NUMBERS, run_replicas
    from .fmt import format_error

    given = [name for name, value in (("--resume", args.resume), ("--np", args.np),
                                      ("--engine", args.engine),
                                      ("--no-analyze", args.no_analyze),
                                      ("--overwrite", args.overwrite)) if value]
    if given:
        raise ConfigError(f"--replicas = {args.replicas}: must not be combined with "
                          f"{', '.join(given)} (each replica is a serial run of the config; "
                          "run the same command again to resume them)")
    jobs = args.jobs or os.cpu_count() or 1
    result = run_replicas(args.config, args.replicas, args.out, jobs=jobs,
                          progress=_progress_print)
    print(f"replicas: {result['replicas']} seeds {result['seeds']}")
    for key in SIM_NUMBERS + NUMBERS:
        if key in result:
            print(f"  {key:<24}: {format_error(result[key], result[key + '_err'])} "
                  f"(one run: seed sd {result[key + '_seed_sd']:.2g}, block error "
                  f"{result[key + '_block_err']:.2g})")
    return 0
