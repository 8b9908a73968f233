"""MPI: speed-up of 2 ranks against 1, the ranks' load balance, the scaling model's calibration.

Three reports (each needs the packing in granjet's cache, and real LAMMPS runs):

``bench_mpi.py [CONFIG] [--transient T] [--average A] [--repeats R]`` (the speed-up):
runs the config (D_jet = 40 d by default) twice through granjet's driver, on 1 rank and
on 2 (``granjet.workflow.run.run``, no analysis), from step 0 to the same end, and prints
the engine seconds of each (the ledger's, the driver's chunks only) and their ratio, over
the whole run and over its second half, where the ejecta have formed and the load is the
steady jet's. The pair is run ``--repeats`` times in turn (default 3), and the median
ratio counts: on a shared machine one pair's ratio moves by 0.1-0.4 from run to run. The
runs repeat bit for bit, so each chunk does the same work in every repeat; the report adds
the speed-up from each chunk's fastest repeat (less noisy where something else ran), how
far a chunk's repeats spread (1.00 on quiet cores), and the wall-clock of the whole
``granjet`` run (preparation, the ranks' start-up and the work between chunks, which the
ledger's engine seconds leave out). Needs two idle cores.

``bench_mpi.py --imbalance RUN_DIR [RUN_DIR ...] [--ranks 2,4,8,16] [--steps S]`` (the
load balance): from the last checkpoint of each run directory (a developed jet: a
finished or stopped ``granjet run``), S steps on N ranks for each decomposition, and per
rank: grains, ghost grains, contact pairs in the neighbour list (newton off: a pair
across a cut is in both ranks' lists) and LAMMPS's pair time. The ranks' work is
alpha grains + beta pairs, alpha and beta from the same state's serial run (LAMMPS's
timer: Modify + Neigh + Other a grain, Pair a pair). Ranks beyond the cores
oversubscribe them: grains, ghosts, pairs and work stay valid, times do not.

``bench_mpi.py --ceiling RUN_DIR [RUN_DIR ...] [--steps S] [--repeats R]`` (what the two
cores give without MPI): the same state on 1 rank alone, then two copies of it at once, in
turn; 2 t_alone / t_together is the most two ranks can reach on this machine (shared
caches, memory bandwidth, a virtual machine's cores), against which --calibrate's speed-up
is MPI's own efficiency. Needs two idle cores.

``bench_mpi.py --threads RUN_DIR [RUN_DIR ...] [--steps S] [--repeats R]`` (MPI's thread
level): the same states on 1 rank, then on 2 at MPI_THREAD_MULTIPLE (what mpi4py asks for
unless ``MPI4PY_RC_THREAD_LEVEL`` says otherwise) and at MPI_THREAD_FUNNELED (only the
main thread calls MPI: MPICH then takes no lock), in turn; then the median time of a
ghost exchange and of a one-number sum on 2 ranks at each level. Needs two idle cores
(with other work on them, funneled is slower: its ranks wait on the core instead of giving
it away).

``bench_mpi.py --calibrate RUN_DIR [RUN_DIR ...] [--steps S] [--repeats R]`` (the model's
two machine constants, :mod:`granjet.config.scaling`): the same states on 1 rank and on
2 in turn, the median step times, and from them a ghost grain's and a step's latency
cost, in serial grain-steps. Needs two idle cores.

    .venv/bin/python bench/bench_mpi.py [CONFIG] [--transient T] [--average A] [--repeats R]
    .venv/bin/python bench/bench_mpi.py --imbalance runs/default runs/d40
    .venv/bin/python bench/bench_mpi.py --calibrate runs/default runs/d40
    .venv/bin/python bench/bench_mpi.py --ceiling runs/default --steps 3000 --repeats 5
    .venv/bin/python bench/bench_mpi.py --threads runs/default --steps 3000 --repeats 5
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import short
from granjet import config
from granjet.config import scaling
from granjet.deck import render as decks
from granjet.workflow import run

#: the decompositions compared: how each sets up (LAMMPS commands before the deck, after
#: it, before the measured steps)
DECOMPOSITIONS = {
    "axis": "today's cut at x = 0 (processors 2 * 1), LAMMPS's even slabs in y",
    "grid": "LAMMPS's own regular grid (processors * * 1)",
    "shift": "processors 2 * 1, the y cuts moved to equal grains (balance shift y)",
    "rcb": "recursive bisection, every grain weight 1 (comm_style tiled, balance rcb)",
    "granjet": "what the driver does (granjet.deck.render.mpi_chunk): 2 ranks the axis "
               "cut, 3 or more the bisection with the rigid feed's grains weighted "
               f"{decks.RIGID_WEIGHT}",
}
SECTIONS = ("Pair", "Neigh", "Comm", "Modify", "Other")


# -- the worker: one state, one decomposition, under mpiexec ---------------------------
def worker(state_dir: Path, mode: str, steps: int, out: Path) -> None:
    from mpi4py import MPI

    from granjet.runtime.lammps import open_lammps

    comm = MPI.COMM_WORLD
    ranks, rank = comm.Get_size(), comm.Get_rank()
    cfg = config.load(state_dir / "config.toml")
    state = json.loads((state_dir / "checkpoints" / "state.json").read_text())
    log = out.with_suffix(".log")
    os.chdir(state_dir)
    lmp = open_lammps(("-log", str(log), "-screen", "none", "-nocite"), world=True)
    if ranks % 2 == 0 and mode in ("axis", "shift", "granjet"):
        lmp.command("variable xranks index 2")  # as the driver does
    deck = decks.lammps_deck(cfg, restart=f"checkpoints/{state['restart']}",
                             restart_step=state["step"])
    for line in deck.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            if not line.startswith(("dump ", "dump_modify ")):  # nothing written
                lmp.command(line)
    setup, chunk = [], []
    if mode == "granjet":
        method = decks.decomposition(ranks, os.environ.get(decks.DECOMPOSITION_VARIABLE))
        setup, chunk = list(decks.mpi_setup(cfg, method)), list(decks.mpi_chunk(method))
    elif mode == "rcb":
        setup = list(decks.mpi_setup(cfg, "rcb"))
        chunk = [decks.mpi_chunk("rcb")[0], "balance 1.0 rcb"]
    elif mode == "shift":
        chunk = ["balance 1.0 shift y 20 1.0"]
    for cmd in setup + list(decks.RENEW_GROUPS) + (chunk if ranks > 1 else []):
        lmp.command(cmd)
    t0 = time.perf_counter()
    lmp.command(f"run {steps} pre yes post yes")
    seconds = time.perf_counter() - t0
    pairs = 0
    idx = lmp.find_pair_neighlist("granular")
    for k in range(lmp.get_neighlist_size(idx) if idx >= 0 else 0):
        pairs += lmp.get_neighlist_element_neighbors(idx, k)[1]
    nlocal, nghost = int(lmp.extract_global("nlocal")), int(lmp.extract_global("nghost"))
    rows = comm.gather((nlocal, nghost, pairs), root=0)
    natoms = lmp.get_natoms()
    lmp.close()
    if rank == 0:
        times = {}
        for line in log.read_text().splitlines():
            cells = [c.strip() for c in line.split("|")]
            if len(cells) > 3 and cells[0] in SECTIONS:
                times[cells[0]] = [float(c) if c else None for c in cells[1:4]]
        rows = np.array(rows, dtype=float)
        out.write_text(json.dumps(dict(
            ranks=ranks, mode=mode, steps=steps, natoms=natoms, seconds=seconds,
            grains=rows[:, 0].tolist(), ghosts=rows[:, 1].tolist(), pairs=rows[:, 2].tolist(),
            times=times)))


def start(state_dir: Path, ranks: int, mode: str, steps: int, out: Path,
          env: dict | None = None) -> subprocess.Popen:
    """One worker run under the wheel's mpiexec, started (its record goes to ``out``);
    ``env``: variables added to the environment."""
    from granjet.runtime.lammps import mpiexec

    env = {**os.environ, **(env or {})}
    if ranks > (os.cpu_count() or 1):  # oversubscribed: let waiting ranks yield the core
        env.setdefault("MPIR_CVAR_CH4_PROGRESS_THROTTLE", "1")
    return subprocess.Popen([mpiexec(), "-n", str(ranks), sys.executable, __file__,
                             "--worker", str(state_dir), mode, str(steps), str(out)], env=env)


def finish(proc: subprocess.Popen, out: Path) -> dict:
    if proc.wait() != 0:
        raise SystemExit(f"bench_mpi: worker {' '.join(map(str, proc.args))} failed "
                         f"(exit {proc.returncode})")
    return json.loads(out.read_text())


def measure(state_dir: Path, ranks: int, mode: str, steps: int, tmp: Path,
            env: dict | None = None) -> dict:
    """One worker run under the wheel's mpiexec; its record."""
    out = tmp / f"{state_dir.name}-{ranks}-{mode}.json"
    return finish(start(state_dir, ranks, mode, steps, out, env), out)


