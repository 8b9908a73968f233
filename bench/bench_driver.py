"""granjet's LAMMPS driver against plain ``lmp -in`` on the same deck and steps.

The driver runs a jet in chunks (``run N pre yes post no``), reads a ledger row after
each chunk (gathered positions for the overlap check, reduced computes) and keeps the
feed going; plain ``lmp -in`` runs the same set-up deck, the same initial tiles and the
same number of steps in one ``run``. The run is short enough that no new tile is due, so
both do exactly the same physics. Prints both wall times (best of 3, alternating) and
their ratio; the target is driver overhead under 5 %.

    .venv/bin/python bench/bench_driver.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from granjet import config, decks, run
from granjet.engines.lammps_driver import LammpsDriver


def main() -> None:
    cfg = config.load().replace(**{"time.transient": 0.2, "time.average": 0.2,
                                   "output.dump_interval": 0.05,
                                   "output.checkpoint_interval": 0.2})
    tmp = Path(tempfile.mkdtemp(prefix="granjet-bench-"))
    run_dir = run.prepare(cfg, tmp / "driver")
    meta = json.loads((run_dir / "run.json").read_text())
    steps = meta["steps"]["end"]
    feed = decks.feed(cfg)
    bottoms = [feed.first_bottom]
    while feed.fits(bottoms[-1] + cfg.tile_length):
        bottoms.append(bottoms[-1] + cfg.tile_length)
    if feed.fits(feed.top(bottoms[-1], 0, steps)):
        raise SystemExit("bench too long: the driver would add a tile that plain lmp cannot")

    # the same deck with the initial tiles and one run, for plain lmp
    plain = tmp / "plain"
    plain.mkdir()
    (plain / "dumps").mkdir()
    (plain / "tile.data").write_text((run_dir / "tile.data").read_text())
    text = (run_dir / "in.jet.lmp").read_text()
    for bottom in bottoms:
        text += decks.lammps_feed("tile.data", bottom)
    text += f"run {steps}\n"
    (plain / "in.lmp").write_text(text)
    lmp = Path(sys.prefix) / "bin" / "lmp"

    times = {"plain lmp -in": [], "granjet driver": []}
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([str(lmp), "-in", "in.lmp", "-log", "none", "-screen", "none"],
                       cwd=plain, check=True)
        times["plain lmp -in"].append(time.perf_counter() - t0)
        for name in ("ledger.csv",):
            (run_dir / name).unlink(missing_ok=True)
        t0 = time.perf_counter()
        LammpsDriver(run_dir, progress=False).run()
        times["granjet driver"].append(time.perf_counter() - t0)
    best = {k: min(v) for k, v in times.items()}
    print(f"jet D_jet = {cfg.jet.width:g} d, {steps} steps, "
          f"{json.loads((run_dir / 'run.json').read_text())['packing']['n']} grains per tile")
    for k, v in best.items():
        print(f"{k:>16}: {v:7.2f} s (best of 3: {', '.join(f'{t:.2f}' for t in times[k])})")
    ratio = best["granjet driver"] / best["plain lmp -in"]
    print(f"driver / plain = {ratio:.3f}  (overhead {100 * (ratio - 1):+.1f} %, target < 5 %)")


if __name__ == "__main__":
    os.environ.setdefault("GRANJET_CACHE", tempfile.mkdtemp(prefix="granjet-cache-"))
    main()
