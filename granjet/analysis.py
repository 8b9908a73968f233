"""The analysis of a run directory: dumps -> fields -> Euler comparison -> outputs.

:func:`analyze` reads a run's dumps in its averaging window, coarse-grains them
(:class:`granjet.fields.CoarseGrain`), measures the ejecta angle
(:class:`granjet.ejecta.EjectaAngle`), compares with the exact Euler solution
(:mod:`granjet.compare`), writes ``fields.h5``, adds an ``"analysis"`` key to
``summary.json`` and makes the figures (:func:`report`). Each headline number comes with
an error bar from block averages: std over blocks / sqrt(blocks - 1); Psi0's and the
exit speed's are the largest of that, half the difference of the two sheets and the
per-frame series' correlation-time error (:data:`granjet.ejecta.ERROR_RULE`): blocks of
one run share one packing, and their scatter understated the seed-to-seed one.

Regions behind the headline numbers (all on the bin grid, lengths in d):

* ``temperature_warm``: mean T_G/(rho_jet U0^2) over valid bins with |x| < D_tar/2 and
  0 < y < D_tar/4 (the warm layer above the target);
* ``temperature_hot``: mean T_G over the valid bins within D_tar/8 of a target edge
  (+-D_tar/2, 0) and above the target surface, the hot spot (a mean over a fixed
  region: a maximum over noisy bins is biased upward);
* ``divergence_*``, ``vorticity_*``: median and 90th percentile of |D_tar div<u>/U0|
  and D_tar |curl<u>|/U0 over valid bins within 1 D_jet of the target and at least one
  bin inside the DEM jet (packing >= half the jet's);
* ``euler_*``: RMS and max of DEM - Euler in the comparison region of
  :mod:`granjet.compare`;
* ``p_max``: the pressure on the target at its centre, from the target's contact forces
  (:mod:`granjet.target`; the first strip of the profile), or, for dumps without them,
  the mean pressure of the bins beside x = 0 in the first row above the target;
* ``target_*``, ``momentum_*``, ``feed_load_fraction``: the target's load and the
  momentum balance (:mod:`granjet.target`);
* ``*_floor``: the same statistic on a field of the same noise and zero true value,
  built from the blocks (:func:`granjet.fields.noise_floor`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import compare
from .files import read_json
from .config import load as load_config
from .dumps import DumpSeries, list_dumps, parse_name, read_frame, resolve_reader
from .ejecta import ERROR_RULE, EjectaAngle, ejecta_results
from .errors import GranjetError, InputFileError
from . import fields as fields_mod
from .fields import FIELD_UNITS, SUMS, CoarseGrain, Grid, block_error, run_together
from .target import momentum_balance, read_table, target_profile, window_means
from . import insitu
from .insitu import WITH_DUMPS, WITH_INSITU
from .h5io import read_fields, write_fields
from .fmt import format_error
from .lock import RunLock, check_free
from .provenance import record
from .rundir import (ANALYSIS, CHECKPOINTS_DIR, CONFIG_FILE, DUMPS_DIR, FIELDS_FILE,
                     INSITU_FILE, LEDGER_FILE, RUN_FILE, RUN_KEYS, STATE_FILE, SUMMARY_FILE,
                     merge_summary_file)


FIGURES = ("snapshot", "temperature", "divergence", "vorticity", "speed_contours",
           "pressure_contours", "free_surface", "target_pressure")

#: Heights on the jet's axis, in D_jet, where the packing fraction is reported
CENTRELINE_HEIGHTS = (1.5, 1.0, 0.5, 0.25)


# -- inputs -----------------------------------------------------------------------------

def load_run_info(run_dir) -> dict:
    """run.json of a run directory, checked for the keys the analysis needs.

    Raises
    ------
    InputFileError
        If run.json is missing, not JSON, or lacks a key.
    """
    run_dir = Path(run_dir)
    if run_dir.is_file():
        if run_dir.suffix == ".toml":
            raise InputFileError(
                f"{run_dir}: a config file, not a run directory; simulate it first with "
                f"`granjet run {run_dir}` (which analyses it too, in runs/{run_dir.stem} "
                "unless --out says otherwise), then `granjet analyze RUN_DIR`")
        raise InputFileError(f"run directory {run_dir}: is a file, not a directory")
    if not run_dir.is_dir():
        raise InputFileError(f"run directory {run_dir}: not found")
    path = run_dir / RUN_FILE
    if not path.exists():
        raise InputFileError(f"run directory {run_dir}: not a granjet run directory "
                             "(no run.json)")
    info = read_json(path, "run file")
    missing = [k for k in RUN_KEYS if k not in info]
    if missing:
        raise InputFileError(f"run file {path}: missing key(s) {', '.join(missing)}")
    return info


def _jet_impact(target_ratio):
    from .euler import JetImpact

    return JetImpact(target_ratio)


# -- numbers ----------------------------------------------------------------------------

def _regions(grid: Grid, fields: dict, info: dict) -> dict:
    X, Y = grid.mesh()
    D_tar, D_jet = float(info["target_width"]), float(info["jet_width"])
    valid = fields["valid"]
    edge = fields_mod.edge_region(grid, D_tar, 0.125 * D_tar)  # fixed: not a max of noise
    thickness = float(info["target_thickness"])
    near = compare.distance_to_target(X, Y, D_tar, thickness) <= D_jet
    interior = compare.dem_jet(fields["packing_fraction"], float(info["packing_fraction"]),
                               grid, erode=1,
                               solid=compare.target_bins(grid, D_tar, thickness))
    # the axis: bins within D_tar/8 of x = 0 (at least the column beside it), above the target
    axis = (np.abs(X) < max(0.125 * D_tar, 0.5 * grid.bin_size + 1e-9)) & (Y > 0)
    return {"warm": valid & (np.abs(X) < 0.5 * D_tar) & (Y > 0) & (Y < 0.25 * D_tar),
            "hot": valid & edge, "near": valid & near & interior,
            "axis": axis, "axis_y": Y[:, 0], "D_tar": D_tar}


#: the speed (U0) below which the flow on the axis counts as the dead zone
DEAD_SPEED = 0.1


def dead_zone_height(speed, axis, y, D_tar: float, threshold: float = DEAD_SPEED) -> float:
    """Height above the target (in D_tar) at which the mean speed on the axis first
    reaches ``threshold`` U0, linear between bin centres and from speed 0 at the target's
    stagnation point (NaN if no bin is that fast); ``axis`` selects the bins, ``y`` the
    rows' centres."""
    cols = np.where(axis, speed, np.nan)
    rows = np.isfinite(cols).any(axis=1)
    if not rows.any():
        return math.nan
    with np.errstate(all="ignore"):
        profile = np.nanmean(cols[rows], axis=1)
    heights = np.asarray(y)[rows]
    fast = np.flatnonzero(profile >= threshold)
    if not fast.size:
        return math.nan
    k = fast[0]
    # the axis meets the target at a stagnation point: speed 0 at y = 0 on either target
    y0, s0 = (heights[k - 1], profile[k - 1]) if k else (0.0, 0.0)
    y1, s1 = heights[k], profile[k]
    return float((y0 + (threshold - s0) * (y1 - y0) / (s1 - s0)) / D_tar)


