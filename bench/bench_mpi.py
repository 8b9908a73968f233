"""MPI: speed-up of 2 ranks against 1, the ranks' load balance, the scaling model's calibration.

Three reports (each needs the packing in granjet's cache, and real LAMMPS runs):

``bench_mpi.py [CONFIG] [--transient T] [--average A] [--repeats R]`` (the speed-up):
runs the config (D_jet = 40 d by default) twice through granjet's driver, on 1 rank and
on 2 (``granjet.workflow.run.run``, no analysis), from step 0 to the same end, and prints
the engine seconds of each (the ledger's, the driver's chunks only) and their ratio, over
the whole run and over its second half, where the ejecta have formed and the load is the
steady jet's. The pair is run ``--repeats`` times in turn (default 3), and the median
ratio counts: on a shared machine one pair's ratio moves by 0.1-0.4 from run to run. The
target is a speed-up of at least 1.7. Needs two idle cores.

``bench_mpi.py --imbalance RUN_DIR [RUN_DIR ...] [--ranks 2,4,8,16] [--steps S]`` (the
load balance): from the last checkpoint of each run directory (a developed jet: a
finished or stopped ``granjet run``), S steps on N ranks for each decomposition, and per
rank: grains, ghost grains, contact pairs in the neighbour list (newton off: a pair
across a cut is in both ranks' lists) and LAMMPS's pair time. The ranks' work is
alpha grains + beta pairs, alpha and beta from the same state's serial run (LAMMPS's
timer: Modify + Neigh + Other a grain, Pair a pair). Ranks beyond the cores
oversubscribe them: grains, ghosts, pairs and work stay valid, times do not.

``bench_mpi.py --calibrate RUN_DIR [RUN_DIR ...] [--steps S] [--repeats R]`` (the model's
two machine constants, :mod:`granjet.config.scaling`): the same states on 1 rank and on
2 in turn, the median step times, and from them a ghost grain's and a step's latency
cost, in serial grain-steps. Needs two idle cores.

    .venv/bin/python bench/bench_mpi.py [CONFIG] [--transient T] [--average A] [--repeats R]
    .venv/bin/python bench/bench_mpi.py --imbalance runs/default runs/d40
    .venv/bin/python bench/bench_mpi.py --calibrate runs/default runs/d40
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


def measure(state_dir: Path, ranks: int, mode: str, steps: int, tmp: Path) -> dict:
    """One worker run under the wheel's mpiexec; its record."""
    from granjet.runtime.lammps import mpiexec

    out = tmp / f"{state_dir.name}-{ranks}-{mode}.json"
    env = dict(os.environ)
    if ranks > (os.cpu_count() or 1):  # oversubscribed: let waiting ranks yield the core
        env.setdefault("MPIR_CVAR_CH4_PROGRESS_THROTTLE", "1")
    subprocess.run([mpiexec(), "-n", str(ranks), sys.executable, __file__, "--worker",
                    str(state_dir), mode, str(steps), str(out)], check=True, env=env)
    return json.loads(out.read_text())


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


def speedup(args) -> None:
    cfg = short(config.load(args.config), args.transient, args.average)
    tmp = Path(tempfile.mkdtemp(prefix="granjet-bench-mpi-"))

    def ledger(out: Path, ranks: int) -> np.ndarray:
        run_dir = run.run(cfg, out=out, ranks=ranks, analyze=False)
        return np.genfromtxt(run_dir / "ledger.csv", delimiter=",", names=True)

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
              f"({', '.join(f'{x:.2f}' for x in r)})  (target >= 1.7)")


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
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
    else:
        speedup(args)
    if report is not None and args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
