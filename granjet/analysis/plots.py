"""Figures of a run, after the paper's figures 1-4.

Every plot function takes arrays (no file reading), draws into ``ax`` (or into a new
figure when ``ax`` is None) and returns the Axes; :func:`save` writes a figure (or an
Axes' figure) to a PNG, atomically, with a provenance line at its foot. Figures are
:class:`matplotlib.figure.Figure` objects made without pyplot, so importing this module
or drawing with it never touches pyplot's global state or switches a notebook's backend.
Lengths on the axes are in D_jet. In a notebook, draw into your own Axes
(``fig, ax = plt.subplots(); plots.field_map(..., ax=ax)``) or show ``ax.figure``.

Conventions shared by every map and profile:

* the rigid feed (above the flux line, where the column is moved rigidly and the
  fields agree with anything "by construction") is hatched grey (:func:`shade_feed`) and
  its bins are left blank;
* colour limits come from the interior of the jet only (:func:`colour_limits`), so the
  few grains of a free-surface bin do not set the colour range;
* a folded (half-jet) field is mirrored about the axis, so maps show the whole jet.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.collections import EllipseCollection
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.patches import Rectangle

from granjet.files import atomic_file, read_json
from granjet.euler.compare import distance_to_target
from scipy.ndimage import gaussian_filter

SPEED_LEVELS = (0.3, 0.6, 0.9)
PRESSURE_LEVELS = (0.2, 0.5, 0.8)

#: the paper's "small": 0.1 % for the divergence, 1 % for the vorticity (U0/D_tar)
SMALL = {"divergence": 1e-3, "vorticity": 1e-2}

FEED_STYLE = dict(facecolor="0.85", edgecolor="0.6", hatch="///", lw=0, zorder=0.5)
FEED_LABEL = "rigid feed (above the flux line)"


# -- figures and saving ---------------------------------------------------------------

def figure(nrows: int = 1, ncols: int = 1, *, figsize=(6.0, 5.0), **subplots_kw):
    """A new pyplot-free figure with constrained layout: ``(fig, axes)``."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=True, **subplots_kw)


def _axes(ax, figsize):
    return figure(figsize=figsize)[1] if ax is None else ax


def provenance_line(name: str, seed, versions: dict) -> str:
    """``name | seed S | granjet V (commit)``, for the foot of every figure."""
    commit = str(versions.get("granjet_commit", "unknown"))
    commit = commit[:10] + ("+dirty" if commit.endswith("+dirty") else "")
    return f"{name} | seed {seed} | granjet {versions.get('granjet', '?')} ({commit})"


