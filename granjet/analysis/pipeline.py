"""The analysis of a run directory: dumps -> fields -> Euler comparison -> outputs.

:func:`analyze` reads a run's dumps in its averaging window, coarse-grains them
(:class:`granjet.fields.coarse.CoarseGrain`), measures the ejecta angle
(:class:`granjet.fields.ejecta.EjectaAngle`), compares with the exact Euler solution
(:mod:`granjet.euler.compare`), writes ``fields.h5``, adds an ``"analysis"`` key to
``summary.json`` and makes the figures (:func:`report`). Each headline number comes with
an error bar from block averages: std over blocks / sqrt(blocks - 1); Psi0's and the
exit speed's are the largest of that, half the difference of the two sheets and the
per-frame series' correlation-time error (:data:`granjet.fields.ejecta.ERROR_RULE`):
blocks of one run share one packing, and their scatter understated the seed-to-seed one.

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
  :mod:`granjet.euler.compare`;
* ``p_max``: the pressure on the target at its centre, from the target's contact forces
  (:mod:`granjet.fields.target`; the first strip of the profile), or, for dumps without them,
  the mean pressure of the bins beside x = 0 in the first row above the target;
* ``target_*``, ``momentum_*``, ``feed_load_fraction``: the target's load and the
  momentum balance (:mod:`granjet.fields.target`);
* ``*_floor``: the same statistic on a field of the same noise and zero true value,
  built from the blocks (:func:`granjet.fields.coarse.noise_floor`).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from granjet.analysis.numbers import DEFINITIONS, UNITS
from granjet.config import load as load_config
from granjet.engines.deck_run import import_deck_run
from granjet.errors import GranjetError, InputFileError, arg
from granjet.euler import JetImpact, compare
from granjet.fields import coarse as fields_mod
from granjet.fields import insitu
from granjet.fields.budget import ControlBudget, mean_flow_outflux
from granjet.fields.dissipation import CHANNELS
from granjet.fields.coarse import FIELD_UNITS, SUMS, CoarseGrain, Grid, block_error, run_together
from granjet.fields.dumps import DumpSeries, list_dumps, parse_name, resolve_reader
from granjet.fields.ejecta import EjectaAngle, ejecta_margin, ejecta_results, sheet_thickness
from granjet.fields.h5io import write_fields
from granjet.fields.insitu import WITH_DUMPS, WITH_INSITU
from granjet.fields.target import balance_with_errors, read_table, target_profile, window_means
from granjet.files import read_json
from granjet.rundir import (ANALYSIS, CHECKPOINTS_DIR, CONFIG_FILE, DUMPS_DIR,
                            ENERGY_PROBE_FILE, FIELDS_FILE, INSITU_FILE, LEDGER_FILE,
                            STATE_FILE, SUMMARY_FILE, RunRecord, merge_summary_file,
                            read_ledger, read_run, read_summary)
from granjet.rundir.lock import RunLock, check_free
from granjet.rundir.provenance import record
from granjet.rundir.summary import simulation_summary
from granjet.analysis.report import report

#: Heights on the jet's axis, in D_jet, where the packing fraction is reported
CENTRELINE_HEIGHTS = (1.5, 1.0, 0.5, 0.25)


# -- inputs -----------------------------------------------------------------------------

def load_run_info(run_dir) -> RunRecord:
    """The run record of a run directory; a config file given instead is named as one.

    Raises
    ------
    InputFileError
        If ``run_dir`` is no run directory, or its run.json is missing, broken or lacks a
        key.
    """
    run_dir = Path(run_dir)
    if run_dir.is_file() and run_dir.suffix == ".toml":
        raise InputFileError(
            f"{run_dir}: a config file, not a run directory; simulate it first with "
            f"`granjet run {run_dir}` (which analyses it too, in runs/{run_dir.stem} "
            "unless --out says otherwise), then `granjet analyze RUN_DIR`")
    return read_run(run_dir)


# -- numbers ----------------------------------------------------------------------------

def _regions(grid: Grid, fields: dict, info: dict) -> dict:
    X, Y = grid.mesh()
    D_tar, D_jet = info.target_width, info.jet_width
    valid = fields["valid"]
    edge = fields_mod.edge_region(grid, D_tar, 0.125 * D_tar)  # fixed: not a max of noise
    thickness = info.target_thickness
    near = compare.distance_to_target(X, Y, D_tar, thickness) <= D_jet
    interior = compare.dem_jet(fields["packing_fraction"], info.packing_fraction,
                               grid, erode=1,
                               solid=compare.target_bins(grid, D_tar, thickness))
    # the axis: bins within D_tar/8 of x = 0 (at least the column beside it), above the target
    axis = (np.abs(X) < max(0.125 * D_tar, 0.5 * grid.bin_size + 1e-9)) & (Y > 0)
    return {"warm": valid & (np.abs(X) < 0.5 * D_tar) & (Y > 0) & (Y < 0.25 * D_tar),
            "hot": valid & edge, "near": valid & near & interior,
            "axis": axis, "axis_y": Y[:, 0], "D_tar": D_tar, "D_jet": D_jet,
            "feed": info.flux_line}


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


#: the DEM's speed on the axis departs from Euler's where the two differ by more than
#: this (U0): well above the block error of the axis speed (a few 1e-3 U0 at 20 d)
DEPARTURE_SPEED = 0.02
#: heights on the axis (D_jet) over which the centre-line pressure excess is averaged:
#: above the stagnation region, where the DEM jet was seen to decelerate before Euler's
EXCESS_HEIGHTS = (1.0, 1.6)


def axis_profile(field, axis):
    """The mean of ``field`` over the ``axis`` bins of each row (NaN for a row with none)."""
    cols = np.where(axis, field, np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # rows without an axis bin
        return np.nanmean(cols, axis=1)


def departure_height(dem, euler, y, below, threshold: float = DEPARTURE_SPEED) -> float:
    """Where, coming down the axis from ``below`` (the flux line), ``|dem - euler|`` first
    exceeds ``threshold``: the height (``y``'s unit), linear between the rows' centres;
    NaN if it never does (or the profiles have no row below ``below``)."""
    y, dem, euler = (np.asarray(v, float) for v in (y, dem, euler))
    ok = (y < below) & np.isfinite(dem) & np.isfinite(euler)
    order = np.argsort(-y[ok])
    heights, gap = y[ok][order], np.abs(dem - euler)[ok][order]
    over = np.flatnonzero(gap > threshold)
    if not over.size:
        return math.nan
    k = over[0]
    if k == 0:
        return float(heights[0])  # departed already at the highest row
    y0, g0, y1, g1 = heights[k - 1], gap[k - 1], heights[k], gap[k]
    return float(y0 + (threshold - g0) * (y1 - y0) / (g1 - g0))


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
    # the mu(I) picture near the target: the effective friction and the inertial number
    for name in ("mu_eff", "inertial_number"):
        out[f"{name}_median"] = _stat(fields[name][regions["near"]], "median")
    # the early deceleration: where the axis speed leaves Euler's, and the pressure excess
    axis = regions["axis"] & fields["valid"] & euler["euler_inside"].astype(bool)
    D_jet = regions["D_jet"]
    out["axis_departure_height"] = departure_height(
        axis_profile(fields["speed"], axis), axis_profile(euler["euler_speed"], axis),
        regions["axis_y"] / D_jet, regions["feed"] / D_jet)
    y = regions["axis_y"] / D_jet
    rows = (y >= EXCESS_HEIGHTS[0]) & (y <= EXCESS_HEIGHTS[1])
    excess = axis_profile(fields["pressure"] - euler["euler_pressure"], axis)[rows]
    out["axis_pressure_excess"] = _stat(excess, "mean")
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
        Dump reader (see :mod:`granjet.fields.dumps`): "auto" reads binary dumps with numpy
        (MDAnalysis cannot read them) and text or gzip dumps with MDAnalysis; "numpy"
        reads every format, several times faster, to the same numbers.
    figures : bool
        Make the figures (run_dir/figures/).
    source : {None, "dumps", "insitu"}
        Where the fields' raw sums come from: the dump frames, or the sums the engine
        accumulated (insitu.h5, :mod:`granjet.fields.insitu`); None: the in-situ sums if the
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
    import_deck_run(run_dir)  # a `granjet deck` run: its own ledger -> ledger.csv
    info = load_run_info(run_dir)
    # a live run says so first; a run with nothing to analyse fails before the lock file
    # is made (bad input writes nothing); then the lock itself settles any race
    check_free(run_dir)
    source = fields_source(run_dir, source)
    _check_window_reached(run_dir, info, source)
    with RunLock(run_dir, "granjet analyze"):
        if load_config(run_dir / CONFIG_FILE).axisymmetric:  # a round jet: (r, y) fields
            from granjet.analysis import axisymmetric

            return axisymmetric.analyze(run_dir, info, figures=figures)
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
        raise GranjetError(f"{arg('source')} {source!r}: must be one of {', '.join(SOURCES)}")
    if kept not in (WITH_INSITU if source == "insitu" else WITH_DUMPS):
        raise InputFileError(
            f"{arg('source')} {source}: run directory {run_dir} has output.fields = "
            f"{kept!r}, which "
            f"keeps no {'in-situ sums' if source == 'insitu' else 'per-grain dumps'}; "
            f"analyse it {arg('source')} {'dumps' if source == 'insitu' else 'insitu'}")
    return source


def _check_window_reached(run_dir: Path, info: dict, source: str = "dumps") -> None:
    """A run stopped before its averaging window has nothing to analyse: say so."""
    if info.status == "complete":
        return
    if source == "insitu":
        if (run_dir / INSITU_FILE).exists() and insitu.frames_in(run_dir / INSITU_FILE):
            return  # stopped inside the window: analyse the frames it has
    else:
        steps = [s for s, _ in list_dumps(run_dir / DUMPS_DIR)]
        if steps and steps[-1] >= info.avg_start_step:
            return  # stopped inside the window: analyse the frames it has
    unit = info.dt / info.time_unit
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
        f"which starts at t = {info.avg_start_step * unit:.3g} D_tar/U0; there are "
        f"no frames to analyse yet: resume it first with `granjet run --resume {run_dir}` "
        "(which analyses it when it is done)")


def _from_dumps(run_dir: Path, info: dict, cfg, complete_frames: bool, reader: str):
    """Coarse-grain the dump frames of the window: (coarse-grain results, ejecta results,
    blocks, frames in the window, {step: why} of the broken frames dropped, the reader
    used and the dumps' format)."""
    an = cfg.analysis
    D_jet, D_tar = info.jet_width, info.target_width
    series = DumpSeries(run_dir / DUMPS_DIR, dt=info.dt,
                        first_step=info.avg_start_step, last_step=info.end_step,
                        skip_broken=complete_frames, reader=reader)
    blocks = min(an.blocks, len(series))
    cg = CoarseGrain(series, info.box, bin_size=an.bin_size, fold=an.fold, blocks=blocks,
                     min_samples=an.min_samples, rho_jet=info.jet_density,
                     target_width=D_tar, wall=cfg.target.kind)
    ej = EjectaAngle(series, D_tar, D_jet, blocks=blocks, box=info.box)  # the flux
    ej_region = EjectaAngle(series, D_tar, D_jet, blocks=blocks)
    budget = ControlBudget(series, D_tar, D_jet, info.box, blocks=blocks)
    try:
        run_together([cg, ej, ej_region, budget])
    except GranjetError:
        if series.dropped and len(series.dropped) == len(series):
            step, why = next(iter(series.dropped.items()))
            raise InputFileError(
                f"dump directory {run_dir / 'dumps'}: all {len(series)} frames in the window "
                f"are broken; the first, at step {step}: {why}") from None
        raise
    first = series.files[0][1]
    read = dict(reader=resolve_reader(reader, first), dump_format=parse_name(first.name)[1],
                budget=budget.results, ejecta_region=ej_region.results)
    return cg.results, ej.results, blocks, len(series), dict(series.dropped), read


def _from_insitu(run_dir: Path, info: dict, cfg):
    """The same from the sums the engine accumulated (insitu.h5): (coarse-grain results,
    ejecta results, blocks, frames summed, {}, no reader)."""
    path = run_dir / INSITU_FILE
    sums = insitu.InSituSums.load(path)
    grid, window = insitu.grid(info, cfg), insitu.window(info, cfg)
    margin = ejecta_margin(info.jet_width)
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
        min_samples=cfg.analysis.min_samples, rho_jet=info.jet_density,
        target_width=info.target_width, wall=cfg.target.kind)
    region = ejecta_results(sums.streams, sums.margin, sums.n_frames)
    if sums.fluxes is None:  # sums made before the in-situ path summed the sheets' flux
        return r, region, window.blocks, sums.n_frames, {}, dict(
            reader=None, dump_format=None, budget=None)
    if not np.allclose(sums.control, insitu.control(info), rtol=1e-12, atol=0.0):
        raise InputFileError(
            f"in-situ sums {path}: their sheets' flux was summed through the control box "
            f"{sums.control} (half width, depth, top in d), not the run's "
            f"{insitu.control(info)}: rerun")
    e = ejecta_results(sums.fluxes, sums.margin, sums.n_frames,
                       frame_sums=np.asarray(sums.flux_frames), method="flux")
    return r, e, window.blocks, sums.n_frames, {}, dict(reader=None, dump_format=None,
                                                        budget=None, ejecta_region=region)


def _analyze(run_dir: Path, info: dict, complete_frames: bool, reader: str,
             figures: bool, source: str = "dumps") -> dict:
    cfg = load_config(run_dir / CONFIG_FILE)
    an = cfg.analysis
    D_jet, D_tar = info.jet_width, info.target_width
    if source == "insitu":
        r, e, blocks, frames_in_window, dropped, read = _from_insitu(run_dir, info, cfg)
    else:
        r, e, blocks, frames_in_window, dropped, read = _from_dumps(
            run_dir, info, cfg, complete_frames, reader)
    grid, fields = r.grid, r.fields
    table = read_table(run_dir)
    load = (target_profile(table, info.target_strips, info.avg_start_step,
                           info.end_step, blocks=blocks,
                           rho_jet=info.jet_density, folded=an.fold)
            if table is not None else None)
    if load is not None and load.available:
        # p_max from the target's own contact forces at its centre: the first row of
        # bins above the target is half empty (grains sit a radius above it) and noisy
        _set_p_max(fields, load.centre_pressure)
        for block, p in zip(r.block_fields, load.block_centre_pressure):
            _set_p_max(block, p)

    jet = JetImpact(D_tar / D_jet)
    euler = compare.euler_on_grid(jet, grid, D_jet)
    region = compare.comparison_region(
        fields, euler, grid, jet_width=D_jet, target_width=D_tar,
        target_thickness=info.target_thickness,
        jet_packing=info.packing_fraction)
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
               psi0_method=e.method, **independent_errors(e), **_region_numbers(read),
               euler_bins=int(region.sum()),
               dead_zone_height_euler=dead_zone_height(
                   euler["euler_speed"], regions["axis"] & euler["euler_inside"].astype(bool),
                   regions["axis_y"], D_tar))
    floors = fields_mod.noise_floor(r.block_fields, grid, regions["near"], D_tar,
                                    frames=r.block_frames, wall=cfg.target.kind)
    out.update({f"{key}_floor": floors[key] for key in
                ("divergence_median", "divergence_p90", "vorticity_median", "vorticity_p90")})
    sheet = sheet_thickness(fields["density"], fields["ux"], fields["uy"], grid,
                            e.psi0_deg, D_tar, D_jet)
    out.update(sheet_thickness=sheet["thickness"], sheet_flux=sheet["flux"],
               sheet_thickness_mass=0.5 / e.exit_speed if e.exit_speed else math.nan)
    out["centreline_packing"] = centreline_packing(fields["packing_fraction"], grid, D_jet,
                                                   info.packing_fraction)
    out.update(_target_numbers(run_dir, info, load, e, jet, blocks))
    out.update(_budget_numbers(read["budget"], out, info))
    out.update(_energy_in(read["budget"], info))
    out.update(energy_numbers(out, _read_probe(run_dir)))
    out.update(_mean_flow_numbers(read["budget"], fields, grid, info))
    dem_lines = compare.dem_free_surface(fields["packing_fraction"], grid,
                                         info.packing_fraction, D_jet, D_tar,
                                         info.target_thickness)
    offset = compare.free_surface_offset(
        dem_lines, compare.euler_free_surfaces(jet), target_ratio=D_tar / D_jet,
        thickness_ratio=info.target_thickness / D_jet)
    out.update(free_surface_offset_median=offset["median"],
               free_surface_offset_max=offset["max"])
    time_unit = info.time_unit
    steps = r.steps
    out.update(
        frames_used=r.n_frames, frames_dropped=len(dropped),
        dropped_steps=sorted(dropped), frames_in_window=frames_in_window,
        window_steps=[steps[0], steps[-1]],
        window_time=[steps[0] * info.dt / time_unit,
                     steps[-1] * info.dt / time_unit],
        blocks=blocks, bin_size=an.bin_size, fold=an.fold, min_samples=an.min_samples,
        reader=read["reader"], dump_format=read["dump_format"], fields_source=source,
        unavailable=_unavailable(cfg), run_status=info.status,
        units=dict(UNITS), definitions=dict(DEFINITIONS))

    prov = record(cfg)
    store = dict(fields)
    store.pop("p_max")
    store.update(euler)
    store["compare_region"] = region
    store["near_region"] = regions["near"]
    errs = fields_mod.bin_errors(r.block_fields, r.block_frames, fields,
                                 ("divergence", "curl"))
    store.update({f"{name}_err": v for name, v in errs.items()})
    units = dict(FIELD_UNITS)
    units.update(valid=("bin has >= min_samples grain samples", "1"),
                 euler_speed=("Euler |u|/U0 at the bin centre", "U0"),
                 euler_pressure=("Euler pressure", "rho U0^2"),
                 euler_p_over_pmax=("Euler p/p_max (p_max = 1/2)", "p_max"),
                 euler_inside=("bin centre inside the Euler fluid", "1"),
                 compare_region=("bins where DEM and Euler are compared", "1"),
                 near_region=("bins inside the jet within D_jet of the target: the "
                              "divergence and vorticity statistics' region", "1"),
                 divergence_err=("block error of the window's divergence in each bin "
                                 "(low when blocks are correlated)", "U0/D_tar"),
                 curl_err=("block error of the window's curl in each bin (low when "
                           "blocks are correlated)", "U0/D_tar"))
    h5 = write_fields(
        run_dir / FIELDS_FILE, grid.x, grid.y, store,
        block_sums={name: r.sums[:, k] for k, name in enumerate(SUMS)},
        frames_per_block=r.frames_per_block, field_attrs=units,
        attrs={"config_toml": prov["config_toml"], "config": prov["config"],
               "seed": prov["seed"], "versions": prov["versions"], "run": info.to_dict(),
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


#: the control box's numbers in summary.json (granjet.fields.budget), with their errors
BUDGET_KEYS = ("mass_out_over_in", "energy_out_over_in", "dissipation")


def _budget_numbers(b, target: dict, info: RunRecord) -> dict:
    """The control box's budgets (NaN for in-situ fields: they need per-grain frames);
    the momentum one against the target's force from the ledger (rho_jet U0^2 D_jet).

    The momentum closure takes the jet's inflow from the engine, ``Mdot_in U0`` plus the
    feed's push (``target``'s ``momentum_in`` and ``feed_force``, time averages over
    every step), not from the box's top strip: between the feed's flux line and the
    top nothing leaves the jet, so both carry the same momentum, but at the top (2 D_jet)
    a part of it is contact stress, and a dump frame's stress is a snapshot of
    collisions whose mean over a few dozen frames reads low (a strong contact is
    rare and brief). D_tar/D_jet = 2 at D_jet = 10 d, 41 frames: horizontal cuts across
    the jet, which must all carry 1.006, read 0.96-1.19 below 2.25 D_jet and 1.00-1.02
    above 2.5; the top's 0.973 made the closure 0.064 (+- 0.036 with the target force's
    error, which the old error left out: +- 0.022), the engine's inflow makes it 0.020 +-
    0.028. The top strip's closure stays as ``budget_momentum_closure_top``.
    """
    keys = BUDGET_KEYS + ("momentum_closure", "momentum_closure_top")
    out = {f"budget_{k}": math.nan for k in keys}
    if b is None:
        return out
    for k in BUDGET_KEYS:
        out[f"budget_{k}"], out[f"budget_{k}_err"] = b[k], b[f"{k}_err"]
    out["budget_inflow_energy"] = b.inflow_energy  # grain mass x U0^3 / d
    out["budget_energy_out_rotation"] = b.energy_out_rotation
    out["budget_energy_out_stress"] = b.energy_out_stress
    out["budget_box"] = dict(half_width=b.half_width, depth=b.depth, top=b.top,
                             strip=b.strip, units="d")
    unit = info.jet_density * info.jet_width  # rho_jet U0^2 D_jet, in engine units
    force = target.get("target_force")
    if force is None or not math.isfinite(force):
        return out
    f_err = target.get("target_force_err", math.nan)
    if b.momentum_out:
        net = b.momentum_out / unit
        out["budget_momentum_closure_top"] = force / net - 1.0
        out["budget_momentum_closure_top_err"] = abs(force / net) * math.hypot(
            b.momentum_out_err / abs(b.momentum_out), f_err / force)
    # steady: what leaves is what entered (the box's mass out/in is 0.99-1.01), so the
    # outflow is the inflow's mass times what a unit of mass carries out, whose block
    # error does not hold the blocks' varying mass outflow (D_tar/D_jet = 0.5: +-0.095
    # from the outflow itself, +-0.02 so)
    m_in = target.get("momentum_in", math.nan)     # Mdot_in U0 / (rho U0^2 D_jet)
    net = m_in + target.get("feed_force", 0.0) + m_in * b.momentum_per_mass_out
    if math.isfinite(net) and net:
        out["budget_momentum_closure"] = force / net - 1.0
        out["budget_momentum_closure_err"] = abs(force / net) * math.hypot(
            m_in * b.momentum_per_mass_out_err / net, f_err / force)
    return out


def _energy_in(budget, info: RunRecord) -> dict:
    """The kinetic-energy flux of the jet into the control box, 1/2 Mdot U0^2, in rho_jet
    U0^3 D_jet (NaN without a budget: in-situ fields)."""
    if budget is None:
        return {"energy_in_kinetic": math.nan}
    return {"energy_in_kinetic": 0.5 * budget.inflow_mass / (info.jet_density * info.jet_width)}


#: where the energy goes: the contact probe's channels over the box's energy inflow
ENERGY_KEYS = tuple(f"dissipation_{c}" for c in CHANNELS) + (
    "dissipation_contacts", "dissipation_work_tangential", "energy_closure")


def _read_probe(run_dir: Path) -> dict | None:
    path = Path(run_dir) / ENERGY_PROBE_FILE
    return read_json(path, "energy probe file") if path.exists() else None


def energy_numbers(analysis: dict, probe: dict | None) -> dict:
    """The contact probe's dissipation by channel (:mod:`granjet.engines.contact_probe`)
    over the control box's energy inflow, and the energy closure: the box's loss (in -
    out through its sides) less the contacts' ``dissipation_contacts``; NaN without a
    probe (LIGGGHTS runs, stick targets, in-situ fields, runs made before it)."""
    out = {k: math.nan for k in ENERGY_KEYS}
    e_in = float(analysis.get("budget_inflow_energy", math.nan))
    if probe is None or "power" not in probe or not math.isfinite(e_in) or e_in <= 0:
        return out  # (a probe file of another format: rerun `granjet energy`)
    power = probe["power"]
    for k in CHANNELS + ("contacts", "work_tangential"):
        out[f"dissipation_{k}"] = power[k] / e_in
        out[f"dissipation_{k}_err"] = power[f"{k}_err"] / e_in
    lost = float(analysis.get("budget_dissipation", math.nan))
    out["energy_closure"] = lost - out["dissipation_contacts"]
    out["energy_closure_err"] = math.hypot(
        out["dissipation_contacts_err"], float(analysis.get("budget_dissipation_err", 0.0)))
    out["energy_probe"] = {k: probe[k] for k in ("from_step", "chunks", "every", "samples",
                                                 "span") if k in probe}
    return out


def merge_energy(run_dir) -> dict:
    """Put the run's contact probe into its summary.json's analysis (after ``granjet
    energy``; a summary from before the probe existed is analysed afresh, without
    figures); returns the analysis section.

    Raises
    ------
    InputFileError
        If the run has not been analysed yet.
    """
    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    if ANALYSIS not in summary:
        raise InputFileError(f"run directory {run_dir}: not analysed yet; run "
                             f"`granjet analyze {run_dir}` first")
    analysis = dict(summary[ANALYSIS])
    if "budget_inflow_energy" not in analysis:  # analysed before the probe existed
        return analyze(run_dir, figures=False)
    analysis.update(_jsonable(energy_numbers(analysis, _read_probe(run_dir))))
    update_summary(run_dir / SUMMARY_FILE, analysis)
    return analysis


def _mean_flow_numbers(b, fields, grid, info: RunRecord) -> dict:
    """The energy the sheets carry out, split: the mean flow's kinetic energy (from the
    fields along the box's sides) and the grains' fluctuations about it (the rest of the
    budget's translational outflow), over the box's energy inflow."""
    if b is None:
        return {"budget_energy_out_mean": math.nan, "budget_energy_out_fluctuation": math.nan}
    mean = mean_flow_outflux(fields["density"], fields["ux"], fields["uy"], grid,
                             b.half_width, b.depth, b.top) * info.jet_density
    translation = b.energy_out_over_in - b.energy_out_rotation - b.energy_out_stress
    return {"budget_energy_out_mean": mean / b.inflow_energy,
            "budget_energy_out_fluctuation": translation - mean / b.inflow_energy}


def _region_numbers(read: dict) -> dict:
    """The region estimator's Psi0 and exit speed (granjet.fields.ejecta) beside the
    flux's: how much the old definition differed; {} where only one was measured."""
    e = read.get("ejecta_region")
    if e is None:
        return {}
    return dict(psi0_region_deg=e.psi0_deg, psi0_region_err_deg=e.psi0_err_deg,
                psi0_region_samples=e.samples,
                psi0_region_err_lower_bound=bool(e.get("psi0_err_lower_bound", True)),
                psi0_region_tau_frames=e.get("psi0_tau_frames", math.nan),
                exit_speed_region=e.exit_speed, exit_speed_region_err=e.exit_speed_err)


def independent_errors(e) -> dict:
    """The estimates behind psi0_err_deg and exit_speed_err (ejecta.ERROR_RULE), under
    their own keys; NaN where the ejecta results lack one (in-situ sums have no
    per-frame series), and whether the quoted ones are lower bounds."""
    keys = ("psi0_err_blocks_deg", "psi0_err_sheets_deg", "psi0_err_frames_deg",
            "psi0_tau_frames", "exit_speed_err_blocks", "exit_speed_err_sheets",
            "exit_speed_err_frames")
    out = {k: e.get(k, math.nan) for k in keys}
    out["psi0_err_lower_bound"] = bool(e.get("psi0_err_lower_bound", True))
    return out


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
    rho, D_jet = info.jet_density, info.jet_width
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
    means = window_means(ledger, info.avg_start_step, info.end_step,
                         ("target_force", "feed_force"), blocks)
    sim = simulation_summary(run_dir)
    out.update(balance_with_errors(means, sim, exit_speed=ejecta.exit_speed,
                                   exit_speed_err=ejecta.exit_speed_err, psi0=ejecta.psi0,
                                   jet_density=rho, jet_width=D_jet))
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
