"""The granjet command: a thin layer over library calls.

Every subcommand is a function of the package that a notebook can call too; this module
only parses arguments, prints, and turns :class:`GranjetError` into a one-line message and
a non-zero exit (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import textwrap
from pathlib import Path

from granjet import config, log
from granjet.config import allowed, check, setting
from granjet.config.plan import engine_key, estimate, throughput
from granjet.config.shipped import EXAMPLES, examples
from granjet.errors import ConfigError, GranjetError, Stopped
from granjet.runtime import mpi as launcher

# The commands that simulate, analyse or draw import their stages when they run
# (granjet.cli.commands, euler_report, paper): scipy, h5py, MDAnalysis and matplotlib take
# a second and a half to import, which `granjet --help`, `config`, `examples` do without.

#: the library's argument names -> the flags that set them (errors name the flags)
FLAGS = {"out": "--out", "resume": "--resume", "overwrite": "--overwrite", "ranks": "--np",
         "engine": "--engine", "config": "CONFIG", "source": "--from", "scale": "--scale",
         "n": "--replicas", "jobs": "--jobs", "sets": "--set", "seeds": "--seeds",
         "analyze": "--no-analyze", "geometry": "--geometry", "solver": "--solver",
         "plot": "--plot", "target_ratio": "--target-ratio", "chunks": "--chunks",
         "every": "--every", "span": "--span", "submit": "--submit", "status": "--status",
         "studies_to_run": "--study", "prepare_only": "--prepare-only"}


def _ratio(text: str) -> float:
    rule = allowed("target.width_ratio").removeprefix("must be ")  # the range config states
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--target-ratio = {text!r}: must be a number {rule}") from None
    try:
        return check("target.width_ratio", value)
    except ConfigError:
        raise argparse.ArgumentTypeError(f"--target-ratio = {text}: must be {rule}") from None


def _positive_int(name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} = {text!r}: must be an integer >= 1") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} = {text}: must be an integer >= 1")
        return value
    return parse


class _Parser(argparse.ArgumentParser):
    """argparse, but errors are one line (plus the usage) and exit with 2."""

    def error(self, message):
        if launcher.world().rank != 0:  # under an MPI launcher, rank 0 says it
            self.exit(2)
        # "argument --np: --np = 'abc': ..." -> "--np = 'abc': ..." (our types name the option)
        message = re.sub(r"^argument (\S+?)(/\S+)?: (?=\1 = )", "", message)
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _cmd_euler(args) -> int:
    if args.solver is None:
        args.solver = "exact" if args.geometry == "planar" else "boundary-integral"
    from granjet.analysis.euler_report import euler_report

    numbers = euler_report(args.target_ratio, plot=args.plot, geometry=args.geometry,
                           solver=args.solver)
    if args.json:
        print(json.dumps(numbers, indent=2))
    else:
        area = "D_jet" if args.geometry == "planar" else "pi D_jet^2/4"
        print(f"geometry             = {numbers['geometry']} ({numbers['solver']} solution)")
        print(f"D_tar/D_jet          = {numbers['target_ratio']:g}")
        print(f"ejecta angle Psi0    = {numbers['psi0_deg']:.4f} deg (from the jet axis)")
        print(f"plate force F/(rho U0^2 {area}) = {numbers['plate_force']:.6f} "
              f"(1 - cos Psi0 = {numbers['plate_force_momentum']:.6f})")
        if numbers["figure"]:
            print(f"figure               : {numbers['figure']}")
    return 0


def _cmd_config(args) -> int:
    if args.file:
        print(config.load(args.file).to_toml(), end="")
    else:
        print(config.describe(), end="")
    return 0


def _cmd_examples(args) -> int:
    shown = examples()
    width = max(map(len, shown), default=0)
    wrap = textwrap.TextWrapper(width=96, subsequent_indent=" " * (width + 2))
    for name, about in shown.items():
        cfg = config.load(name)
        cost = estimate(cfg, throughput(engine_key(cfg))[0])["predicted_seconds"]
        print(wrap.fill(f"{name:<{width}}  {about} (~{_duration(cost)} on one core)"))
    print(f"(costs in the engine at {throughput()[1]}; run one with `granjet run NAME`; "
          f"`granjet plan NAME` says more; the files are in {EXAMPLES})")
    return 0


def _duration(seconds: float) -> str:
    if seconds < 3600:
        return f"{max(1, round(seconds / 60))} min"
    if seconds < 48 * 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.0f} days"


def _command(name: str):
    """The subcommand ``name`` of :mod:`granjet.cli.commands`, imported when it runs."""
    def run(args) -> int:
        from granjet.cli import commands

        return getattr(commands, name)(args)
    return run


def _cmd_paper(args) -> int:
    from granjet.studies.paper import make_paper
    from granjet.studies.sweep import default_jobs

    if args.analyse_shared and (args.submit or not args.no_run):
        raise ConfigError("--analyse-shared: goes with --no-run, not with a run or --submit "
                          "(both analyse those points themselves)")
    if args.submit:
        from granjet.cli import commands

        return commands.paper_submit_cli(args)

    if args.study and args.scale == "paper":
        raise ConfigError(f"--study = {args.study[0]!r}: the paper scale is one run, not "
                          "studies; --study goes with --scale quick or full")
    result = make_paper(args.scale, args.out, jobs=args.jobs or default_jobs(),
                        progress=log.info,
                        run=not args.no_run, studies_to_run=args.study,
                        analyse_shared=args.analyse_shared)
    if args.scale != "paper":
        out = Path(args.out or f"paper-{args.scale}")
        print(f"{result['points_done']} runs, {result['engine_seconds'] / 60:.0f} core-min in "
              f"the engine; figures: {', '.join(sorted(result['figures']))}")
        print(f"index: {out / 'index.html'}")
    return 0


def _slurm_flags(parser) -> None:
    """The scheduler flags of ``sweep`` and ``paper`` (granjet.config.slurm)."""
    g = parser.add_argument_group("submitting to Slurm (with --submit slurm; they override "
                                  "the config's [slurm] section)")
    g.add_argument("--submit", choices=("slurm",), default=None,
                   help="submit the points as a Slurm job array and the table as a job "
                        "after it, instead of running them here")
    g.add_argument("--partition", help="sbatch --partition")
    g.add_argument("--time", metavar="LIMIT", help="each allocation's time limit (sbatch "
                                                   "--time; default 24:00:00)")
    g.add_argument("--account", help="sbatch --account")
    g.add_argument("--ntasks", type=_positive_int("--ntasks"), metavar="N",
                   help="MPI ranks per point, started by srun (default 1)")
    g.add_argument("--mpi", metavar="TYPE", help="with --ntasks > 1: srun --mpi, e.g. pmi2 "
                   "(default: the site's MpiDefault)")
    g.add_argument("--signal", type=_positive_int("--signal"), metavar="SECONDS",
                   help="SIGTERM this long before the time limit: the run checkpoints and "
                        "the task requeues itself (default 300)")
    g.add_argument("--max-requeues", type=int, metavar="N", dest="max_requeues",
                   help="allocations a point may take after its first (default 20)")
    g.add_argument("--sbatch", action="append", metavar="OPTION", default=[],
                   help="one more #SBATCH line for every job, e.g. --sbatch=--mem-per-cpu=2G "
                        "(repeatable)")


def build_parser() -> argparse.ArgumentParser:
    engines = setting("run.engine").metadata["choices"]
    p = _Parser(prog="granjet", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    e = sub.add_parser("euler", help="the perfect-fluid jet impact solution: exact (planar), "
                                     "or by boundary integrals (planar or axisymmetric)")
    e.add_argument("--target-ratio", type=_ratio, default=1.0, metavar="R",
                   help=f"D_tar/D_jet, {allowed('target.width_ratio').removeprefix('must be ')} "
                        "(default 1; the boundary-integral solver takes [0.3, 5])")
    e.add_argument("--geometry", default="planar", metavar="planar|axisymmetric",
                   help="a 2D jet on a plate (default), or a round jet on a coaxial disk")
    e.add_argument("--solver", default=None, metavar="exact|boundary-integral",
                   help="exact: the conformal map (planar only; the default there); "
                        "boundary-integral: the panel method (the default for axisymmetric)")
    e.add_argument("--plot", metavar="PATH",
                   help="write the speed and pressure fields as a PNG figure to PATH "
                        "(exact solution only; default: no figure)")
    e.add_argument("--json", action="store_true", help="print the numbers (and the profiles) "
                                                       "as JSON")
    e.set_defaults(func=_cmd_euler)

    c = sub.add_parser("config", help="print every setting with its default and range, "
                                      "or the resolved form of a config file")
    c.add_argument("file", nargs="?", help="a TOML config (or the name of a shipped "
                                           "example) to validate and print")
    c.set_defaults(func=_cmd_config)

    x = sub.add_parser("examples", help="list the shipped example configs "
                                        "(`granjet run NAME` runs one)")
    x.set_defaults(func=_cmd_examples)

    r = sub.add_parser("run", help="simulate a jet (no CONFIG: the built-in default), "
                                   "then analyse it")
    r.add_argument("config", nargs="?", help="TOML config, or the name of a shipped example "
                                             "(`granjet examples`; default: the built-in "
                                             "default)")
    r.add_argument("--out", help="run directory (default runs/<config name>)")
    r.add_argument("--np", type=_positive_int("--np"), dest="np",
                   help="MPI ranks (overrides run.ranks)")
    r.add_argument("--engine", choices=engines, help="overrides run.engine")
    r.add_argument("--resume", metavar="RUN_DIR", help="continue a stopped run")
    r.add_argument("--no-analyze", action="store_true", help="skip the analysis at the end")
    r.add_argument("--prepare-only", action="store_true", dest="prepare_only",
                   help="make the packing, tiles and decks and stop (one core); `granjet run "
                        "--resume DIR` runs it later on any ranks: a cluster's pack job")
    r.add_argument("--overwrite", action="store_true",
                   help="replace a finished or stopped run already in --out")
    r.add_argument("--replicas", type=_positive_int("--replicas"), metavar="N",
                   help="run the config with N seeds (seed, seed+1, ...) into --out/seed-<s>/ "
                        "and combine them: error bars with the seed-to-seed scatter")
    r.add_argument("--jobs", type=_positive_int("--jobs"), default=None, metavar="J",
                   help="with --replicas: replicas run at once, one core each (default: "
                        "the machine's cores)")
    r.set_defaults(func=_command("run_cli"))

    d = sub.add_parser("deck", help="write a run directory that needs only the engine "
                                    "(deck, tiles, run.json, batch script); run nothing")
    d.add_argument("config", nargs="?", help="TOML config (default: the built-in default)")
    d.add_argument("--out", help="run directory (default runs/<config name>)")
    d.add_argument("--engine", choices=engines, help="overrides run.engine")
    d.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    d.set_defaults(func=_command("deck_cli"))

    a = sub.add_parser("analyze", aliases=["analyse"],
                       help="coarse-grain a run's dumps and compare with Euler")
    a.add_argument("run_dir")
    a.add_argument("--complete-frames", action="store_true",
                   help="skip broken dump frames instead of failing, and say how many")
    a.add_argument("--from", dest="source", choices=("dumps", "insitu"), default=None,
                   help="coarse-grain the dump frames, or derive the fields from the sums "
                        "binned during the run (insitu.h5); default: the in-situ sums if "
                        "the run kept them (output.fields = insitu or both)")
    a.add_argument("--reader", choices=("auto", "mdanalysis", "numpy"), default="auto",
                   help="dump reader: numpy reads every format several times faster to the "
                        "same numbers; auto (default): numpy for binary dumps, which "
                        "MDAnalysis cannot read, MDAnalysis for text and gzip")
    a.set_defaults(func=_command("analyze_cli"))

    sw = sub.add_parser("sweep", help="run a grid of configs (the product of --set lists, "
                                      "times --seeds), resumable, into one table")
    sw.add_argument("config", nargs="?", help="base TOML config (default: the built-in "
                                              "default)")
    sw.add_argument("--set", action="append", metavar="KEY=V1,V2,...",
                    help="a dotted config key and its values (repeatable)")
    sw.add_argument("--seeds", type=_positive_int("--seeds"), default=1, metavar="N",
                    help="seeds per grid point: the config's seed, seed+1, ... (default 1)")
    sw.add_argument("--jobs", type=_positive_int("--jobs"), default=None, metavar="J",
                    help="points run at once, one core each (default: the machine's cores)")
    sw.add_argument("--out", help="directory of the sweep (required)")
    sw.add_argument("--plan", action="store_true",
                    help="print the grid and its predicted cost; run nothing")
    sw.add_argument("--throughput", type=float, default=None, metavar="ATOM_STEPS_PER_S",
                    help="with --plan: one job's engine throughput (default: measured here)")
    sw.add_argument("--no-run", action="store_true",
                    help="write the table from the points already done; run nothing")
    sw.add_argument("--analyse-shared", action="store_true",
                    help="with --no-run: first analyse the points that only change how "
                         "another point's run is analysed (analysis.*), from its dumps; "
                         "one whose run did not finish fails (what --submit's table job "
                         "does, once every point has ended)")
    sw.add_argument("--status", metavar="DIR",
                    help="the state of every point of the sweep submitted into DIR "
                         "(queued, running, stopped, done, failed) and its job id")
    _slurm_flags(sw)
    sw.set_defaults(func=_command("sweep_cli"))

    pl = sub.add_parser("plan", help="what a run will cost: grains, steps, atom-steps, dump "
                                     "volume and predicted time, before anything starts")
    pl.add_argument("config", nargs="?", help="TOML config (default: the built-in default)")
    pl.add_argument("--np", type=_positive_int("--np"), dest="np",
                    help="MPI ranks (default run.ranks)")
    pl.add_argument("--throughput", type=float, default=None, metavar="ATOM_STEPS_PER_S",
                    help="one rank's engine throughput (default: measured here)")
    pl.add_argument("--json", action="store_true", help="print the numbers as JSON")
    pl.set_defaults(func=_command("plan_cli"))

    pp = sub.add_parser("paper", help="every figure of the paper, with an index page "
                                      "(runs its studies; resumable)")
    pp.add_argument("--scale", choices=("quick", "full", "paper"), default="quick",
                    help="quick: minutes (default); full: D_jet up to 80 d, hours on 2 "
                         "cores; paper: write the D_jet = 200 d cluster job, run nothing")
    pp.add_argument("--out", help="output directory (default ./paper-<scale>)")
    pp.add_argument("--jobs", type=_positive_int("--jobs"), default=None, metavar="J",
                    help="runs at once, one core each (default: the machine's cores)")
    pp.add_argument("--no-run", action="store_true",
                    help="make the figures and the index from the runs already done")
    pp.add_argument("--analyse-shared", action="store_true",
                    help="with --no-run: first analyse the bin-size points from their "
                         "trajectories' dumps (what --submit's figures job does)")
    pp.add_argument("--study", action="append", metavar="NAME", default=[],
                    help="run only this study's points (repeatable; e.g. rigidity, "
                         "time_step, window, grain_size); the figures and the index show "
                         "every study with runs")
    _slurm_flags(pp)
    pp.set_defaults(func=_cmd_paper)

    rp = sub.add_parser("report", help="all figures of an analysed run")
    rp.add_argument("run_dir")
    rp.set_defaults(func=_command("report_cli"))

    en = sub.add_parser("energy", help="where the energy goes: continue an analysed run "
                        "from its last checkpoint for a span of time and sum its contacts' "
                        "dissipation by channel every few steps (energy_probe.json)")
    en.add_argument("run_dir")
    when = en.add_mutually_exclusive_group()
    when.add_argument("--span", type=float, default=None,
                      help="D_tar/U0 to continue for (default 1, or the most the jet's "
                           "tail allows if less)")
    when.add_argument("--chunks", type=_positive_int("--chunks"), default=None,
                      help="chunks to continue for, instead of --span")
    en.add_argument("--every", type=_positive_int("--every"), default=None,
                    help="steps between samples (default: one a collision time, "
                         "grains.steps_per_collision)")
    en.set_defaults(func=_command("energy_cli"))
    return p


def _stop_on_sigterm(signum, frame):
    raise Stopped(signum)


def _check_launched(world: launcher.World, args) -> None:
    """Under an MPI launcher with several processes only ``granjet run`` takes part."""
    if not world.launched:
        return
    what = f"granjet {args.command}"
    if args.command == "run" and getattr(args, "replicas", None):
        what = f"--replicas = {args.replicas}"
    elif args.command == "run":
        return
    raise ConfigError(f"{what}: started by an MPI launcher with {world.size} processes "
                      f"({world.hint}); only `granjet run` (one run) takes part as MPI ranks: "
                      "start this without the launcher")


def main(argv: list[str] | None = None) -> int:
    try:
        world = launcher.world()  # before anything opens LAMMPS (mpi4py first)
    except GranjetError as exc:
        print(f"granjet: error: {exc}", file=sys.stderr)
        return exc.exit_code
    parser = build_parser()
    args = parser.parse_args(argv)
    if world.rank == 0:
        log.cli_handler()  # the library logs to "granjet"; the command prints it on stderr
    else:
        log.silence()  # under an MPI launcher rank 0 alone speaks
    # SIGTERM (a scheduler's warning before it kills) stops granjet as Ctrl-C does
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    try:
        _check_launched(world, args)
        return args.func(args)
    except GranjetError as exc:
        if args.debug:
            raise
        if world.rank == 0:
            print(f"granjet: error: {exc.render(FLAGS)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        if args.debug:
            raise
        if world.rank == 0 and not getattr(exc, "told", False):
            print(f"granjet: stopped by {exc if isinstance(exc, Stopped) else 'SIGINT'}",
                  file=sys.stderr)
        return 128 + getattr(exc, "signum", signal.SIGINT)
    except BrokenPipeError:
        # the reader of our output went away (`granjet euler --json | head`): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