def save(fig, path, provenance: str | None = None, dpi: int = 130) -> Path:
    """Write ``fig`` (a Figure, an Axes or an array of Axes: their figure) to ``path``
    as PNG, atomically (a temporary file in the same directory, then a rename); returns
    the path."""
    if not isinstance(fig, Figure):
        fig = np.ravel(fig)[0].figure if isinstance(fig, (list, tuple, np.ndarray)) \
            else fig.figure
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if provenance:
        engine = fig.get_layout_engine()
        if isinstance(engine, ConstrainedLayoutEngine):
            engine.set(rect=(0, 0.025, 1, 0.975))  # room for the line at the foot
        fig.text(0.005, 0.005, provenance, fontsize=6, color="0.4", ha="left", va="bottom")
    with atomic_file(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return path


# -- shared pieces --------------------------------------------------------------------

def _target(ax, target_ratio, thickness_ratio, half=False):
    x0 = 0.0 if half else -0.5 * target_ratio
    width = 0.5 * target_ratio if half else target_ratio
    ax.add_patch(Rectangle((x0, -thickness_ratio), width, thickness_ratio, color="0.3",
                           zorder=5))


def shade_feed(ax, flux_line, *, vertical: bool = False, label: bool = True):
    """Hatch the rigid feed, ``y > flux_line`` (D_jet), up to the current limit.

    ``vertical``: the axis's x is the height (a profile drawn against y on x). Nothing
    is drawn if the feed is outside the view. Returns the patch (or None)."""
    if flux_line is None or not np.isfinite(flux_line):
        return None
    lo, hi = ax.get_xlim() if vertical else ax.get_ylim()
    if hi <= flux_line:
        return None
    span = ax.axvspan if vertical else ax.axhspan
    patch = span(flux_line, hi, label=FEED_LABEL if label else None, **FEED_STYLE)
    patch.set_gid("feed")
    (ax.set_xlim if vertical else ax.set_ylim)(lo, hi)
    return patch


def colour_limits(values, interior=None, *, log: bool = False, percentiles=(2, 98)):
    """Colour limits from the interior bins only: percentiles of the finite (positive,
    if ``log``) values of ``values[interior]``; ``(nan, nan)`` if there are none."""
    v = np.asarray(values, float)
    if interior is not None:
        v = v[np.asarray(interior, bool)]
    v = v[np.isfinite(v) & ((v > 0) if log else True)]
    if not v.size:
        return np.nan, np.nan
    lo, hi = np.percentile(v, percentiles)
    return float(lo), float(hi if hi > lo else lo * 1.001 + 1e-12)


def mirrored(x, field):
    """A folded field (x >= 0 only) and its mirror image: the whole jet.

    Returns ``x`` (2 nx,) and ``field`` (ny, 2 nx)."""
    x = np.asarray(x, float)
    return (np.concatenate([-x[::-1], x]),
            np.concatenate([np.asarray(field)[:, ::-1], np.asarray(field)], axis=1))


def _extent(x, y):
    h = x[1] - x[0] if len(x) > 1 else 1.0
    return (x[0] - h / 2, x[-1] + h / 2, y[0] - h / 2, y[-1] + h / 2)


def _data_box(x, y, mask, pad):
    """Bounding box (x0, x1, y0, y1) of the bins in ``mask``, padded."""
    h = x[1] - x[0] if len(x) > 1 else 1.0
    rows, cols = np.nonzero(mask)
    if not rows.size:
        return _extent(x, y)
    return (x[cols.min()] - h / 2 - pad, x[cols.max()] + h / 2 + pad,
            y[rows.min()] - h / 2 - pad, y[rows.max()] + h / 2 + pad)


def map_size(box, *, height=5.0, extra=1.6, min_width=3.5, max_width=10.0):
    """A figure size for an equal-aspect map of ``box`` plus ``extra`` inches (colour
    bar, labels)."""
    x0, x1, y0, y1 = box
    width = (height - 1.0) * (x1 - x0) / max(y1 - y0, 1e-9) + extra
    return (float(np.clip(width, min_width, max_width)), height)


def _legend_below(ax, ncol=1, **kw):
    """A legend under the axes, off the data (none if nothing is labelled)."""
    if not ax.get_legend_handles_labels()[0]:
        return None
    return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=ncol,
                     fontsize=7, frameon=False, **kw)


def _frame(ax, title=None):
    ax.set_aspect("equal")
    ax.set_xlabel("x / D_jet")
    ax.set_ylabel("y / D_jet")
    if title:
        ax.set_title(title, fontsize=9)


# -- one function per figure ----------------------------------------------------------

