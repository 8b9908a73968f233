"""Every figure of the paper from one command: ``granjet paper [--scale S] --out DIR``.

A scale is a set of studies, each a sweep around the built-in default config:

- ``grain_size`` (paper Fig. 2b): the jet width D_jet/d, i.e. the grain size against the
  target D_grain/D_tar = 1/D_jet at D_tar = D_jet;
- ``target_width`` (the Psi0 text claim and its dependence on D_tar/D_jet);
- ``friction`` and ``restitution`` (the paper: their effects are small);
- ``stick`` (Fig. 1b against 1c: a stick target's dead zone against a slip target).

All points of a scale share one pool of run directories, ``DIR/runs/<changes>/seed-<s>/``
(a point named by what it changes from the default, so the default-like point of one
study is the same run as another's), and each study writes its table into
``DIR/<study>/``. ``quick`` is the reviewer's scale (minutes), ``full`` the grain-size study to
D_jet = 80 d (hours on this 2-core machine: the 56 and 80 d points are the runs of
``inputs/examples/d56.toml`` and ``d80.toml``, which can be made apart and moved into the
pool as ``runs/jet.width=56/seed-1``), and ``paper`` the
paper's own D_jet = 200 d, written as a cluster job instead of run.
"""

from __future__ import annotations

import html
import math
import shutil
import time
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path

from granjet import config as config_mod
from granjet import log, rundir
from granjet.analysis.numbers import NUMBERS, fmt
from granjet.config import plan as plan_mod
from granjet.config.shipped import example_path
from granjet.config.slurm import SlurmOptions
from granjet.deck.render import render
from granjet.errors import ConfigError, EngineError, arg
from granjet.files import read_json, write_json_atomic, write_text_atomic
from granjet.rundir import provenance
from granjet.studies import figures as studies
from granjet.studies import sweep as sweep_mod
from granjet.studies.sweep import Point, grid


@dataclass(frozen=True)
class Study:
    name: str
    #: (sets, seeds) groups whose grids together make the study's points
    groups: tuple[tuple[dict, tuple[int, ...]], ...]
    #: the key the study varies (its figures' abscissa)
    key: str


#: the numerical knobs (issue 20 item 3): study name -> (key, label, default, values
#: at the quick scale, values at the full scale). Each varies one knob about the
#: default's value; a bin-size or window point repeats the default's trajectory (same
#: seed, same steps) and differs only in its analysis.
KNOBS = {
    "rigidity": ("grains.max_overlap", "max overlap (d)", 0.005,
                 [0.0025, 0.005, 0.01, 0.02], [0.0025, 0.005, 0.01, 0.02]),
    "time_step": ("grains.steps_per_collision", "steps per collision", 25.0,
                  [12.5, 25.0, 50.0], [12.5, 25.0, 50.0]),
    "window": ("time.average", "averaging window (D_tar/U0)", None,
               [4.0, 8.0, 16.0], [8.0, 16.0, 30.0]),
    "bins": ("analysis.bin_size", "bin size (d)", 2.5, [1.25, 2.5, 5.0], [1.25, 2.5, 5.0]),
    "box_side": ("domain.side", "box side (D_jet)", 1.25, [1.25, 2.5], [1.25, 2.5]),
    "box_below": ("domain.below", "box below (D_jet)", 1.25, [1.25, 2.5], [1.25, 2.5]),
    "feed": ("domain.upstream", "feed height (D_jet)", 4.0, [4.0, 6.0], [4.0, 6.0]),
}


def _knob_studies(width: float, seeds: tuple[int, ...], full: bool) -> tuple:
    return tuple(Study(name, (({"jet.width": [width], key: values[1 if full else 0]},
                               seeds),), key)
                 for name, (key, _label, _default, *values) in KNOBS.items())


def knob_default(name: str, base: config_mod.Config) -> float:
    """The value of study ``name``'s knob in the scale's base config."""
    key = KNOBS[name][0]
    section, setting = key.split(".")
    return float(getattr(getattr(base, section), setting))


