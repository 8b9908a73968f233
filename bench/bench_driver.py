"""granjet's LAMMPS driver against plain ``lmp -in`` on the same run.

The driver runs a jet in chunks (``run N pre yes post no``) from Python, reads a ledger
row after each chunk (gathered positions for the overlap check, reduced computes), keeps
the feed going and renews the rigid part of the feed. ``granjet deck`` writes the same
run as one LAMMPS input that does all of that in LAMMPS's own loop commands, for a plain
``lmp -in`` (its dumps are the driver's byte for byte: tests/test_deck.py). Both run the
same short config here; the script prints both wall times (best of 3, alternating) and
their ratio; the target is driver overhead under 5 %.

    .venv/bin/python bench/bench_driver.py
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from granjet import config
from granjet.deck import standalone as deck
from granjet.engines.lammps_driver import LammpsDriver
from granjet.deck.prepare import prepare


def main() -> None:
    cfg = config.load().replace(**{"time.transient": 0.4, "time.average": 0.2,
                                   "output.dump_interval": 0.1,
                                   "output.checkpoint_interval": 0.6, "analysis.blocks": 2})
    tmp = Path(tempfile.mkdtemp(prefix="granjet-bench-"))
    run_dir = prepare(cfg, tmp / "driver")
    plain = deck.write_deck(cfg, out=tmp / "plain")
    lmp = Path(sys.prefix) / "bin" / "lmp"

    times = {"plain lmp -in": [], "granjet driver": []}
    for _ in range(3):
        for d in ("dumps", "checkpoints"):
            shutil.rmtree(plain / d, ignore_errors=True)
        (plain / deck.LEDGER).unlink(missing_ok=True)
        t0 = time.perf_counter()
        subprocess.run([str(lmp), "-in", deck.DECK, "-log", "none", "-screen", "none"],
                       cwd=plain, check=True)
        times["plain lmp -in"].append(time.perf_counter() - t0)
        for d in ("dumps", "checkpoints"):
            shutil.rmtree(run_dir / d, ignore_errors=True)
        t0 = time.perf_counter()
        LammpsDriver(run_dir, progress=False).run()
        times["granjet driver"].append(time.perf_counter() - t0)
    best = {k: min(v) for k, v in times.items()}
    steps = cfg.time.transient + cfg.time.average
    print(f"jet D_jet = {cfg.jet.width:g} d, {steps:g} D_tar/U0")
    for k, v in best.items():
        print(f"{k:>16}: {v:7.2f} s (best of 3: {', '.join(f'{t:.2f}' for t in times[k])})")
    ratio = best["granjet driver"] / best["plain lmp -in"]
    print(f"driver / plain = {ratio:.3f}  (overhead {100 * (ratio - 1):+.1f} %, target < 5 %)")


if __name__ == "__main__":
    os.environ.setdefault("GRANJET_CACHE", tempfile.mkdtemp(prefix="granjet-cache-"))
    main()