def snapshot(pos, vel, radius, types, *, jet_width, target_ratio, thickness_ratio,
             flux_line=None, title=None, ax=None):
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
    flux_line : float, optional
        Height of the flux line in D_jet: the feed above it is hatched.
    """
    xy = pos / jet_width
    box = (xy[:, 0].min() - 0.05, xy[:, 0].max() + 0.05,
           min(xy[:, 1].min(), -thickness_ratio) - 0.05, xy[:, 1].max() + 0.05)
    ax = _axes(ax, map_size(box, height=5.5, extra=1.8))
    speed = np.hypot(vel[:, 0], vel[:, 1])
    stuck = np.asarray(types) == 2
    d = 2 * radius / jet_width
    mobile = EllipseCollection(d[~stuck], d[~stuck], 0, units="xy", offsets=xy[~stuck],
                               offset_transform=ax.transData, cmap="inferno",
                               array=speed[~stuck], clim=(0, 1.05), zorder=1)
    ax.add_collection(mobile)
    if stuck.any():
        ax.add_collection(EllipseCollection(d[stuck], d[stuck], 0, units="xy",
                                            offsets=xy[stuck], offset_transform=ax.transData,
                                            facecolors="tab:blue", zorder=1))
        ax.scatter([], [], color="tab:blue", s=12, label="stuck grains (stick target)")
    _target(ax, target_ratio, thickness_ratio)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    _frame(ax, title)
    # over the grains, translucent: they are there, but moved rigidly
    feed = shade_feed(ax, flux_line)
    if feed is not None:
        feed.set(alpha=0.45, zorder=2)
    ax.figure.colorbar(mobile, ax=ax, label="|u| / U0", shrink=0.8)
    _legend_below(ax)
    return ax


def field_map(x, y, field, *, label, target_ratio, thickness_ratio, half=True,
              flux_line=None, interior=None, log=False, norm=None, cmap="viridis",
              levels=(), title=None, ax=None):
    """A field on the bin grid as an image (paper Figs. 2a and 3).

    Parameters
    ----------
    x, y : ndarray, shape (nx,), (ny,)
        Bin centres in D_jet.
    field : ndarray, shape (ny, nx)
        NaN bins are left blank; so are the bins above ``flux_line``.
    half : bool
        The grid holds x >= 0 only (a folded field): it is mirrored to the whole jet.
    flux_line : float, optional
        In D_jet: the rigid feed above it is blank and hatched.
    interior : ndarray of bool, shape (ny, nx), optional
        The bins that set the colour limits (the jet's interior: no free-surface bins);
        default all.
    log : bool
        Logarithmic colour scale (non-positive values blank).
    norm : matplotlib.colors.Normalize, optional
        Use these colour limits (e.g. one scale shared by two maps) instead.
    levels : sequence of (value, tag, text, linestyle)
        Marked levels (``tag`` short, on the contour; ``text`` in the legend): lines
        on the colour bar, and labelled contours on the map of the
        interior's field smoothed over one bin (:func:`_level_field`: a bin-to-bin noisy
        field crosses a level in a froth of one-bin loops; the image itself is raw).
    """
    f = np.array(field, float)
    inner = np.ones(f.shape, bool) if interior is None else np.asarray(interior, bool)
    if flux_line is not None:
        feed = (np.asarray(y)[:, None] > flux_line) & np.ones(f.shape, bool)
        f[feed] = np.nan
    if log:
        f[f <= 0] = np.nan
    if norm is None:
        lo, hi = colour_limits(f, inner, log=log)
        norm = (LogNorm if log else Normalize)(lo, hi) if np.isfinite(lo) else None
    marked = _level_field(f, inner, log)
    xs = x
    if half:
        (xs, f), marked = mirrored(x, f), mirrored(x, marked)[1]
    box = _map_box(xs, y, f, thickness_ratio, flux_line)
    ax = _axes(ax, map_size(box))
    im = ax.imshow(f, origin="lower", extent=_extent(xs, y), cmap=cmap, norm=norm,
                   interpolation="nearest", zorder=1)
    # limits first: clabel places its labels in the current display coordinates
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal")
    cb = ax.figure.colorbar(im, ax=ax, label=label, shrink=0.85, extend="both")
    for value, tag, text, style in levels:
        cb.ax.axhline(value, color="k", ls=style, lw=1.2)
        level = np.log10(value) if log else value
        if np.isfinite(marked).sum() > 3 and np.nanmin(marked) < level < np.nanmax(marked):
            cs = ax.contour(xs, y, np.ma.masked_invalid(marked), levels=[level], colors="w",
                            linestyles=style, linewidths=1.2, zorder=3)
            ax.clabel(cs, fmt={level: tag}, fontsize=7, colors="w")
        ax.plot([], [], color="k", ls=style, lw=1.2, label=f"{text}: {value:.2g}")
    _target(ax, target_ratio, thickness_ratio)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    _frame(ax, title)
    shade_feed(ax, flux_line)
    _legend_below(ax)
    return ax


def _level_field(f, inner, log):
    """The field (log10 of it if ``log``) in the interior bins, Gaussian-smoothed over
    one bin by normalised convolution (NaN and exterior bins carry no weight); NaN
    outside the interior. Used only to draw the marked levels' contours."""
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.log10(f) if log else np.array(f, float)
    w = (inner & np.isfinite(v)).astype(float)
    num = gaussian_filter(np.where(w > 0, v, 0.0), 1.0, mode="nearest")
    den = gaussian_filter(w, 1.0, mode="nearest")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(w > 0, num / den, np.nan)


def _map_box(xs, y, f, thickness_ratio, flux_line):
    """The view of a map: the finite bins, the target, and half a D_jet of the feed."""
    box = _data_box(xs, y, np.isfinite(f), pad=0.1)
    top = box[3]
    if flux_line is not None and flux_line < np.max(y):
        top = flux_line + 0.5
    return (box[0], box[1], min(box[2], -thickness_ratio - 0.1), top)


def shared_log_norm(fields, interiors, marks=()):
    """One logarithmic colour scale for several maps (the divergence and the vorticity):
    from the lowest lower to the highest upper interior limit of any of them, widened to
    hold the ``marks`` (the levels drawn on them)."""
    lims = np.array([colour_limits(f, m, log=True) for f, m in zip(fields, interiors)])
    marks = [v for v in marks if v is not None and v > 0]
    lo = np.nanmin(list(lims[:, 0]) + [v / 1.5 for v in marks])
    hi = np.nanmax(list(lims[:, 1]) + [v * 1.5 for v in marks])
    return LogNorm(lo, hi)