#: the round jet (issue 24): small3d's settings (D_jet = 6 d of spheres, bins 1 d), at
#: D_tar/D_jet = 0.5 with small3d's longer window there (10 + 6 D_tar/U0, the disk 3 d
#: across), and default3d's (D_jet = 20 d, a 60 d period) at the full scale, at
#: default3d's seed: its D_tar = D_jet point is then the shipped default3d run (hours:
#: `granjet run default3d` serves both, moved into the pool), and all three share its packing
ROUND_QUICK = {"jet.geometry": ["axisymmetric"], "jet.width": [6.0], "jet.tile_length": [12.0],
               "target.thickness": [3.0], "domain.upstream": [3.0], "domain.side": [1.0],
               "domain.below": [0.75], "output.dump_format": ["binary"],
               "analysis.bin_size": [1.0]}
_DEFAULT3D = config_mod.load(str(example_path("default3d")))
ROUND_FULL_SEED = _DEFAULT3D.seed
#: default3d's settings, read from its file (its cheaper numerics among them, licensed by
#: the planar convergence table)
ROUND_FULL = {key: [attrgetter(key)(_DEFAULT3D)] for key in (
    "jet.geometry", "jet.width", "jet.repeat_length", "output.dump_format",
    "analysis.bin_size", "grains.max_overlap", "grains.steps_per_collision")}
AXISYMMETRIC = {
    "quick": Study("axisymmetric", (
        (dict(ROUND_QUICK, **{"target.width_ratio": [0.5], "time.transient": [10.0],
                              "time.average": [6.0]}), (1,)),
        (dict(ROUND_QUICK, **{"target.width_ratio": [1.0, 2.0]}), (1,))),
        "target.width_ratio"),
    "full": Study("axisymmetric", ((dict(ROUND_FULL, **{"target.width_ratio": [0.5, 1.0, 2.0]}),
                                    (ROUND_FULL_SEED,)),), "target.width_ratio"),
}


SCALES: dict[str, dict] = {
    "quick": {
        "about": "D_jet = 10-16 d, 10 D_tar/U0 per run (transient 6, window 4)",
        "base": {"time.transient": 6.0, "time.average": 4.0},
        "studies": (
            Study("grain_size", (({"jet.width": [10.0, 13.0, 16.0]}, (1, 2)),), "jet.width"),
            Study("target_width", (({"jet.width": [10.0],
                                     "target.width_ratio": [0.5, 1.0, 2.0]}, (1,)),),
                  "target.width_ratio"),
            Study("friction", (({"jet.width": [10.0],
                                 "grains.friction": [0.0, 0.2, 0.5]}, (1, 2)),),
                  "grains.friction"),
            Study("restitution", (({"jet.width": [10.0],
                                    "grains.restitution": [0.5, 0.9, 0.99]}, (1, 2)),),
                  "grains.restitution"),
            Study("stick", (({"jet.width": [13.0], "target.kind": ["slip", "stick"]},
                             (1,)),), "target.kind"),
        ) + _knob_studies(10.0, (1,), full=False) + (AXISYMMETRIC["quick"],),
        "snapshot_width": 13.0,
    },
    "full": {
        "about": "D_jet = 10-80 d, 15 D_tar/U0 per run (the default's transient 7, window 8)",
        "base": {},
        "studies": (
            Study("grain_size", (({"jet.width": [10.0, 14.0, 20.0]}, (1, 2, 3)),
                                 ({"jet.width": [28.0, 40.0, 56.0, 80.0]}, (1,))),
                  "jet.width"),
            Study("target_width", (({"jet.width": [14.0],
                                     "target.width_ratio": [0.5, 1.0, 2.0]}, (1, 2)),),
                  "target.width_ratio"),
            Study("friction", (({"jet.width": [14.0], "grains.friction": [0.2]}, (1, 2, 3)),
                               ({"jet.width": [14.0], "grains.friction": [0.0, 0.5]}, (1,))),
                  "grains.friction"),
            Study("restitution", (({"jet.width": [14.0], "grains.restitution": [0.9]},
                                   (1, 2, 3)),
                                  ({"jet.width": [14.0], "grains.restitution": [0.5, 0.99]},
                                   (1,))),
                  "grains.restitution"),
            Study("stick", (({"jet.width": [20.0], "target.kind": ["slip", "stick"]},
                             (1,)),), "target.kind"),
        ) + _knob_studies(20.0, (1, 2, 3), full=True) + (AXISYMMETRIC["full"],),
        "snapshot_width": 20.0,
    },
}


