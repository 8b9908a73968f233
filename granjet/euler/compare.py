"""DEM fields against the exact Euler (perfect-fluid) jet impact solution.

The Euler solution (:class:`granjet.euler.JetImpact`) is in units D_jet = U0 = rho = 1;
DEM bins are in d, so bin coordinates are divided by D_jet before the solution is
evaluated at the same bin centres. Pressures are compared as p/p_max, with the Euler
p_max = rho U0^2/2 at the stagnation point and the DEM p_max read at the target centre
(:func:`granjet.fields.coarse.centre_pressure_bins`).

The comparison region (where error norms are taken) is the set of bins that are

* valid DEM bins (enough samples),
* inside the Euler fluid,
* at least one bin inside the DEM jet: the DEM jet is where the packing fraction is at
  least half the incoming jet's, and it is eroded by one bin so that bins straddling the
  DEM free surface (where both the packing and the velocity change over a grain) are out,
* within one D_jet of the target block (|x| <= D_tar/2, -thickness <= y <= 0).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import ndimage
import contourpy
from scipy.spatial import cKDTree

EULER_P_MAX = 0.5
"""Stagnation pressure of the Euler solution, in rho U0^2."""


def distance_to_target(X, Y, target_width, thickness):
    """Distance of points from the target block, in the units of the inputs.

    Parameters
    ----------
    X, Y : ndarray
        Positions (any shape, e.g. bin centres from ``Grid.mesh()``).
    target_width, thickness : float
        Block ``|x| <= target_width/2, -thickness <= y <= 0``.
    """
    dx = np.maximum(np.abs(X) - 0.5 * target_width, 0.0)
    dy = np.maximum(np.maximum(Y, -thickness - Y), 0.0)
    return np.hypot(dx, dy)


def dem_jet(packing_fraction, jet_packing, grid, erode=0, solid=None):
    """Bins inside the DEM jet: packing fraction >= half the jet's.

    Parameters
    ----------
    packing_fraction : ndarray, shape (ny, nx)
    jet_packing : float
        Packing fraction of the incoming jet.
    grid : granjet.fields.Grid
        A folded grid mirrors across x = 0 before eroding, so the axis is not a surface.
    erode : int
        Bins to erode from the DEM free surface.
    solid : ndarray of bool, shape (ny, nx), optional
        Bins of the target: a wall, not a free surface, so they do not erode the jet.

    Returns
    -------
    ndarray of bool, shape (ny, nx)
    """
    inside = np.nan_to_num(packing_fraction) >= 0.5 * jet_packing
    if erode <= 0:
        return inside
    grown = inside | (False if solid is None else solid)
    if grid.folded:
        mirrored = np.concatenate([grown[:, ::-1], grown], axis=1)
        eroded = ndimage.binary_erosion(mirrored, np.ones((3, 3), bool),
                                        iterations=erode)[:, inside.shape[1]:]
    else:
        eroded = ndimage.binary_erosion(grown, np.ones((3, 3), bool), iterations=erode)
    return eroded & inside


def target_bins(grid, target_width, thickness):
    """Bins whose centre lies in the target block; bool, shape (ny, nx)."""
    X, Y = grid.mesh()
    return (np.abs(X) <= 0.5 * target_width) & (Y <= 0) & (Y >= -thickness)


def euler_on_grid(jet, grid, jet_width) -> dict:
    """The Euler solution at the bin centres.

    Parameters
    ----------
    jet : granjet.euler.JetImpact
        (or any object with ``speed_pressure`` or ``speed`` and ``pressure``).
    grid : granjet.fields.Grid
    jet_width : float
        D_jet in d.

    Returns
    -------
    dict of ndarray, shape (ny, nx)
        ``euler_speed`` (U0), ``euler_pressure`` (rho U0^2), ``euler_p_over_pmax``, all
        NaN outside the fluid, and ``euler_inside`` (bool).
    """
    X, Y = grid.mesh()
    xs, ys = X / jet_width, Y / jet_width
    if hasattr(jet, "speed_pressure"):
        speed, pressure = jet.speed_pressure(xs, ys)
    else:
        speed, pressure = jet.speed(xs, ys), jet.pressure(xs, ys)
    speed, pressure = np.asarray(speed, float), np.asarray(pressure, float)
    inside = np.isfinite(speed)
    return {"euler_speed": speed, "euler_pressure": pressure,
            "euler_p_over_pmax": pressure / EULER_P_MAX, "euler_inside": inside}


def comparison_region(fields, euler, grid, *, jet_width, target_width, target_thickness,
                      jet_packing) -> np.ndarray:
    """Bins where DEM and Euler are compared (see the module docstring); bool (ny, nx)."""
    X, Y = grid.mesh()
    near = distance_to_target(X, Y, target_width, target_thickness) <= jet_width
    interior = dem_jet(fields["packing_fraction"], jet_packing, grid, erode=1,
                       solid=target_bins(grid, target_width, target_thickness))
    return (fields["valid"] & euler["euler_inside"] & interior & near
            & np.isfinite(fields["speed"]) & np.isfinite(fields["p_over_pmax"]))


def error_norms(fields, euler, region) -> dict:
    """RMS and max of DEM - Euler over ``region`` for speed (U0), p/p_max, and the
    pressure itself in rho_jet U0^2 (no p_max involved: DEM p/(rho_jet U0^2) against
    Euler's p/(rho U0^2)).

    Returns
    -------
    dict
        ``speed_rms``, ``speed_max``, ``p_rms``, ``p_max_abs``, ``pressure_rms``,
        ``pressure_max`` (all NaN if the region is empty) and ``bins``, the number of
        bins compared.
    """
    out = {"bins": int(region.sum())}
    for key, dem, eul, worst in (("speed", "speed", "euler_speed", "speed_max"),
                                 ("p", "p_over_pmax", "euler_p_over_pmax", "p_max_abs"),
                                 ("pressure", "pressure", "euler_pressure", "pressure_max")):
        if dem not in fields or eul not in euler:
            continue
        d = (fields[dem] - euler[eul])[region]
        out[f"{key}_rms"] = float(np.sqrt(np.mean(d * d))) if d.size else math.nan
        out[worst] = float(np.max(np.abs(d))) if d.size else math.nan
    return out


def centerline(fields, euler, grid, jet_width) -> dict:
    """Profiles up the jet axis, in the bin column(s) next to x = 0, y > 0.

    Returns
    -------
    dict of ndarray, shape (n,)
        ``y`` (D_jet), ``x`` (the column centre, D_jet), ``speed``, ``p_over_pmax``
        (DEM; mean of the two columns beside the axis if not folded) and
        ``euler_speed``, ``euler_p_over_pmax`` at the same bin centres.
    """
    cols = np.flatnonzero(np.abs(grid.x) < grid.bin_size)
    rows = grid.y > 0
    out = {"y": grid.y[rows] / jet_width,
           "x": np.full(rows.sum(), np.abs(grid.x[cols]).mean() / jet_width)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows stay NaN
        for key in ("speed", "p_over_pmax"):
            out[key] = np.nanmean(fields[key][rows][:, cols], axis=1)
            out[f"euler_{key}"] = np.nanmean(euler[f"euler_{key}"][rows][:, cols], axis=1)
    return out


def euler_free_surfaces(jet) -> list[tuple[np.ndarray, np.ndarray]]:
    """The right half's free streamlines as a list of (x, y) arrays in D_jet.

    Accepts :meth:`granjet.euler.JetImpact.free_surfaces` returning a FreeSurface
    (outer and inner streamlines) or a plain (x, y) pair.
    """
    fs = jet.free_surfaces()
    if hasattr(fs, "outer_x"):
        return [(np.asarray(fs.outer_x), np.asarray(fs.outer_y)),
                (np.asarray(fs.inner_x), np.asarray(fs.inner_y))]
    x, y = fs
    return [(np.asarray(x), np.asarray(y))]


def dem_free_surface(packing_fraction, grid, jet_packing, jet_width, target_width=None,
                     target_thickness=0.0):
    """The DEM half-packing contour (packing = jet_packing/2) as (x, y) lines in D_jet.

    Parameters
    ----------
    packing_fraction : ndarray, shape (ny, nx)
    grid : granjet.fields.Grid
    jet_packing : float
    jet_width : float
        D_jet in d.
    target_width, target_thickness : float, optional
        In d. Contour points within one bin of the target block trace the wall, where
        the packing drops because no grain can be inside it, not a free surface: they are
        cut out.

    Returns
    -------
    list of ndarray, shape (n, 2)
    """
    z = np.nan_to_num(packing_fraction)
    gen = contourpy.contour_generator(grid.x / jet_width, grid.y / jet_width, z)
    lines = [line for line in gen.lines(0.5 * jet_packing) if len(line) > 1]
    if target_width is None:
        return lines
    out = []
    for line in lines:
        far = distance_to_target(line[:, 0], line[:, 1], target_width / jet_width,
                                 target_thickness / jet_width) > grid.bin_size / jet_width
        # split the line where it touches the wall
        breaks = np.flatnonzero(np.diff(far.astype(int)) != 0) + 1
        for piece, keep in zip(np.split(line, breaks), np.split(far, breaks)):
            if keep[0] and len(piece) > 1:
                out.append(piece)
    return out


def free_surface_offset(dem_lines, euler_lines, *, target_ratio, thickness_ratio,
                        within=1.5) -> dict:
    """Distance of the DEM free surface from the Euler one near the target.

    Takes the DEM contour points within ``within`` D_jet of the target and, for each,
    the distance to the nearest point of the (densified) Euler free streamlines.

    Parameters
    ----------
    dem_lines : list of ndarray, shape (n, 2)
        From :func:`dem_free_surface`, in D_jet.
    euler_lines : list of (x, y)
        From :func:`euler_free_surfaces`, in D_jet.
    target_ratio, thickness_ratio : float
        D_tar/D_jet and target thickness / D_jet.

    Returns
    -------
    dict
        ``median`` and ``max`` distance in D_jet, and ``points`` compared.
    """
    pts = np.concatenate(dem_lines) if dem_lines else np.zeros((0, 2))
    if len(pts):
        keep = distance_to_target(pts[:, 0], pts[:, 1], target_ratio, thickness_ratio) <= within
        pts = pts[keep]
    curve = []
    for x, y in euler_lines:
        xy = np.column_stack([x, y])
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        # densify so the nearest vertex is within 1e-3 D_jet of the nearest curve point
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        for a, b, n in zip(xy[:-1], xy[1:], np.ceil(seg / 1e-3).astype(int) + 1):
            curve.append(a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a))
    if not len(pts) or not curve:
        return {"median": math.nan, "max": math.nan, "points": int(len(pts))}
    dist, _ = cKDTree(np.concatenate(curve)).query(pts)
    return {"median": float(np.median(dist)), "max": float(np.max(dist)),
            "points": int(len(pts))}