def _stat(values, how):
    v = values[np.isfinite(values)]
    if not v.size:
        return math.nan
    return float({"mean": np.mean, "max": np.max, "median": np.median,
                  "p90": lambda a: np.percentile(a, 90)}[how](v))


def headline(fields: dict, regions: dict, euler: dict, compare_region) -> dict:
    """Headline numbers of one set of fields (the window's or one block's)."""
    out = {
        "temperature_warm": _stat(fields["temperature"][regions["warm"]], "mean"),
        "temperature_hot": _stat(fields["temperature"][regions["hot"]], "mean"),
        "p_max": fields["p_max"],
        "dead_zone_height": dead_zone_height(fields["speed"], regions["axis"] & fields["valid"],
                                             regions["axis_y"], regions["D_tar"]),
    }
    for name in ("divergence", "vorticity"):
        a = np.abs(fields[name][regions["near"]])
        out[f"{name}_median"] = _stat(a, "median")
        out[f"{name}_p90"] = _stat(a, "p90")
    region = compare_region & np.isfinite(fields["speed"]) & np.isfinite(fields["p_over_pmax"])
    for key, value in compare.error_norms(fields, euler, region).items():
        if key != "bins":
            out[f"euler_{key}"] = value
    return out


# -- the pipeline -------------------------------------------------------------------------

def analyze(run_dir, complete_frames: bool = False, reader: str = "auto",
            figures: bool = True, source: str | None = None) -> dict:
    """Analyse a run directory.

    Parameters
    ----------
    run_dir : path
        Holds config.toml, run.json, dumps/dump.<step>.txt (or .txt.gz, .bin; or insitu.h5) and
        (optionally) summary.json.
    complete_frames : bool
        Skip broken dump frames (and count them) instead of failing.
    reader : {"auto", "mdanalysis", "numpy"}
        Dump reader (see :mod:`granjet.dumps`): "auto" reads binary dumps with numpy
        (MDAnalysis cannot read them) and text or gzip dumps with MDAnalysis; "numpy"
        reads every format, several times faster, to the same numbers.
    figures : bool
        Make the figures (run_dir/figures/).
    source : {None, "dumps", "insitu"}
        Where the fields' raw sums come from: the dump frames, or the sums the engine
        accumulated (insitu.h5, :mod:`granjet.insitu`); None: the in-situ sums if the
        run kept them (``output.fields`` = insitu or both), else the dumps.

    Returns
    -------
    dict
        The numbers also stored under ``summary.json["analysis"]``: headline values
        with ``_err`` error bars, ``psi0_deg`` (DEM) and ``psi0_euler_deg``, frame
        counts, and the output paths.

    Raises
    ------
    InputFileError
        For a missing or broken input; a broken dump names its file and step.
    """
    run_dir = Path(run_dir)
    load_run_info(run_dir)
    from .deck import import_deck_run  # a `granjet deck` run: its own ledger -> ledger.csv

    import_deck_run(run_dir)
    info = load_run_info(run_dir)
    # a live run says so first; a run with nothing to analyse fails before the lock file
    # is made (bad input writes nothing); then the lock itself settles any race
    check_free(run_dir)
    source = fields_source(run_dir, source)
    _check_window_reached(run_dir, info, source)
    with RunLock(run_dir, "granjet analyze"):
        return _analyze(run_dir, info, complete_frames, reader, figures, source)


#: where the fields' raw sums can come from (:func:`analyze`'s ``source``)
SOURCES = ("dumps", "insitu")


