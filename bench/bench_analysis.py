"""Benchmark of the analysis: reading dumps alone vs the full coarse-graining.

Writes a synthetic 20 000-atom, 50-frame set of dumps (one file per frame, the contract's
columns) to a temporary directory, then times

1. MDAnalysis reading alone (open each frame's file, touch positions and ts.data),
2. the full coarse-graining (granjet.fields.CoarseGrain + EjectaAngle over a DumpSeries)
   with the default MDAnalysis reader,
3. granjet's numpy reader alone, and
4. the full coarse-graining with it,

and prints atom-frames/s for each and their ratios to MDAnalysis reading alone (the
baseline, measured in the same run). Usage: python bench/bench_analysis.py
[--atoms N] [--frames F]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from granjet.dumps import COLUMNS, DumpSeries, dump_path, read_frame, write_dump
from granjet.ejecta import EjectaAngle
from granjet.fields import CoarseGrain, run_together

BOX = (-150.0, 150.0, -120.0, 300.0)


def write_frames(root: Path, atoms: int, frames: int) -> list[Path]:
    rng = np.random.default_rng(0)
    paths = []
    for k in range(frames):
        n = atoms + int(rng.integers(-50, 50))  # N changes between frames, as in a run
        radius = rng.uniform(0.4, 0.6, n)
        pos = np.column_stack([rng.uniform(BOX[0], BOX[1], n), rng.uniform(BOX[2], BOX[3], n)])
        paths.append(write_dump(
            dump_path(root, 1000 * k), 1000 * k, BOX, ids=np.arange(1, n + 1),
            types=np.ones(n, int), radius=radius, mass=np.pi * radius ** 2, pos=pos,
            vel=rng.normal(0, 0.3, (n, 2)) + [0, -1], omega=rng.normal(size=n),
            virial=rng.normal(size=(n, 3))))
    return paths


def read_mdanalysis(paths) -> int:
    """MDAnalysis alone: one DumpReader per file (each file holds one frame, which the
    reader parses when it opens), touching positions and the extra columns."""
    from granjet.dumps import _planar_dump_reader

    reader_class = _planar_dump_reader()  # the stock DumpReader needs a z column
    total = 0
    for p in paths:
        r = reader_class(str(p), dt=0.002, additional_columns=list(COLUMNS))
        ts = r.ts
        total += ts.positions.shape[0]
        _ = ts.data["sxx"].sum() + ts.data["x"].sum()
        r.close()
    return total


def read_numpy(paths) -> int:
    """granjet's numpy reader alone."""
    return sum(read_frame(p, 0.002, reader="numpy").n_atoms for p in paths)


def coarse_grain(root: Path, reader: str) -> int:
    series = DumpSeries(root, dt=0.002, reader=reader)
    cg = CoarseGrain(series, BOX, bin_size=2.5, fold=True, blocks=5, min_samples=20,
                     rho_jet=0.82, target_width=100.0)
    ej = EjectaAngle(series, 100.0, 100.0, blocks=5)
    run_together([cg, ej])
    return int(cg.results.sums[:, 0].sum() + cg.results.outside)


def timed(fn, *args):
    t = time.perf_counter()
    n = fn(*args)
    return n, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--atoms", type=int, default=20000)
    ap.add_argument("--frames", type=int, default=50)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        paths, t_write = timed(write_frames, root, args.atoms, args.frames)
        print(f"wrote {len(paths)} dumps of ~{args.atoms} atoms in {t_write:.1f} s")
        n_read, t_read = timed(read_mdanalysis, paths)
        n_rnp, t_rnp = timed(read_numpy, paths)
        n_cg, t_cg = timed(coarse_grain, root, "mdanalysis")
        n_np, t_np = timed(coarse_grain, root, "numpy")
        assert n_read == n_rnp == n_cg == n_np, (n_read, n_rnp, n_cg, n_np)
        rate = {k: n_read / t / 1e6 for k, t in
                (("read", t_read), ("rnp", t_rnp), ("cg", t_cg), ("np", t_np))}
        print(f"atom-frames: {n_read}")
        print(f"MDAnalysis reading alone         : {rate['read']:.3f} M atom-frames/s "
              f"({t_read:.2f} s)")
        print(f"coarse-graining, MDAnalysis read : {rate['cg']:.3f} M atom-frames/s "
              f"({t_cg:.2f} s); ratio to MDAnalysis reading alone "
              f"{rate['cg'] / rate['read']:.2f}")
        print(f"numpy reading alone              : {rate['rnp']:.3f} M atom-frames/s "
              f"({t_rnp:.2f} s); ratio to MDAnalysis reading {rate['rnp'] / rate['read']:.2f}")
        print(f"coarse-graining, numpy read      : {rate['np']:.3f} M atom-frames/s "
              f"({t_np:.2f} s); ratio to MDAnalysis reading alone "
              f"{rate['np'] / rate['read']:.2f}")
        kernels = max(t_np - t_rnp, 1e-9)
        print(f"kernels alone (numpy run - numpy read): {n_read / kernels / 1e6:.2f} "
              f"M atom-frames/s ({kernels:.2f} s)")

if __name__ == "__main__":
    main()
