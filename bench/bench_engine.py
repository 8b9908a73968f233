"""Engine throughput: granjet's LAMMPS path against a plain box and against LIGGGHTS.

Three measurements in one script, one after the other on one core each:

1. granjet's LAMMPS path: the config run through the driver (``granjet.run.run``, no
   analysis), throughput = the ledger's atom-steps / engine seconds;
2. the same config through the LIGGGHTS path (skipped if ``liggghts`` is not installed);
3. a plain periodic box of the same disks (diameters uniform in [1-a, 1+a] d, the
   config's area fraction of the jet's packing, random velocities of 0.3 U0) with the
   same contact law, time step and integrator (``pair_style granular``, ``fix nve/sphere
   disc``, ``fix enforce2d``), as many grains as the jet's run held on average, run for as
   many steps.

Each is run ``--repeats`` times (default 2), in turn, and the best counts. It prints each
throughput and the two ratios the issue sets targets for: LAMMPS path /
LIGGGHTS path (target >= 1) and LAMMPS path / plain box (target >= 0.8). Throughput of
the jet counts every grain in the box, the rigid feed's too (whose contacts with each
other are not computed); the line "without the rigid feed" divides by the grains below
the flux line only.

    .venv/bin/python bench/bench_engine.py [CONFIG] [--transient T] [--average A]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from common import short
from granjet import config
from granjet.workflow import run
from granjet.config.contact import GRAIN_DENSITY
from granjet.config.contact import contact


def jet(cfg: config.Config, out: Path) -> dict:
    """Run ``cfg`` without analysis; its engine seconds, atom-steps and grain counts."""
    run_dir = run.run(cfg, out=out, analyze=False)
    rows = np.genfromtxt(run_dir / "ledger.csv", delimiter=",", names=True)
    meta = json.loads((run_dir / "run.json").read_text())
    return dict(seconds=float(rows["wall_seconds"][-1]), atom_steps=float(rows["atom_steps"][-1]),
                steps=int(meta["steps"]["end"]), atoms_mean=float(rows["atoms"].mean()),
                feed_fraction=float((rows["mass_above"] / rows["mass"]).mean()))


def plain_box(cfg: config.Config, atoms: int, steps: int, seed: int = 1) -> float:
    """Seconds for ``steps`` steps of a periodic box of ``atoms`` of the jet's disks."""
    from granjet.runtime.lammps import open_lammps

    c = contact(cfg)
    a = cfg.jet.polydispersity
    phi = cfg.jet.packing_fraction or 0.80  # just jammed: a dense but flowing box
    mean_area = math.pi / 4 * (1 + a * a / 3)  # <d^2> of d uniform in [1-a, 1+a]
    side = math.sqrt(atoms * mean_area / phi)
    lmp = open_lammps(("-log", "none", "-screen", "none", "-nocite"))
    for cmd in (
        "units lj", "dimension 2", "atom_style sphere", "atom_modify map array",
        "boundary p p p", "newton off", "comm_modify vel yes",
        f"region box block 0 {side} 0 {side} -0.5 0.5 units box", "create_box 1 box",
        f"create_atoms 1 random {atoms} {seed} NULL overlap 0.5 maxtry 200",
        f"variable d atom 1.0-{a}+2.0*{a}*random(0,1,{seed + 1})",
        "set group all diameter v_d", f"set group all density/disc {GRAIN_DENSITY}",
        f"velocity all create 0.09 {seed + 2} dist gaussian",
        f"neighbor {c.skin} bin", "neigh_modify delay 0 every 1 check yes",
        f"timestep {c.dt}",
        "pair_style granular",
        f"pair_coeff * * hooke {c.kn} {c.restitution} tangential linear_history {c.kt} "
        f"{c.xgammat} {c.friction} damping coeff_restitution",
        "fix integrate all nve/sphere disc", "fix plane all enforce2d",
        # relax the random overlaps before timing: capped displacements
        "fix relax all nve/limit 0.01", "unfix integrate", "run 2000",
        "unfix relax", "fix integrate all nve/sphere disc",
        "velocity all create 0.09 3 dist gaussian", "run 100",
    ):
        lmp.command(cmd)
    t0 = time.perf_counter()
    lmp.command(f"run {steps} pre yes post no")
    seconds = time.perf_counter() - t0
    lmp.close()
    return seconds


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("config", nargs="?", default=None, help="config (default: the built-in one)")
    p.add_argument("--transient", type=float, default=3.0, help="time.transient (D_tar/U0)")
    p.add_argument("--average", type=float, default=1.0, help="time.average (D_tar/U0)")
    p.add_argument("--repeats", type=int, default=2, help="runs of each, in turn; the best counts")
    args = p.parse_args(argv)
    cfg = short(config.load(args.config), args.transient, args.average)
    tmp = Path(tempfile.mkdtemp(prefix="granjet-bench-engine-"))
    engines = ["lammps"] + (["liggghts"] if shutil.which("liggghts") else [])
    rates: dict[str, list[float]] = {k: [] for k in engines + ["box"]}
    for rep in range(args.repeats):  # in turn, so a slow spell of the machine hits all
        for name in engines:
            res = jet(cfg.replace(**{"run.engine": name}), tmp / f"{name}-{rep}")
            rates[name].append(res["atom_steps"] / res["seconds"])
            if name == "lammps":
                lam = res
        atoms = int(round(lam["atoms_mean"]))
        rates["box"].append(atoms * lam["steps"] / plain_box(cfg, atoms, lam["steps"]))
    rate = {k: max(v) for k, v in rates.items()}  # the best of the repeats
    print(f"config: D_jet = {cfg.jet.width:g} d, {lam['steps']} steps, "
          f"{lam['atoms_mean']:.0f} grains on average "
          f"({100 * lam['feed_fraction']:.0f} % of the mass in the rigid feed)")
    for name, label in (("lammps", "granjet, LAMMPS"), ("liggghts", "granjet, LIGGGHTS"),
                        ("box", "plain periodic box, LAMMPS")):
        if name in rate:
            print(f"  {label:28s} {rate[name] / 1e6:6.2f} M atom-steps/s  (best of "
                  f"{', '.join(f'{r / 1e6:.2f}' for r in rates[name])})")
    print(f"  {'LAMMPS, without the rigid feed':28s} "
          f"{rate['lammps'] * (1 - lam['feed_fraction']) / 1e6:6.2f} M atom-steps/s")
    if "liggghts" in rate:
        print(f"LAMMPS path / LIGGGHTS path = {rate['lammps'] / rate['liggghts']:.2f}  "
              "(target >= 1)")
    print(f"LAMMPS path / plain box     = {rate['lammps'] / rate['box']:.2f}  (target >= 0.8)")


if __name__ == "__main__":
    os.environ.setdefault("GRANJET_CACHE", tempfile.mkdtemp(prefix="granjet-cache-"))
    main()