def fields_source(run_dir, source: str | None = None) -> str:
    """``source`` checked against what the run kept (its ``output.fields``), or, if None,
    the in-situ sums when the run kept them, else its dumps."""
    kept = load_config(Path(run_dir) / CONFIG_FILE).output.fields
    if source is None:
        return "insitu" if kept in WITH_INSITU else "dumps"
    if source not in SOURCES:
        raise GranjetError(f"--from {source!r}: must be one of {', '.join(SOURCES)}")
    if kept not in (WITH_INSITU if source == "insitu" else WITH_DUMPS):
        raise InputFileError(
            f"--from {source}: run directory {run_dir} has output.fields = {kept!r}, which "
            f"keeps no {'in-situ sums' if source == 'insitu' else 'per-grain dumps'}; "
            f"analyse it --from {'dumps' if source == 'insitu' else 'insitu'}")
    return source


def _check_window_reached(run_dir: Path, info: dict, source: str = "dumps") -> None:
    """A run stopped before its averaging window has nothing to analyse: say so."""
    if info.get("status") == "complete":
        return
    if source == "insitu":
        if (run_dir / INSITU_FILE).exists() and insitu.frames_in(run_dir / INSITU_FILE):
            return  # stopped inside the window: analyse the frames it has
    else:
        steps = [s for s, _ in list_dumps(run_dir / DUMPS_DIR)]
        if steps and steps[-1] >= int(info["avg_start_step"]):
            return  # stopped inside the window: analyse the frames it has
    unit = float(info["dt"]) / float(info.get("time_unit", info["target_width"]))
    reached = ""
    state = run_dir / CHECKPOINTS_DIR / STATE_FILE
    if state.exists():
        try:
            step = int(read_json(state, "checkpoint state").get("step"))
            reached = f" at t = {step * unit:.3g} D_tar/U0 (its last checkpoint)"
        except (InputFileError, TypeError, ValueError):
            reached = ""
    raise InputFileError(
        f"run directory {run_dir}: the run stopped{reached} before its averaging window, "
        f"which starts at t = {int(info['avg_start_step']) * unit:.3g} D_tar/U0; there are "
        f"no frames to analyse yet: resume it first with `granjet run --resume {run_dir}` "
        "(which analyses it when it is done)")


def _from_dumps(run_dir: Path, info: dict, cfg, complete_frames: bool, reader: str):
    """Coarse-grain the dump frames of the window: (coarse-grain results, ejecta results,
    blocks, frames in the window, {step: why} of the broken frames dropped, the reader
    used and the dumps' format)."""
    an = cfg.analysis
    D_jet, D_tar = float(info["jet_width"]), float(info["target_width"])
    series = DumpSeries(run_dir / DUMPS_DIR, dt=float(info["dt"]),
                        first_step=int(info["avg_start_step"]), last_step=int(info["end_step"]),
                        skip_broken=complete_frames, reader=reader)
    blocks = min(an.blocks, len(series))
    cg = CoarseGrain(series, info["box"], bin_size=an.bin_size, fold=an.fold, blocks=blocks,
                     min_samples=an.min_samples, rho_jet=float(info["jet_density"]),
                     target_width=D_tar, wall=cfg.target.kind)
    ej = EjectaAngle(series, D_tar, D_jet, blocks=blocks)
    try:
        run_together([cg, ej])
    except GranjetError:
        if series.dropped and len(series.dropped) == len(series):
            step, why = next(iter(series.dropped.items()))
            raise InputFileError(
                f"dump directory {run_dir / 'dumps'}: all {len(series)} frames in the window "
                f"are broken; the first, at step {step}: {why}") from None
        raise
    first = series.files[0][1]
    read = dict(reader=resolve_reader(reader, first), dump_format=parse_name(first.name)[1])
    return cg.results, ej.results, blocks, len(series), dict(series.dropped), read


def _from_insitu(run_dir: Path, info: dict, cfg):
    """The same from the sums the engine accumulated (insitu.h5): (coarse-grain results,
    ejecta results, blocks, frames summed, {}, no reader)."""
    path = run_dir / INSITU_FILE
    sums = insitu.InSituSums.load(path)
    grid, window = insitu.grid(info, cfg), insitu.window(info, cfg)
    margin = 0.25 * float(info["jet_width"])  # EjectaAngle's default
    if not (np.array_equal(sums.grid.x_edges, grid.x_edges)
            and np.array_equal(sums.grid.y_edges, grid.y_edges)
            and sums.grid.folded == grid.folded and sums.window == window
            and sums.margin == margin):
        raise InputFileError(
            f"in-situ sums {path}: made for another grid, window or ejecta margin than the "
            f"run's config.toml asks for now (analysis.bin_size, fold, blocks); they were "
            "binned during the run and cannot be rebinned: restore the config, or rerun")
    if sums.n_frames == 0:
        raise InputFileError(f"in-situ sums {path}: no frame summed yet")
    r = fields_mod.coarse_grain_results(
        sums.grid, sums.sums, sums.frames_per_block, steps=sums.steps, outside=sums.outside,
        min_samples=cfg.analysis.min_samples, rho_jet=float(info["jet_density"]),
        target_width=float(info["target_width"]), wall=cfg.target.kind)
    e = ejecta_results(sums.streams, sums.margin, sums.n_frames)
    return r, e, window.blocks, sums.n_frames, {}, dict(reader=None, dump_format=None)


