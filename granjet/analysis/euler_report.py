"""The ``granjet euler`` report: the perfect-fluid solution's numbers (the exact planar
one, or the boundary-integral one, planar or axisymmetric), and a figure when asked."""

from __future__ import annotations

import math

import numpy as np

from granjet.analysis import plots
from granjet.errors import ConfigError, arg
from granjet.euler import JetImpact, axisymmetric
from granjet.rundir.provenance import versions
from granjet.version import __version__


#: ``granjet euler --geometry``: the planar jet on a plate, the round jet on a disk
GEOMETRIES = ("planar", "axisymmetric")
#: ``--solver``: the planar conformal map (exact), or the boundary-integral method
SOLVERS = ("exact", "boundary-integral")


def euler_report(target_ratio: float, plot=None, geometry: str = "planar",
                 solver: str = "exact") -> dict:
    """Solve the perfect-fluid jet impact; draw its speed and pressure fields only if
    asked (the exact planar solution).

    Parameters
    ----------
    target_ratio : float
        ``D_tar/D_jet``: in ``[0.05, 20]`` for the exact solution, ``[0.3, 5]`` for the
        boundary-integral one.
    plot : path, optional
        Write the figure (PNG) here; its directory is created if missing. None (the
        default) writes nothing. Only with ``solver = "exact"``.
    geometry : {"planar", "axisymmetric"}
        A 2D jet on a plate, or a round jet on a coaxial disk.
    solver : {"exact", "boundary-integral"}
        The conformal map (planar only) or :func:`granjet.euler.axisymmetric.solve`.

    Returns
    -------
    dict
        ``geometry``, ``solver``, ``target_ratio``; ``psi0_deg`` (Psi0 from the downward
        jet axis; also ``ejecta_angle_deg`` and, exact, ``ejecta_angle_rad``);
        ``plate_force`` (the integrated plate pressure over rho U0^2 A, A = D_jet planar,
        pi D_jet^2/4 axisymmetric) and ``plate_force_momentum`` (``1 - cos Psi0``, the
        momentum balance it must equal); ``stagnation_pressure`` (rho U0^2);
        ``plate_x``, ``plate_pressure`` (the target's pressure profile, centre to edge);
        ``free_surface_x``, ``free_surface_y`` (the outer free streamline, x >= 0);
        ``centerline_y``, ``centerline_speed``; ``figure`` (path of the PNG, or None);
        ``versions``.

    Raises
    ------
    ConfigError
        If an argument is out of range, or the exact solver is asked for the round jet.
    """
    if geometry not in GEOMETRIES:
        raise ConfigError(f"{arg('geometry')} = {geometry!r}: must be one of "
                          + ", ".join(GEOMETRIES))
    if solver not in SOLVERS:
        raise ConfigError(f"{arg('solver')} = {solver!r}: must be one of " + ", ".join(SOLVERS))
    if solver == "exact" and geometry != "planar":
        raise ConfigError(f"{arg('solver')} = 'exact' with {arg('geometry')} = {geometry!r}: "
                          "the round jet has no closed-form solution; use "
                          f"{arg('solver')} = 'boundary-integral'")
    if plot is not None and solver != "exact":
        raise ConfigError(f"{arg('plot')} {plot}: the figure is of the exact planar solution; "
                          f"leave it out with {arg('solver')} = {solver!r}")
    if solver == "exact":
        numbers = _exact(target_ratio)
    else:
        sol = axisymmetric.solve(target_ratio, geometry)
        d = sol.to_dict()
        numbers = {k: d[k] for k in ("target_ratio", "psi0_deg", "plate_force", "plate_x",
                                     "plate_pressure", "free_surface_x", "free_surface_y",
                                     "centerline_y", "centerline_speed", "iterations",
                                     "residual")}
        numbers.update(ejecta_angle_deg=sol.psi0_deg,
                       plate_force_momentum=1 - math.cos(math.radians(sol.psi0_deg)),
                       stagnation_pressure=float(sol.plate_pressure[0]))
    figure = None
    if plot is not None:
        figure = plots.save(draw(JetImpact(target_ratio)), plot,
                            provenance=f"granjet {__version__}: exact Euler jet impact")
    return {"geometry": geometry, "solver": solver, **numbers,
            "figure": None if figure is None else str(figure), "versions": versions()}


def _exact(target_ratio: float) -> dict:
    """The exact planar solution's numbers and profiles (as :func:`euler_report`)."""
    jet = JetImpact(target_ratio)
    psi0 = jet.ejecta_angle
    plate_x = np.linspace(0.0, 0.5 * jet.target_ratio, 101)
    surface = jet.free_surfaces()
    centre_y = np.linspace(0.0, 3.0, 121)
    return {
        "target_ratio": jet.target_ratio,
        "ejecta_angle_rad": psi0,
        "ejecta_angle_deg": math.degrees(psi0),
        "psi0_deg": math.degrees(psi0),
        "plate_force": jet.plate_force(),
        "plate_force_momentum": 1 - math.cos(psi0),
        "stagnation_pressure": float(jet.pressure(0.0, 0.0)),
        "plate_x": plate_x.tolist(),
        "plate_pressure": np.asarray(jet.plate_pressure(plate_x), float).tolist(),
        "free_surface_x": np.asarray(surface.outer_x, float).tolist(),
        "free_surface_y": np.asarray(surface.outer_y, float).tolist(),
        "centerline_y": centre_y.tolist(),
        "centerline_speed": np.asarray(jet.centerline(centre_y), float).tolist(),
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
