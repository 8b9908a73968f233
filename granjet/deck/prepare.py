"""A run directory from a config: the packing's pieces, the LAMMPS set-up deck, the
resolved config and the run record (``run.json``), ready for an engine.

Every quantity a later stage needs that follows from the config is computed here, once,
and written into the record (:class:`granjet.rundir.RunRecord`); the engines and the
analysis read it from there.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from granjet import log
from granjet.config import Config
from granjet.config.contact import GRAIN_DENSITY, U0, contact, grain_mass
from granjet.config.derived import box, disk_annuli, flux_line, steps
from granjet.deck.render import lammps_deck
from granjet.errors import InputFileError, arg
from granjet.euler import JetImpact
from granjet.fields.target import strip_edges
from granjet.packing import check_not_jammed, packing_for, pieces, write_lammps_data
from granjet.packing.spheres import sphere_packing_for
from granjet.rundir import (ANALYSIS, CONFIG_FILE, RUN_FILE, SUMMARY_FILE, RunRecord,
                            read_run, read_summary, tile_file, write_run)
from granjet.rundir.lock import RunLock, check_free
from granjet.rundir.provenance import record as provenance_record

#: the LAMMPS set-up deck of a prepared run directory
SETUP_DECK = "in.jet.lmp"


def prepare(cfg: Config, run_dir: Path, overwrite: bool = False,
            lock: RunLock | None = None) -> Path:
    """Create ``run_dir`` with everything the engine needs, or refuse if it holds a run.

    Writes ``config.toml``, ``run.json``, ``tile.<k>.data`` and the rendered set-up deck.
    The directory is assembled under a temporary name and renamed at the end, so a failure
    never leaves a half-prepared run behind. ``lock``, if given, is taken in the
    temporary directory, so the run directory is locked from the moment it appears.
    """
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise InputFileError(f"{arg('out')} {run_dir}: is a file, not a directory; pick "
                             f"another {arg('out')}")
    if run_dir.exists():
        if (run_dir / CONFIG_FILE).exists() or (run_dir / RUN_FILE).exists():
            check_free(run_dir)  # never overwrite, nor advise on, a run another process drives
            if not overwrite:
                raise InputFileError(_holds_a_run(run_dir))
        elif any(run_dir.iterdir()):
            raise InputFileError(f"{arg('out')} {run_dir}: exists and is not empty (and holds "
                                 f"no granjet run); pick another {arg('out')}")
    parent = run_dir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_preparations(parent, run_dir.name)
    tmp = parent / f".{run_dir.name}.preparing.{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    done = False
    try:
        if lock is not None:
            lock.acquire(tmp)
        if cfg.axisymmetric:  # a round jet: a cylinder cut from a jammed packing of spheres
            packing = sphere_packing_for(cfg, progress=log.info)
        else:
            packing = packing_for(cfg, progress=log.info)
        stats = packing.stats()
        check_not_jammed(stats["max_overlap"], cfg.jet.packing_fraction)
        # The jet is fed in pieces of the periodic packing, in turn (deck.render.Feed)
        tiles = []
        for k, piece in enumerate(pieces(packing, cfg.tile_length)):
            write_lammps_data(piece, tmp / tile_file(k))
            if cfg.axisymmetric:
                mass = grain_mass(0.5 * piece.diameter, sphere=True)
            else:
                mass = GRAIN_DENSITY * np.pi * (0.5 * piece.diameter) ** 2
            tiles.append(dict(file=tile_file(k), n=piece.n, mass=float(mass.sum())))
        (tmp / CONFIG_FILE).write_text(cfg.to_toml())
        (tmp / SETUP_DECK).write_text(lammps_deck(cfg))
        write_run(tmp, run_record(cfg, stats, packing.packing_fraction, packing.length,
                                  tiles))
        if run_dir.exists():
            shutil.rmtree(run_dir)
        os.replace(tmp, run_dir)
        done = True
    finally:
        if lock is not None and not done:
            lock.release()
        shutil.rmtree(tmp, ignore_errors=True)
    return run_dir


def run_record(cfg: Config, packing_stats: dict, packing_fraction: float,
               repeat_length: float, tiles: list[dict]) -> RunRecord:
    """The record of a run of ``cfg`` fed with ``tiles``, pieces of a packing of
    ``packing_fraction`` whose period is ``repeat_length`` (d)."""
    law = contact(cfg)
    s = steps(cfg)
    line = flux_line(cfg)
    return RunRecord(
        engine=cfg.run.engine, status="prepared", dt=law.dt, time_unit=cfg.time_unit,
        steps=s, avg_start_step=s["avg_start"], end_step=s["end"],
        dump_every=s["dump_every"], grain_density=GRAIN_DENSITY, u0=U0,
        packing=packing_stats, packing_fraction=packing_fraction,
        jet_density=GRAIN_DENSITY * packing_fraction, jet_width=cfg.jet.width,
        target_width=cfg.target_width, target_thickness=cfg.target.thickness,
        box=list(box(cfg)), flux_line=line,
        euler_pressure_at_flux_line=_euler_centre_pressure(cfg, line),
        tiles=tiles, tile_length=repeat_length / len(tiles), repeat_length=repeat_length,
        # a round jet's disk: annuli from its axis to its edge (derived.disk_annuli)
        target_strips=(disk_annuli(cfg) if cfg.axisymmetric else
                       strip_edges(cfg.target_width, cfg.analysis.bin_size,
                                   folded=False).tolist()),
        contact=law.to_dict(), provenance=provenance_record(cfg))


def _holds_a_run(run_dir: Path) -> str:
    """What to say when ``out`` already holds a run: what state it is in, what to do."""
    try:
        status = read_run(run_dir).status
        summary = read_summary(run_dir)
    except InputFileError:
        status, summary = None, {}
    out, again = arg("out"), arg("overwrite")
    if status == "complete":
        if ANALYSIS in summary:
            return (f"{out} {run_dir}: already holds a complete, analysed run (its numbers "
                    f"are in {run_dir / SUMMARY_FILE}); analyse it again with `granjet "
                    f"analyze {run_dir}`, or simulate it again with {again}, or pick "
                    f"another {out}")
        return (f"{out} {run_dir}: already holds a complete run, not yet analysed; analyse "
                f"it with `granjet analyze {run_dir}`, or simulate it again with {again}, "
                f"or pick another {out}")
    return (f"{out} {run_dir}: already holds a run that has not finished; continue it with "
            f"`granjet run --resume {run_dir}`, or pass {again}, or pick another {out}")


def _euler_centre_pressure(cfg: Config, y: float) -> float:
    """Euler pressure on the jet's axis at height ``y`` (d), over p_max = rho U0^2/2: the
    planar solution's (for a round jet too: its own, granjet.euler.axisymmetric, is
    solved in a box only 3 D_jet high, below its flux line)."""
    jet = JetImpact(cfg.target.width_ratio)
    return float(jet.pressure(0.0, y / cfg.jet.width)) / 0.5


def _remove_stale_preparations(parent: Path, name: str) -> None:
    """Remove what a ``prepare`` killed before its final rename left behind."""
    for old in parent.glob(f".{name}.preparing.*"):
        pid = old.name.rsplit(".", 1)[-1]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(old, ignore_errors=True)
        except PermissionError:
            pass  # another user's live process