def _analyze(run_dir: Path, info: dict, complete_frames: bool, reader: str,
             figures: bool, source: str = "dumps") -> dict:
    cfg = load_config(run_dir / CONFIG_FILE)
    an = cfg.analysis
    D_jet, D_tar = float(info["jet_width"]), float(info["target_width"])
    if source == "insitu":
        r, e, blocks, frames_in_window, dropped, read = _from_insitu(run_dir, info, cfg)
    else:
        r, e, blocks, frames_in_window, dropped, read = _from_dumps(
            run_dir, info, cfg, complete_frames, reader)
    grid, fields = r.grid, r.fields
    table = read_table(run_dir)
    load = (target_profile(table, info["target_strips"], int(info["avg_start_step"]),
                           int(info["end_step"]), blocks=blocks,
                           rho_jet=float(info["jet_density"]), folded=an.fold)
            if table is not None and "target_strips" in info else None)
    if load is not None and load.available:
        # p_max from the target's own contact forces at its centre: the first row of
        # bins above the target is half empty (grains sit a radius above it) and noisy
        _set_p_max(fields, load.centre_pressure)
        for block, p in zip(r.block_fields, load.block_centre_pressure):
            _set_p_max(block, p)

    jet = _jet_impact(D_tar / D_jet)
    euler = compare.euler_on_grid(jet, grid, D_jet)
    region = compare.comparison_region(
        fields, euler, grid, jet_width=D_jet, target_width=D_tar,
        target_thickness=float(info["target_thickness"]),
        jet_packing=float(info["packing_fraction"]))
    regions = _regions(grid, fields, info)
    numbers = headline(fields, regions, euler, region)
    per_block = [headline(b, regions, euler, region) for b in r.block_fields]

    out = {}
    for key, value in numbers.items():
        out[key] = value
        out[f"{key}_err"] = block_error([b[key] for b in per_block])
    out.update(psi0_deg=e.psi0_deg, psi0_err_deg=e.psi0_err_deg,
               psi0_right_deg=e.psi0_right_deg, psi0_left_deg=e.psi0_left_deg,
               psi0_samples=e.samples, psi0_euler_deg=math.degrees(jet.ejecta_angle),
               exit_speed=e.exit_speed, exit_speed_err=e.exit_speed_err,
               **_independent_errors(e),
               euler_bins=int(region.sum()),
               dead_zone_height_euler=dead_zone_height(
                   euler["euler_speed"], regions["axis"] & euler["euler_inside"].astype(bool),
                   regions["axis_y"], D_tar))
    floors = fields_mod.noise_floor(r.block_fields, grid, regions["near"], D_tar,
                                    frames=r.block_frames, wall=cfg.target.kind)
    out.update({f"{key}_floor": floors[key] for key in
                ("divergence_median", "divergence_p90", "vorticity_median", "vorticity_p90")})
    out["centreline_packing"] = centreline_packing(fields["packing_fraction"], grid, D_jet,
                                                   float(info["packing_fraction"]))
    out.update(_target_numbers(run_dir, info, load, e, jet, blocks))
    dem_lines = compare.dem_free_surface(fields["packing_fraction"], grid,
                                         float(info["packing_fraction"]), D_jet, D_tar,
                                         float(info["target_thickness"]))
    offset = compare.free_surface_offset(
        dem_lines, compare.euler_free_surfaces(jet), target_ratio=D_tar / D_jet,
        thickness_ratio=float(info["target_thickness"]) / D_jet)
    out.update(free_surface_offset_median=offset["median"],
               free_surface_offset_max=offset["max"])
    time_unit = float(info.get("time_unit", D_tar))
    steps = r.steps
    out.update(
        frames_used=r.n_frames, frames_dropped=len(dropped),
        dropped_steps=sorted(dropped), frames_in_window=frames_in_window,
        window_steps=[steps[0], steps[-1]],
        window_time=[steps[0] * float(info["dt"]) / time_unit,
                     steps[-1] * float(info["dt"]) / time_unit],
        blocks=blocks, bin_size=an.bin_size, fold=an.fold, min_samples=an.min_samples,
        reader=read["reader"], dump_format=read["dump_format"], fields_source=source,
        unavailable=_unavailable(cfg), run_status=info.get("status", "unknown"),
        units={"temperature": "rho_jet U0^2", "p_max": "rho_jet U0^2",
               "exit_speed": "U0", "target_force": "rho_jet U0^2 D_jet",
               "target_centre_pressure": "rho_jet U0^2", "euler_pressure": "rho_jet U0^2",
               "divergence": "U0/D_tar", "vorticity": "U0/D_tar", "euler_speed": "U0",
               "euler_p": "p/p_max", "psi0": "deg from the downward jet axis",
               "free_surface_offset": "D_jet", "window_time": "D_tar/U0",
               "dead_zone_height": "D_tar"},
        definitions=_DEFINITIONS)

    prov = record(cfg)
    store = dict(fields)
    store.pop("p_max")
    store.update(euler)
    store["compare_region"] = region
    units = dict(FIELD_UNITS)
    units.update(valid=("bin has >= min_samples grain samples", "1"),
                 euler_speed=("Euler |u|/U0 at the bin centre", "U0"),
                 euler_pressure=("Euler pressure", "rho U0^2"),
                 euler_p_over_pmax=("Euler p/p_max (p_max = 1/2)", "p_max"),
                 euler_inside=("bin centre inside the Euler fluid", "1"),
                 compare_region=("bins where DEM and Euler are compared", "1"))
    h5 = write_fields(
        run_dir / FIELDS_FILE, grid.x, grid.y, store,
        block_sums={name: r.sums[:, k] for k, name in enumerate(SUMS)},
        frames_per_block=r.frames_per_block, field_attrs=units,
        attrs={"config_toml": prov["config_toml"], "config": prov["config"],
               "seed": prov["seed"], "versions": prov["versions"], "run": info,
               "folded": int(grid.folded), "bin_size": grid.bin_size,
               # lengths here are in d; every figure divides them by D_jet
               "length_unit": "d (mean grain diameter): x, y, bin_size and every length "
                              "in this file",
               "jet_width": D_jet,
               "figure_length_unit": "D_jet: the figures show x/D_jet and y/D_jet "
                                     "(divide x and y by the jet_width attribute, in d)",
               "p_max": fields["p_max"], "steps": steps, "analysis": _jsonable(out)})
    # absolute: a relative path would be relative to wherever `analyze` was run from
    out["fields_file"] = str(Path(h5).resolve())
    if figures:
        out["figures"] = [str(Path(p).resolve())
                          for p in report(run_dir, complete_frames=complete_frames)]
    out = _jsonable(out)
    update_summary(run_dir / SUMMARY_FILE, out)
    return out