# -- MPI's thread level: mpi4py initialises MPI with MPI_THREAD_MULTIPLE unless told ------
#: the environment variable mpi4py (4.x) reads before it initialises MPI
THREAD_VARIABLE = "MPI4PY_RC_THREAD_LEVEL"
THREAD_LEVELS = ("multiple", "funneled")


def latency_worker(out: Path) -> None:
    """Under ``mpiexec -n 2``: the median time of the messages a 2-rank step makes, a
    ghost exchange (190 grains' positions, velocities and spins each way: the default jet's
    cut) and a one-number sum over the ranks (the neighbour-list check, the samples)."""
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    other = 1 - comm.Get_rank()
    one, sum_one = np.zeros(1), np.zeros(1)
    ghosts, got = np.zeros(190 * 9), np.zeros(190 * 9)
    ops = {"ghost exchange": lambda: comm.Sendrecv(ghosts, other, recvbuf=got, source=other),
           "sum of one number": lambda: comm.Allreduce(one, sum_one)}
    times = {}
    for name, op in ops.items():
        blocks = []
        for _ in range(50):
            comm.Barrier()
            t0 = time.perf_counter()
            for _ in range(200):
                op()
            blocks.append((time.perf_counter() - t0) / 200)
        times[name] = float(np.median(blocks))
    if comm.Get_rank() == 0:
        out.write_text(json.dumps(dict(thread_level=MPI.Query_thread(), times=times)))


