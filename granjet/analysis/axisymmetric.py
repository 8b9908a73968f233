"""The analysis of a round jet's run directory (``jet.geometry = "axisymmetric"``):
dumps -> axisymmetric fields (:mod:`granjet.fields.axisym`) -> the ideal-fluid solution of
the same ratio (:mod:`granjet.euler.axisymmetric`) -> fields.h5 and summary.json.

The headline numbers keep the planar analysis's keys where they mean the same thing in
(r, y) (:data:`DEFINITIONS` says how), so the registry (:mod:`granjet.analysis.numbers`)
prints them; forces are over rho_jet U0^2 A and fluxes over rho_jet U0 A with the jet's
cross-section A = pi D_jet^2 / 4 (:func:`granjet.rundir.summary.jet_section`):

* ``psi0_deg``, ``exit_speed``: the sheet's momentum flux out of the planar control box's
  closed surface of revolution (:func:`granjet.fields.axisym.flux_sums`, ``psi0_method =
  "flux"``), with the planar errors (:data:`granjet.fields.ejecta.ERROR_RULE`);
  ``psi0_region_deg``, ``exit_speed_region``: the cone (region) rule
  (:func:`granjet.fields.axisym.cone_sums`), block errors; ``psi0_euler_deg``,
  ``target_force_euler``: the axisymmetric ideal fluid;
* ``temperature_warm``: mean T_G over valid bins with r < D_tar/2, 0 < y < D_tar/4;
  ``temperature_hot``: within D_tar/8 of the disk's edge (r = D_tar/2, y = 0), above it;
* ``divergence_*``, ``vorticity_*``: median and 90th percentile of |D_tar div u / U0| and
  D_tar |omega_theta| / U0 over valid bins within 1 D_jet of the disk (y < D_jet, r <
  D_tar/2 + D_jet) and inside the jet (packing >= half the jet's), with their floors;
* ``target_force``, ``feed_force``, ``feed_load_fraction``, ``momentum_closure``: the
  ledger's disk and feed forces and F = Mdot_in U0 - Mdot_out u_exit cos Psi0 + F_feed
  (:func:`granjet.fields.target.momentum_balance`);
* ``p_max``: the disk's pressure in its central annulus (target.csv), and the profile
  ``target_profile`` in annuli beside the ideal fluid's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granjet.analysis.numbers import DEFINITIONS, UNITS
from granjet.analysis.pipeline import _jsonable, dead_zone_height, independent_errors
from granjet.config import load as load_config
from granjet.errors import InputFileError
from granjet.euler import axisymmetric as ideal
from granjet.euler import compare
from granjet.fields import axisym
from granjet.fields.budget import control_box
from granjet.fields.coarse import block_error
from granjet.fields.ejecta import STREAM_SUMS, ejecta_margin, ejecta_results
from granjet.fields.dumps import list_dumps, read_columns, wall_virial
from granjet.fields.h5io import write_fields
from granjet.fields.target import balance_with_errors, read_table, window_means
from granjet.rundir import (CONFIG_FILE, DUMPS_DIR, FIELDS_FILE, LEDGER_FILE, SUMMARY_FILE,
                            RunRecord, merge_summary_file, read_ledger)
from granjet.rundir.provenance import record
from granjet.rundir.summary import jet_section, simulation_summary

#: heights on the axis, in D_jet, where the packing fraction is reported
CENTRELINE_HEIGHTS = (1.5, 1.0, 0.5, 0.25)

#: the units of the round jet's numbers where they differ from the planar ones
UNITS_3D = {"target_force": "rho_jet U0^2 pi D_jet^2/4"}

#: the definitions of the round jet's numbers where they differ from the planar ones
DEFINITIONS_3D = {
    "temperature_warm": "mean T_G over valid bins with r < D_tar/2, 0 < y < D_tar/4",
    "temperature_hot": "mean T_G over valid bins within D_tar/8 of the disk's edge, above it",
    "temperature": "T_G = (K_rr + K_tt + K_yy)/3, K the kinetic stress about the local mean "
                   "velocity field (interpolated linearly between bin centres), over "
                   "rho_jet U0^2",
    "divergence": "|D_tar ((1/r) d(r u_r)/dr + du_y/dy) / U0| over valid bins within 1 D_jet "
                  "of the disk, inside the DEM jet (packing >= half the jet's)",
    "vorticity": "D_tar |du_r/dy - du_y/dr| / U0 (azimuthal), same bins as divergence",
    "p_max": "pressure on the disk in its central annulus r < D_tar/2 / annuli, from its "
             "contact forces (target.csv)",
    "target_force": "mean y force of the grains on the disk over the window (ledger), in "
                    "rho_jet U0^2 pi D_jet^2/4; _euler: the axisymmetric ideal fluid's",
    "psi0": "direction in the meridian plane of the momentum the sheet carries out of the "
            "closed surface made of the cylinder r = half width and the plane y = -depth of "
            "the planar control box (control_box: half width, depth, top in d), the contact "
            "stress across it counted: atan2(F_r, -F_y) (granjet.fields.axisym.flux_sums); "
            "exit_speed |F| / Mdot; flux_out that Mdot over rho_jet U0 pi D_jet^2/4; "
            "_euler: the axisymmetric ideal fluid's",
    "psi0_region": "the cone rule: direction in the meridian plane of the mass-weighted mean "
                   "velocity of mobile grains beyond the disk's edge (r > D_tar/2 + D_jet/4) "
                   "and below its surface by D_jet/4, moving away from the axis "
                   "(granjet.fields.axisym.cone_sums; the round jet's psi0 before "
                   "2026-12-18); exit_speed_region its speed",
    "momentum_closure": "target_force / (flux_in U0 - flux_out exit_speed cos Psi0 + "
                        "feed_force) - 1, fluxes over rho_jet U0 pi D_jet^2/4 (flux_in, "
                        "flux_out the engine's); _flux: with the measured axial momentum "
                        "flux out of psi0's closed surface (momentum_out_flux) in place of "
                        "flux_out exit_speed cos Psi0",
    "centreline_packing": "packing fraction at heights (D_jet) above the disk, within "
                          "D_jet/4 of the axis; feed: the jet's packing",
}


def window_files(run_dir: Path, info: RunRecord) -> list[tuple[int, Path]]:
    files = [(s, p) for s, p in list_dumps(run_dir / DUMPS_DIR)
             if info.avg_start_step <= s <= info.end_step]
    if not files:
        raise InputFileError(f"dump directory {run_dir / DUMPS_DIR}: no frame in the "
                             f"averaging window (steps {info.avg_start_step} to "
                             f"{info.end_step})")
    return files


def _frame(path: Path):
    """(pos, vel, mass, radius, virial trace, mobile, types, virial) of the dump at
    ``path``: the contact virial's trace for the fields and its six components (xx, yy,
    zz, xy, xz, yz) for the sheet's momentum flux, each with the disk's contact."""
    d = read_columns(path)
    pos = np.column_stack([d["x"], d["y"], d["z"]])
    vel = np.column_stack([d["vx"], d["vy"], d["vz"]])
    trace = d["sxx"] + d["syy"] + d["szz"]
    virial = np.column_stack([d[k] for k in ("sxx", "syy", "szz", "sxy", "sxz", "syz")])
    if "wfx" in d:  # the disk's contact: -(x - x_c) (x) F_wall, as a pair contact's virial
        wf = np.column_stack([d["wfx"], d["wfy"], d["wfz"]])
        wc = np.column_stack([d["wcx"], d["wcy"], d["wcz"]])
        # a grain stuck to a stick disk (type 2) is frozen in its overlap: its disk force
        # is a constant spring, not a load, so it gets no disk term (the planar rule,
        # granjet.fields.dumps)
        wall = wall_virial(pos, np.where((d["type"] != 2)[:, None], wf, 0.0), wc)
        trace = trace + (wall[:, 0] + wall[:, 1] + wall[:, 2])
        virial = virial + wall
    return pos, vel, d["mass"], d["radius"], trace, d["type"] == 1, d["type"], virial


def coarse_grain(files, grid: axisym.Grid, blocks: int, target_width: float,
                 jet_width: float, control):
    """Two passes over the frames: (sums per block (blocks, SUMS, ny, nr), cone sums per
    block (blocks, 3), frames per block, cone samples, the sheet's flux sums
    (:func:`granjet.fields.axisym.flux_sums` through the closed surface ``control`` =
    (radius, depth, top)) per block (blocks, 2, len(STREAM_SUMS)) and per frame)."""
    parts = np.array_split(np.arange(len(files)), blocks)
    sums = np.zeros((blocks, len(axisym.SUMS)) + grid.shape)
    cone = np.zeros((blocks, 3))
    flux = np.zeros((blocks, 2, len(STREAM_SUMS)))
    flux_frames = []
    samples = 0
    for b, idx in enumerate(parts):
        for k in idx:
            pos, vel, m, rad, trace, mobile, types, virial = _frame(files[k][1])
            sums[b] += axisym.frame_sums(grid, pos, vel, m, rad, trace)
            cone[b] += axisym.cone_sums(pos, vel, m, target_width, jet_width, mobile)
            f = axisym.flux_sums(pos, vel, m, types, virial, *control)
            flux[b] += f
            flux_frames.append(f)
            samples += int(np.count_nonzero(mobile))
    total = sums.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = axisym.mean_field(grid, total[2] / total[1], total[4] / total[1])
    k_dv2 = axisym.SUMS.index("mdv2")
    for b, idx in enumerate(parts):  # pass 2: fluctuations about the window's mean field
        for k in idx:
            pos, vel, m, rad = _frame(files[k][1])[:4]
            sums[b, k_dv2] = sums[b, k_dv2] + axisym.frame_sums(
                grid, pos, vel, m, rad, mean_field=mean)[k_dv2]
    return (sums, cone, np.array([len(i) for i in parts]), samples, flux,
            np.array(flux_frames))


def _regions(grid: axisym.Grid, D_tar: float, D_jet: float, packing, jet_packing) -> dict:
    R = 0.5 * D_tar
    rr, yy = np.meshgrid(grid.r, grid.y)
    inside = np.nan_to_num(packing) >= 0.5 * jet_packing
    return dict(
        warm=(rr < R) & (yy > 0) & (yy < 0.25 * D_tar),
        hot=(np.hypot(rr - R, yy) < D_tar / 8) & (yy > 0),
        near=(yy > 0) & (yy < D_jet) & (rr < R + D_jet) & inside,
        axis=rr < 0.25 * D_jet,
        # the planar dead zone's axis: within D_tar/8 of it (at least the first annulus)
        dead_axis=(rr < max(0.125 * D_tar, 0.5 * grid.bin_size + 1e-9)) & (yy > 0))


def _stat(values, how):
    v = np.abs(values[np.isfinite(values)])
    if v.size == 0:
        return math.nan
    return float(np.median(v)) if how == "median" else float(np.percentile(v, 90))


def headline(f: dict, regions: dict, grid: axisym.Grid, D_tar: float, euler=None,
             compare_region=None) -> dict:
    """The numbers of one set of fields (the window's or one block's); with ``euler`` (the
    ideal fluid on the bins) its rms and max differences over ``compare_region``."""
    def mean(field, region):
        v = field[region & f["valid"]]
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else math.nan

    near = regions["near"] & f["valid"]
    out = dict(temperature_warm=mean(f["temperature"], regions["warm"]),
               temperature_hot=mean(f["temperature"], regions["hot"]),
               divergence_median=_stat(f["divergence"][near], "median"),
               divergence_p90=_stat(f["divergence"][near], "p90"),
               vorticity_median=_stat(f["vorticity"][near], "median"),
               vorticity_p90=_stat(f["vorticity"][near], "p90"),
               dead_zone_height=dead_zone_height(f["speed"], regions["dead_axis"] & f["valid"],
                                                 grid.y, D_tar))
    if euler is not None:
        region = (compare_region & np.isfinite(f["speed"]) & np.isfinite(f["p_over_pmax"]))
        for key, value in compare.error_norms(f, euler, region).items():
            if key != "bins":
                out[f"euler_{key}"] = value
    return out


def centreline_errors(block_fields: list[dict], euler: dict, grid: axisym.Grid,
                      D_jet: float) -> dict:
    """Block errors of the centre-line profiles (speed, p/p_max) of
    :func:`granjet.euler.compare.centerline`; ``euler`` the ideal fluid on the bins."""
    if len(block_fields) < 2:
        return {}
    profiles = [compare.centerline(b, euler, grid, D_jet) for b in block_fields]
    return {key: np.array([block_error(v) for v in np.array([p[key] for p in profiles]).T])
            for key in ("speed", "p_over_pmax")}


def centreline_packing(packing, grid: axisym.Grid, D_jet: float, feed: float) -> dict:
    out = {}
    axis = grid.r < 0.25 * D_jet
    for h in CENTRELINE_HEIGHTS:
        row = int(np.argmin(np.abs(grid.y - h * D_jet)))
        v = packing[row, axis]
        v = v[np.isfinite(v)]
        out[f"{h:g}"] = float(v.mean()) if v.size else math.nan
    out["feed"] = feed
    return out


def disk_profile(run_dir: Path, info: RunRecord, blocks: int) -> dict | None:
    """The disk's pressure in its annuli over the window (target.csv), rho_jet U0^2."""
    table = read_table(run_dir)
    if table is None or table["force"].size == 0:
        return None
    rows = (table["step"] > info.avg_start_step) & (table["step"] <= info.end_step)
    force = table["force"][rows]
    if len(force) == 0:
        return None
    edges = np.asarray(info.target_strips, float)
    area = np.pi * np.diff(edges ** 2) * info.jet_density
    parts = np.array_split(force, min(blocks, len(force)))
    per = np.array([p.mean(axis=0) / area for p in parts])
    return dict(r=0.5 * (edges[1:] + edges[:-1]), pressure=force.mean(axis=0) / area,
                pressure_err=np.array([block_error(per[:, k]) for k in range(per.shape[1])]),
                force=float(force.mean(axis=0).sum()))


