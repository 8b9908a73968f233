"""The analysis of a run directory: dumps -> fields -> Euler comparison -> outputs.

:func:`analyze` reads a run's dumps in its averaging window, coarse-grains them
(:class:`granjet.fields.CoarseGrain`), measures the ejecta angle
(:class:`granjet.ejecta.EjectaAngle`), compares with the exact Euler solution
(:mod:`granjet.compare`), writes ``fields.h5``, adds an ``"analysis"`` key to
``summary.json`` and makes the figures (:func:`report`). Each headline number comes with
an error bar from block averages: std over blocks / sqrt(blocks - 1).

Regions behind the headline numbers (all on the bin grid, lengths in d):

* ``temperature_warm``: mean T_G/(rho_jet U0^2) over valid bins with |x| < D_tar/2 and
  0 < y < D_tar/4 (the warm layer above the target);
* ``temperature_hot``: max T_G over valid bins within D_tar/4 of a target edge
  (+-D_tar/2, 0), the hottest spot;
* ``divergence_*``, ``vorticity_*``: median and 90th percentile of |D_tar div<u>/U0|
  and D_tar |curl<u>|/U0 over valid bins within 1 D_jet of the target and at least one
  bin inside the DEM jet (packing >= half the jet's);
* ``euler_*``: RMS and max of DEM - Euler in the comparison region of
  :mod:`granjet.compare`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import compare
from .files import read_json, write_json_atomic
from .config import load as load_config
from .dumps import DumpSeries, list_dumps, read_frame
from .ejecta import EjectaAngle
from .errors import GranjetError, InputFileError
from .fields import FIELD_UNITS, SUMS, CoarseGrain, Grid, block_error, run_together
from .h5io import read_fields, write_fields
from .provenance import record

RUN_KEYS = ("dt", "avg_start_step", "end_step", "jet_density", "packing_fraction",
            "jet_width", "target_width", "target_thickness", "box")
"""run.json keys the analysis needs."""

FIGURES = ("snapshot", "temperature", "divergence", "vorticity", "speed_contours",
           "pressure_contours", "free_surface")


# -- inputs -----------------------------------------------------------------------------

def load_run_info(run_dir) -> dict:
    """run.json of a run directory, checked for the keys the analysis needs.

    Raises
    ------
    InputFileError
        If run.json is missing, not JSON, or lacks a key.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputFileError(f"run directory {run_dir}: not found")
    path = run_dir / "run.json"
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
    edge = np.hypot(np.abs(X) - 0.5 * D_tar, Y) <= 0.25 * D_tar
    thickness = float(info["target_thickness"])
    near = compare.distance_to_target(X, Y, D_tar, thickness) <= D_jet
    interior = compare.dem_jet(fields["packing_fraction"], float(info["packing_fraction"]),
                               grid, erode=1,
                               solid=compare.target_bins(grid, D_tar, thickness))
    return {"warm": valid & (np.abs(X) < 0.5 * D_tar) & (Y > 0) & (Y < 0.25 * D_tar),
            "hot": valid & edge, "near": valid & near & interior}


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
        "temperature_hot": _stat(fields["temperature"][regions["hot"]], "max"),
        "p_max": fields["p_max"],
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