def threads(states: list[Path], steps: int, repeats: int, tmp: Path) -> dict:
    """MPI's thread level on 2 ranks: per state, in turn ``repeats`` times, 1 rank, then 2
    ranks at each of :data:`THREAD_LEVELS`; then the latency of a step's messages at each.
    At MPI_THREAD_MULTIPLE (mpi4py's default) MPICH takes a lock for every call and every
    turn of its wait loop, and yields the core often; at funneled a waiting rank spins."""
    from granjet.runtime.lammps import mpiexec

    report = {}
    for state in states:
        t = {"1": [], **{lvl: [] for lvl in THREAD_LEVELS}}
        for _ in range(repeats):
            t["1"].append(measure(state, 1, "granjet", steps, tmp)["seconds"])
            for lvl in THREAD_LEVELS:
                t[lvl].append(measure(state, 2, "granjet", steps, tmp,
                                      {THREAD_VARIABLE: lvl})["seconds"])
        med = {k: float(np.median(v)) for k, v in t.items()}
        print(f"{state}: 1 rank {med['1'] / steps * 1e3:.3f} ms a step; " + "; ".join(
            f"2 ranks at thread level {lvl} {med[lvl] / steps * 1e3:.3f} ms, speed-up "
            f"x{med['1'] / med[lvl]:.2f}" for lvl in THREAD_LEVELS)
            + f" (medians of {repeats} in turn: " + " / ".join(
                ", ".join(f"{x:.2f}" for x in v) for v in t.values()) + " s)", flush=True)
        report[str(state)] = t
    for lvl in THREAD_LEVELS:
        out = tmp / f"latency-{lvl}.json"
        subprocess.run([mpiexec(), "-n", "2", sys.executable, __file__, "--latency-worker",
                        str(out)], check=True, env={**os.environ, THREAD_VARIABLE: lvl})
        lat = json.loads(out.read_text())
        print(f"2 ranks, thread level {lvl} (MPI says {lat['thread_level']}): " + ", ".join(
            f"{k} {v * 1e6:.2f} us" for k, v in lat["times"].items()), flush=True)
        report[f"latency-{lvl}"] = lat
    return report