def analyze(run_dir, info: RunRecord, figures: bool = True) -> dict:
    """Analyse a round jet's run directory (the caller holds its lock); returns the numbers
    also stored under ``summary.json["analysis"]``."""
    run_dir = Path(run_dir)
    cfg = load_config(run_dir / CONFIG_FILE)
    an = cfg.analysis
    D_jet, D_tar = info.jet_width, info.target_width
    files = window_files(run_dir, info)
    blocks = min(an.blocks, len(files))
    xlo, xhi, ylo, yhi = info.box
    grid = axisym.Grid.make(xhi, ylo, min(yhi, info.flux_line + D_jet), an.bin_size)
    # the control box of the planar runs (granjet.fields.budget.control_box), its side
    # the cylinder r = half width: the closed surface of the sheet's momentum flux
    control = control_box(D_tar, D_jet, info.box)
    sums, cone_blocks, frames, samples, flux_blocks, flux_frames = coarse_grain(
        files, grid, blocks, D_tar, D_jet, control)
    rho = info.jet_density
    unit_flux = rho * jet_section(info)  # rho_jet U0 A

    def fields_of(s, n):
        return axisym.fields_from_sums(grid, s, n, rho, an.min_samples, D_tar)

    fields = fields_of(sums.sum(axis=0), int(frames.sum()))
    block_fields = [fields_of(sums[b], int(frames[b])) for b in range(blocks)]
    regions = _regions(grid, D_tar, D_jet, fields["packing_fraction"], info.packing_fraction)
    # the ideal fluid of the same ratio, inside the fluid on the bins (paper Fig. 4 in
    # (r, y)); p/p_max with the disk's p_max (its central annulus, target.csv) for the DEM
    sol = ideal.solve(D_tar / D_jet, "axisymmetric")
    euler = compare.euler_on_grid(sol.interior, grid, D_jet)
    profile = disk_profile(run_dir, info, blocks)
    p_max = float(profile["pressure"][0]) if profile is not None else math.nan
    for f in [fields] + block_fields:
        f["p_over_pmax"] = f["pressure"] / p_max
    region = compare.comparison_region(
        fields, euler, grid, jet_width=D_jet, target_width=D_tar,
        target_thickness=info.target_thickness, jet_packing=info.packing_fraction)
    numbers = headline(fields, regions, grid, D_tar, euler, region)
    per_block = [headline(b, regions, grid, D_tar, euler, region) for b in block_fields]
    out = {}
    for key, value in numbers.items():
        out[key] = value
        out[f"{key}_err"] = block_error([b[key] for b in per_block])
    # floors: the same statistics of a field of the same noise and no signal
    floor_ur = axisym.noise_floor_field([b["u_r"] for b in block_fields])
    floor_uy = axisym.noise_floor_field([b["u_y"] for b in block_fields])
    div0, vort0 = axisym.derivatives(grid, floor_ur, floor_uy)
    near = regions["near"] & fields["valid"]
    out.update(divergence_median_floor=_stat(div0[near] * D_tar, "median"),
               divergence_p90_floor=_stat(div0[near] * D_tar, "p90"),
               vorticity_median_floor=_stat(vort0[near] * D_tar, "median"),
               vorticity_p90_floor=_stat(vort0[near] * D_tar, "p90"))

    # Psi0 and the exit speed: the sheet's momentum flux out of the closed surface (the
    # planar rule in the meridian plane); the cone (region) rule beside it
    e = ejecta_results(flux_blocks, ejecta_margin(D_jet), int(frames.sum()),
                       frame_sums=flux_frames, method="flux")
    cone = axisym.cone_from_blocks(cone_blocks, samples)
    out.update(psi0_region_deg=cone.psi0_deg, psi0_region_err_deg=cone.psi0_err_deg,
               psi0_region_samples=cone.samples, exit_speed_region=cone.exit_speed,
               exit_speed_region_err=cone.exit_speed_err,
               flux_out=float(flux_blocks[:, :, 1].sum() / frames.sum() / unit_flux),
               flux_out_err=block_error(flux_blocks[:, :, 1].sum(axis=1) / frames) / unit_flux,
               control_box=[float(v) for v in control])
    out.update(euler_bins=int(region.sum()),
               dead_zone_height_euler=dead_zone_height(
                   euler["euler_speed"], regions["dead_axis"] & euler["euler_inside"], grid.y,
                   D_tar))
    out.update(psi0_deg=e.psi0_deg, psi0_err_deg=e.psi0_err_deg, psi0_samples=e.samples,
               psi0_euler_deg=sol.psi0_deg, exit_speed=e.exit_speed,
               exit_speed_err=e.exit_speed_err, psi0_method=e.method,
               **independent_errors(e),
               target_force_euler=sol.plate_force)
    out["centreline_packing"] = centreline_packing(fields["packing_fraction"], grid, D_jet,
                                                   info.packing_fraction)
    out["packing_fraction_jet"] = info.packing_fraction
    section = jet_section(info)
    unit = rho * section  # rho_jet U0^2 A
    if profile is not None:
        euler_p = np.interp(profile["r"] / D_jet, sol.plate_x, sol.plate_pressure)
        out.update(p_max=float(profile["pressure"][0]), p_max_err=float(profile["pressure_err"][0]),
                   target_face_force=profile["force"] / unit,
                   target_profile=dict(r=(profile["r"] / D_jet).tolist(),
                                       pressure=profile["pressure"].tolist(),
                                       pressure_err=profile["pressure_err"].tolist(),
                                       euler=euler_p.tolist(),
                                       units="r: D_jet, p: rho_jet U0^2"))
    if (run_dir / LEDGER_FILE).exists():
        ledger = read_ledger(run_dir)
        means = window_means(ledger, info.avg_start_step, info.end_step,
                             ("target_force", "feed_force"), blocks)
        sim = simulation_summary(run_dir)
        out.update(balance_with_errors(
            means, sim, exit_speed=e.exit_speed, exit_speed_err=e.exit_speed_err,
            psi0=e.psi0, jet_density=rho, jet_width=section))
        if "momentum_in" in out:
            # the same balance with the measured axial momentum flux out of the closed
            # surface (flux_sums) in place of Mdot_out u_exit cos Psi0
            m_out = -float(flux_blocks[:, :, 3].sum()) / frames.sum() / unit
            m_flux = out["momentum_in"] - m_out + out["feed_force"]
            out.update(momentum_out_flux=m_out,
                       momentum_closure_flux=out["target_force"] / m_flux - 1.0)
    steps = [s for s, _ in files]
    units = dict(UNITS, **UNITS_3D)
    definitions = dict(DEFINITIONS, **DEFINITIONS_3D)
    out.update(geometry="axisymmetric", frames_used=len(files), frames_dropped=0,
               dropped_steps=[], frames_in_window=len(files), window_steps=[steps[0], steps[-1]],
               window_time=[steps[0] * info.dt / info.time_unit,
                            steps[-1] * info.dt / info.time_unit],
               blocks=blocks, bin_size=an.bin_size, min_samples=an.min_samples,
               reader="numpy", fields_source="dumps", run_status=info.status,
               ideal_fluid=dict(psi0_deg=sol.psi0_deg, plate_force=sol.plate_force,
                                converged=bool(sol.converged), residual=sol.residual,
                                solver="granjet.euler.axisymmetric (boundary integral)"),
               units=units, definitions=definitions)

    prov = record(cfg)
    field_units = {
        "u_r": ("mean radial velocity", "U0"), "u_t": ("mean azimuthal velocity", "U0"),
        "u_y": ("mean axial velocity", "U0"), "speed": ("|(u_r, u_y)|", "U0"),
        "density": ("mass density", "grain mass / d^3"),
        "packing_fraction": ("volume fraction of grains (counted whole at their centres)",
                             "1"),
        "temperature": ("T_G = (K_rr + K_tt + K_yy)/3 about the local mean field",
                        "rho_jet U0^2"),
        "pressure": ("trace of the stress / 3 (contact + kinetic)", "rho_jet U0^2"),
        "divergence": ("(1/r) d(r u_r)/dr + du_y/dy", "U0/D_tar"),
        "vorticity": ("du_r/dy - du_y/dr", "U0/D_tar"),
        "valid": ("bin has >= min_samples grain samples", "1"),
        "p_over_pmax": ("pressure over the disk's p_max (its central annulus)", "p_max"),
        "euler_speed": ("ideal fluid |u|/U0 at the bin centre", "U0"),
        "euler_pressure": ("ideal fluid pressure", "rho U0^2"),
        "euler_p_over_pmax": ("ideal fluid p/p_max (p_max = 1/2)", "p_max"),
        "euler_inside": ("bin centre inside the ideal fluid", "1"),
        "compare_region": ("bins where DEM and the ideal fluid are compared", "1")}
    store = dict(fields, **euler, compare_region=region)
    h5 = write_fields(
        run_dir / FIELDS_FILE, grid.r, grid.y, store,
        block_sums={name: sums[:, k] for k, name in enumerate(axisym.SUMS)},
        frames_per_block=frames, field_attrs=field_units,
        attrs={"config_toml": prov["config_toml"], "config": prov["config"],
               "seed": prov["seed"], "versions": prov["versions"], "run": info.to_dict(),
               "geometry": "axisymmetric", "bin_size": an.bin_size, "jet_width": D_jet,
               "length_unit": "d (mean grain diameter): the x dataset is r (distance from "
                              "the jet's axis), y the axial coordinate",
               "steps": steps, "analysis": _jsonable(out)})
    out["fields_file"] = str(Path(h5).resolve())
    if figures:
        out["figures"] = [str(Path(p).resolve()) for p in _figures(
            run_dir, grid, store, block_fields, sol, info, out, prov)]
    out = _jsonable(out)
    merge_summary_file(run_dir / SUMMARY_FILE, {"analysis": out})
    return out