def base_config(scale: str) -> config_mod.Config:
    cfg = config_mod.load()
    overrides = SCALES[scale]["base"]
    return cfg.replace(**overrides) if overrides else cfg


def study_points(study: Study, base: config_mod.Config) -> list[Point]:
    """The study's points, each named canonically (so studies share runs)."""
    points = []
    for sets, seeds in study.groups:
        for p in grid(sets, seeds):
            c = p.canonical(base)
            if c not in points:
                points.append(c)
    return points


def check_studies(scale: str, names) -> tuple[str, ...] | None:
    """``names`` (``--study``) checked against the scale's studies; None for all of them."""
    if not names:
        return None
    allowed = [s.name for s in SCALES[scale]["studies"]]
    for name in names:
        if name not in allowed:
            raise ConfigError(f"{arg('studies_to_run')} = {name!r}: the {scale!r} scale has no such "
                              f"study; choose from {', '.join(allowed)}")
    return tuple(dict.fromkeys(names))


def all_points(scale: str, names=None) -> list[Point]:
    """The points of the scale's studies (of those named in ``names`` if given)."""
    base = base_config(scale)
    names = check_studies(scale, names)
    points: list[Point] = []
    for study in SCALES[scale]["studies"]:
        if names is not None and study.name not in names:
            continue
        for p in study_points(study, base):
            if p not in points:
                points.append(p)
    return points


def pool(out: Path) -> Path:
    return Path(out) / "runs"


# -- the command --------------------------------------------------------------------------

#: the paper's figures: (id, what it shows, the paper's statement, the paper's number)
FIGURES = (
    ("1b", "stick target: the dead zone above it (snapshot)",
     "grains that touch a stick target stop: a dead zone of immobile grains forms over it",
     "qualitative"),
    ("1c", "slip target: two collimated ejecta streams (snapshot)",
     "a frictionless target sheds two collimated ejecta streams", "qualitative"),
    ("2a", "granular temperature T_G / (rho U0^2), half jet",
     "T_G is about 1e-3 of the impact energy density at D_tar/D_grain = 200", "~1e-3"),
    ("2b", "T_G in the warm region and at the target edge against D_grain/D_tar",
     "as the grains shrink, the granular temperature decreases", "falls with grain size"),
    ("3a", "divergence D_tar |div<u>| / U0",
     "the divergence of the mean velocity is small near the target", "~1e-3 (0.1 %)"),
    ("3b", "vorticity D_tar |curl<u>| / U0",
     "the vorticity in most of the jet is small", "~1e-2 (1 %)"),
    ("4a", "speed contours |u|/U0 against exact Euler",
     "Euler captures the speed field; the 0.9 contour differs at the free surface", "agree"),
    ("4b", "pressure contours p/p_max against exact Euler",
     "the pressure agrees quantitatively; DEM fluctuates near the target", "agree"),
    ("Psi0", "ejecta angle at D_tar/D_jet = 1",
     "Psi0 = 51 deg in the DEM against 54 deg for Euler", "51 deg (Euler 54)"),
)

#: the entries of FIGURES that are a number in the paper's text, with no figure of their own
TEXT_CLAIMS = ("Psi0",)

#: the run figure (granjet report) that shows each paper figure
RUN_FIGURE = {"1b": "snapshot.png", "1c": "snapshot.png", "2a": "temperature.png",
              "3a": "divergence.png", "3b": "vorticity.png", "4a": "speed_contours.png",
              "4b": "pressure_contours.png"}


def _study(scale: str, name: str) -> Study:
    return next(s for s in SCALES[scale]["studies"] if s.name == name)


def _largest_slip(scale: str, base) -> Point:
    """The grain-size study's largest jet, seed 1: the run the field figures show."""
    points = study_points(_study(scale, "grain_size"), base)
    return max(points, key=lambda p: (p.config(base).jet.width, -p.seed))


def _snapshot_point(scale: str, base, kind: str) -> Point:
    points = study_points(_study(scale, "stick"), base)
    return next(p for p in points if p.config(base).target.kind == kind)