# -- the reports ------------------------------------------------------------------------
def costs(serial: dict) -> tuple[float, float]:
    """(alpha, beta): a step's seconds per grain and per pair in the serial run."""
    t = serial["times"]
    steps, grains, pairs = serial["steps"], serial["grains"][0], serial["pairs"][0]
    per_grain = sum(t[s][1] for s in ("Neigh", "Comm", "Modify", "Other") if s in t)
    return per_grain / (steps * grains), t["Pair"][1] / (steps * pairs)


def balance_row(r: dict, alpha: float, beta: float) -> dict:
    g, gh, p = (np.array(r[k]) for k in ("grains", "ghosts", "pairs"))
    work = alpha * g + beta * p
    pair = r["times"].get("Pair", [None] * 3)
    return dict(grains=g.max() / g.mean(), ghosts_mean=gh.mean(), ghosts_max=gh.max(),
                ghost_fraction=gh.sum() / g.sum(), pairs=p.max() / p.mean(),
                work=work.max() / work.mean(),
                pair_time=(pair[2] / pair[1]) if pair[1] else float("nan"))


def imbalance(states: list[Path], ranks: list[int], steps: int, tmp: Path) -> dict:
    report = {}
    for state in states:
        serial = measure(state, 1, "grid", steps, tmp)
        alpha, beta = costs(serial)
        print(f"\n{state}: {serial['natoms']} grains, {serial['pairs'][0]:.0f} pairs; "
              f"a step costs {alpha * 1e9:.0f} ns a grain + {beta * 1e9:.0f} ns a pair "
              f"(serial, alpha/beta = {alpha / beta:.2f})")
        print(f"{'ranks':>5} {'decomposition':>13} {'grains max/mean':>15} "
              f"{'ghosts mean':>11} {'ghosts max':>10} {'ghost/grain':>11} "
              f"{'pairs max/mean':>14} {'work max/mean':>13} {'pair time max/mean':>18}")
        rows = {}
        for n in ranks:
            for mode in DECOMPOSITIONS:
                b = balance_row(measure(state, n, mode, steps, tmp), alpha, beta)
                rows[f"{n}-{mode}"] = b
                print(f"{n:5d} {mode:>13} {b['grains']:15.2f} {b['ghosts_mean']:11.0f} "
                      f"{b['ghosts_max']:10.0f} {b['ghost_fraction']:11.3f} "
                      f"{b['pairs']:14.2f} {b['work']:13.2f} {b['pair_time']:18.2f}",
                      flush=True)
        ours = [(n, rows[f"{n}-granjet"]) for n in ranks if n > 2]
        if ours:
            slope = scaling.fit_imbalance([n for n, _ in ours], [b["work"] for _, b in ours])
            coeff = scaling.fit_ghosts([serial["natoms"] / n for n, _ in ours],
                                       [b["ghosts_max"] for _, b in ours])
            print(f"granjet's decomposition: work imbalance 1 + {slope:.3f} log2(N/2), "
                  f"ghosts of the busiest rank {coeff:.2f} sqrt(grains a rank) "
                  "(granjet.config.scaling)")
        report[str(state)] = dict(grains=serial["natoms"], alpha=alpha, beta=beta, rows=rows)
    print("\n" + "\n".join(f"  {k}: {v}" for k, v in DECOMPOSITIONS.items()))
    print("work = alpha grains + beta pairs a rank; pair time is LAMMPS's, valid only "
          "where the ranks had a core each")
    return report


