"""What a run will cost before it starts: grains in the box, steps, atom-steps, time.

The estimate is geometric. In the steady state the box holds the jet column above the
target (D_jet wide, from the target to the top of the feed, at the packing's area
fraction) and the ejecta, whose area grows with the jet width squared and with the
domain's extent beside and below the target. :data:`EJECTA_AREA` was measured on the
default geometry: the steady grain count exceeds the column's by 3.15 D_jet^2 grains at
D_jet = 20 d and 3.0 D_jet^2 at 40 d (3390 and 13320 grains in the box), i.e. 1.25 D_jet^2
per D_jet of domain side plus depth. Atom-steps are counted with the steady grain count
over the whole run (the start-up holds fewer grains), so they are an upper estimate by
about 5 % for the default.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np

from granjet.config.contact import contact
from granjet.config.derived import PHI_JAMMED, PHI_JAMMED_3D
from granjet.config.scaling import MODEL
from granjet.config.settings import Config

#: bytes per grain per dump frame of the dump columns of jet.lmp.j2, by
#: output.dump_format (measured: text 98 B on the default jet, 114 B on test_deck's tiny
#: one; gzip 40 B there, LAMMPS's custom/gz at zlib's default level; binary 16 doubles,
#: 128 B and a header)
DUMP_BYTES_PER_GRAIN = {"text": 110, "gzip": 45, "binary": 130}


#: ejecta grains per D_jet^2 per D_jet of (domain.side + domain.below), measured (above)
EJECTA_AREA = 1.25
#: atom-steps/s of one serial LAMMPS run of the default deck when another job shares this
#: 2-core machine (2026-12-15, commit bddf609: bench/bench_engine.py 18.1 and 18.5 M over
#: the default's first 4 D_tar/U0 beside the default run, which averaged 18.0 M over its
#: 15 D_tar/U0 beside the benchmark; at cf3f07c 16.3 and 18.5 M beside another run;
#: the mean of those five, 17.8 M, rounded down)
THROUGHPUT = 17e6

#: the measured throughputs kept (the newest), and the shortest run that counts: a
#: shorter one measures its start-up more than its steps
KEEP_RUNS = 20
MIN_ENGINE_SECONDS = 10.0
#: a jammed packing's cost, when it is not cached: about PACKING_SECONDS (N /
#: PACKING_GRAINS)^PACKING_POWER on one core (measured on the development machine:
#: 40-56 s for the default's 3400 disks, 6.6 min for d40's 13500). The power holds to
#: 54 000 disks: the CPU times recorded here (2026-12-18), 75, 478 and 6060 s for 3370,
#: 12 665 and 54 035 disks (d80), each within 15 % of one prefactor at power 1.6 (the FIRE
#: steps grow as N^0.78, 1.2e5 to 1.0e6), which is 1.4x the development machine's
PACKING_SECONDS, PACKING_GRAINS, PACKING_POWER = 50.0, 3400, 1.6
#: the smallest packings whose time calibrates the prediction (below, start-up dominates)
PACKING_MIN_GRAINS = 400


#: a round jet (jet.geometry = "axisymmetric"): the ejecta are a conical sheet; its grains
#: in the box are the jet's mass flux times the time the sheet takes to cross the domain
#: beside and below the disk: grains = EJECTA_CROSSING phi (pi D_jet^2 / 4) (side + below)
#: D_jet / mean sphere volume. Measured on small3d (2026-12-17): 1683 grains in the box on
#: average over its window, 1032 of them the column, so 1.86 (the planar jet's EJECTA_AREA
#: is 1.19 in the same terms)
EJECTA_CROSSING = 1.86
#: atom-steps/s of one serial LAMMPS run of a round jet, before this machine has measured
#: one (small3d, 2026-12-17, beside two long runs on this 2-core machine: see
#: docs/performance.md)
THROUGHPUT_3D = 6e6
#: the sphere packing's cost when not cached: PACKING_SECONDS_3D (N /
#: PACKING_SPHERES)^PACKING_POWER on one core (measured: 7.5 CPU s for 512 spheres at
#: W = 6 d; the power is the disks')
PACKING_SECONDS_3D, PACKING_SPHERES = 7.5, 512


def engine_key(cfg: Config) -> str:
    """The name a run's throughput is kept and predicted under: its engine, with
    ``-3d`` for a round jet (spheres cost more per atom-step than disks)."""
    return cfg.run.engine + ("-3d" if cfg.axisymmetric else "")


def cache_dir() -> Path:
    """granjet's cache on this machine: ``$GRANJET_CACHE`` or ``~/.cache/granjet``
    (packings, and the throughput the runs measured)."""
    base = os.environ.get("GRANJET_CACHE")
    return Path(base) if base else Path.home() / ".cache" / "granjet"


def _throughput_file() -> Path:
    return cache_dir() / "throughput.json"


def record_throughput(atom_steps_per_second: float, engine_seconds: float, ranks: int,
                      engine: str) -> None:
    """Keep what a finished run measured (the newest :data:`KEEP_RUNS` of each engine,
    so that a stream of planar runs does not push out the round jet's), for
    :func:`throughput`: atom-steps per CPU second of a core (so that other work sharing
    the machine does not lower it); runs shorter than :data:`MIN_ENGINE_SECONDS` are not
    kept."""
    if not (engine_seconds >= MIN_ENGINE_SECONDS and atom_steps_per_second > 0):
        return
    path = _throughput_file()
    try:
        runs = json.loads(path.read_text()) if path.exists() else []
    except (OSError, ValueError):
        runs = []  # a broken cache file is replaced, not a reason to fail a run
    runs.append({"atom_steps_per_second": float(atom_steps_per_second), "ranks": int(ranks),
                 "engine": engine, "engine_seconds": float(engine_seconds),
                 "date": time.strftime("%Y-%m-%d")})
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        counts: dict = {}
        kept = []
        for r in reversed(runs):  # newest first
            engine = r.get("engine") if isinstance(r, dict) else None
            counts[engine] = counts.get(engine, 0) + 1
            if counts[engine] <= KEEP_RUNS:
                kept.append(r)
        tmp.write_text(json.dumps(kept[::-1], indent=1))
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only home: predictions keep the default


def throughput(engine: str = "lammps") -> tuple[float, str]:
    """The atom-steps/s per rank to predict with, and where it comes from: the median of
    this machine's last serial runs of ``engine`` (kept by :func:`record_throughput`), or
    granjet's default :data:`THROUGHPUT` if none has run here yet."""
    try:
        runs = json.loads(_throughput_file().read_text())
    except (OSError, ValueError):
        runs = []
    rates = [r["atom_steps_per_second"] for r in runs if isinstance(r, dict)
             and r.get("ranks") == 1 and r.get("engine") == engine
             and isinstance(r.get("atom_steps_per_second"), (int, float))]
    if not rates:
        default = THROUGHPUT_3D if engine.endswith("-3d") else THROUGHPUT
        return default, ("granjet's default, measured on its development machine (no "
                            f"{engine} run has finished on this one yet)")
    return float(statistics.median(rates)), (
        f"measured on this machine: the median of its last {len(rates)} serial {engine} "
        f"run(s) per CPU second, i.e. on a free core ({_throughput_file()})")


def packing_seconds(cfg: Config) -> float:
    """The predicted time (one core) to make the packing of ``cfg``, if it is not cached
    (:func:`packing_estimate`)."""
    return packing_estimate(cfg)[0]


def packing_estimate(cfg: Config) -> tuple[float, str]:
    """The predicted time (one core) to make the packing of ``cfg`` and what it rests on.

    Its disks fill the jet's width times its repeat length at :data:`PHI_JAMMED` (spheres:
    the W x L x W cell at :data:`PHI_JAMMED_3D`), and the time grows as the grain count to
    :data:`PACKING_POWER`. The prefactor is this machine's where it has made packings of
    the geometry (:func:`_cached_packings`: the geometric mean over their CPU seconds),
    else the development machine's. With three or more, the source also says
    how far one seed strayed from the fit (the factor of their rms log residual): the
    approach to jamming takes a seed-dependent number of relaxations."""
    if cfg.axisymmetric:  # a W x L x W cell of spheres
        n = cfg.jet.width ** 2 * cfg.jet_repeat_length * PHI_JAMMED_3D / _mean_sphere_volume(cfg)
        prefactor = PACKING_SECONDS_3D / PACKING_SPHERES ** PACKING_POWER
    else:
        n = cfg.jet.width * cfg.jet_repeat_length * PHI_JAMMED / _mean_disk_area(cfg)
        prefactor = PACKING_SECONDS / PACKING_GRAINS ** PACKING_POWER
    made = _cached_packings(cfg.axisymmetric, cfg.jet.polydispersity)
    if not made:
        return prefactor * n ** PACKING_POWER, "the development machine's packing times"
    logs = [math.log(t) - PACKING_POWER * math.log(m) for m, t in made]
    mean = statistics.fmean(logs)
    source = (f"calibrated on this machine's {len(made)} cached packing(s) of "
              f"{PACKING_MIN_GRAINS}+ grains (their CPU time)")
    if len(made) >= 3:
        source += (f"; one seed's time strays from that by a factor "
                   f"{math.exp(statistics.pstdev(logs)):.1f}")
    return math.exp(mean) * n ** PACKING_POWER, source


def _cached_packings(spheres: bool, polydispersity: float) -> list[tuple[int, float]]:
    """(grains, CPU seconds to make) of the jammed packings in this machine's cache
    (disks, or ``spheres``) of this polydispersity and at least :data:`PACKING_MIN_GRAINS`
    grains that recorded their CPU time (``cpu_time``; older packings have only their
    wall time, which counts whatever else the cores ran: on this shared machine 2-10
    times the CPU time). A loose packing (``jet.packing_fraction`` below jamming) stops
    before the approach to jamming and says nothing about its cost."""
    found = []
    for path in sorted((cache_dir() / "packings").glob("spheres_*.npz" if spheres
                                                       else "packing_*.npz")):
        if path.name.endswith(".partial.npz"):
            continue
        try:
            with np.load(path, allow_pickle=False) as f:
                info = json.loads(str(f["meta" if "meta" in f.files else "protocol"]))
                n = int(f["diameter"].size)
                cpu = float(f["cpu_time"]) if "cpu_time" in f.files else info.get("cpu_time")
                alike = ("polydispersity" not in f.files or
                         math.isclose(float(f["polydispersity"]), polydispersity))
        except Exception:  # noqa: BLE001 - an unreadable file says nothing about the time
            continue
        loose = info.get("target_packing_fraction") is not None
        if (alike and not loose and n >= PACKING_MIN_GRAINS and cpu is not None
                and math.isfinite(cpu) and cpu > 0):
            found.append((n, float(cpu)))
    return found


def _mean_disk_area(cfg: Config) -> float:
    """pi <d^2> / 4 of diameters uniform in [1-a, 1+a] d, a = jet.polydispersity."""
    a = cfg.jet.polydispersity
    return math.pi / 4 * (1 + a * a / 3)


def _mean_sphere_volume(cfg: Config) -> float:
    """pi <d^3> / 6 of diameters uniform in [1-a, 1+a] d: <d^3> = 1 + a^2."""
    a = cfg.jet.polydispersity
    return math.pi / 6 * (1 + a * a)


def estimate(cfg: Config, throughput: float | None = None, ranks: int = 1) -> dict:
    """Grains, steps, atom-steps and the predicted engine seconds of ``cfg`` on ``ranks``
    ranks at ``throughput`` atom-steps/s a rank (by default granjet's default for its
    geometry).

    Past one rank the time is the serial time over the speed-up of granjet's
    strong-scaling model (:mod:`granjet.config.scaling`), not over ``ranks``: the entry
    ``perfect_seconds`` is what perfect scaling would give, ``suggested_ranks`` the count
    the model says to ask for instead when ``ranks`` wastes the allocation (``ranks``
    itself when it does not), with its ``suggested_seconds``.
    """
    if throughput is None:
        throughput = THROUGHPUT_3D if cfg.axisymmetric else THROUGHPUT
    d_jet = cfg.jet.width
    length = cfg.domain.upstream * d_jet + cfg.tile_length + cfg.domain.gap
    if cfg.axisymmetric:  # a cylinder of spheres, and the conical sheet
        section = math.pi * d_jet ** 2 / 4
        grains = PHI_JAMMED_3D * section / _mean_sphere_volume(cfg) * (
            length + EJECTA_CROSSING * (cfg.domain.side + cfg.domain.below) * d_jet)
    else:
        mean_area = _mean_disk_area(cfg)
        phi = cfg.jet.packing_fraction or PHI_JAMMED
        column = d_jet * length
        grains = phi * column / mean_area + EJECTA_AREA * d_jet ** 2 * (
            cfg.domain.side + cfg.domain.below)
    dt = contact(cfg).dt
    steps = math.ceil((cfg.time.transient + cfg.time.average) * cfg.time_unit / dt)
    atom_steps = grains * steps
    frames = math.floor(cfg.time.average / cfg.output.dump_interval + 1e-9) + 1
    if cfg.output.fields == "insitu":  # binned in the run: no per-grain dump frames
        frames = 0
    per_grain = DUMP_BYTES_PER_GRAIN[cfg.output.dump_format]
    serial = atom_steps / throughput
    speedup = MODEL.speedup(grains, ranks)
    best = MODEL.best_ranks(grains, ranks)
    return {"grains": round(grains), "steps": steps, "atom_steps": atom_steps,
            "dump_frames": frames, "dump_bytes": frames * grains * per_grain,
            "throughput": throughput, "ranks": ranks, "speedup": speedup,
            "efficiency": speedup / ranks, "predicted_seconds": serial / speedup,
            "perfect_seconds": serial / ranks, "suggested_ranks": best,
            "suggested_seconds": serial / MODEL.speedup(grains, best),
            "suggested_efficiency": MODEL.efficiency(grains, best)}
