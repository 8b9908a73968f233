"""MPI speed-up: the same jet (D_jet = 40 d by default) on 2 ranks against 1.

Runs the config twice through granjet's driver, on 1 rank and on 2 (``granjet.run.run``,
no analysis), from step 0 to the same end, and prints the engine seconds of each (the
ledger's, the driver's chunks only) and their ratio, over the whole run and over its
second half, where the ejecta have formed and the load is the steady jet's. The pair is
run ``--repeats`` times in turn (default 3), and the median ratio counts: on a shared
machine one pair's ratio moves by 0.1-0.4 from run to run. The target is a speed-up of at
least 1.7. Needs two idle cores: anything else running on them is measured too.

    .venv/bin/python bench/bench_mpi.py [CONFIG] [--transient T] [--average A] [--repeats R]

The packing comes from granjet's cache (making the 40 d jet's takes minutes the first time).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from common import short
from granjet import config
from granjet.workflow import run


def ledger(cfg: config.Config, out: Path, ranks: int) -> np.ndarray:
    run_dir = run.run(cfg, out=out, ranks=ranks, analyze=False)
    return np.genfromtxt(run_dir / "ledger.csv", delimiter=",", names=True)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("config", nargs="?", default=str(config.EXAMPLES / "d40.toml"))
    p.add_argument("--transient", type=float, default=1.0, help="time.transient (D_tar/U0)")
    p.add_argument("--average", type=float, default=0.5, help="time.average (D_tar/U0)")
    p.add_argument("--repeats", type=int, default=3,
                   help="pairs of runs (1 rank, then 2), in turn; the median ratio counts")
    args = p.parse_args(argv)
    cfg = short(config.load(args.config), args.transient, args.average)
    tmp = Path(tempfile.mkdtemp(prefix="granjet-bench-mpi-"))

    def seconds(r, start=0):
        base = r["wall_seconds"][start - 1] if start else 0.0
        return float(r["wall_seconds"][-1] - base)

    ratios: dict[str, list[float]] = {"whole run": [], "second half": []}
    for rep in range(args.repeats):  # in turn, so a slow spell of the machine hits both
        rows = {n: ledger(cfg, tmp / f"ranks-{n}-{rep}", n) for n in (1, 2)}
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


if __name__ == "__main__":
    main()
