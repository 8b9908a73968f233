"""Figures of a run (matplotlib, Agg, PNG), after the paper's figures 1-4.

Every function takes arrays (no file reading), writes one PNG atomically (temporary
file in the same directory, then rename) with a small provenance line at the bottom,
and returns its path. Lengths on the axes are in D_jet.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from .files import atomic_file  # noqa: E402

SPEED_LEVELS = (0.3, 0.6, 0.9)
PRESSURE_LEVELS = (0.2, 0.5, 0.8)


def provenance_line(name: str, seed, versions: dict) -> str:
    """``name | seed S | granjet V (commit)``, for the foot of every figure."""
    commit = str(versions.get("granjet_commit", "unknown"))
    commit = commit[:10] + ("+dirty" if commit.endswith("+dirty") else "")
    return f"{name} | seed {seed} | granjet {versions.get('granjet', '?')} ({commit})"


def _save(fig, path, provenance: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.text(0.005, 0.005, provenance, fontsize=6, color="0.4", ha="left", va="bottom")
    try:
        with atomic_file(path) as tmp:
            fig.savefig(tmp, format="png", dpi=130)
    finally:
        plt.close(fig)
    return path


def _target(ax, target_ratio, thickness_ratio, half=False):
    x0 = 0.0 if half else -0.5 * target_ratio
    width = 0.5 * target_ratio if half else target_ratio
    ax.add_patch(Rectangle((x0, -thickness_ratio), width, thickness_ratio, color="0.3",
                           zorder=5))


def snapshot(pos, vel, radius, types, path, *, jet_width, target_ratio, thickness_ratio,
             title, provenance) -> Path:
    """Grains coloured by speed; stuck grains (type 2) blue (paper Fig. 1b/c).

    Parameters
    ----------
    pos, vel : ndarray, shape (N, 2)
        Positions (d) and velocities (U0).
    radius : ndarray, shape (N,)
        In d.
    types : ndarray, shape (N,)
    jet_width : float
        D_jet in d (axes are in D_jet).
    target_ratio, thickness_ratio : float
        Target width and thickness over D_jet.
    """
    xy = pos / jet_width
    speed = np.hypot(vel[:, 0], vel[:, 1])
    stuck = np.asarray(types) == 2
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    d = 2 * radius / jet_width
    mobile = EllipseCollection(d[~stuck], d[~stuck], 0, units="xy", offsets=xy[~stuck],
                               offset_transform=ax.transData, cmap="inferno",
                               array=speed[~stuck], clim=(0, 1.05))
    ax.add_collection(mobile)
    if stuck.any():
        ax.add_collection(EllipseCollection(d[stuck], d[stuck], 0, units="xy",
                                            offsets=xy[stuck], offset_transform=ax.transData,
                                            facecolors="tab:blue"))
    _target(ax, target_ratio, thickness_ratio)
    ax.set_xlim(xy[:, 0].min() - 0.05, xy[:, 0].max() + 0.05)
    ax.set_ylim(min(xy[:, 1].min(), -thickness_ratio) - 0.05, xy[:, 1].max() + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x / D_jet")
    ax.set_ylabel("y / D_jet")
    ax.set_title(title)
    fig.colorbar(mobile, ax=ax, label="|u| / U0", shrink=0.8)
    return _save(fig, path, provenance)


def field_map(x, y, field, path, *, label, title, provenance, target_ratio,
              thickness_ratio, half=True, log=False, cmap="viridis", vmin=None,
              vmax=None, symmetric=False, absolute=False, floor=None) -> Path:
    """A field on the bin grid as an image (paper Figs. 2a and 3).

    Parameters
    ----------
    x, y : ndarray, shape (nx,), (ny,)
        Bin centres in D_jet.
    field : ndarray, shape (ny, nx)
        NaN bins are left blank.
    log : bool
        Logarithmic colour scale (non-positive values blank).
    symmetric : bool
        Colour scale symmetric about zero (for signed fields).
    absolute : bool
        Show the absolute value.
    floor : float, optional
        A noise floor: its level is drawn as a dotted contour (bins inside it hold no
        signal above the noise).
    """
    from matplotlib.colors import LogNorm

    f = np.array(field, float)
    if absolute:
        f = np.abs(f)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    finite = f[np.isfinite(f)]
    norm = None
    if log:
        f[f <= 0] = np.nan
        pos = f[np.isfinite(f)]
        if pos.size:
            norm = LogNorm(vmin or np.percentile(pos, 2), vmax or pos.max())
    elif symmetric and finite.size:
        lim = vmax or np.percentile(np.abs(finite), 98) or 1.0
        vmin, vmax = -lim, lim
    h = x[1] - x[0] if len(x) > 1 else 1.0
    extent = (x[0] - h / 2, x[-1] + h / 2, y[0] - h / 2, y[-1] + h / 2)
    im = ax.imshow(f, origin="lower", extent=extent, cmap=cmap, norm=norm,
                   vmin=None if norm else vmin, vmax=None if norm else vmax,
                   interpolation="nearest")
    if floor is not None and np.isfinite(f).sum() > 3:
        ax.contour(x, y, np.ma.masked_invalid(np.abs(f)), levels=[floor], colors="w",
                   linestyles="dotted", linewidths=1.0)
    _target(ax, target_ratio, thickness_ratio, half=half)
    ax.set_aspect("equal")
    ax.set_xlabel("x / D_jet")
    ax.set_ylabel("y / D_jet")
    ax.set_title(title, fontsize=9)
    cb = fig.colorbar(im, ax=ax, label=label, shrink=0.8)
    if floor is not None:
        cb.ax.axhline(floor, color="w", ls=":", lw=1.5)
    return _save(fig, path, provenance)


def target_pressure(x, pressure, err, euler, path, *, title, provenance) -> Path:
    """The pressure on the target against x (DEM with block errors; exact Euler).

    Parameters
    ----------
    x : sequence of float
        Strip centres, in D_jet (|x|, from the target's centre).
    pressure, err, euler : sequence of float
        DEM pressure, its error and the Euler plate pressure, in rho_jet U0^2.
    """
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    ax.errorbar(x, pressure, yerr=err, fmt="o", ms=4, capsize=2,
                label="DEM: target contact forces")
    xe = np.asarray(x, float)
    ax.plot(xe, euler, "--", color="k", label="Euler plate pressure")
    ax.set_xlabel("|x| / D_jet")
    ax.set_ylabel("p / (rho_jet U0^2)")
    ax.set_ylim(bottom=0)
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return _save(fig, path, provenance)


def contours(x, y, dem, euler, path, *, levels, label, title, provenance, profile,
             target_ratio, thickness_ratio, half=True, free_surface=None) -> Path:
    """DEM contours (solid) against Euler (dashed), with the centre-line profile
    (paper Fig. 4).

    Parameters
    ----------
    x, y : ndarray, shape (nx,), (ny,)
        Bin centres in D_jet.
    dem, euler : ndarray, shape (ny, nx)
        The same quantity (speed/U0 or p/p_max), NaN outside.
    levels : sequence of float
    profile : dict
        ``y`` and ``dem``, ``euler`` values on the centre line (see
        :func:`granjet.compare.centerline`).
    free_surface : list of (x, y), optional
        Euler free streamlines drawn thin grey.
    """
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 5), gridspec_kw={"width_ratios": [3, 2]})
    colors = plt.cm.viridis(np.linspace(0.1, 0.85, len(levels)))
    for data, style in ((dem, "solid"), (euler, "dashed")):
        if np.isfinite(data).sum() > 3:
            ax.contour(x, y, np.ma.masked_invalid(data), levels=list(levels), colors=colors,
                       linestyles=style, linewidths=1.5)
    for fx, fy in free_surface or []:
        ax.plot(fx, fy, color="0.6", lw=0.8)
    _target(ax, target_ratio, thickness_ratio, half=half)
    h = x[1] - x[0] if len(x) > 1 else 1.0
    ax.set_xlim(x[0] - h / 2, x[-1] + h / 2)
    ax.set_ylim(y[0] - h / 2, y[-1] + h / 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x / D_jet")
    ax.set_ylabel("y / D_jet")
    ax.set_title(title + "  (DEM solid, Euler dashed; levels "
                 + ", ".join(f"{v:g}" for v in levels) + ")", fontsize=9)
    ax2.plot(profile["dem"], profile["y"], "o-", ms=3, label="DEM")
    ax2.plot(profile["euler"], profile["y"], "--", label="Euler")
    ax2.set_xlabel(label + " on the centre line")
    ax2.set_ylabel("y / D_jet")
    ax2.legend()
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    return _save(fig, path, provenance)


def free_surface(dem_lines, euler_lines, path, *, title, provenance, target_ratio,
                 thickness_ratio, half=True) -> Path:
    """DEM half-packing contour against the Euler free streamlines.

    Parameters
    ----------
    dem_lines : list of ndarray, shape (n, 2)
        In D_jet.
    euler_lines : list of (x, y)
        In D_jet.
    """
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    for k, line in enumerate(dem_lines):
        ax.plot(line[:, 0], line[:, 1], "-", color="tab:red", label="DEM (half packing)"
                if k == 0 else None)
    for k, (fx, fy) in enumerate(euler_lines):
        ax.plot(fx, fy, "--", color="k", label="Euler free streamline" if k == 0 else None)
    _target(ax, target_ratio, thickness_ratio, half=half)
    pts = np.concatenate(dem_lines) if dem_lines else np.zeros((0, 2))
    if len(pts):
        ax.set_xlim(min(pts[:, 0].min(), 0), pts[:, 0].max())
        ax.set_ylim(pts[:, 1].min(), pts[:, 1].max())
    ax.set_aspect("equal")
    ax.set_xlabel("x / D_jet")
    ax.set_ylabel("y / D_jet")
    ax.set_title(title)
    ax.legend(fontsize=8)
    return _save(fig, path, provenance)


def series(xs, ys, errs, path, *, xlabel, ylabel, title, provenance, labels,
           curve=None, logx=False, logy=False) -> Path:
    """Numbers across runs with error bars, optionally against a curve.

    Parameters
    ----------
    xs : sequence of float
        One x per run.
    ys, errs : list of sequences
        One series per label: values and error bars per run.
    curve : (x, y, label), optional
        A reference curve (e.g. Euler's Psi0 against D_tar/D_jet).
    """
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    markers = ["+", "x", "o", "s"]
    for k, (y, e, lab) in enumerate(zip(ys, errs, labels)):
        ax.errorbar(xs, y, yerr=e, fmt=markers[k % 4], ms=8, capsize=3, label=lab)
    if curve is not None:
        ax.plot(curve[0], curve[1], "-", color="k", lw=1, label=curve[2])
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return _save(fig, path, provenance)