def make_paper(scale: str = "quick", out=None, jobs: int = 1,
               progress=log.info, run: bool = True, studies_to_run=None,
               analyse_shared: bool = False) -> dict:
    """Run a scale's studies (resumable) and write every figure and ``index.html``.

    ``run = False`` makes the figures and the page from the runs already done (e.g. while
    another process runs the rest); with ``analyse_shared`` it first analyses the points
    that only re-analyse another point's finished run (the bin-size study; what the
    figures job of ``--submit slurm`` does). ``studies_to_run`` (``--study``): run only these
    studies' points; the figures and the page still show every study with runs.

    ``scale = "paper"`` writes the D_jet = 200 d cluster job instead (:func:`write_job`).
    Returns the numbers also written to ``OUT/paper.json``.
    """
    if scale == "paper":
        return write_job(Path(out or "paper-job"), progress)
    if scale not in SCALES:
        raise ConfigError(f"{arg('scale')} = {scale!r}: must be one of quick, full, paper")
    to_run = all_points(scale, studies_to_run)
    out = Path(out or f"paper-{scale}")
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / "paper.json"
    previous = read_json(meta_path, "paper file") if meta_path.exists() else {}
    if previous.get("scale", scale) != scale:
        raise ConfigError(f"{arg('out')} {out}: holds the {previous['scale']!r} scale; pick "
                          f"another {arg('out')} for {scale!r}")
    t0 = time.perf_counter()
    base = base_config(scale)
    points = all_points(scale)
    if run:
        failed = sweep_mod.run_points(base, to_run, pool(out), jobs=jobs, progress=progress)
    elif analyse_shared:
        shared = sweep_mod.shared_points(base, to_run, pool(out))
        failed = sweep_mod.analyse_shared(base, shared, pool(out), jobs=jobs,
                                          progress=progress)
    else:
        failed = []
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    numbers: dict = {}
    made: dict[str, str] = {}
    for study in SCALES[scale]["studies"]:
        pts = study_points(study, base)
        keys = list(dict.fromkeys([study.key, "jet.width"]))
        table = sweep_mod.table(base, pts, pool(out), where=out / study.name, keys=keys)
        if not any(p["seeds"] for p in table["points"]):
            continue
        path = figures / f"study_{study.name}.png"
        if study.name == "grain_size":
            _, numbers[study.name] = studies.grain_size(table, path)
        elif study.name == "target_width":
            _, numbers[study.name] = studies.target_width(table, path)
        elif study.name == "stick":
            _, numbers[study.name] = studies.stick_slip(table, path)
        elif study.name == "axisymmetric":
            _, numbers[study.name] = studies.axisymmetric(
                table, path, numbers.get("target_width"), _planar_twin(scale, base, out))
        elif study.name in KNOBS:
            label = KNOBS[study.name][1]
            _, numbers[study.name] = studies.convergence(
                table, study.key, path, label, knob_default(study.name, base))
            numbers[study.name]["sentence"] = studies.convergence_sentence(
                study.name, study.key, label, numbers[study.name])
        else:
            _, numbers[study.name] = studies.parameter(
                table, study.key, path, {"friction": "grain friction mu",
                                         "restitution": "restitution e"}[study.name])
        made[study.name] = str(path.relative_to(out))
    knobs = {name: numbers[name] for name in KNOBS if name in numbers}
    if knobs:
        write_text_atomic(out / "convergence.md", studies.convergence_table(
            knobs, {name: KNOBS[name][:2] for name in knobs}))
    if (figures / "study_grain_size.png").exists():
        made["2b"] = made["grain_size"]
    sources = {"1b": _snapshot_point(scale, base, "stick"),
               "1c": _snapshot_point(scale, base, "slip")}
    big = _largest_slip(scale, base)
    for fig in ("2a", "3a", "3b", "4a", "4b"):
        sources[fig] = big
    runs = {}
    for fig, point in sources.items():
        src = point.run_dir(pool(out)) / "figures" / RUN_FIGURE[fig]
        if sweep_mod.status(point, pool(out)) == "done" and src.exists():
            dst = figures / f"fig{fig}.png"
            shutil.copyfile(src, dst)
            made[fig] = str(dst.relative_to(out))
            runs[fig] = f"{point.slug} seed {point.seed}"
    numbers["runs"] = {k: _run_numbers(p, pool(out), base) for k, p in
                       (("largest", big), ("stick", sources["1b"]), ("slip", sources["1c"]))}
    rows = [sweep_mod.row(p, pool(out), base) for p in points]
    done = [r for r in rows if r["status"] == "done"]
    wall = previous.get("wall_seconds", 0.0) + time.perf_counter() - t0
    result = {
        "scale": scale, "about": SCALES[scale]["about"], "figures": made, "figure_runs": runs,
        "numbers": numbers, "points": len(points), "points_done": len(done),
        "points_failed": [f"{r['run_dir']}" for r in rows if r["status"] == "failed"],
        "engine_seconds": sum(r.get("engine_seconds", 0.0) for r in done),
        "atom_steps": sum(r.get("atom_steps", 0.0) for r in done),
        "wall_seconds": wall, "invocations": previous.get("invocations", 0) + 1,
        "jobs": jobs, "base_config": base.to_dict(),
        "versions": provenance.versions()}
    write_json_atomic(meta_path, result)
    write_index(out, result)
    if failed:
        p, log_file = failed[0]
        raise EngineError("paper", f"point {p.slug} seed {p.seed}",
                          f"{len(failed)} of {len(points)} runs failed (index.html lists "
                          f"what was made); see {log_file}; run the same command again to retry",
                          run_dir=out, returncode=1)
    return result


