"""In-situ coarse-graining against per-grain dumps on the same jet: engine time, analysis
time and disk bytes.

Runs one config twice, serially and one after the other: with ``output.fields = "dumps"``
(the baseline: a text dump per frame, coarse-grained after the run) and with
``"insitu"`` (the driver bins the grains at the same frames; no dumps). Both runs are the
same trajectory (serial LAMMPS is deterministic). Prints, each as a ratio to the dump
run measured in the same invocation:

* the engine time (``simulation.engine_seconds``: the LAMMPS runs, with the dump writing
  in them, plus, for in-situ, the binning after each frame's chunk),
* the analysis time (``granjet analyze`` without figures), and of it the part that
  differs: reading and coarse-graining the dumps, or loading insitu.h5 and deriving,
* the bytes on disk per frame (dumps/ over the frames; insitu.h5, which does not grow
  with the frames, over the same frames) and in all, with a projection to the paper's
  D_jet = 200 d.

    .venv/bin/python bench/bench_insitu.py [CONFIG] [--set KEY=VALUE ...] [--keep DIR]

Default: the small jet (inputs/examples/small.toml) as shipped (6 + 3 D_tar/U0, 31 frames).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from granjet.fields.ejecta import ejecta_margin
from granjet.analysis import pipeline as analysis
from granjet import config
from granjet.fields import insitu
from granjet.workflow import run
from granjet.fields.dumps import DumpSeries

# the paper's scale (README, issue 12): ~3e5 grains; a 1200 x 1400 d box in 2.5 d bins,
# folded: 240 x 560 bins
PAPER_GRAINS, PAPER_BINS = 3.0e5, 240 * 560


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.is_dir() \
        else path.stat().st_size


def _binning_seconds(run_dir: Path, info: dict, cfg) -> float:
    """What the driver's binning costs on the run's frames: insitu.frame_sums of each dump
    frame's arrays (the driver's extraction from LAMMPS is views and a sort by id); the
    frames' virials already hold the wall term, so the values differ, the work does not."""
    frames = list(DumpSeries(run_dir / "dumps", dt=info.dt,
                             first_step=info.avg_start_step, reader="numpy"))
    grid = insitu.grid(info, cfg)
    t = time.perf_counter()
    for f in frames:
        insitu.frame_sums(grid, pos=f.pos, vel=f.vel, mass=f.mass, radius=f.radius,
                          pair_virial=f.virial, types=f.types, wall_force=f.wall_force,
                          wall_point=np.zeros_like(f.pos),
                          target_width=info.target_width,
                          margin=ejecta_margin(info.jet_width))
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(config.EXAMPLES / "small.toml"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="change a setting of the config (e.g. time.average=1)")
    ap.add_argument("--keep", metavar="DIR", help="keep the two run directories in DIR")
    ap.add_argument("--repeat", type=int, default=2, metavar="N",
                    help="run each mode N times, alternating, and take the fastest engine "
                         "time of each (other work on the machine slows runs unevenly)")
    args = ap.parse_args()
    changes = dict(item.split("=", 1) for item in args.set)
    base = config.load(args.config).replace(**{k: _value(v) for k, v in changes.items()})
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="granjet-bench-"))
    root.mkdir(parents=True, exist_ok=True)
    measured, engine = {}, {"dumps": [], "insitu": []}
    try:
        for mode in ("dumps", "insitu") * args.repeat:
            cfg = base.replace(**{"output.fields": mode})
            out = run.run(cfg, out=root / mode, analyze=False, overwrite=True)
            sim = json.loads((out / "summary.json").read_text())["simulation"]
            engine[mode].append(sim["engine_seconds"])
            t = time.perf_counter()
            a = analysis.analyze(out, figures=False)
            t_all = time.perf_counter() - t
            # the part that differs: the raw sums from the dumps, or from insitu.h5
            info, cfg_run = analysis.load_run_info(out), config.load(out / "config.toml")
            t = time.perf_counter()
            if mode == "dumps":
                analysis._from_dumps(out, info, cfg_run, False, "mdanalysis")
            else:
                analysis._from_insitu(out, info, cfg_run)
            t_sums = time.perf_counter() - t
            if mode == "dumps":  # the binning alone, on the same frames: frame_sums
                t_bin = _binning_seconds(out, info, cfg_run)
            measured[mode] = dict(
                engine=min(engine[mode]), analysis=t_all, sums=t_sums,
                frames=a["frames_used"], grains=sim["grains_max"], psi0=a["psi0_deg"],
                bytes=_bytes(out / "dumps") if mode == "dumps" else _bytes(out / "insitu.h5"))
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    d, s = measured["dumps"], measured["insitu"]
    print(f"config: {args.config} {' '.join(args.set)}; {d['frames']} frames, up to "
          f"{d['grains']} grains")
    print(f"engine time   : dumps {d['engine']:.1f} s, in-situ {s['engine']:.1f} s (fastest of "
          f"{args.repeat}: {engine['dumps']}, {engine['insitu']}); ratio in-situ/dumps "
          f"{s['engine'] / d['engine']:.3f}")
    print(f"  binning     : {1e3 * t_bin / d['frames']:.1f} ms per frame (insitu.frame_sums on "
          f"the dump run's frames), {t_bin:.2f} s in all = "
          f"{t_bin / d['engine']:.4f} of the dump run's engine time")
    print(f"analysis time : dumps {d['analysis']:.2f} s, in-situ {s['analysis']:.2f} s; "
          f"ratio in-situ/dumps {s['analysis'] / d['analysis']:.3f} (granjet analyze without "
          "figures: the Euler comparison and noise floors cost both the same)")
    print(f"  of which sums: dumps {d['sums']:.3f} s (read + coarse-grain {d['frames']} "
          f"frames, MDAnalysis reader), in-situ {s['sums']:.4f} s (load insitu.h5 + derive); "
          f"ratio in-situ/dumps {s['sums'] / d['sums']:.4f}")
    per_frame = {m: v["bytes"] / v["frames"] for m, v in measured.items()}
    print(f"disk per frame: dumps {per_frame['dumps'] / 1024:.1f} KiB, in-situ "
          f"{per_frame['insitu'] / 1024:.2f} KiB (insitu.h5, {s['bytes'] / 1024:.1f} KiB in "
          f"all, whatever the frame count); ratio {per_frame['insitu'] / per_frame['dumps']:.4f}")
    print(f"Psi0          : dumps {d['psi0']:.6f} deg, in-situ {s['psi0']:.6f} deg (the same "
          "run, two paths)")
    # projection: dumps grow with grains x frames, insitu.h5 with bins x blocks only
    frames_paper = 301  # 30 D_tar/U0 at 0.1 D_tar/U0
    dump_paper = per_frame["dumps"] / d["grains"] * PAPER_GRAINS * frames_paper
    print(f"paper scale   : dumps ~{dump_paper / 2**30:.0f} GiB for {frames_paper} frames of "
          f"{PAPER_GRAINS:.0e} grains ({per_frame['dumps'] / d['grains']:.0f} B/grain/frame, "
          f"measured); in-situ sums {PAPER_BINS} bins x 20 sums x blocks x 8 B = "
          f"{PAPER_BINS * 20 * 4 * 8 / 2**20:.0f} MiB before compression, for any number of "
          "frames")


if __name__ == "__main__":
    main()