_DEFINITIONS = {
    "temperature_warm": "mean T_G over valid bins with |x| < D_tar/2, 0 < y < D_tar/4",
    "temperature_hot": "mean T_G over valid bins within D_tar/8 of a target edge, above it",
    "temperature": "T_G = (K_xx + K_yy)/2, K the kinetic stress about the local mean "
                   "velocity field (a mass-weighted linear fit of the velocity in each bin), "
                   "over rho_jet U0^2",
    "divergence": "|D_tar div<u>/U0| over valid bins within 1 D_jet of the target, "
                  "at least one bin inside the DEM jet (packing >= half the jet's)",
    "vorticity": "D_tar |curl<u>|/U0, same bins as divergence",
    "euler": "DEM - Euler over valid bins inside the Euler fluid, at least one bin inside "
             "the DEM jet, within 1 D_jet of the target",
    "p_max": "pressure on the target at its centre, from the target's contact forces on "
             "the strip |x| < bin_size (without wall columns in the dumps: the mean "
             "pressure of the bins beside x = 0 in the first row above the target)",
    "exit_speed": "speed of the mean velocity of the ejecta grains (those of psi0), in U0",
    "target_force": "mean y force of the grains on the target over the window, from the "
                    "ledger (averaged over steps), in rho_jet U0^2 D_jet; _euler: 1 - cos Psi0; "
                    "target_face_force: the sum of target_profile's strips (target.csv)",
    "target_profile": "pressure on the target in strips of x (its force on the grains "
                      "above it; on a stick target with what holds the stuck grains), "
                      "averaged over the steps of the window (target.csv), rho_jet U0^2",
    "feed_force": "mean y force holding the feed rigid takes (what fix setforce removes), "
                  "in rho_jet U0^2 D_jet; feed_load_fraction = feed_force / target_force",
    "momentum_closure": "target_force / (flux_in U0 - flux_out exit_speed cos Psi0 + "
                        "feed_force) - 1: the steady y-momentum balance of the grains below "
                        "the flux line",
    "floor": "_floor: the statistic of a field with the window mean's noise and no signal: "
             "balanced sign flips of the block fields about their mean",
    "centreline_packing": "packing fraction at heights (D_jet) above the target, within "
                          "D_jet/4 of the axis; feed: the jet's packing",
    "psi0": "direction of the mean velocity of mobile grains beyond the target edge and "
            "below its surface by D_jet/4, moving away from the axis",
    "free_surface_offset": "distance from points of the DEM half-packing contour within "
                           "1.5 D_jet of the target (and more than one bin from it, where "
                           "the contour traces the wall) to the Euler free streamlines",
    "dead_zone_height": "height above the target, in D_tar, at which the mean speed on "
                        "the axis (bins within D_tar/8 of it) first reaches 0.1 U0; _euler: "
                        "the same of the Euler field on the same bins",
    "errors": "_err: std over blocks / sqrt(blocks - 1), except psi0_err_deg and "
              "exit_speed_err (see psi0_error)",
    "psi0_error": "psi0_err_deg, exit_speed_err: " + ERROR_RULE + "; each estimate "
                  "under its own key (psi0_err_blocks_deg is the error bar before issue 20)",
}


def _independent_errors(e) -> dict:
    """The estimates behind psi0_err_deg and exit_speed_err (ejecta.ERROR_RULE), under
    their own keys; NaN where the ejecta results lack one (in-situ sums have no
    per-frame series)."""
    keys = ("psi0_err_blocks_deg", "psi0_err_sheets_deg", "psi0_err_frames_deg",
            "psi0_tau_frames", "exit_speed_err_blocks", "exit_speed_err_sheets",
            "exit_speed_err_frames")
    return {k: e.get(k, math.nan) for k in keys}


def _unavailable(cfg) -> dict:
    """What a run without per-grain dumps cannot give, and why (summary.json's
    ``unavailable``); {} for a run with dumps."""
    if cfg.output.fields in WITH_DUMPS:
        return {}
    why = (f"output.fields = {cfg.output.fields!r}: no per-grain dump frames were written "
           "(the fields and the ejecta angle come from the sums binned in the run)")
    return {"snapshot": f"the snapshot figure needs one; {why}",
            "frames": f"per-grain data (granjet.open_run(...).frames()); {why}"}


def _set_p_max(fields: dict, p_max: float) -> None:
    fields["p_max"] = p_max
    fields["p_over_pmax"] = fields["pressure"] / p_max if p_max else fields["pressure"] * np.nan


