"""Where the energy goes: a run continued from its last checkpoint for a span of time, its
contacts' dissipation summed every few steps.

The dump frames of a run are 0.1 D_tar/U0 apart and hold few contacts each (the grains
below the feed touch briefly: 30-70 pairs at an instant in the small jet), so the
channels of :mod:`granjet.fields.dissipation` averaged over them are noisy. This probe
reads the run's last restart into LAMMPS with the run's own deck, renews the driver's
groups before every chunk as the driver does, and after every ``every`` steps takes the
contacts (``compute pair/local``, ``property/local``) and the grains (velocities, spins,
the target's contacts) straight from the engine, summing each channel inside the control
box. Nothing is written to the run but ``energy_probe.json`` (the mean power of each
channel, engine units, with its error); the analysis divides them by the box's energy
inflow (:func:`granjet.analysis.pipeline.energy_numbers`). The feed is not topped up: the
jet's tail falls at U0, so a probe may last at most half the time the tail
takes from the flux line to the control box's top (:func:`max_span`; 1 D_tar/U0 at D_tar =
D_jet). ``granjet run`` probes every LAMMPS run on a slip target for :data:`RUN_SPAN`
D_tar/U0 (or that most), a sample every collision time; ``granjet energy`` as long as
asked.

Span before density: the power of the contacts is heavy-tailed and varies on the flow's
time scale, so a short dense probe misreads it beyond its own errors. On the full-scale
10 and 14 d jets (three seeds each, 2026-12-18), 2 chunks with a sample every 5 steps
(0.1 D_tar/U0: this module's run probe until then) read the contacts 0.39-0.64 of the
energy inflow, errors 0.02-0.04, against the box's 0.44-0.47: closures of -0.17 to +0.07,
rms pull 2.4; 8 chunks every step (0.4 D_tar/U0) still 1.7; 2 D_tar/U0 a sample every
25 steps 0.449-0.493 (closures -0.055 +- 0.030, +0.013 +- 0.028) in less wall time
(docs/results.md).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from granjet import log
from granjet.config import load as load_config
from granjet.config.contact import contact
from granjet.deck.render import RENEW_GROUPS, lammps_deck
from granjet.engines.checkpoint import load_state
from granjet.errors import ConfigError, arg
from granjet.fields.budget import control_box
from granjet.fields.coarse import correlated_error
from granjet.fields.dissipation import CHANNELS, contact_powers
from granjet.fields.dumps import Frame
from granjet.files import write_json_atomic
from granjet.rundir import CHECKPOINTS_DIR, CONFIG_FILE, ENERGY_PROBE_FILE, read_run
from granjet.rundir.provenance import record
from granjet.runtime.lammps import open_lammps

#: what it sums per sample: the channels and the tangential work
SUMS = CHANNELS + ("work_tangential",)
#: the span of the probe ``granjet run`` makes, D_tar/U0 (or :func:`max_span`, if less)
RUN_SPAN = 1.0


def max_span(info) -> float:
    """The longest probe, D_tar/U0: half the time the jet's tail (not topped up) takes
    from the flux line to the control box's top, so the box's flow stays fed."""
    _, _, top = control_box(info.target_width, info.jet_width, info.box)
    return 0.5 * (info.flux_line - top) / info.target_width


#: at most this many progress lines a probe (minutes at 80 d, seconds at 10 d)
PROGRESS_LINES = 5


def chunk_span(info) -> float:
    """One chunk of the driver (``log_every`` steps), in D_tar/U0."""
    return int(info.steps["log_every"]) * info.dt / info.time_unit


def chunks_for(info, span: float) -> int:
    """The most whole chunks that last no longer than ``span`` D_tar/U0 (at least one)."""
    return max(1, math.floor(span / chunk_span(info) + 1e-9))


def probe_every(info, cfg) -> int:
    """Steps between samples: one a collision time (``grains.steps_per_collision``),
    within a chunk."""
    return max(1, min(int(info.steps["log_every"]), round(cfg.grains.steps_per_collision)))


#: the contacts' computes (the production decks do not define them: an occasional
#: neighbour list requested from the start changes a run's round-off)
COMPUTES = ("compute cforce all pair/local force p1 p2 cutoff radius",
            "compute cpair all property/local patom1 patom2 cutoff radius")


def engine_frame(lmp, step: int, wall: bool = True) -> Frame:
    """The grains of the LAMMPS instance ``lmp`` now, as a frame (ordered by id), with the
    target's contacts (``fix target``'s per-grain force and point) when ``wall``."""
    n = lmp.get_natoms()
    a = {k: np.array(lmp.numpy.extract_atom(k))[:n] for k in
         ("id", "type", "radius", "rmass", "x", "v", "omega")}
    order = np.argsort(a["id"])
    a = {k: v[order] for k, v in a.items()}
    target = np.array(lmp.numpy.extract_fix("target", 1, 2))[:n][order] if wall else None
    return Frame(step=step, time=0.0, box=(0.0, 0.0, 0.0, 0.0),
                 ids=a["id"].astype(np.int64), types=a["type"].astype(np.int64),
                 radius=a["radius"], mass=a["rmass"], pos=a["x"][:, :2], vel=a["v"][:, :2],
                 omega=a["omega"][:, 2], virial=np.zeros((n, 3)),
                 wall_force=target[:, 1:3] if wall else None, has_wall=wall,
                 wall_point=target[:, 4:6] if wall else None)


def engine_contacts(lmp, step: int) -> dict:
    """The grain contacts of ``lmp`` now (the computes of :data:`COMPUTES`), as
    :func:`granjet.fields.dissipation.contact_powers` takes them."""
    from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY

    f = lmp.numpy.extract_compute("cforce", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
    ij = lmp.numpy.extract_compute("cpair", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
    if f is None or np.size(f) == 0:
        return {"step": step, "i": np.zeros(0, np.int64), "j": np.zeros(0, np.int64),
                "fn": np.zeros(0), "ft": np.zeros((0, 2))}
    f, ij = np.atleast_2d(f), np.atleast_2d(ij).astype(np.int64)
    return {"step": step, "i": ij[:, 0], "j": ij[:, 1], "fn": f[:, 0].copy(),
            "ft": f[:, 1:3].copy()}


def probe(run_dir, span: float | None = None, chunks: int | None = None,
          every: int | None = None, progress=log.info) -> dict:
    """Continue the run in ``run_dir`` from its last checkpoint for ``span`` D_tar/U0
    (whole chunks; or ``chunks`` chunks; default :data:`RUN_SPAN`, or :func:`max_span` if
    less), summing its contacts' dissipation in the control box every ``every`` steps
    (default :func:`probe_every`); the mean power of each channel (grain mass x U0^3 /
    d) and its error are written to ``energy_probe.json`` and returned.

    Raises
    ------
    ConfigError
        For ``span``, ``chunks`` or ``every`` out of range (a probe longer than
        :func:`max_span` would see the jet's tail), or a stick target (its stuck grains
        are updated by the driver between segments, which the probe does not do).
    """
    run_dir = Path(run_dir)
    info = read_run(run_dir)
    cfg = load_config(run_dir / CONFIG_FILE)
    log_every = int(info.steps["log_every"])
    longest, chunk = max_span(info), chunk_span(info)
    if longest < chunk:
        raise ConfigError(f"the energy probe needs the jet's tail to stay above the control "
                          f"box for one chunk ({chunk:.3g} D_tar/U0), but the flux line "
                          f"is only {2 * longest * info.target_width:.3g} d above the box's top "
                          "(domain.upstream)")
    if chunks is None:
        if span is not None and not 0 < span <= longest:
            raise ConfigError(f"{arg('span')} = {span:g}: must be in (0, {longest:.3g}] "
                              "D_tar/U0 (half the time the jet's tail, not topped up, takes "
                              "from the flux line to the control box)")
        chunks = chunks_for(info, min(RUN_SPAN, longest) if span is None else span)
    if not 1 <= int(chunks) <= chunks_for(info, longest):
        raise ConfigError(f"{arg('chunks')} = {chunks}: must be in [1, "
                          f"{chunks_for(info, longest)}] (a chunk is {chunk:.3g} "
                          f"D_tar/U0, and a probe lasts {longest:.3g} at most: half the time "
                          "the jet's tail, not topped up, takes from the flux line to the "
                          "control box)")
    every = probe_every(info, cfg) if every is None else every
    if not 1 <= int(every) <= log_every:
        raise ConfigError(f"{arg('every')} = {every}: must be in [1, {log_every}] (a chunk "
                          f"is {log_every} steps)")
    if cfg.jet.geometry != "planar":
        raise ConfigError(f"jet.geometry = {cfg.jet.geometry!r}: the energy probe runs planar "
                          "jets only (its contact powers are those of disks)")
    if cfg.target.kind != "slip":
        raise ConfigError(f"target.kind = {cfg.target.kind!r}: the energy probe runs slip "
                          "targets only (a stick target's grains are frozen by the driver "
                          "between segments)")
    state = load_state(run_dir, "lammps")
    restart = (run_dir / CHECKPOINTS_DIR / str(state["restart"])).resolve()
    law = contact(cfg)
    half, depth, top = control_box(info.target_width, info.jet_width, info.box)
    deck = lammps_deck(cfg, restart=str(restart), restart_step=int(state["step"]))
    samples = {k: [] for k in SUMS}
    report_every = max(1, math.ceil(int(chunks) / PROGRESS_LINES))
    t0 = time.perf_counter()
    cwd = os.getcwd()
    lmp = open_lammps(("-log", "none", "-screen", "none", "-nocite"))
    try:
        with tempfile.TemporaryDirectory() as tmp:  # the deck's relative paths land here
            os.chdir(tmp)
            os.mkdir("dumps")
            lmp.commands_string(deck)
            lmp.command("undump frames")
            for command in COMPUTES:
                lmp.command(command)
            for chunk in range(int(chunks)):
                for cmd in RENEW_GROUPS:
                    lmp.command(cmd)
                lmp.command("run 0 post no")
                for _ in range(log_every // int(every)):
                    lmp.command(f"run {int(every)} pre no post no")
                    step = int(lmp.get_thermo("step"))
                    p = contact_powers(engine_frame(lmp, step), engine_contacts(lmp, step), law)
                    x, y = p["point"][:, 0], p["point"][:, 1]
                    inside = (np.abs(x) <= half) & (y >= -depth) & (y <= top)
                    for k in SUMS:
                        samples[k].append(float(p[k][inside].sum()))
                if log_every % int(every):  # the chunk's last steps, as the driver runs them
                    lmp.command(f"run {log_every % int(every)} pre no post no")
                if (chunk + 1) % report_every == 0 or chunk + 1 == int(chunks):
                    spent = time.perf_counter() - t0
                    progress(f"energy probe: chunk {chunk + 1} of {chunks} "
                             f"({len(samples['normal'])} samples, {spent / 60:.1f} min, "
                             f"{spent * (int(chunks) / (chunk + 1) - 1) / 60:.1f} min left)")
    finally:
        os.chdir(cwd)
        lmp.close()
    powers: dict = {}
    for k in SUMS:
        series = np.asarray(samples[k])
        powers[k] = float(series.mean())
        powers[f"{k}_err"] = float(correlated_error(series)["err"])
    total = sum(np.asarray(samples[k]) for k in CHANNELS)
    powers["contacts"] = float(total.mean())
    powers["contacts_err"] = float(correlated_error(total)["err"])
    prov = record(cfg)
    steps = int(chunks) * log_every
    result = {"from_step": int(state["step"]), "chunks": int(chunks), "every": int(every),
              "samples": len(samples["normal"]), "steps": steps,
              "span": steps * info.dt / info.time_unit,
              "box": dict(half_width=half, depth=depth, top=top, units="d"),
              "wall_seconds": time.perf_counter() - t0, "power": powers,
              "about": "mean dissipated power inside the control box by channel, grain "
                       "mass x U0^3 / d, over the probe's steps after the last checkpoint "
                       "(span in D_tar/U0); "
                       "errors: integrated autocorrelation of the per-sample series",
              "config_toml": prov["config_toml"], "seed": prov["seed"],
              "versions": prov["versions"]}
    write_json_atomic(run_dir / ENERGY_PROBE_FILE, result)
    return result