def twin_points(scale: str, base) -> list[Point]:
    """The planar jet at the round study's D_jet with D_tar = D_jet, at every seed the
    scale's studies run it (issue 24: the round jet beside the planar of its grain size)."""
    width = study_points(_study(scale, "axisymmetric"), base)[0].config(base).jet.width
    want = Point((("jet.width", width),), 0).canonical(base).values
    return sorted((p for p in all_points(scale) if p.values == want), key=lambda p: p.seed)


def _planar_twin(scale: str, base, out: Path) -> dict | None:
    """:func:`twin_points`' finished runs averaged (a :func:`sweep.average` row), or None."""
    rows = [sweep_mod.row(p, pool(out), base) for p in twin_points(scale, base)]
    groups = sweep_mod.average(rows, [])
    return groups[0] if groups and groups[0]["seeds"] else None


def _run_numbers(point: Point, where: Path, base) -> dict:
    """The numbers of one run that the index page quotes: the registry's analysis numbers
    with their errors, the noise floors, and the Euler values."""
    run_dir = point.run_dir(where)
    if not (run_dir / rundir.SUMMARY_FILE).exists():
        return {}
    a = rundir.read_summary(run_dir).get(rundir.ANALYSIS, {})
    keep = ["psi0_euler_deg", "dead_zone_height_euler", "divergence_median_floor",
            "vorticity_median_floor"]
    for num in NUMBERS:
        if num.section == rundir.ANALYSIS:
            keep += [num.name] + ([num.err_key] if num.err_key else [])
    return {"run": f"{point.slug} seed {point.seed}",
            "jet_width": point.config(base).jet.width, **{k: a.get(k) for k in keep}}