def calibrate(states: list[Path], steps: int, repeats: int, tmp: Path) -> dict:
    """Per state the median serial and 2-rank step times (runs in turn), then the ghost
    cost gamma and latency L of granjet.config.scaling, in serial grain-steps."""
    rows = []
    for state in states:
        t = {1: [], 2: []}
        for _ in range(repeats):
            for n in (1, 2):
                t[n].append(measure(state, n, "granjet", steps, tmp))
        r2 = t[2][-1]
        t1, t2 = (float(np.median([x["seconds"] for x in t[n]])) / steps for n in (1, 2))
        grains = r2["natoms"]
        unit = t1 / grains  # a serial grain-step
        rows.append(dict(state=str(state), grains=grains, ghosts=max(r2["ghosts"]),
                         step_1=t1, step_2=t2, speedup=t1 / t2,
                         excess=t2 / unit - grains / 2))
        runs = [", ".join(f"{x['seconds']:.2f}" for x in t[n]) for n in (1, 2)]
        print(f"{state}: {grains} grains, serial {t1 * 1e3:.3f} ms a step, 2 ranks "
              f"{t2 * 1e3:.3f} ms (medians of {repeats}: {runs[0]} s / {runs[1]} s): speed-up "
              f"{t1 / t2:.2f}; {rows[-1]['excess']:.0f} grain-steps over half, "
              f"{rows[-1]['ghosts']:.0f} ghosts", flush=True)
    if len(rows) >= 2:  # excess = gamma ghosts + L, least squares
        gamma, latency = scaling.fit_costs(
            [(r["grains"], r["ghosts"], r["step_1"], r["step_2"]) for r in rows])
        print(f"ghost cost gamma = {gamma:.2f} serial grain-steps a ghost, latency L = "
              f"{latency:.0f} grain-steps a step (granjet.config.scaling)")
        return dict(rows=rows, ghost_cost=float(gamma), latency=float(latency))
    return dict(rows=rows)


def ceiling(states: list[Path], steps: int, repeats: int, tmp: Path) -> dict:
    """Per state the throughput of the machine's two cores without MPI: one serial run
    alone, then two copies of it at once (in turn, ``repeats`` times); the ceiling is
    2 t_alone / t_together (medians), what two ranks would reach with no communication,
    no ghosts and no wait. Both cores must be idle."""
    rows = []
    for state in states:
        alone, together = [], []
        for _ in range(repeats):
            alone.append(measure(state, 1, "granjet", steps, tmp)["seconds"])
            outs = [tmp / f"{state.name}-together-{k}.json" for k in (0, 1)]
            procs = [start(state, 1, "granjet", steps, out) for out in outs]
            together.append(max(finish(p, out)["seconds"] for p, out in zip(procs, outs)))
        t1, t2 = float(np.median(alone)), float(np.median(together))
        rows.append(dict(state=str(state), alone=alone, together=together,
                         ceiling=2 * t1 / t2))
        print(f"{state}: one serial run alone {t1 / steps * 1e3:.3f} ms a step, two at once "
              f"{t2 / steps * 1e3:.3f} ms (medians of {repeats}: "
              f"{', '.join(f'{x:.2f}' for x in alone)} s / "
              f"{', '.join(f'{x:.2f}' for x in together)} s): the two cores' ceiling "
              f"x{2 * t1 / t2:.2f} (two ranks cannot beat it)", flush=True)
    return dict(rows=rows)