def centreline_packing(packing, grid: Grid, jet_width: float, feed: float) -> dict:
    """Packing fraction on the jet's axis at :data:`CENTRELINE_HEIGHTS` (D_jet above the
    target): mean over the row of bins holding that height, within D_jet/4 of the axis;
    ``feed`` is the packing the jet is made of."""
    out = {"feed": float(feed)}
    X, Y = grid.mesh()
    h = grid.bin_size
    for height in CENTRELINE_HEIGHTS:
        y = height * jet_width
        row = (np.abs(X) < 0.25 * jet_width) & (Y - h / 2 <= y) & (y < Y + h / 2)
        out[f"{height:g}"] = float(np.mean(packing[row])) if row.any() else math.nan
    return out


def _target_numbers(run_dir: Path, info: dict, load, ejecta, jet, blocks: int) -> dict:
    """The target's load against Euler's, and the momentum balance (granjet.target)."""
    from .run import simulation_summary
    from .rundir import read_ledger

    rho, D_jet = float(info["jet_density"]), float(info["jet_width"])
    unit = rho * D_jet  # rho_jet U0^2 D_jet
    out = {"target_force_euler": float(jet.plate_force())}
    if load is not None and load.available:
        out.update(target_centre_pressure=load.centre_pressure,
                   target_centre_pressure_err=load.centre_pressure_err,
                   target_face_force=load.force / unit,
                   target_face_force_err=load.force_err / unit)
        xs = load.x / D_jet
        euler_p = np.asarray(jet.plate_pressure(xs), float)
        d = load.pressure - euler_p
        ok = np.isfinite(d)
        out["target_pressure_rms"] = float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() \
            else math.nan
        out["target_profile"] = dict(x=xs.tolist(), pressure=load.pressure.tolist(),
                                     pressure_err=load.pressure_err.tolist(),
                                     euler=euler_p.tolist(), units="x: D_jet, p: rho_jet U0^2")
    if not (run_dir / LEDGER_FILE).exists():
        return out  # dumps without a run (a synthetic or copied directory)
    ledger = read_ledger(run_dir)
    means = window_means(ledger, int(info["avg_start_step"]), int(info["end_step"]),
                         ("target_force", "feed_force"), blocks)
    sim = simulation_summary(run_dir)
    if "flux_in" not in sim or not np.isfinite(means["target_force"]):
        return out
    balance = momentum_balance(
        target_force=means["target_force"], feed_force=means["feed_force"],
        flux_in=sim["flux_in"], flux_out=sim["flux_out"], exit_speed=ejecta.exit_speed,
        psi0=ejecta.psi0, jet_density=rho, jet_width=D_jet)
    out.update(balance)
    out["target_force_err"] = means["target_force_err"] / unit
    out["feed_force_err"] = means["feed_force_err"] / unit
    # the load fraction's error, from the feed force's (the target force is far better
    # known); the closure's from the target force's and the exit speed's
    f_t = balance["target_force"]
    out["feed_load_fraction_err"] = out["feed_force_err"] / f_t if f_t else math.nan
    out["momentum_closure_err"] = (1 + balance["momentum_closure"]) * math.hypot(
        out["target_force_err"] / f_t if f_t else math.nan,
        ejecta.exit_speed_err * balance["momentum_out"] / ejecta.exit_speed
        / balance["momentum_flux"])
    return out


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None  # JSON has no NaN
    return obj


def update_summary(path, analysis: dict) -> Path:
    """Set ``summary.json["analysis"]``, keeping every other key; atomic.

    Raises
    ------
    InputFileError
        If an existing summary.json is not a JSON object.
    """
    path = Path(path)
    merge_summary_file(path, {ANALYSIS: analysis})
    return path