def measured(result: dict) -> dict[str, str]:
    """granjet's number for each paper figure, as text (from ``paper.json``'s numbers)."""
    n = result["numbers"]
    big, stick, slip = (n["runs"].get(k, {}) for k in ("largest", "stick", "slip"))
    text = {}
    if stick and slip:
        text["1b"] = (f"dead zone height (axis speed < 0.1 U0) {fmt(stick['dead_zone_height'], stick['dead_zone_height_err'])} D_tar "
                      f"on the stick target, {fmt(slip['dead_zone_height'], slip['dead_zone_height_err'])} on the slip "
                      f"(Euler {fmt(slip['dead_zone_height_euler'])}); D_jet = {stick['jet_width']:g} d")
        text["1c"] = (f"Psi0 = {fmt(slip['psi0_deg'], slip['psi0_err_deg'])} deg, exit speed "
                      f"{fmt(slip['exit_speed'], slip['exit_speed_err'])} U0; D_jet = {slip['jet_width']:g} d")
    gs = n.get("grain_size", {})
    if big:
        w = big["jet_width"]
        text["2a"] = (f"T_G warm {fmt(big['temperature_warm'], big['temperature_warm_err'])}, "
                      f"hot {fmt(big['temperature_hot'], big['temperature_hot_err'])} at "
                      f"D_tar/D_grain = {w:g}")
        if "temperature_warm" in gs:
            text["2a"] += (f"; the power law gives {fmt(gs['temperature_warm']['at_200'])} "
                           "(warm) at 200")
        text["3a"] = (f"median {fmt(big['divergence_median'], big['divergence_median_err'])} within "
                      f"1 D_jet of the target (noise floor {fmt(big['divergence_median_floor'])}); "
                      f"D_jet = {w:g} d")
        text["3b"] = (f"median {fmt(big['vorticity_median'], big['vorticity_median_err'])} (noise "
                      f"floor {fmt(big['vorticity_median_floor'])}); D_jet = {w:g} d")
        text["4a"] = (f"rms |u| difference from Euler {fmt(big['euler_speed_rms'], big['euler_speed_rms_err'])} U0 "
                      f"within 1 D_jet of the target; D_jet = {w:g} d")
        text["4b"] = (f"rms p difference {fmt(big['euler_pressure_rms'], big['euler_pressure_rms_err'])} "
                      f"rho U0^2; D_jet = {w:g} d")
        text["Psi0"] = (f"{fmt(big['psi0_deg'], big['psi0_err_deg'])} deg at D_jet = {w:g} d "
                        f"(Euler {big['psi0_euler_deg']:.2f})")
    if "temperature_warm" in gs:
        tw, th = gs["temperature_warm"]["power_law"], gs["temperature_hot"]["power_law"]
        text["2b"] = (f"T_G warm ~ (D_grain/D_tar)^({fmt(tw['k'], tw['k_err'])}), hot "
                      f"^({fmt(th['k'], th['k_err'])}), over D_tar/D_grain = "
                      f"{', '.join(f'{1 / x:g}' for x in gs['grain_to_target'])}")
    if "psi0_deg" in gs and "Psi0" in text:
        p = gs["psi0_deg"]
        text["Psi0"] += (f"; linear in D_grain/D_tar to the continuum: "
                         f"{fmt(p['continuum'], p['continuum_err'])} deg")
    return text


