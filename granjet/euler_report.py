"""The ``granjet euler`` report: the exact Euler solution's numbers, and a figure when
asked for one."""

from __future__ import annotations

import math

import numpy as np

from . import __version__, plots
from .euler import JetImpact
from .provenance import versions


def euler_report(target_ratio: float, plot=None) -> dict:
    """Solve the perfect-fluid jet impact; draw its speed and pressure fields only if
    asked.

    Parameters
    ----------
    target_ratio : float
        ``D_tar/D_jet`` in ``[0.05, 20]``.
    plot : path, optional
        Write the figure (PNG) here; its directory is created if missing. None (the
        default) writes nothing.

    Returns
    -------
    dict
        ``target_ratio``; ``ejecta_angle_rad`` and ``ejecta_angle_deg`` (Psi0 from the
        downward jet axis); ``plate_force`` (integrated plate pressure, rho U0^2 D_jet per
        unit depth) and ``plate_force_momentum`` (``1 - cos Psi0``, the momentum balance it
        must equal); ``stagnation_pressure`` (rho U0^2); ``figure`` (path of the PNG, or
        None); ``versions``.

    Raises
    ------
    ConfigError
        If ``target_ratio`` is out of range.
    """
    jet = JetImpact(target_ratio)
    psi0 = jet.ejecta_angle
    figure = None
    if plot is not None:
        figure = plots.save(draw(jet), plot,
                            provenance=f"granjet {__version__}: exact Euler jet impact")
    return {
        "target_ratio": jet.target_ratio,
        "ejecta_angle_rad": psi0,
        "ejecta_angle_deg": math.degrees(psi0),
        "plate_force": jet.plate_force(),
        "plate_force_momentum": 1 - math.cos(psi0),
        "stagnation_pressure": float(jet.pressure(0.0, 0.0)),
        "figure": None if figure is None else str(figure),
        "versions": versions(),
    }


def draw(jet: JetImpact, axes=None):
    """The Euler speed and pressure fields with the free streamlines, two panels.

    Parameters
    ----------
    jet : JetImpact
    axes : pair of matplotlib Axes, optional
        Default: a new pyplot-free figure.

    Returns
    -------
    pair of Axes
    """
    half = max(3.0, jet.target_ratio / 2 + 1.5)   # keep the plate edges in view
    x = np.linspace(-half, half, 361)
    y = np.linspace(-2.0, 4.0, 301)
    X, Y = np.meshgrid(x, y)
    speed, pressure = jet.speed_pressure(X, Y)
    curves = jet.full_free_surfaces(upstream=6.0, downstream=3 * half, n=1201)
    if axes is None:
        axes = plots.figure(1, 2, figsize=(11, 5.2), sharey=True)[1]
    fig = axes[0].figure
    panels = ((speed, "speed |u| / U0", "viridis", np.linspace(0, 1, 21)),
              (pressure, "pressure p / (rho U0^2)", "magma", np.linspace(0, 0.5, 21)))
    for ax, (field, label, cmap, levels) in zip(axes, panels):
        # "both": rounding puts a few values a hair outside [0, 1] or [0, 1/2]
        cs = ax.contourf(X, Y, field, levels=levels, cmap=cmap, extend="both")
        lines = ax.contour(X, Y, field, levels=levels[2::4], colors="k", linewidths=0.4)
        ax.clabel(lines, fmt="%g", fontsize=7)
        fig.colorbar(cs, ax=ax, label=label, shrink=0.85)
        for cx, cy in curves:
            ax.plot(cx, cy, color="tab:cyan", lw=1.2)
        ax.plot([-jet.target_ratio / 2, jet.target_ratio / 2], [0, 0], color="k", lw=3,
                solid_capstyle="butt")
        ax.set_xlim(-half, half)
        ax.set_ylim(-2, 4)
        ax.set_aspect("equal")
        ax.set_xlabel("x / D_jet")
    axes[0].set_ylabel("y / D_jet")
    fig.suptitle(f"Euler jet impact: D_tar/D_jet = {jet.target_ratio:g}, "
                 f"Psi0 = {math.degrees(jet.ejecta_angle):.4f} deg, "
                 f"F = {jet.plate_force():.6f} rho U0^2 D_jet")
    return axes