# -- figures --------------------------------------------------------------------------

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
    from . import plots

    wanted = set(FIGURES if only is None else only)
    unknown = wanted - set(FIGURES)
    if unknown:
        raise GranjetError(f"unknown figure(s) {', '.join(sorted(unknown))}; "
                           f"choose from {', '.join(FIGURES)}")
    run_dir = Path(run_dir)
    info = load_run_info(run_dir)
    x, y, f, attrs = read_fields(run_dir / FIELDS_FILE)
    config = attrs.get("config") if isinstance(attrs.get("config"), dict) else {}
    if config.get("output", {}).get("fields") == "insitu" and "snapshot" in wanted:
        if only is not None:
            raise GranjetError(f"snapshot of {run_dir}: the run kept no per-grain dumps "
                               "(output.fields = 'insitu'), so there is no frame to draw")
        wanted.discard("snapshot")
    D_jet, D_tar = float(info["jet_width"]), float(info["target_width"])
    thickness = float(info["target_thickness"])
    ratio, thick = D_tar / D_jet, thickness / D_jet
    half = bool(attrs.get("folded", 1))
    prov = plots.provenance_line(run_dir.name, attrs.get("seed"), attrs.get("versions", {}))
    out_dir = run_dir / "figures"
    xs, ys = x / D_jet, y / D_jet
    feed = flux_line(info, attrs)
    geo = dict(target_ratio=ratio, thickness_ratio=thick)
    grid = _grid_from_centres(x, y, half)
    # the colour limits come from the jet's interior: one bin inside the half-packing
    # contour, so the few grains of a free-surface bin do not set the range
    interior = f["valid"] & compare.dem_jet(f["packing_fraction"],
                                            float(info["packing_fraction"]), grid, erode=1,
                                            solid=compare.target_bins(grid, D_tar, thickness))
    numbers = attrs.get("analysis") if isinstance(attrs.get("analysis"), dict) else {}
    paths = []

    def save(ax, name):
        paths.append(plots.save(ax, out_dir / f"{name}.png", prov))

    if "snapshot" in wanted:
        frame = _last_frame(run_dir, float(info["dt"]), complete_frames)
        t = frame.time / float(info.get("time_unit", D_tar))
        save(plots.snapshot(frame.pos, frame.vel, frame.radius, frame.types,
                            jet_width=D_jet, flux_line=feed,
                            title=f"step {frame.step}, t = {t:.2f} D_tar/U0", **geo),
             "snapshot")
    if "temperature" in wanted:
        save(plots.field_map(xs, ys, f["temperature"], label="T_G / (rho_jet U0^2)",
                             title="granular temperature", log=True, cmap="magma",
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
    if "target_pressure" in wanted and numbers.get("target_profile"):
        tp = numbers["target_profile"]
        save(plots.target_pressure(
            tp["x"], tp["pressure"], tp["pressure_err"], tp["euler"],
            title=f"pressure on the target (force {_fmt(numbers.get('target_force'))}, "
                  f"Euler {_fmt(numbers.get('target_force_euler'))} rho_jet U0^2 D_jet)"),
            "target_pressure")

    jet = _jet_impact(ratio)
    surfaces = compare.euler_free_surfaces(jet)
    # fields.h5 holds the DEM fields and the Euler ones (euler_*) side by side
    prof = compare.centerline(f, f, grid, D_jet)
    prof_err = _centreline_errors(run_dir, f, grid, info, attrs)
    for key, levels, label, name in (
            ("speed", plots.SPEED_LEVELS, "|u| / U0", "speed_contours"),
            ("p_over_pmax", plots.PRESSURE_LEVELS, "p / p_max", "pressure_contours")):
        if name in wanted:
            fig, (a1, a2) = _map_and_profile(xs, ys, f[key], feed, ratio, thick, half)
            plots.contours(xs, ys, f[key], f[f"euler_{key}"], levels=levels, half=half,
                           free_surface=surfaces, flux_line=feed, ax=a1,
                           title=f"{label}: DEM solid, Euler dashed", **geo)
            plots.centreline({"y": prof["y"], "dem": prof[key], "euler": prof[f"euler_{key}"],
                              "dem_err": prof_err.get(key)}, label=label, flux_line=feed,
                             ax=a2)
            save(fig, name)
    if "free_surface" in wanted:
        dem_lines = compare.dem_free_surface(f["packing_fraction"], grid,
                                             float(info["packing_fraction"]), D_jet, D_tar,
                                             thickness)
        # near the target only (as compared in the analysis): not the jet's top edge,
        # nor where the contour follows the domain's side or bottom (grains leave there)
        h, box = grid.bin_size, [float(v) for v in info["box"]]
        inner = ((box[0] + h) / D_jet, (box[1] - h) / D_jet, (box[2] + h) / D_jet, np.inf)
        dem_lines = plots.near_target(dem_lines, box=inner, **geo)
        save(plots.free_surface(dem_lines, surfaces, half=half, **geo,
                                title="free surface within 1.5 D_jet of the target"),
             "free_surface")
    return paths


def flux_line(info: dict, attrs: dict | None = None):
    """Height of the flux line (the rigid feed's lower edge) in D_jet: run.json's
    ``flux_line`` (d), else the config's ``domain.upstream``; None if neither is known."""
    if info.get("flux_line") is not None:
        return float(info["flux_line"]) / float(info["jet_width"])
    cfg = (attrs or {}).get("config")
    upstream = cfg.get("domain", {}).get("upstream") if isinstance(cfg, dict) else None
    return None if upstream is None else float(upstream)


def _map_and_profile(xs, ys, dem, feed, ratio, thick, half):
    """A figure for a contour map (sized to the jet) beside its centre-line profile."""
    from . import plots

    width = 2 * xs[-1] if half else xs[-1] - xs[0]
    top = ys[np.isfinite(dem).any(axis=1)].max() if np.isfinite(dem).any() else ys[-1]
    height = (feed + 0.5 if feed is not None and feed < ys[-1] else top) - min(ys[0], -thick)
    map_w = plots.map_size((0, width, 0, height), extra=0.9)[0]
    return plots.figure(1, 2, figsize=(map_w + 3.6, 5.4),
                        gridspec_kw={"width_ratios": [map_w, 3.4]})


def _centreline_errors(run_dir: Path, f: dict, grid: Grid, info: dict, attrs: dict) -> dict:
    """Block errors of the centre-line profiles (``speed``, ``p_over_pmax``), each shape
    (n,) as :func:`granjet.compare.centerline`'s rows; {} without block sums.

    Each block's fields are derived from its raw sums on the window's bins; p/p_max of a
    block divides by the window's p_max (its own error is a common scale, quoted with
    the numbers), so the band is the scatter of the pressure field itself."""
    from .h5io import read_block_sums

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
        b = fields_mod.derive(s, int(n), grid, rho_jet=float(info["jet_density"]),
                              target_width=float(info["target_width"]), valid=f["valid"],
                              wall=wall)
        b["p_over_pmax"] = b["pressure"] / p_max
        profiles.append(compare.centerline(b, f, grid, float(info["jet_width"])))
    if len(profiles) < 2:
        return {}
    return {key: np.array([block_error(v) for v in np.array([p[key] for p in profiles]).T])
            for key in ("speed", "p_over_pmax")}


def load_analysis(run_dir) -> tuple[dict, dict]:
    """(run.json, summary.json["analysis"]) of an analysed run.

    Raises
    ------
    InputFileError
        If the run has not been analysed.
    """
    run_dir = Path(run_dir)
    info = load_run_info(run_dir)
    path = run_dir / SUMMARY_FILE
    summary = read_json(path, "summary file") if path.exists() else {}
    analysis = summary.get(ANALYSIS)
    if not isinstance(analysis, dict):
        raise InputFileError(f"summary file {path}: no analysis (run `granjet analyze "
                             f"{run_dir}` first)")
    return info, analysis


def _grid_from_centres(x, y, folded) -> Grid:
    h = float(x[1] - x[0]) if len(x) > 1 else float(y[1] - y[0])
    return Grid(np.append(x - h / 2, x[-1] + h / 2), np.append(y - h / 2, y[-1] + h / 2),
                bool(folded))


# -- CLI ------------------------------------------------------------------------------

def _fmt(value, err=None, spec=".3g"):
    if value is None:
        return "n/a"
    if err is not None:
        return format_error(value, err)
    return format(value, spec)


def print_numbers(a: dict) -> None:
    """The headline numbers of an analysis dict, one per line."""
    print(f"frames used          : {a['frames_used']} of {a['frames_in_window']} in the "
          f"window (dropped {a['frames_dropped']})"
          + (", binned in the run (in-situ)" if a.get("fields_source") == "insitu" else ""))
    if a.get("frames_dropped"):
        print(f"dropped              : {a['frames_dropped']} broken frame(s): steps "
              + ", ".join(str(s) for s in a.get("dropped_steps", [])))
    print(f"ejecta angle Psi0    : DEM {_fmt(a['psi0_deg'], a['psi0_err_deg'], '.2f')} deg, "
          f"Euler {_fmt(a['psi0_euler_deg'], None, '.2f')} deg")
    print(f"T_G/(rho U0^2)       : warm {_fmt(a['temperature_warm'], a['temperature_warm_err'])}"
          f", hottest {_fmt(a['temperature_hot'], a['temperature_hot_err'])}")
    for name in ("divergence", "vorticity"):
        print(f"{name:<21}: median {_fmt(a[f'{name}_median'], a[f'{name}_median_err'])} "
              f"(floor {_fmt(a.get(f'{name}_median_floor'))}), "
              f"90% {_fmt(a[f'{name}_p90'], a[f'{name}_p90_err'])} "
              f"(floor {_fmt(a.get(f'{name}_p90_floor'))}) (U0/D_tar)")
    print(f"DEM - Euler speed    : rms {_fmt(a['euler_speed_rms'], a['euler_speed_rms_err'])}, "
          f"max {_fmt(a['euler_speed_max'], a['euler_speed_max_err'])} "
          f"({a['euler_bins']} bins)")
    print(f"DEM - Euler p/p_max  : rms {_fmt(a['euler_p_rms'], a['euler_p_rms_err'])}, "
          f"max {_fmt(a['euler_p_max_abs'], a['euler_p_max_abs_err'])} "
          f"(p_max {_fmt(a['p_max'], a.get('p_max_err'))} rho_jet U0^2)")
    print(f"DEM - Euler p        : rms {_fmt(a['euler_pressure_rms'], a['euler_pressure_rms_err'])}"
          " rho_jet U0^2")
    print(f"exit speed           : {_fmt(a.get('exit_speed'), a.get('exit_speed_err'))} U0")
    if a.get("target_force") is not None:
        print(f"force on the target  : {_fmt(a['target_force'], a.get('target_force_err'))} "
              f"rho_jet U0^2 D_jet (Euler {_fmt(a['target_force_euler'])})")
        feed = _fmt(a["feed_load_fraction"], a.get("feed_load_fraction_err"))
        print(f"feed load            : {feed} of the target force")
        closure = _fmt(a["momentum_closure"], a.get("momentum_closure_err"))
        print(f"momentum closure     : {closure}")
    cp = a.get("centreline_packing") or {}
    if cp:
        print("packing on the axis  : " + ", ".join(
            f"{k} {_fmt(v)}" if k == "feed" else f"{k} D_jet {_fmt(v)}" for k, v in cp.items()))
    print(f"free surface offset  : median {_fmt(a['free_surface_offset_median'])}, "
          f"max {_fmt(a['free_surface_offset_max'])} D_jet")


def analyze_cli(args) -> int:
    """``granjet analyze RUN_DIR [--complete-frames] [--from dumps|insitu] [--reader R]``."""
    a = analyze(args.run_dir, complete_frames=getattr(args, "complete_frames", False),
                reader=getattr(args, "reader", None) or "auto",
                source=getattr(args, "source", None))
    print_numbers(a)
    print(f"fields               : {a['fields_file']}")
    for p in a.get("figures", []):
        print(f"figure               : {p}")
    return 0


def report_cli(args) -> int:
    """``granjet report RUN_DIR``."""
    run_dir = Path(args.run_dir)
    load_run_info(run_dir)
    _, _, _, attrs = read_fields(run_dir / FIELDS_FILE)
    if isinstance(attrs.get("analysis"), dict):
        print_numbers(attrs["analysis"])
    for p in report(run_dir):
        print(f"figure               : {p}")
    return 0
