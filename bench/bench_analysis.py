"""Benchmark of the analysis: reading dumps alone vs the full coarse-graining, per format.

Writes a synthetic set of dump frames (one file per frame, the columns of the LAMMPS
deck, wall columns included; ``--atoms`` grains per frame, N changing between frames as
in a run) in each dump format (text, gzip, binary) to a temporary directory, then times

1. MDAnalysis reading the text frames alone (open each file, touch positions and
   ts.data): the baseline;
2. granjet's numpy reader alone, on each format (how much of 3 is reading);
3. the full coarse-graining, what ``granjet analyze`` does per frame
   (granjet.fields.CoarseGrain + EjectaAngle over a DumpSeries), through each path:
   MDAnalysis on text and on gzip, numpy on text, gzip and binary;

and prints atom-frames/s for each, its ratio to the baseline measured in the same run,
by the wall clock and by the process's CPU time, the peak memory of each path
(tracemalloc, in a second pass so it does not slow the timed one) beside the size of one
frame's arrays and of the run's, and each format's bytes per grain on disk (gzip: the
text at zlib's default level, as LAMMPS's dump custom/gz writes it). The sums of every
path are checked against the text path's (exactly, or to the text's 10 significant
digits for binary). Usage:

    python bench/bench_analysis.py [--atoms N] [--frames F] [--skip-mdanalysis]

Cost here: 16 min for the default 20 000 atoms x 50 frames, about 30 min for
``--atoms 100000 --frames 20``; most of it is the tracemalloc passes of the MDAnalysis
paths (tracemalloc slows its per-line Python parsing several-fold). ``--skip-mdanalysis``
leaves out its two coarse-graining paths.
"""

import argparse
import gc
import gzip
import os
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from granjet import __version__
from granjet.fields.dumps import (COLUMNS, WALL_COLUMNS, DumpSeries, dump_path, read_frame,
    write_dump)
from granjet.fields.ejecta import EjectaAngle
from granjet.fields.coarse import CoarseGrain, run_together
from granjet.rundir.provenance import versions

BOX = (-150.0, 150.0, -120.0, 300.0)
DT = 0.002


def write_frames(root: Path, atoms: int, frames: int) -> dict[str, Path]:
    """The same frames in each format, in root/<format>/; returns format -> directory."""
    rng = np.random.default_rng(0)
    dirs = {fmt: root / fmt for fmt in ("text", "gzip", "binary")}
    for d in dirs.values():
        d.mkdir()
    for k in range(frames):
        n = atoms + int(rng.integers(-50, 50))  # N changes between frames, as in a run
        radius = rng.uniform(0.4, 0.6, n)
        pos = np.column_stack([rng.uniform(BOX[0], BOX[1], n), rng.uniform(BOX[2], BOX[3], n)])
        # a few grains touch the target (y ~ 0, |x| < 50): nonzero wall columns
        touch = (np.abs(pos[:, 0]) < 50) & (np.abs(pos[:, 1]) < 0.5)
        wall_force = np.where(touch[:, None], rng.normal(0, 5, (n, 2)), 0.0)
        wall_point = np.where(touch[:, None], pos - [0, 0.5], 0.0)
        arrays = dict(ids=np.arange(1, n + 1), types=np.ones(n, int), radius=radius,
                      mass=np.pi * radius ** 2, pos=pos,
                      vel=rng.normal(0, 0.3, (n, 2)) + [0, -1], omega=rng.normal(size=n),
                      virial=rng.normal(size=(n, 3)), wall_force=wall_force,
                      wall_point=wall_point)
        text = write_dump(dump_path(dirs["text"], 1000 * k), 1000 * k, BOX, **arrays)
        # gzip: the same text at zlib's default level, as LAMMPS's dump custom/gz writes it
        dump_path(dirs["gzip"], 1000 * k, "gzip").write_bytes(
            gzip.compress(text.read_bytes(), compresslevel=6, mtime=0))
        write_dump(dump_path(dirs["binary"], 1000 * k, "binary"), 1000 * k, BOX, **arrays)
    return dirs


def read_mdanalysis(d: Path) -> int:
    """MDAnalysis alone: one DumpReader per file (each file holds one frame, which the
    reader parses when it opens), touching positions and the extra columns."""
    from granjet.fields.dumps import _planar_dump_reader

    reader_class = _planar_dump_reader()  # the stock DumpReader needs a z column
    total = 0
    for _, p in DumpSeries(d).files:
        r = reader_class(str(p), dt=DT, additional_columns=list(COLUMNS + WALL_COLUMNS))
        ts = r.ts
        total += ts.positions.shape[0]
        _ = ts.data["sxx"].sum() + ts.data["x"].sum()
        r.close()
    return total


def read_numpy(d: Path) -> int:
    """granjet's numpy reader alone (the whole Frame: sorted, checked, wall virial added)."""
    return sum(read_frame(p, DT, reader="numpy").n_atoms for _, p in DumpSeries(d).files)


def coarse_grain(d: Path, reader: str):
    """What `granjet analyze` does per frame; returns (atom-frames, CoarseGrain sums)."""
    series = DumpSeries(d, dt=DT, reader=reader)
    cg = CoarseGrain(series, BOX, bin_size=2.5, fold=True, blocks=5, min_samples=20,
                     rho_jet=0.82, target_width=100.0, wall="slip")
    ej = EjectaAngle(series, 100.0, 100.0, blocks=5)
    run_together([cg, ej])  # with the fields of the window and its blocks at the end
    return int(cg.results.sums[:, 0].sum() + cg.results.outside), cg.results.sums.sum(axis=0)