def write_index(out: Path, result: dict) -> Path:
    """``OUT/index.html``: each figure beside the paper's statement, the paper's number
    and granjet's, with the scale and its cost."""
    text = measured(result)
    esc = html.escape
    rows = []
    for fig, what, claim, number in FIGURES:
        img = result["figures"].get(fig)
        if img:
            cell = f'<a href="{esc(img)}"><img src="{esc(img)}" width="420"></a>'
        elif fig in TEXT_CLAIMS and fig in text:
            cell = "<em>a number in the paper's text, not a figure: granjet's is at the right</em>"
        else:
            cell = "<em>not made (its runs are missing or failed)</em>"
        source = result.get("figure_runs", {}).get(fig, "")
        rows.append(
            f"<tr><td><b>{esc(fig)}</b><br>{esc(what)}</td><td>{cell}<br><small>"
            f"{esc(source)}</small></td><td>{esc(claim)}</td><td>{esc(number)}</td>"
            f"<td>{esc(text.get(fig, '-'))}</td></tr>")
    extra = []
    for name in ("target_width", "friction", "restitution", "stick", *KNOBS, "axisymmetric"):
        img = result["figures"].get(name)
        if img:
            sentence = result["numbers"].get(name, {}).get("sentence", "")
            extra.append(f'<h3>{esc(name.replace("_", " "))}</h3><p>{esc(sentence)}</p>'
                         f'<a href="{esc(img)}"><img src="{esc(img)}" width="640"></a>')
    cost = (f"{result['points_done']} of {result['points']} runs done; engine "
            f"{result['engine_seconds'] / 60:.0f} core-min, {result['atom_steps']:.3g} "
            f"atom-steps; wall time of `granjet paper` {result['wall_seconds'] / 60:.0f} min over "
            f"{result['invocations']} invocation(s) with {result['jobs']} job(s)")
    failed = "".join(f"<li>{esc(f)}</li>" for f in result["points_failed"])
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>granjet: the paper's figures ({esc(result['scale'])})</title>
<style>body{{font-family:sans-serif;max-width:1400px;margin:auto}} td{{vertical-align:top;
padding:6px;border-bottom:1px solid #ccc}} th{{text-align:left}}</style></head><body>
<h1>Perfect fluid flow from granular jet impact: granjet's reproduction</h1>
<p>Scale <b>{esc(result['scale'])}</b>: {esc(result['about'])}. {esc(cost)}.
granjet {esc(str(result['versions'].get('granjet')))} ({esc(str(result['versions'].get('granjet_commit')))}),
{esc(str(result['versions'].get('lammps', '')))} LAMMPS module.</p>
{'<p><b>Failed runs</b> (run the same command again to retry):</p><ul>' + failed + '</ul>' if failed else ''}
<table><tr><th>figure</th><th>granjet</th><th>the paper says</th><th>paper's number</th>
<th>granjet's number</th></tr>
{''.join(rows)}
</table>
<h2>Studies</h2>
{''.join(extra)}
<p>Numbers and tables: <code>paper.json</code>, <code>&lt;study&gt;/sweep.csv</code>; every
run in <code>runs/</code> with its config, seed and versions.</p>
</body></html>
"""
    path = Path(out) / "index.html"
    write_text_atomic(path, page)
    return path


def write_job(out: Path, progress=log.info, source: Path | None = None) -> dict:
    """The paper-scale job: ``config.toml`` (inputs/examples/paper.toml), ``plan.json``
    (grains, steps, atom-steps, predicted core-hours, the packing's seconds), ``pack.sh``
    (one task: the packing and the run directory), ``job.sh`` (the run on its ranks) and
    ``submit.sh`` (queues pack.sh, then job.sh after it); nothing runs. ``source``: another
    config than the paper's (the tests' small jet)."""
    out.mkdir(parents=True, exist_ok=True)
    src = Path(source) if source is not None else config_mod.EXAMPLES / "paper.toml"
    cfg = config_mod.load(src)
    ranks = cfg.run.ranks
    est = plan_mod.estimate(cfg, ranks=ranks)
    core_hours = est["perfect_seconds"] * ranks / 3600  # the serial engine time
    hours = est["predicted_seconds"] / 3600  # on `ranks` ranks, by the scaling model
    numbers = {"scale": "paper", **est, "core_hours": core_hours,
               "hours_at_ranks_ideal": core_hours / ranks, "hours_at_ranks": hours,
               "config": cfg.to_dict()}
    # the packing (hours on one core at 200 d) is a job of its own, so that the ranks do
    # not wait for it and its time does not count against the run's limit
    pack_seconds = plan_mod.packing_seconds(cfg)
    numbers["packing_seconds"] = pack_seconds
    slurm = SlurmOptions()  # the sweeps' defaults: SIGTERM 300 s before, 20 requeues
    write_text_atomic(out / "config.toml", src.read_text())
    write_json_atomic(out / "plan.json", numbers)
    # both requeued at their limit's warning (slurm/requeue.sh.j2), job.sh resuming the
    # run and pack.sh the packing
    scripts = {"job.sh": render("slurm/paper.sh.j2", core_hours=core_hours, hours=hours,
                                limit=max(1, math.ceil(3 * hours)), signal=slurm.signal,
                                max_requeues=slurm.max_requeues, **est),
               "pack.sh": render("slurm/paper_pack.sh.j2", ranks=ranks,
                                 packing_minutes=pack_seconds / 60,
                                 pack_limit=max(1, math.ceil(2 * pack_seconds / 3600)),
                                 signal=slurm.signal, max_requeues=slurm.max_requeues),
               "submit.sh": render("slurm/paper_submit.sh.j2", ranks=ranks)}
    for name, text in scripts.items():
        write_text_atomic(out / name, text)
        (out / name).chmod(0o755)
    progress(f"the paper's job (D_jet = {cfg.jet.width:g} d) is in {out}: {est['grains']} "
             f"grains, {est['atom_steps']:.3g} atom-steps, about {core_hours:.0f} core-hours "
             f"after a packing of about {pack_seconds / 3600:.1f} h on one core; submit it "
             f"with `{out / 'submit.sh'}` (pack.sh, then job.sh after it)")
    return numbers
