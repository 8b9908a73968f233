"""The figures of an analysed run (``granjet report``), from fields.h5 and the last dump."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm

from granjet.analysis import plots
from granjet.analysis.numbers import fmt
from granjet.errors import GranjetError, InputFileError
from granjet.euler import JetImpact, compare
from granjet.fields import coarse as fields_mod
from granjet.fields.coarse import Grid, block_error
from granjet.fields.dumps import list_dumps, read_frame
from granjet.fields.h5io import read_block_sums, read_fields
from granjet.rundir import DUMPS_DIR, FIELDS_FILE, read_run

#: the temperature map's colours span the flow below this height (D_jet)
TEMPERATURE_HEIGHT = 1.5

#: beside the pressure's centre-line profile: why the DEM's does not reach 1 at the target
PRESSURE_NOTE = ("p_max is the target's own pressure at its centre (its contact forces); "
                 "the DEM profile starts at the first row of bins, whose lower part the "
                 "grains (a radius above the target) leave empty, so it reads below p_max "
                 "there")

FIGURES = ("snapshot", "temperature", "divergence", "vorticity", "speed_contours",
           "pressure_contours", "free_surface", "target_pressure")


def _last_frame(run_dir: Path, dt: float, complete_frames: bool):
    dumps = list_dumps(run_dir / DUMPS_DIR)
    if not dumps:
        raise InputFileError(f"dump directory {run_dir / 'dumps'}: no dump frame")
    for step, path in reversed(dumps):
        try:
            return read_frame(path, dt, step=step)
        except InputFileError:
            if not complete_frames:
                raise
    raise InputFileError(f"dump directory {run_dir / 'dumps'}: no readable dump")


def report(run_dir, complete_frames: bool = False, only=None) -> list[Path]:
    """All figures of an analysed run, from fields.h5 and the last dump.

    Parameters
    ----------
    run_dir : path
        An analysed run directory (holds fields.h5).
    complete_frames : bool
        If the last dump is broken, use the latest readable one.
    only : sequence of str, optional
        Make only these figures (names from :data:`FIGURES`).

    Returns
    -------
    list of Path
        PNGs in run_dir/figures/, in the order of :data:`FIGURES`.
    """
    wanted = set(FIGURES if only is None else only)
    unknown = wanted - set(FIGURES)
    if unknown:
        raise GranjetError(f"unknown figure(s) {', '.join(sorted(unknown))}; "
                           f"choose from {', '.join(FIGURES)}")
    run_dir = Path(run_dir)
    info = read_run(run_dir)
    x, y, f, attrs = read_fields(run_dir / FIELDS_FILE)
    config = attrs.get("config") if isinstance(attrs.get("config"), dict) else {}
    if config.get("output", {}).get("fields") == "insitu" and "snapshot" in wanted:
        if only is not None:
            raise GranjetError(f"snapshot of {run_dir}: the run kept no per-grain dumps "
                               "(output.fields = 'insitu'), so there is no frame to draw")
        wanted.discard("snapshot")
    D_jet, D_tar = info.jet_width, info.target_width
    thickness = info.target_thickness
    ratio, thick = D_tar / D_jet, thickness / D_jet
    half = bool(attrs.get("folded", 1))
    prov = plots.provenance_line(run_dir.name, attrs.get("seed"), attrs.get("versions", {}))
    out_dir = run_dir / "figures"
    xs, ys = x / D_jet, y / D_jet
    feed = info.flux_line / D_jet  # the rigid feed's lower edge, in D_jet
    geo = dict(target_ratio=ratio, thickness_ratio=thick)
    grid = _grid_from_centres(x, y, half)
    # the colour limits come from the jet's interior: one bin inside the half-packing
    # contour, so the few grains of a free-surface bin do not set the range
    interior = f["valid"] & compare.dem_jet(f["packing_fraction"],
                                            info.packing_fraction, grid, erode=1,
                                            solid=compare.target_bins(grid, D_tar, thickness))
    numbers = attrs.get("analysis") if isinstance(attrs.get("analysis"), dict) else {}
    paths = []

    def save(ax, name):
        paths.append(plots.save(ax, out_dir / f"{name}.png", prov))

    if "snapshot" in wanted:
        frame = _last_frame(run_dir, info.dt, complete_frames)
        t = frame.time / info.time_unit
        save(plots.snapshot(frame.pos, frame.vel, frame.radius, frame.types,
                            jet_width=D_jet, flux_line=feed,
                            title=f"t = {t:.2f} D_tar/U0", **geo),
             "snapshot")
    if "temperature" in wanted:
        # the colours span the flow near the target, where T_G is made: the free jet above
        # it is nearly rigid (its T_G is the feed's noise) and would take the low end
        near = interior & (ys[:, None] < TEMPERATURE_HEIGHT)
        lo, hi = plots.colour_limits(f["temperature"], near, log=True, percentiles=(5, 100))
        save(plots.field_map(xs, ys, f["temperature"], label="T_G / (rho_jet U0^2)",
                             title=f"granular temperature (colours: the flow below "
                                   f"{TEMPERATURE_HEIGHT:g} D_jet)", log=True, cmap="magma",
                             norm=LogNorm(lo, hi) if np.isfinite(lo) else None,
                             interior=interior, flux_line=feed, half=half, **geo),
             "temperature")
    # divergence and vorticity on one scale, so that "both are small" can be judged
    small = {"divergence": np.abs(f["divergence"]), "vorticity": np.abs(f["vorticity"])}
    below = ys[:, None] <= (np.inf if feed is None else feed)
    norm = plots.shared_log_norm(small.values(), [interior & below] * 2,
                                 marks=list(plots.SMALL.values())
                                 + [numbers.get(f"{k}_median_floor") for k in small])
    for name, symbol in (("divergence", "div"), ("vorticity", "curl")):
        if name in wanted:
            small_pc = f"{100 * plots.SMALL[name]:g} %"
            levels = [(plots.SMALL[name], small_pc, f"the paper's small, {small_pc}", "solid")]
            floor = numbers.get(f"{name}_median_floor")
            if floor is not None:
                levels.append((floor, "floor", "noise floor of the median", "dotted"))
            save(plots.field_map(
                xs, ys, small[name], label=f"D_tar |{symbol}<u>| / U0", log=True,
                norm=norm, cmap="viridis", levels=levels, interior=interior,
                flux_line=feed, half=half,
                title=f"{name} (one colour scale with the "
                      f"{'vorticity' if name == 'divergence' else 'divergence'})", **geo),
                name)
    jet = JetImpact(ratio)
    if "target_pressure" in wanted and numbers.get("target_profile"):
        tp = numbers["target_profile"]
        curve_x = np.linspace(0.0, 0.5 * ratio, 201)
        strip = np.diff(info.target_strips).mean() / D_jet if len(info.target_strips) > 1 \
            else None
        save(plots.target_pressure(
            tp["x"], tp["pressure"], tp["pressure_err"], curve_x,
            np.asarray(jet.plate_pressure(curve_x), float), strip=strip,
            title=f"pressure on the target (force {fmt(numbers.get('target_force'))}, "
                  f"Euler {fmt(numbers.get('target_force_euler'))} rho_jet U0^2 D_jet)"),
            "target_pressure")

    surfaces = compare.euler_free_surfaces(jet)
    # fields.h5 holds the DEM fields and the Euler ones (euler_*) side by side
    prof = compare.centerline(f, f, grid, D_jet)
    prof_err = _centreline_errors(run_dir, f, grid, info, attrs)
    contour_figures(save, wanted, xs, ys, f, prof, prof_err, feed=feed, half=half,
                    surfaces=surfaces, **geo)
    if "free_surface" in wanted:
        dem_lines = compare.dem_free_surface(f["packing_fraction"], grid,
                                             info.packing_fraction, D_jet, D_tar,
                                             thickness)
        # near the target only (as compared in the analysis): not the jet's top edge,
        # nor where the contour follows the domain's side or bottom (grains leave there)
        h, box = grid.bin_size, [float(v) for v in info.box]
        inner = ((box[0] + h) / D_jet, (box[1] - h) / D_jet, (box[2] + h) / D_jet, np.inf)
        dem_lines = plots.near_target(dem_lines, box=inner, **geo)
        save(plots.free_surface(dem_lines, surfaces, half=half, **geo,
                                title="free surface within 1.5 D_jet of the target"),
             "free_surface")
    return paths


def contour_figures(save, wanted, xs, ys, f, prof, prof_err, *, feed, half, surfaces,
                    target_ratio, thickness_ratio, r_axis=False) -> None:
    """Paper Fig. 4: speed_contours and pressure_contours, each a map of DEM contours
    against Euler's (``f[key]``, ``f["euler_" + key]``, shape (ny, nx), in D_jet units
    ``xs``, ``ys``) beside the centre-line profiles ``prof`` (:func:`compare.centerline`)
    with their block errors ``prof_err``; ``save(fig, name)`` writes each. ``r_axis``: a
    round jet's (r, y) section, mirrored to -r, beside the axisymmetric ideal fluid."""
    geo = dict(target_ratio=target_ratio, thickness_ratio=thickness_ratio)
    other = "ideal fluid" if r_axis else "Euler"
    for key, levels, label, name in (
            ("speed", plots.SPEED_LEVELS, "|u| / U0", "speed_contours"),
            ("p_over_pmax", plots.PRESSURE_LEVELS, "p / p_max", "pressure_contours")):
        if name in wanted:
            fig, (a1, a2) = _map_and_profile(xs, ys, f[key], feed, target_ratio,
                                             thickness_ratio, half)
            plots.contours(xs, ys, f[key], f[f"euler_{key}"], levels=levels, half=half,
                           free_surface=surfaces, flux_line=feed, ax=a1,
                           title=f"{label}: DEM solid, {other} dashed", **geo)
            plots.centreline({"y": prof["y"], "dem": prof[key], "euler": prof[f"euler_{key}"],
                              "dem_err": prof_err.get(key)}, label=label, flux_line=feed,
                             ax=a2)
            _match_heights(a1, a2)
            if r_axis:
                a1.set_xlabel("r / D_jet (mirrored: a meridian section)")
            if key == "p_over_pmax":
                a2.text(0.97, 0.62, textwrap.fill(PRESSURE_NOTE, 40), transform=a2.transAxes,
                        fontsize=6.5, ha="right", va="center",
                        bbox=dict(facecolor="white", edgecolor="0.8", alpha=0.9))
            save(fig, name)