def _figures(run_dir: Path, grid: axisym.Grid, f: dict, block_fields, sol, info, numbers,
             prov) -> list[Path]:
    """fields_rz.png, and paper Fig. 4 in (r, y): speed_contours.png and
    pressure_contours.png against the axisymmetric ideal fluid (analysis.report's)."""
    from granjet.analysis import plots, report
    D_jet = info.jet_width
    paths = [plots.axisymmetric_figure(run_dir, grid, f, D_jet, numbers)]
    line = plots.provenance_line(run_dir.name, prov["seed"], prov["versions"])

    def save(fig, name):
        paths.append(plots.save(fig, run_dir / "figures" / f"{name}.png", line))

    surfaces = [(sol.free_surface_x, sol.free_surface_y),
                (sol.inner_surface_x, sol.inner_surface_y)]
    prof = compare.centerline(f, f, grid, D_jet)
    report.contour_figures(save, {"speed_contours", "pressure_contours"}, grid.r / D_jet,
                           grid.y / D_jet, f, prof, centreline_errors(block_fields, f, grid, D_jet),
                           feed=info.flux_line / D_jet, half=True, surfaces=surfaces,
                           target_ratio=info.target_width / D_jet,
                           thickness_ratio=info.target_thickness / D_jet, r_axis=True)
    return paths