CPU = {}
"""Process CPU seconds of each timed call, by its wall seconds (on a shared machine the
wall clock also counts the time other processes had the core)."""


def timed(fn, *args):
    gc.collect()
    t, c = time.perf_counter(), time.process_time()
    out = fn(*args)
    wall = time.perf_counter() - t
    CPU[wall] = time.process_time() - c
    return out, wall


def peak_memory(fn, *args) -> int:
    """Peak bytes allocated (tracemalloc: Python objects and numpy arrays) while fn runs."""
    gc.collect()
    tracemalloc.start()
    try:
        fn(*args)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--atoms", type=int, default=20000, help="grains per frame")
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--skip-mdanalysis", action="store_true",
                    help="time MDAnalysis reading alone (the baseline) but not its full "
                         "coarse-graining paths (slow at 1e5 atoms)")
    args = ap.parse_args()
    v = versions()
    print(f"granjet {__version__} ({v['granjet_commit']}), numpy {v['numpy']}, "
          f"MDAnalysis {v['MDAnalysis']}; {args.frames} frames of ~{args.atoms} atoms")
    with tempfile.TemporaryDirectory() as tmp:
        dirs, t_write = timed(write_frames, Path(tmp), args.atoms, args.frames)
        print(f"wrote the frames in 3 formats in {t_write:.1f} s; load average "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        for fmt, reader in (("text", "mdanalysis"), ("gzip", "numpy"), ("binary", "numpy")):
            read_frame(DumpSeries(dirs[fmt]).files[0][1], DT, reader)  # imports, warm caches
        disk = {}
        for fmt, d in dirs.items():
            files = [p for _, p in DumpSeries(d).files]
            disk[fmt] = sum(p.stat().st_size for p in files)
        (n_read, t_read) = timed(read_mdanalysis, dirs["text"])
        n_atoms = n_read
        base = n_read / t_read
        rows = [("MDAnalysis reading alone, text (baseline)", t_read,
                 peak_memory(read_mdanalysis, dirs["text"]))]
        for fmt in ("text", "gzip", "binary"):
            n, t = timed(read_numpy, dirs[fmt])
            assert n == n_atoms, (fmt, n, n_atoms)
            rows.append((f"numpy reader alone, {fmt}", t, peak_memory(read_numpy, dirs[fmt])))
        paths = [("mdanalysis", "text"), ("mdanalysis", "gzip"), ("numpy", "text"),
                 ("numpy", "gzip"), ("numpy", "binary")]
        if args.skip_mdanalysis:
            paths = [p for p in paths if p[0] != "mdanalysis"]
        reference = None
        for reader, fmt in paths:
            (n, sums), t = timed(coarse_grain, dirs[fmt], reader)
            assert n == n_atoms, (reader, fmt, n, n_atoms)
            if reference is None:
                reference = sums
            if fmt != "binary":  # the same decimal text, parsed to the same doubles
                assert np.array_equal(sums, reference), (reader, fmt)
            else:
                # the text keeps 10 significant digits, binary every bit: a grain within
                # that of a bin edge changes bins, so compare the grid's totals of the
                # sums that do not depend on the bin (count ... sxy: the first 11), to
                # 1e-8 (sums of ~1e6 terms rounded at 5e-11 each)
                np.testing.assert_allclose(sums[:11].sum(axis=(1, 2)),
                                           reference[:11].sum(axis=(1, 2)), rtol=1e-8,
                                           atol=1e-8 * np.abs(reference[:11]).sum())
            mem = peak_memory(coarse_grain, dirs[fmt], reader)
            rows.append((f"coarse-graining, {reader} reading {fmt}", t, mem))
        frame_bytes = (args.atoms * (len(COLUMNS) + len(WALL_COLUMNS)) * 8)
        grid = CoarseGrain([], BOX, bin_size=2.5, fold=True).grid
        sums_bytes = 5 * 20 * grid.shape[0] * grid.shape[1] * 8
        print(f"atom-frames: {n_atoms}; one frame's 16 columns as float64: "
              f"{frame_bytes / 2**20:.1f} MiB, all {args.frames} frames "
              f"{args.frames * frame_bytes / 2**20:.0f} MiB; the coarse-graining's block "
              f"sums (5 blocks x 20 sums x {grid.shape[0]} x {grid.shape[1]} bins): "
              f"{sums_bytes / 2**20:.1f} MiB")
        print(f"{'path':<44} {'M atom-frames/s':>15} {'x baseline':>10} {'CPU M/s':>8} "
              f"{'x baseline':>10} {'peak MiB':>8}")
        cpu_base = n_atoms / CPU[t_read]
        for name, t, mem in rows:
            rate, cpu = n_atoms / t, n_atoms / CPU[t]
            print(f"{name:<44} {rate / 1e6:15.3f} {rate / base:10.2f} {cpu / 1e6:8.3f} "
                  f"{cpu / cpu_base:10.2f} {mem / 2**20:8.1f}")
        print("M atom-frames/s: by the wall clock; CPU M/s: by the process's CPU time (what "
              "one core gives it alone)")
        print("bytes per grain on disk: " + ", ".join(
            f"{fmt} {disk[fmt] / n_atoms:.1f}" for fmt in disk)
            + " (text with 10 significant digits)")


if __name__ == "__main__":
    main()