def target_pressure(x, pressure, err, euler_x, euler, *, strip=None, title=None, ax=None):
    """The pressure on the target against x: the DEM's strips with their block errors,
    the exact Euler plate pressure as its curve.

    Parameters
    ----------
    x : sequence of float
        Strip centres, in D_jet (|x|, from the target's centre).
    pressure, err : sequence of float
        DEM pressure of each strip and its error, in rho_jet U0^2.
    euler_x, euler : sequence of float
        The Euler plate pressure (rho_jet U0^2) at the points ``euler_x`` (D_jet), fine
        enough to draw it as a curve.
    strip : float, optional
        Width of a strip, in D_jet: each DEM point spans its strip.
    """
    ax = _axes(ax, (5.5, 4.6))
    xerr = None if strip is None else 0.5 * strip
    ax.errorbar(x, pressure, yerr=err, xerr=xerr, fmt="o", ms=4, capsize=2,
                label="DEM: target contact forces, per strip (block errors)")
    ax.plot(np.asarray(euler_x, float), euler, "-", color="k", lw=1.2,
            label="Euler plate pressure")
    ax.set_xlabel("|x| / D_jet")
    ax.set_ylabel("p / (rho_jet U0^2)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    if title:
        ax.set_title(title, fontsize=8)
    _legend_below(ax, ncol=1)
    return ax


def contours(x, y, dem, euler, *, levels, target_ratio, thickness_ratio, half=True,
             flux_line=None, free_surface=None, title=None, ax=None):
    """DEM contours (solid) against Euler (dashed), levels labelled on the lines
    (paper Fig. 4).

    Parameters
    ----------
    x, y : ndarray, shape (nx,), (ny,)
        Bin centres in D_jet.
    dem, euler : ndarray, shape (ny, nx)
        The same quantity (speed/U0 or p/p_max), NaN outside; the DEM is blank above
        ``flux_line``.
    levels : sequence of float
    half : bool
        A folded grid (x >= 0): mirrored to the whole jet, as are the free surfaces.
    free_surface : list of (x, y), optional
        Euler free streamlines (right half), drawn thin grey.
    """
    dem = np.array(dem, float)
    if flux_line is not None:
        dem[np.asarray(y) > flux_line, :] = np.nan
    xs = x
    if half:
        xs, dem = mirrored(x, dem)
        euler = mirrored(x, euler)[1]
    box = _map_box(xs, y, dem, thickness_ratio, flux_line)
    ax = _axes(ax, map_size(box))
    colors = colormaps["viridis"](np.linspace(0.1, 0.85, len(levels)))
    for data, style, name in ((dem, "solid", "DEM"), (euler, "dashed", "Euler")):
        if np.isfinite(data).sum() > 3:
            cs = ax.contour(xs, y, np.ma.masked_invalid(data), levels=list(levels),
                            colors=colors, linestyles=style, linewidths=1.5, zorder=3)
            ax.clabel(cs, fmt="%g", fontsize=7)
        ax.plot([], [], color="k", ls=style, label=name)
    for k, (fx, fy) in enumerate(free_surface or []):
        for sign in ((1, -1) if half else (1,)):
            ax.plot(sign * np.asarray(fx), fy, color="0.6", lw=0.8,
                    label="Euler free streamline" if k == 0 and sign == 1 else None)
    _target(ax, target_ratio, thickness_ratio)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    _frame(ax, title)
    shade_feed(ax, flux_line)
    _legend_below(ax, ncol=2)
    return ax


def centreline(profile, *, label, flux_line=None, ax=None):
    """A centre-line profile, DEM with its block-error band against Euler.

    Parameters
    ----------
    profile : dict
        ``y`` (D_jet), ``dem``, ``euler`` and optionally ``dem_err`` (the band is
        +- one error bar), each shape (n,).
    label : str
        The quantity, e.g. ``"|u| / U0"``.
    flux_line : float, optional
        In D_jet: the feed above it (where DEM and Euler agree by construction) is
        hatched.
    """
    ax = _axes(ax, (4.0, 5.0))
    y, dem = np.asarray(profile["y"], float), np.asarray(profile["dem"], float)
    err = profile.get("dem_err")
    line, = ax.plot(dem, y, "o-", ms=2.5, lw=1, label="DEM")
    if err is not None:
        err = np.asarray(err, float)
        ax.fill_betweenx(y, dem - err, dem + err, color=line.get_color(), alpha=0.3,
                         lw=0, label="DEM +- block error", gid="error_band")
    ax.plot(profile["euler"], y, "--", color="k", label="Euler")
    ax.set_ylim(0, np.nanmax(y) + 0.1)
    ax.set_xlabel(label + " on the centre line")
    ax.set_ylabel("y / D_jet")
    shade_feed(ax, flux_line)
    _legend_below(ax, ncol=2)
    return ax


def free_surface(dem_lines, euler_lines, *, target_ratio, thickness_ratio, half=True,
                 title=None, ax=None):
    """The DEM half-packing contour against the Euler free streamlines, near the target.

    Parameters
    ----------
    dem_lines : list of ndarray, shape (n, 2)
        In D_jet, already restricted to the region of interest (e.g.
        :func:`near_target`: without the jet's top edge).
    euler_lines : list of (x, y)
        In D_jet; clipped to the DEM lines' box.
    half : bool
        The lines are the right half's (x >= 0): the target is drawn from x = 0.
    """
    pts = np.concatenate(dem_lines) if dem_lines else np.zeros((0, 2))
    if len(pts):
        box = (min(pts[:, 0].min(), 0.0) - 0.05, pts[:, 0].max() + 0.05,
               min(pts[:, 1].min(), -thickness_ratio) - 0.05, pts[:, 1].max() + 0.05)
    else:
        box = (0, 1.5, -1, 1.5)
    ax = _axes(ax, map_size(box, extra=1.2))
    for k, line in enumerate(dem_lines):
        ax.plot(line[:, 0], line[:, 1], "-", color="tab:red", lw=1.5,
                label="DEM (half packing)" if k == 0 else None)
    for k, (fx, fy) in enumerate(euler_lines):
        ax.plot(fx, fy, "--", color="k", label="Euler free streamline" if k == 0 else None)
    _target(ax, target_ratio, thickness_ratio, half=half)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    _frame(ax, title)
    _legend_below(ax)
    return ax


def near_target(lines, *, target_ratio, thickness_ratio, within=1.5, box=None):
    """The pieces of (x, y) lines (D_jet) within ``within`` D_jet of the target block,
    split where they leave it: the free surface the comparison is about, without the
    jet's top edge. ``box = (x0, x1, y0, y1)``: keep only points inside it too (e.g. the
    grid less one bin, where the contour follows the domain's edge)."""
    out = []
    for line in lines:
        near = distance_to_target(line[:, 0], line[:, 1], target_ratio,
                                  thickness_ratio) <= within
        if box is not None:
            near &= ((line[:, 0] >= box[0]) & (line[:, 0] <= box[1])
                     & (line[:, 1] >= box[2]) & (line[:, 1] <= box[3]))
        breaks = np.flatnonzero(np.diff(near.astype(int)) != 0) + 1
        for piece, keep in zip(np.split(line, breaks), np.split(near, breaks)):
            if keep[0] and len(piece) > 1:
                out.append(piece)
    return out


def series(xs, ys, errs, *, xlabel, ylabel, labels, title=None, curve=None,
           logx=False, logy=False, ax=None):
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
    ax = _axes(ax, (5.5, 4.8))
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
    if title:
        ax.set_title(title)
    _legend_below(ax, ncol=2)
    return ax


def axisymmetric_figure(run_dir, grid, fields: dict, jet_width: float, numbers: dict):
    """A round jet's fields in a meridian section (r mirrored to -r): speed, pressure,
    packing fraction and T_G, with the disk; ``figures/fields_rz.png``."""
    run_dir = Path(run_dir)
    r, y = grid.r / jet_width, grid.y / jet_width
    run = read_json(run_dir / "run.json", "run file")
    ratio = run["target_width"] / jet_width
    thick = run["target_thickness"] / jet_width
    flux = run["flux_line"] / jet_width
    fig, axes = figure(2, 2, figsize=(10.0, 9.0))
    for ax, (key, label) in zip(np.ravel(axes), (
            ("speed", "|u| / U0"), ("pressure", "p / (rho_jet U0^2)"),
            ("packing_fraction", "packing fraction"),
            ("temperature", "T_G / (rho_jet U0^2)"))):
        field_map(r, y, fields[key], label=label, target_ratio=ratio, thickness_ratio=thick,
                  half=True, flux_line=flux, log=key == "temperature", ax=ax,
                  title=f"{label} (r, y)")
        ax.set_xlabel("r / D_jet (mirrored to -r: a meridian section)")
    cfg = run["provenance"]
    fig.suptitle(f"round jet: Psi0 {numbers.get('psi0_deg', float('nan')):.1f} deg "
                 f"(ideal fluid {numbers.get('psi0_euler_deg', float('nan')):.1f} deg)")
    return save(fig, run_dir / "figures" / "fields_rz.png",
                provenance_line(run_dir.name, cfg["seed"], cfg["versions"]))
