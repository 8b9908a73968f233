"""The load on the target: its pressure profile, total force and the momentum balance.

The LAMMPS deck sums the target's force on the grains (its contacts, and on a stick
target what holds the stuck grains) over strips of x across the target, and averages
them over the steps of every chunk (``fix ave/chunk``; LAMMPS samples every
:func:`granjet.config.derived.sample_every` steps); the driver writes them to ``target.csv``, one
row per chunk. Averaged over the window and divided by the strips'
lengths they are the pressure the jet exerts on the target as a function of x, and their
sum is the force on the target from the grains above its bottom face (all of it but
grazing contacts on its sides). (The dumps hold the same forces per grain,
``wfx wfy``, but a snapshot rarely catches a contact: they last a collision time, and the
grains on the target are few.) The ledger holds the total force on the target averaged
over the steps (``target_force``), and the force holding the rigid feed takes
(``feed_force``).

Momentum balance of the grains below the flux line, along y, in a steady state: the jet
brings y-momentum -U0 per unit mass at the rate Mdot_in, the two ejecta streams take
away v_y = -v_exit cos(Psi0) per unit mass at Mdot_out, the target pushes the grains up
with F_target, and the feed pushes them down with F_feed (by Newton's third law, the
force ``fix setforce`` removes from the feed grains is what the flow exerts on the feed):

    F_target = Mdot_in U0 - Mdot_out v_exit cos(Psi0) + F_feed.

The closure is the relative difference of the two sides. The exact Euler solution has
Mdot_out = Mdot_in, v_exit = U0 and F_feed = 0, i.e. F = rho U0^2 D_jet (1 - cos Psi0).

Units: lengths in d, forces in grain mass x U0^2 / d (the engine's units), pressures in
rho_jet U0^2 once divided by the jet's density.
"""

from __future__ import annotations

import math

import numpy as np

from pathlib import Path

from granjet.fields.coarse import Results, block_error
from granjet.rundir import TARGET_FILE
from granjet.errors import InputFileError


def strip_edges(target_width: float, bin_size: float, folded: bool = True) -> np.ndarray:
    """Edges, in d, of the strips along the target: multiples of ``bin_size`` (the field
    grid's), from the centre (folded) or the left edge out to the target's edge; the
    outermost strip is cut at the edge."""
    half = 0.5 * target_width
    n = max(1, math.ceil(half / bin_size - 1e-9))
    right = np.minimum(bin_size * np.arange(n + 1), half)
    return right if folded else np.concatenate([-right[:0:-1], right])


def read_table(run_dir) -> dict | None:
    """``target.csv`` of a run directory as ``{"step": (rows,), "force": (rows, strips)}``:
    per chunk, the target's y force on the grains of each strip, averaged over the chunk's
    steps (engine units); None if the run has no such file (LIGGGHTS runs)."""
    path = Path(run_dir) / TARGET_FILE
    if not path.exists():
        return None
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise InputFileError(f"target table {path}: unreadable ({exc})") from None
    if data.size == 0:
        return {"step": np.zeros(0, np.int64), "force": np.zeros((0, 0))}
    if not np.isfinite(data).all():
        raise InputFileError(f"target table {path}: non-finite values (the file is corrupt)")
    return {"step": data[:, 0].astype(np.int64), "force": data[:, 1:]}


def target_profile(table: dict, edges, first_step: int, last_step: int, *, blocks: int,
                   rho_jet: float = 1.0, folded: bool = True) -> Results:
    """The target's pressure profile and force over the averaging window.

    Parameters
    ----------
    table : dict
        :func:`read_table`.
    edges : sequence of float
        The strips' edges across the whole target, in d (run.json ``target_strips``).
    first_step, last_step : int
        The window: chunks ending in ``(first_step, last_step]``.
    blocks : int
        Consecutive blocks of chunks for the error bars.
    rho_jet : float
        Pressures in rho_jet U0^2.
    folded : bool
        Average each strip with its mirror image across x = 0.

    Returns
    -------
    Results
        ``available`` (False if the window holds no chunk); ``x`` strip centres (d; |x|
        when folded), ``pressure``, ``pressure_err`` (rho_jet U0^2: force over the strip's
        length), ``force``, ``force_err`` (the sum over strips, engine units),
        ``centre_pressure``, ``centre_pressure_err``, ``block_centre_pressure``.
    """
    edges = np.asarray(edges, float)
    rows = np.nonzero((table["step"] > first_step) & (table["step"] <= last_step))[0]
    if rows.size == 0 or table["force"].shape[1] != len(edges) - 1:
        return Results(available=False)
    length = np.diff(edges)
    x = 0.5 * (edges[1:] + edges[:-1])
    force = table["force"][rows]
    if folded:
        keep = x > 0
        force = (force + force[:, ::-1])[:, keep]
        length, x = 2 * length[keep], x[keep]
        centre = 0
    else:
        centre = int(np.argmin(np.abs(x)))
    pressure_rows = force / length / rho_jet
    parts = np.array_split(np.arange(rows.size), min(blocks, rows.size))
    block_p = np.array([pressure_rows[p].mean(axis=0) for p in parts])
    block_f = [force[p].sum(axis=1).mean() for p in parts]
    pressure = pressure_rows.mean(axis=0)
    return Results(
        available=True, x=x, pressure=pressure,
        pressure_err=np.array([block_error(block_p[:, k]) for k in range(len(x))]),
        force=float(force.sum(axis=1).mean()), force_err=block_error(block_f),
        centre_pressure=float(pressure[centre]),
        centre_pressure_err=block_error(block_p[:, centre]),
        block_centre_pressure=block_p[:, centre], chunks=int(rows.size))


