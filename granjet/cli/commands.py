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
from granjet.config.plan import engine_key, estimate, packing_estimate, throughput
from granjet.config.scaling import EFFICIENCY_FLOOR
from granjet.deck.standalone import DECK, RESUME, SCRIPT, write_deck
from granjet.errors import ConfigError, EngineError
from granjet.files import write_text_atomic
from granjet.packing import is_cached
from granjet.runtime import mpi as launcher
from granjet.studies.replicas import run_replicas
from granjet.studies.sweep import (_show, analyse_shared, default_jobs, grid, parse_set, plan,
                                   shared_points, sweep, table)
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
        # the analysis's own units (a round jet's forces are over rho_jet U0^2 pi D_jet^2/4)
        unit = (a.get("units") or {}).get(num.group or num.name, num.unit)
        unit = "" if unit == "1" else f" {unit}"
        _line(num.label, text + unit + (f" ({', '.join(beside)})" if beside else ""))
        if num.name == "psi0_deg" and a.get("psi0_err_lower_bound"):
            _line("  its error", "a lower bound: the window is too short to measure its own "
                  "correlation time (psi0_tau_frames); `granjet run --replicas N` gives "
                  "the error to quote")
    cp = a.get("centreline_packing") or {}
    if cp:
        _line("packing on the axis", ", ".join(
            f"{k} {fmt(v)}" if k == "feed" else f"{k} D_jet {fmt(v)}" for k, v in cp.items()))
    if "free_surface_offset_median" in a:  # planar runs (the round jet's has none yet)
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
                  analyze=not args.no_analyze, prepare_only=args.prepare_only)
    if args.prepare_only:
        return 0
    if launcher.world().rank != 0:  # under an MPI launcher rank 0 alone reports
        return 0
    print_summary(run_dir, rundir.read_summary(run_dir))
    return 0


def _replicas_cli(args) -> int:
    """``granjet run CONFIG --replicas N [--jobs J] [--out DIR]``."""
    given = [name for name, value in (("--resume", args.resume), ("--np", args.np),
                                      ("--engine", args.engine),
                                      ("--no-analyze", args.no_analyze),
                                      ("--prepare-only", args.prepare_only),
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
    print_summary(run_dir, rundir.read_summary(run_dir), figures=[Path(p).resolve() for p in paths])
    return 0


def energy_cli(args) -> int:
    """``granjet energy RUN_DIR [--span T | --chunks N] [--every K]``: the contact probe,
    then the analysis's energy numbers from it."""
    from granjet.analysis.pipeline import merge_energy
    from granjet.engines.contact_probe import probe

    run_dir = Path(args.run_dir)
    result = probe(run_dir, span=args.span, chunks=args.chunks, every=args.every)
    a = merge_energy(run_dir)
    print(f"energy probe: {result['samples']} samples over {result['steps']} steps "
          f"({result['span']:.2g} D_tar/U0) from step {result['from_step']}, "
          f"{result['wall_seconds']:.0f} s; over the box's energy inflow:")
    for num in NUMBERS:
        if num.about == "energy" or num.name == "budget_dissipation":
            _line(num.label, fmt(a.get(num.name), a.get(num.err_key), missing="n/a"))
    _line("written", f"{(run_dir / rundir.ENERGY_PROBE_FILE).resolve()}, "
          f"{(run_dir / rundir.SUMMARY_FILE).resolve()}")
    return 0


def plan_cli(args) -> int:
    """``granjet plan [CONFIG] [--np N] [--throughput X] [--json]``."""
    cfg = config_mod.load(args.config)
    ranks = args.np or cfg.run.ranks
    if args.throughput:
        per_rank, source = args.throughput, "given (--throughput)"
    else:
        per_rank, source = throughput(engine_key(cfg))
    est = estimate(cfg, per_rank, ranks)
    cached = is_cached(cfg)
    pack_seconds, pack_source = packing_estimate(cfg)
    est.update(ranks=ranks, throughput_per_rank=per_rank, throughput_source=source,
               packing_cached=cached, packing_seconds=0.0 if cached else pack_seconds,
               packing_source=pack_source)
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
                                    " min more, once, to make it (one core; "
                                    f"{pack_source})"))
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
        if g.get("psi0_err_lower_bound"):
            cells.append("  ! Psi0's error is one short run's: a lower bound")
        print("  ".join(cells))


def _slurm_options(args, config_file=None):
    """The [slurm] section of ``config_file`` with the flags given in its place."""
    from granjet.config import slurm

    return slurm.merged(slurm.from_file(config_file), partition=args.partition,
                        time=args.time, account=args.account, ntasks=args.ntasks, mpi=args.mpi,
                        signal=args.signal, max_requeues=args.max_requeues,
                        extra=args.sbatch)


