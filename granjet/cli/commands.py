"""What each ``granjet`` subcommand prints: calls into the library, then printing only.

One printer of a run's numbers (:func:`print_summary`), driven by the registry of
headline numbers (:mod:`granjet.analysis.numbers`), serves ``granjet run``, ``analyze``
and ``report``; paths are printed absolute.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from granjet import config as config_mod
from granjet import log, rundir
from granjet.analysis.numbers import NUMBERS, fmt, format_error, in_table
from granjet.config.plan import estimate, packing_seconds, throughput
from granjet.config.scaling import EFFICIENCY_FLOOR
from granjet.deck.standalone import DECK, RESUME, SCRIPT, write_deck
from granjet.errors import ConfigError
from granjet.packing import is_cached
from granjet.runtime import mpi as launcher
from granjet.studies.replicas import run_replicas
from granjet.studies.sweep import _show, default_jobs, grid, parse_set, plan, sweep
from granjet.workflow.run import run
from granjet.analysis.pipeline import analyze
from granjet.analysis.report import report

#: width of the label column
_W = 21


def _line(label: str, text: str) -> None:
    print(f"{label:<{_W}}: {text}")


# -- one run's numbers -------------------------------------------------------------------

def print_simulation(sim: dict) -> None:
    """The ``simulation`` section of summary.json: grains, fluxes, overlaps, cost."""
    _line("grains", f"{sim['grains_inserted']} inserted, {sim['grains_max']} at most at once")
    if "flux_balance" in sim:
        _line("mass flux out/in", f"{sim['flux_balance']:.4f} (steady state)")
    _line("largest overlap", f"{sim['max_pair_overlap_steady']:.2e} d between grains, "
          f"{sim['max_wall_overlap_steady']:.2e} d with the target, in the window (bound "
          f"{sim['max_overlap_bound']:g} d)")
    if max(sim["max_pair_overlap"], sim["max_wall_overlap"]) > sim["max_overlap_bound"]:
        # the bound sets the stiffness for a grain arriving at U0; the start-up impact of
        # the jet's front throws grains faster than that, once, before the window
        _line("  in the start-up", f"{sim['max_pair_overlap']:.2e} and "
              f"{sim['max_wall_overlap']:.2e} d: above the bound, as expected of the jet "
              "front's first impact (its splashes exceed U0); the window's overlaps are "
              "the ones that count")
    _line("engine", f"{sim['engine_seconds']:.1f} s, "
          f"{sim['atom_steps_per_second'] / 1e6:.1f} M atom-steps/s on {sim['ranks']} rank(s)")


#: what some numbers are printed beside: (word, key of the analysis section)
_BESIDE = {"psi0_deg": (("Euler", "psi0_euler_deg"),),
           "divergence_median": (("floor", "divergence_median_floor"),),
           "vorticity_median": (("floor", "vorticity_median_floor"),),
           "target_force": (("Euler", "target_force_euler"),),
           "dead_zone_height": (("Euler", "dead_zone_height_euler"),)}


def print_numbers(a: dict) -> None:
    """The headline numbers of an analysis section (the registry's), one per line."""
    _line("frames used", f"{a['frames_used']} of {a['frames_in_window']} in the window "
          f"(dropped {a['frames_dropped']})"
          + (", binned in the run (in-situ)" if a.get("fields_source") == "insitu" else ""))
    if a.get("frames_dropped"):
        _line("dropped", f"{a['frames_dropped']} broken frame(s): steps "
              + ", ".join(str(s) for s in a.get("dropped_steps", [])))
    for num in NUMBERS:
        if num.section != rundir.ANALYSIS or a.get(num.name) is None:
            continue
        err = a.get(num.err_key) if num.err_key else None
        text = fmt(a[num.name], err, missing="n/a")
        beside = [f"{word} {fmt(a.get(key), missing='n/a')}"
                  for word, key in _BESIDE.get(num.name, ()) if key in a]
        unit = "" if num.unit == "1" else f" {num.unit}"
        _line(num.label, text + unit + (f" ({', '.join(beside)})" if beside else ""))
    cp = a.get("centreline_packing") or {}
    if cp:
        _line("packing on the axis", ", ".join(
            f"{k} {fmt(v)}" if k == "feed" else f"{k} D_jet {fmt(v)}" for k, v in cp.items()))
    _line("free surface offset", f"median {fmt(a.get('free_surface_offset_median'))}, "
          f"max {fmt(a.get('free_surface_offset_max'))} D_jet")


def print_summary(run_dir: Path, summary: dict, figures=None) -> None:
    """Everything ``granjet run``, ``analyze`` and ``report`` say of a run directory."""
    run_dir = Path(run_dir).resolve()
    _line("run directory", str(run_dir))
    if rundir.SIMULATION in summary:
        print_simulation(summary[rundir.SIMULATION])
    analysis = summary.get(rundir.ANALYSIS)
    if analysis:
        print_numbers(analysis)
        _line("fields", str(run_dir / rundir.FIELDS_FILE))
        for fig in analysis.get("figures", []) if figures is None else figures:
            _line("figure", str((run_dir / fig).resolve()))


# -- the commands -------------------------------------------------------------------------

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
    print_summary(run_dir, rundir.read_summary(run_dir))
    return 0


def _replicas_cli(args) -> int:
    """``granjet run CONFIG --replicas N [--jobs J] [--out DIR]``."""
    given = [name for name, value in (("--resume", args.resume), ("--np", args.np),
                                      ("--engine", args.engine),
                                      ("--no-analyze", args.no_analyze),
                                      ("--overwrite", args.overwrite)) if value]
    if given:
        raise ConfigError(f"--replicas = {args.replicas}: must not be combined with "
                          f"{', '.join(given)} (each replica is a serial run of the config; "
                          "run the same command again to resume them)")
    result = run_replicas(args.config, args.replicas, args.out, jobs=args.jobs or default_jobs(),
                          progress=log.info)
    print(f"replicas: {result['replicas']} seeds {result['seeds']}")
    for num in in_table("replicas"):
        key = num.name
        if key in result:
            print(f"  {key:<24}: {format_error(result[key], result[key + '_err'])} "
                  f"(one run: seed sd {result[key + '_seed_sd']:.2g}, block error "
                  f"{result[key + '_block_err']:.2g})")
    return 0


def deck_cli(args) -> int:
    """``granjet deck [CONFIG] --out DIR [--engine lammps|liggghts]``: say how to run it."""
    run_dir = write_deck(args.config, out=args.out, engine=args.engine,
                         overwrite=getattr(args, "overwrite", False))
    deck = rundir.read_run(run_dir).deck
    print(f"run directory: {run_dir.resolve()}  (nothing was run)")
    print(f"  files: {', '.join(deck['files'])}, tile.*.data, run.json, config.toml")
    if deck["engine"] == "lammps":
        print(f"  run it there:     lmp -in {DECK}     (or: mpirun -n N lmp -var xranks 2 "
              f"-in {DECK}, for an even N)")
        print(f"  resume it:        lmp -in {RESUME} -log log.resume.lammps   (newest "
              "checkpoint)")
        print(f"  batch script:     {run_dir.resolve() / SCRIPT}   (runs or resumes; edit "
              "#SBATCH)")
    else:
        print("  run it there:     liggghts -in in.jet.liggghts -log log.liggghts")
        print("  resume it:        liggghts -in resume/in.resume.<S>.liggghts -log "
              "log.resume.<S>.liggghts   (S: the newest checkpoints/restart.<S>.bin)")
    print(f"  then analyse it:  granjet analyze {run_dir}")
    return 0


def analyze_cli(args) -> int:
    """``granjet analyze RUN_DIR [--complete-frames] [--from dumps|insitu] [--reader R]``."""
    analyze(args.run_dir, complete_frames=getattr(args, "complete_frames", False),
            reader=getattr(args, "reader", None) or "auto",
            source=getattr(args, "source", None))
    print_summary(args.run_dir, rundir.read_summary(args.run_dir))
    return 0


def report_cli(args) -> int:
    """``granjet report RUN_DIR``: every figure again, and the numbers they show."""
    run_dir = Path(args.run_dir)
    rundir.read_run(run_dir)  # a clear message for what is not a run directory
    paths = report(run_dir)
    print_summary(run_dir, rundir.read_summary(run_dir), figures=paths)
    return 0


def plan_cli(args) -> int:
    """``granjet plan [CONFIG] [--np N] [--throughput X] [--json]``."""
    cfg = config_mod.load(args.config)
    ranks = args.np or cfg.run.ranks
    if args.throughput:
        per_rank, source = args.throughput, "given (--throughput)"
    else:
        per_rank, source = throughput(cfg.run.engine)
    est = estimate(cfg, per_rank, ranks)
    cached = is_cached(cfg)
    est.update(ranks=ranks, throughput_per_rank=per_rank, throughput_source=source,
               packing_cached=cached,
               packing_seconds=0.0 if cached else packing_seconds(cfg))
    if args.json:
        print(json.dumps(est, indent=2))
        return 0
    print(f"grains in the box : {est['grains']} (steady state, estimated)")
    print(f"steps             : {est['steps']}")
    print(f"atom-steps        : {est['atom_steps']:.3g}")
    print(f"dumps             : {est['dump_frames']} frames, about "
          f"{est['dump_bytes'] / 2**20:.0f} MiB ({cfg.output.dump_format})")
    hours = est["predicted_seconds"] / 3600
    print(f"predicted         : {est['predicted_seconds'] / 60:.1f} min ({hours:.2f} h) in "
          f"the engine on {ranks} rank(s) at {per_rank / 1e6:.1f} M atom-steps/s per rank, "
          f"{source}")
    if ranks > 1:
        print(f"scaling           : speed-up {est['speedup']:.1f} on {ranks} ranks, efficiency "
              f"{est['efficiency']:.0%}: granjet's strong-scaling model (granjet.config.scaling: "
              "load imbalance and ghost grains measured to 16 ranks, a ghost's cost on 1 and 2 "
              "ranks of a 2-core machine, latency estimated), not perfect scaling "
              f"({est['perfect_seconds'] / 60:.1f} min)")
        if est["suggested_ranks"] != ranks:
            core_h = est["predicted_seconds"] * ranks / 3600
            best = est["suggested_ranks"]
            print(f"ranks             : {ranks} ranks waste the allocation (efficiency "
                  f"{est['efficiency']:.0%} < {EFFICIENCY_FLOOR:.0%}: {core_h:.0f} core-h); ask "
                  f"for {best}: {est['suggested_seconds'] / 60:.1f} min, efficiency "
                  f"{est['suggested_efficiency']:.0%}, "
                  f"{est['suggested_seconds'] * best / 3600:.0f} core-h")
    print("packing           : " + ("in the cache" if cached else
                                    f"not in the cache: about {est['packing_seconds'] / 60:.0f}"
                                    " min more, once, to make it (one core)"))
    return 0


def print_plan(result: dict) -> None:
    print(f"{'point':<44} {'seed':>5} {'status':<8} {'grains':>7} {'atom-steps':>11} "
          f"{'predicted':>10}")
    for r in result["points"]:
        print(f"{r['point']:<44} {r['seed']:>5} {r['status']:<8} {r['grains']:>7} "
              f"{r['atom_steps']:>11.3g} {r['predicted_seconds'] / 60:>8.1f} min")
    print(f"total: {len(result['points'])} points, {result['atom_steps']:.3g} atom-steps; "
          f"predicted {result['predicted_seconds'] / 60:.0f} min for what is left on "
          f"{result['jobs']} job(s) at {result['throughput'] / 1e6:.1f} M atom-steps/s each")


#: the columns of a sweep table that the command prints
TABLE_SHOWN = ("psi0_deg", "exit_speed", "temperature_warm", "temperature_hot",
               "euler_speed_rms", "dead_zone_height")


def print_table(result: dict) -> None:
    keys = result["keys"]
    print("  ".join([*(f"{k:>18}" for k in keys), f"{'seeds':>7}",
                     *(f"{k:>20}" for k in TABLE_SHOWN)]))
    for g in result["points"]:
        cells = [f"{_show(g[k]):>18}" for k in keys]
        tried = len(g["seeds"]) + len(g["failed"]) + len(g["missing"])
        cells.append(f"{len(g['seeds']):>3}/{tried:<3}")
        cells += [f"{fmt(g.get(k, math.nan), g.get(k + '_err')):>20}" for k in TABLE_SHOWN]
        if not g.get("balance_closes", True):
            cells.append("  ! momentum balance does not close")
        print("  ".join(cells))


def sweep_cli(args) -> int:
    """``granjet sweep [CONFIG] --set KEY=V1,V2 ... [--seeds N] [--jobs J] --out DIR``."""
    base = config_mod.load(args.config)
    if not args.set:
        raise ConfigError("--set: give at least one KEY=V1,V2,... to sweep (for seeds "
                          "alone use `granjet run CONFIG --replicas N`)")
    sets: dict[str, list] = {}
    for text in args.set:
        key, values = parse_set(text, base)
        if key in sets:
            raise ConfigError(f"--set {key}: given twice; list all its values in one --set")
        sets[key] = values
    seeds = [base.seed + k for k in range(args.seeds)]
    jobs = args.jobs or default_jobs()
    out = Path(args.out)
    points = grid(sets, seeds)
    for p in points:  # every combination is a valid config, or nothing runs
        p.config(base)
    if args.plan:
        print_plan(plan(base, points, out, throughput=args.throughput or throughput()[0],
                        jobs=jobs))
        return 0
    result = sweep(base, sets, seeds, out, jobs=jobs, progress=log.info)
    print_table(result)
    print(f"table: {out.resolve() / 'sweep.csv'}, {out.resolve() / 'sweep.json'}")
    return 0