def speedup(args) -> None:
    cfg = short(config.load(args.config), args.transient, args.average)
    tmp = Path(tempfile.mkdtemp(prefix="granjet-bench-mpi-"))

    walls: dict[int, list[float]] = {1: [], 2: []}
    chunks: dict[int, list[np.ndarray]] = {1: [], 2: []}

    def ledger(out: Path, ranks: int) -> np.ndarray:
        t0 = time.perf_counter()
        run_dir = run.run(cfg, out=out, ranks=ranks, analyze=False)
        walls[ranks].append(time.perf_counter() - t0)
        rows = np.genfromtxt(run_dir / "ledger.csv", delimiter=",", names=True)
        chunks[ranks].append(np.diff(rows["wall_seconds"], prepend=0.0))
        return rows

    def seconds(r, start=0):
        base = r["wall_seconds"][start - 1] if start else 0.0
        return float(r["wall_seconds"][-1] - base)

    ratios: dict[str, list[float]] = {"whole run": [], "second half": []}
    for rep in range(args.repeats):  # in turn, so a slow spell of the machine hits both
        rows = {n: ledger(tmp / f"ranks-{n}-{rep}", n) for n in (1, 2)}
        half = len(rows[1]) // 2
        if rep == 0:
            print(f"config: D_jet = {cfg.jet.width:g} d, {int(rows[1]['step'][-1])} steps, "
                  f"{rows[1]['atoms'][0]:.0f} -> {rows[1]['atoms'][-1]:.0f} grains")
        for label, start in (("whole run", 0), ("second half", half)):
            s1, s2 = seconds(rows[1], start), seconds(rows[2], start)
            steps = rows[1]["atom_steps"][-1] - (rows[1]["atom_steps"][start - 1] if start else 0)
            ratios[label].append(s1 / s2)
            print(f"  run {rep + 1}, {label:12s} 1 rank {s1:7.1f} s "
                  f"({steps / s1 / 1e6:5.1f} M atom-steps/s), 2 ranks {s2:7.1f} s: "
                  f"speed-up {s1 / s2:.2f}", flush=True)
    for label, r in ratios.items():
        print(f"speed-up, {label}: median {np.median(r):.2f} of {len(r)} "
              f"({', '.join(f'{x:.2f}' for x in r)})  (issue 22: >= 1.6 at D_jet = 20 d)")
    # The runs repeat bit for bit, so a chunk does the same work in every repeat: its
    # fastest repeat is the one least slowed by anything else on the machine. Their sum
    # is a second estimate, less noisy than a pair's ratio when the cores are not quiet.
    best = {n: np.min(chunks[n], axis=0) for n in (1, 2)}
    spread = {n: float(np.median(np.max(chunks[n], axis=0) / best[n])) for n in (1, 2)}
    half = len(best[1]) // 2
    print(f"speed-up from each chunk's fastest repeat: whole run "
          f"{best[1].sum() / best[2].sum():.2f}, second half "
          f"{best[1][half:].sum() / best[2][half:].sum():.2f} (a chunk's slowest repeat over "
          f"its fastest, median over chunks: 1 rank {spread[1]:.2f}, 2 ranks {spread[2]:.2f}; "
          "1.00 on quiet cores)")
    print(f"wall-clock of granjet's run (preparation, start-up and the work between chunks "
          f"too; medians): 1 rank {np.median(walls[1]):.1f} s, 2 ranks "
          f"{np.median(walls[2]):.1f} s: x{np.median(walls[1]) / np.median(walls[2]):.2f}")


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--latency-worker"]:
        latency_worker(Path(argv[1]).resolve())
        return
    if argv[:1] == ["--worker"]:
        state, mode, steps, out = argv[1:5]
        worker(Path(state).resolve(), mode, int(steps), Path(out).resolve())
        return
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("config", nargs="?", default=str(config.EXAMPLES / "d40.toml"))
    p.add_argument("--transient", type=float, default=1.0, help="time.transient (D_tar/U0)")
    p.add_argument("--average", type=float, default=0.5, help="time.average (D_tar/U0)")
    p.add_argument("--repeats", type=int, default=3,
                   help="pairs of runs (1 rank, then 2), in turn; the median ratio counts")
    p.add_argument("--imbalance", nargs="+", type=Path, metavar="RUN_DIR",
                   help="the load-balance report from these runs' last checkpoints")
    p.add_argument("--calibrate", nargs="+", type=Path, metavar="RUN_DIR",
                   help="the scaling model's constants from these runs' last checkpoints")
    p.add_argument("--threads", nargs="+", type=Path, metavar="RUN_DIR",
                   help="2 ranks at MPI thread levels multiple and funneled, against 1 rank, "
                        "from these runs' last checkpoints; and the messages' latency")
    p.add_argument("--ceiling", nargs="+", type=Path, metavar="RUN_DIR",
                   help="the two cores' throughput without MPI: these runs' last "
                        "checkpoints on one rank alone, then two copies at once")
    p.add_argument("--ranks", default="2,4,8,16", help="rank counts for --imbalance")
    p.add_argument("--steps", type=int, default=200,
                   help="steps a measurement for --imbalance / --calibrate")
    p.add_argument("--json", type=Path, help="also write the report here")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="granjet-bench-mpi-"))
    report = None
    if args.imbalance:
        report = imbalance([d.resolve() for d in args.imbalance],
                           [int(n) for n in args.ranks.split(",")], args.steps, tmp)
    elif args.calibrate:
        report = calibrate([d.resolve() for d in args.calibrate], args.steps, args.repeats,
                           tmp)
    elif args.threads:
        report = threads([d.resolve() for d in args.threads], args.steps, args.repeats, tmp)
    elif args.ceiling:
        report = ceiling([d.resolve() for d in args.ceiling], args.steps, args.repeats, tmp)
    else:
        speedup(args)
    if report is not None and args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