def print_submitted(record: dict, out: Path) -> None:
    tasks = sum(1 for p in record["points"] if p["task"] is not None)
    done = len(record["points"]) - tasks
    if record["array_job"]:
        print(f"submitted: job array {record['array_job']} ({tasks} points"
              + (f"; {done} already done" if done else "") + f"), table job "
              f"{record['table_job']} after it (afterany)")
    else:
        print(f"submitted: table job {record['table_job']} (all {done} points done already)")
    print(f"scripts and job output: {out.resolve() / 'slurm'}; follow it with: "
          f"granjet sweep --status {out}")


def sweep_status_cli(args) -> int:
    """``granjet sweep --status DIR``: one line per point, then the table job."""
    from granjet.studies.slurm import point_states

    result = point_states(Path(args.status))
    if not result["scheduler"]:
        print("(squeue not reachable: states from the run directories alone)")
    width = max([len(r["point"]) for r in result["points"]] + [5])
    print(f"{'point':<{width}} {'seed':>5} {'state':<8} {'job':<12} progress")
    for r in result["points"]:
        extra = r["progress"] + (f" ({r['reason']})" if r.get("reason") else "")
        if r["state"] == "failed":
            extra += f"  {r['why']}: {r['log']}"
        print(f"{r['point']:<{width}} {r['seed']:>5} {r['state']:<8} {r['job'] or '-':<12} "
              f"{extra}")
    counts = {}
    for r in result["points"]:
        counts[r["state"]] = counts.get(r["state"], 0) + 1
    print(", ".join(f"{n} {state}" for state, n in counts.items())
          + f"; table job {result['table_job']}: {result['table_state']}")
    return 0


def sweep_cli(args) -> int:
    """``granjet sweep [CONFIG] --set KEY=V1,V2 ... [--seeds N] [--jobs J] --out DIR``,
    ``--submit slurm``, ``--no-run``, ``--status DIR``."""
    from granjet.studies.slurm import check_sbatch, submit

    if args.status:
        return sweep_status_cli(args)
    if not args.out:
        raise ConfigError("--out: the directory of the sweep is required (or --status DIR)")
    options = _slurm_options(args, config_mod.locate(args.config) if args.config else None)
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
    if args.submit and args.analyse_shared:
        raise ConfigError("--analyse-shared: goes with --no-run, not --submit (the table "
                          "job --submit queues does it)")
    if args.submit:
        check_sbatch()  # before anything is written
        (out / "slurm").mkdir(parents=True, exist_ok=True)
        base_file = (out / "slurm" / "base.toml").resolve()
        write_text_atomic(base_file, base.to_toml())
        table_args = ["sweep", str(base_file), *(f"--set={t}" for t in args.set),
                      f"--seeds={args.seeds}", f"--out={out.resolve()}", "--no-run"]
        record = submit(base, points, out, table_args, options, what=f"sweep {out}",
                        name=f"granjet-{out.resolve().name}", throttle=args.jobs or 0)
        print_submitted(record, out)
        return 0
    if args.analyse_shared and not args.no_run:
        raise ConfigError("--analyse-shared: goes with --no-run (a run analyses those "
                          "points itself)")
    if args.no_run:
        if args.analyse_shared:
            analyse_shared(base, shared_points(base, points, out), out, jobs=jobs,
                           progress=log.info)
        result = table(base, points, out)
        failed = [r for r in result["rows"] if r["status"] == "failed"]
        print_table(result)
        print(f"table: {out.resolve() / 'sweep.csv'}, {out.resolve() / 'sweep.json'}")
        if failed:
            raise EngineError("sweep", f"point seed {failed[0]['seed']}",
                              f"{len(failed)} of {len(points)} points failed; see "
                              f"{failed[0]['log']}", run_dir=out, returncode=1)
        return 0
    result = sweep(base, sets, seeds, out, jobs=jobs, progress=log.info)
    print_table(result)
    print(f"table: {out.resolve() / 'sweep.csv'}, {out.resolve() / 'sweep.json'}")
    return 0


def paper_submit_cli(args) -> int:
    """``granjet paper --scale quick|full --out DIR --submit slurm``: the scale's runs as a
    job array, the figures and index as a job after it."""
    from granjet.studies import paper
    from granjet.studies.slurm import submit

    if args.scale == "paper":
        raise ConfigError("--scale paper --submit slurm: the paper-scale job is one run on "
                          "many ranks; write it with `granjet paper --scale paper --out DIR` "
                          "and run DIR/submit.sh (its packing job, then the run after it)")
    if args.no_run:
        raise ConfigError("--no-run: must not be combined with --submit (the figures job "
                          "that --submit queues runs `granjet paper --no-run` itself)")
    out = Path(args.out or f"paper-{args.scale}").resolve()
    options = _slurm_options(args)
    table_args = ["paper", f"--scale={args.scale}", f"--out={out}", "--no-run",
                  *(f"--study={name}" for name in args.study)]
    record = submit(paper.base_config(args.scale), paper.all_points(args.scale, args.study),
                    paper.pool(out), table_args, options, what=f"paper {args.scale} {out}",
                    name=f"granjet-paper-{args.scale}", throttle=args.jobs or 0)
    print_submitted(record, paper.pool(out))
    return 0