def window_means(ledger: dict, first_step: int, last_step: int, columns, blocks: int) -> dict:
    """Means over the averaging window of ledger columns, with block errors.

    Ledger rows are chunk means (``target_force``, ``feed_force``); the rows whose step
    lies in ``(first_step, last_step]`` are the chunks inside the window, split into
    ``blocks`` consecutive blocks like the frames.
    """
    step = np.asarray(ledger["step"])
    rows = np.nonzero((step > first_step) & (step <= last_step))[0]
    out = {}
    for name in columns:
        v = np.asarray(ledger[name], float)[rows]
        if v.size == 0 or not np.isfinite(v).all():
            out[name], out[f"{name}_err"] = math.nan, math.nan
            continue
        parts = np.array_split(v, min(blocks, v.size))
        out[name] = float(v.mean())
        out[f"{name}_err"] = block_error([p.mean() for p in parts])
    return out


def momentum_balance(*, target_force, feed_force, flux_in, flux_out, exit_speed, psi0,
                     jet_density, jet_width, u0=1.0) -> dict:
    """Both sides of the steady momentum balance (see the module docstring).

    Parameters
    ----------
    target_force, feed_force : float
        Mean y forces on the grains from the target and from the feed (engine units).
    flux_in, flux_out : float
        Mass fluxes in and out, in rho_jet U0 D_jet.
    exit_speed : float
        Speed of the ejecta, in U0.
    psi0 : float
        Ejecta angle from the downward axis, radians.
    jet_density, jet_width : float
        rho_jet (mass per d^2) and D_jet (d).

    Returns
    -------
    dict
        ``target_force`` and ``momentum_flux`` (in minus out, plus the feed's push), both
        in rho_jet U0^2 D_jet; ``momentum_closure`` = target_force / momentum_flux - 1;
        ``feed_load_fraction`` = feed_force / target_force; ``momentum_in``,
        ``momentum_out`` (rho_jet U0^2 D_jet).
    """
    unit = jet_density * u0 * u0 * jet_width
    f_target = target_force / unit
    f_feed = feed_force / unit
    m_in = flux_in * u0  # Mdot_in U0 over rho_jet U0^2 D_jet
    m_out = flux_out * exit_speed * math.cos(psi0)
    flux = m_in - m_out + f_feed
    return dict(target_force=f_target, feed_force=f_feed, momentum_in=m_in,
                momentum_out=m_out, momentum_flux=flux,
                momentum_closure=f_target / flux - 1.0 if flux else math.nan,
                feed_load_fraction=f_feed / f_target if f_target else math.nan)


def balance_with_errors(means: dict, sim: dict, *, exit_speed, exit_speed_err, psi0,
                        jet_density, jet_width) -> dict:
    """:func:`momentum_balance` from a window's ledger means (:func:`window_means` of
    ``target_force`` and ``feed_force``, with their errors) and the run's fluxes
    (``sim``: ``flux_in``, ``flux_out``), with the errors of the forces, of the feed's
    load fraction (from the feed force's: the target force is far better known) and of
    the closure (from the target force's and the exit speed's); {} without the fluxes or
    a finite target force."""
    if "flux_in" not in sim or not math.isfinite(means["target_force"]):
        return {}
    out = momentum_balance(
        target_force=means["target_force"], feed_force=means["feed_force"],
        flux_in=sim["flux_in"], flux_out=sim["flux_out"], exit_speed=exit_speed, psi0=psi0,
        jet_density=jet_density, jet_width=jet_width)
    unit = jet_density * jet_width
    out["target_force_err"] = means["target_force_err"] / unit
    out["feed_force_err"] = means["feed_force_err"] / unit
    f_t = out["target_force"]
    out["feed_load_fraction_err"] = out["feed_force_err"] / f_t if f_t else math.nan
    out["momentum_closure_err"] = (1 + out["momentum_closure"]) * math.hypot(
        out["target_force_err"] / f_t if f_t else math.nan,
        exit_speed_err * out["momentum_out"] / exit_speed / out["momentum_flux"])
    return out