def analyze(run_dir, complete_frames: bool = False, reader: str = "mdanalysis",
            figures: bool = True) -> dict:
    """Analyse a run directory.

    Parameters
    ----------
    run_dir : path
        Holds config.toml, run.json, dumps/dump.<step>.txt and (optionally)
        summary.json.
    complete_frames : bool
        Skip broken dump frames (and count them) instead of failing.
    reader : {"mdanalysis", "numpy"}
        Dump reader (see :mod:`granjet.dumps`).
    figures : bool
        Make the figures (run_dir/figures/).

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
    info = load_run_info(run_dir)
    cfg = load_config(run_dir / "config.toml")
    an = cfg.analysis
    D_jet, D_tar = float(info["jet_width"]), float(info["target_width"])
    series = DumpSeries(run_dir / "dumps", dt=float(info["dt"]),
                        first_step=int(info["avg_start_step"]), last_step=int(info["end_step"]),
                        skip_broken=complete_frames, reader=reader)
    blocks = min(an.blocks, len(series))
    cg = CoarseGrain(series, info["box"], bin_size=an.bin_size, fold=an.fold, blocks=blocks,
                     min_samples=an.min_samples, rho_jet=float(info["jet_density"]),
                     target_width=D_tar)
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
    r = cg.results
    grid, fields = r.grid, r.fields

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
    e = ej.results
    out.update(psi0_deg=e.psi0_deg, psi0_err_deg=e.psi0_err_deg,
               psi0_right_deg=e.psi0_right_deg, psi0_left_deg=e.psi0_left_deg,
               psi0_samples=e.samples, psi0_euler_deg=math.degrees(jet.ejecta_angle),
               euler_bins=int(region.sum()))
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
        frames_used=r.n_frames, frames_dropped=len(series.dropped),
        dropped_steps=sorted(series.dropped), frames_in_window=len(series),
        window_steps=[steps[0], steps[-1]],
        window_time=[steps[0] * float(info["dt"]) / time_unit,
                     steps[-1] * float(info["dt"]) / time_unit],
        blocks=blocks, bin_size=an.bin_size, fold=an.fold, min_samples=an.min_samples,
        reader=reader, run_status=info.get("status", "unknown"),
        units={"temperature": "rho_jet U0^2", "p_max": "rho_jet U0^2",
               "divergence": "U0/D_tar", "vorticity": "U0/D_tar", "euler_speed": "U0",
               "euler_p": "p/p_max", "psi0": "deg from the downward jet axis",
               "free_surface_offset": "D_jet", "window_time": "D_tar/U0"},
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
        run_dir / "fields.h5", grid.x, grid.y, store,
        block_sums={name: r.sums[:, k] for k, name in enumerate(SUMS)},
        frames_per_block=r.frames_per_block, field_attrs=units,
        attrs={"config_toml": prov["config_toml"], "config": prov["config"],
               "seed": prov["seed"], "versions": prov["versions"], "run": info,
               "folded": int(grid.folded), "bin_size": grid.bin_size,
               "p_max": fields["p_max"], "steps": steps, "analysis": _jsonable(out)})
    out["fields_file"] = str(h5)
    if figures:
        out["figures"] = [str(p) for p in report(run_dir, complete_frames=complete_frames)]
    out = _jsonable(out)
    update_summary(run_dir / "summary.json", out)
    return out


_DEFINITIONS = {
    "temperature_warm": "mean T_G over valid bins with |x| < D_tar/2, 0 < y < D_tar/4",
    "temperature_hot": "max T_G over valid bins within D_tar/4 of a target edge",
    "divergence": "|D_tar div<u>/U0| over valid bins within 1 D_jet of the target, "
                  "at least one bin inside the DEM jet (packing >= half the jet's)",
    "vorticity": "D_tar |curl<u>|/U0, same bins as divergence",
    "euler": "DEM - Euler over valid bins inside the Euler fluid, at least one bin inside "
             "the DEM jet, within 1 D_jet of the target",
    "p_max": "mean pressure of the bins beside x = 0 in the first row above the target",
    "psi0": "direction of the mean velocity of mobile grains beyond the target edge and "
            "below its surface by D_jet/4, moving away from the axis",
    "free_surface_offset": "distance from points of the DEM half-packing contour within "
                           "1.5 D_jet of the target (and more than one bin from it, where "
                           "the contour traces the wall) to the Euler free streamlines",
    "errors": "_err: std over blocks / sqrt(blocks - 1)",
}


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
    data = {}
    if path.exists():
        data = read_json(path, "summary file")
    data["analysis"] = analysis
    write_json_atomic(path, data)
    return path


# -- figures --------------------------------------------------------------------------

def _last_frame(run_dir: Path, dt: float, complete_frames: bool):
    dumps = list_dumps(run_dir / "dumps")
    if not dumps:
        raise InputFileError(f"dump directory {run_dir / 'dumps'}: no dump.<step>.txt")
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
    x, y, f, attrs = read_fields(run_dir / "fields.h5")
    D_jet, D_tar = float(info["jet_width"]), float(info["target_width"])
    ratio, thick = D_tar / D_jet, float(info["target_thickness"]) / D_jet
    half = bool(attrs.get("folded", 1))
    prov = plots.provenance_line(run_dir.name, attrs.get("seed"), attrs.get("versions", {}))
    out_dir = run_dir / "figures"
    xs, ys = x / D_jet, y / D_jet
    geo = dict(target_ratio=ratio, thickness_ratio=thick)
    paths = []

    if "snapshot" in wanted:
        frame = _last_frame(run_dir, float(info["dt"]), complete_frames)
        t = frame.time / float(info.get("time_unit", D_tar))
        paths.append(plots.snapshot(
            frame.pos, frame.vel, frame.radius, frame.types, out_dir / "snapshot.png",
            jet_width=D_jet, title=f"step {frame.step}, t = {t:.2f} D_tar/U0",
            provenance=prov, **geo))
    maps = (("temperature", "T_G / (rho_jet U0^2)", "granular temperature",
             dict(log=True, cmap="magma")),
            ("divergence", "D_tar div<u> / U0", "divergence",
             dict(symmetric=True, cmap="RdBu_r")),
            ("vorticity", "D_tar |curl<u>| / U0", "vorticity", dict(log=True, cmap="viridis")))
    for name, label, title, style in maps:
        if name in wanted:
            paths.append(plots.field_map(xs, ys, f[name], out_dir / f"{name}.png", label=label,
                                         title=title, provenance=prov, half=half, **style,
                                         **geo))

    jet = _jet_impact(ratio)
    surfaces = compare.euler_free_surfaces(jet)
    grid = _grid_from_centres(x, y, half)
    # fields.h5 holds the DEM fields and the Euler ones (euler_*) side by side
    prof = compare.centerline(f, f, grid, D_jet)
    for key, levels, label, name in (
            ("speed", plots.SPEED_LEVELS, "|u| / U0", "speed_contours"),
            ("p_over_pmax", plots.PRESSURE_LEVELS, "p / p_max", "pressure_contours")):
        if name in wanted:
            paths.append(plots.contours(
                xs, ys, f[key], f[f"euler_{key}"], out_dir / f"{name}.png", levels=levels,
                label=label, title=label, provenance=prov, half=half, free_surface=surfaces,
                profile={"y": prof["y"], "dem": prof[key], "euler": prof[f"euler_{key}"]},
                **geo))
    if "free_surface" in wanted:
        dem_lines = compare.dem_free_surface(f["packing_fraction"], grid,
                                             float(info["packing_fraction"]), D_jet, D_tar,
                                             float(info["target_thickness"]))
        paths.append(plots.free_surface(
            dem_lines, surfaces, out_dir / "free_surface.png", title="free surface",
            provenance=prov, half=half, **geo))
    return paths


def load_analysis(run_dir) -> tuple[dict, dict]:
    """(run.json, summary.json["analysis"]) of an analysed run.

    Raises
    ------
    InputFileError
        If the run has not been analysed.
    """
    run_dir = Path(run_dir)
    info = load_run_info(run_dir)
    path = run_dir / "summary.json"
    summary = read_json(path, "summary file") if path.exists() else {}
    analysis = summary.get("analysis")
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
    text = format(value, spec)
    return text if err is None else f"{text} +- {format(err, spec)}"


def print_numbers(a: dict) -> None:
    """The headline numbers of an analysis dict, one per line."""
    print(f"frames used          : {a['frames_used']} of {a['frames_in_window']} in the "
          f"window (dropped {a['frames_dropped']})")
    if a.get("frames_dropped"):
        print(f"dropped              : {a['frames_dropped']} broken frame(s): steps "
              + ", ".join(str(s) for s in a.get("dropped_steps", [])))
    print(f"ejecta angle Psi0    : DEM {_fmt(a['psi0_deg'], a['psi0_err_deg'], '.2f')} deg, "
          f"Euler {_fmt(a['psi0_euler_deg'], None, '.2f')} deg")
    print(f"T_G/(rho U0^2)       : warm {_fmt(a['temperature_warm'], a['temperature_warm_err'])}"
          f", hottest {_fmt(a['temperature_hot'], a['temperature_hot_err'])}")
    for name in ("divergence", "vorticity"):
        print(f"{name:<21}: median {_fmt(a[f'{name}_median'], a[f'{name}_median_err'])}, "
              f"90% {_fmt(a[f'{name}_p90'], a[f'{name}_p90_err'])} (U0/D_tar)")
    print(f"DEM - Euler speed    : rms {_fmt(a['euler_speed_rms'], a['euler_speed_rms_err'])}, "
          f"max {_fmt(a['euler_speed_max'], a['euler_speed_max_err'])} "
          f"({a['euler_bins']} bins)")
    print(f"DEM - Euler p/p_max  : rms {_fmt(a['euler_p_rms'], a['euler_p_rms_err'])}, "
          f"max {_fmt(a['euler_p_max_abs'], a['euler_p_max_abs_err'])}")
    print(f"free surface offset  : median {_fmt(a['free_surface_offset_median'])}, "
          f"max {_fmt(a['free_surface_offset_max'])} D_jet")


def analyze_cli(args) -> int:
    """``granjet analyze RUN_DIR [--complete-frames]``."""
    a = analyze(args.run_dir, complete_frames=getattr(args, "complete_frames", False))
    print_numbers(a)
    print(f"fields               : {a['fields_file']}")
    for p in a.get("figures", []):
        print(f"figure               : {p}")
    return 0


def report_cli(args) -> int:
    """``granjet report RUN_DIR``."""
    run_dir = Path(args.run_dir)
    load_run_info(run_dir)
    _, _, _, attrs = read_fields(run_dir / "fields.h5")
    if isinstance(attrs.get("analysis"), dict):
        print_numbers(attrs["analysis"])
    for p in report(run_dir):
        print(f"figure               : {p}")
    return 0
