"""summary.json's ``simulation`` section: the headline numbers of a run's ledger."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granjet.config.contact import U0
from granjet.rundir.layout import read_ledger, read_run
from granjet.rundir.record import RunRecord


def simulation_summary(run_dir: Path) -> dict:
    """Headline numbers of the simulation, from the ledger and run.json.

    Mass flux in is the mass that crossed the flux line (inserted mass minus the mass
    still above the line), flux out the mass that left the box (inserted minus present);
    each is the slope of a straight-line fit over the averaging window, in units of
    rho_jet U0 A, A the jet's cross-section (:func:`jet_section`; so 1 means the jet's
    nominal flux).
    """
    run_dir = Path(run_dir)
    meta = read_run(run_dir)
    led = read_ledger(run_dir)
    window = led["step"] >= meta.avg_start_step
    t = led["step"] * meta.dt
    m_in = led["inserted_mass"] - led["mass_above"]
    m_out = led["inserted_mass"] - led["mass"]
    nominal = meta.jet_density * U0 * jet_section(meta)
    flux = {}
    if window.sum() >= 3:
        flux_in = np.polyfit(t[window], m_in[window], 1)[0]
        flux_out = np.polyfit(t[window], m_out[window], 1)[0]
        flux = dict(flux_in=flux_in / nominal, flux_out=flux_out / nominal,
                    flux_balance=flux_out / flux_in)
    wall = float(led["wall_seconds"][-1])
    steady = window if window.any() else slice(None)
    return dict(
        steps=int(led["step"][-1]), simulated_time=float(led["time"][-1]),
        grains_max=int(led["atoms"].max()), grains_steady_mean=float(led["atoms"][steady].mean()),
        grains_inserted=_grains_inserted(meta, led["inserted_mass"][-1]),
        # LIGGGHTS fills pair overlaps from the dumps, so rows without a frame are NaN
        max_pair_overlap=float(np.nanmax(led["pair_overlap"])),
        max_wall_overlap=float(led["wall_overlap"].max()),
        max_pair_overlap_steady=float(np.nanmax(led["pair_overlap"][steady])),
        max_wall_overlap_steady=float(led["wall_overlap"][steady].max()),
        max_overlap_bound=meta.provenance["config"]["grains"]["max_overlap"],
        grains_inside_target_max=int(led["in_target"].max()),
        engine_seconds=wall, atom_steps=float(led["atom_steps"][-1]),
        atom_steps_per_second=float(led["atom_steps"][-1]) / wall if wall > 0 else float("nan"),
        packing=meta.packing, **flux,
    )


def jet_section(meta: RunRecord) -> float:
    """The jet's cross-section A, in d (planar: its width D_jet, per unit depth) or d^2 (a
    round jet, jet.geometry = "axisymmetric": pi D_jet^2 / 4): forces are reported over
    rho_jet U0^2 A, fluxes over rho_jet U0 A."""
    if meta.provenance["config"]["jet"].get("geometry") == "axisymmetric":
        return math.pi * meta.jet_width ** 2 / 4.0
    return meta.jet_width


def _grains_inserted(meta: RunRecord, inserted_mass: float) -> int:
    """Grains the feed inserted, from the mass it inserted (pieces are fed in turn)."""
    tiles = meta.tiles
    cycle_mass = sum(t["mass"] for t in tiles)
    cycles, rest = divmod(float(inserted_mass), cycle_mass)
    n = int(cycles) * sum(t["n"] for t in tiles)
    for t in tiles:
        if rest < 0.5 * t["mass"]:
            break
        n += t["n"]
        rest -= t["mass"]
    return n