def _match_heights(map_ax, profile_ax) -> None:
    """The profile beside a map on the map's heights, in a box as tall as the map's."""
    (x0, x1), (y0, y1) = map_ax.get_xlim(), map_ax.get_ylim()
    profile_ax.set_ylim(y0, y1)
    widths = map_ax.get_subplotspec().get_gridspec().get_width_ratios()
    profile_ax.set_box_aspect((y1 - y0) / (x1 - x0) * widths[0] / widths[1])


def _map_and_profile(xs, ys, dem, feed, ratio, thick, half):
    """A figure for a contour map (sized to the jet) beside its centre-line profile."""
    width = 2 * xs[-1] if half else xs[-1] - xs[0]
    top = ys[np.isfinite(dem).any(axis=1)].max() if np.isfinite(dem).any() else ys[-1]
    height = (feed + 0.5 if feed is not None and feed < ys[-1] else top) - min(ys[0], -thick)
    map_w = plots.map_size((0, width, 0, height), extra=0.9)[0]
    return plots.figure(1, 2, figsize=(map_w + 3.6, 5.4),
                        gridspec_kw={"width_ratios": [map_w, 3.4]})


def _centreline_errors(run_dir: Path, f: dict, grid: Grid, info: dict, attrs: dict) -> dict:
    """Block errors of the centre-line profiles (``speed``, ``p_over_pmax``), each shape
    (n,) as :func:`granjet.euler.compare.centerline`'s rows; {} without block sums.

    Each block's fields are derived from its raw sums on the window's bins; p/p_max of a
    block divides by the window's p_max (its own error is a common scale, quoted with
    the numbers), so the band is the scatter of the pressure field itself."""
    sums, frames = read_block_sums(run_dir / FIELDS_FILE)
    if sums is None:
        return {}
    cfg = attrs.get("config") if isinstance(attrs.get("config"), dict) else {}
    wall = cfg.get("target", {}).get("kind")
    p_max = float(attrs.get("p_max") or math.nan)
    profiles = []
    for s, n in zip(sums, frames):
        if n <= 0:
            continue
        b = fields_mod.derive(s, int(n), grid, rho_jet=info.jet_density,
                              target_width=info.target_width, valid=f["valid"],
                              wall=wall)
        b["p_over_pmax"] = b["pressure"] / p_max
        profiles.append(compare.centerline(b, f, grid, info.jet_width))
    if len(profiles) < 2:
        return {}
    return {key: np.array([block_error(v) for v in np.array([p[key] for p in profiles]).T])
            for key in ("speed", "p_over_pmax")}




def _grid_from_centres(x, y, folded) -> Grid:
    h = float(x[1] - x[0]) if len(x) > 1 else float(y[1] - y[0])
    return Grid(np.append(x - h / 2, x[-1] + h / 2), np.append(y - h / 2, y[-1] + h / 2),
                bool(folded))
