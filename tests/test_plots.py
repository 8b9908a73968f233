"""The figures: what each one draws, checked on the drawn artists, not only that a PNG
exists.

Unit tests feed the plot functions small synthetic arrays whose answer is known (a
field with a hot free-surface ring, a feed above a known flux line); the report tests
run :func:`granjet.analysis.report` on the synthetic analysed run of test_analysis and
look at the figures it saves (captured at :func:`granjet.plots.save`).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granjet.analysis import plots


# -- no pyplot, no backend switch ---------------------------------------------------------

def test_import_and_drawing_leave_the_backend_and_pyplot_alone(tmp_path):
    # a notebook's backend: whatever it is, importing granjet and drawing keeps it
    code = f"""
import sys, matplotlib
matplotlib.use("svg")
import granjet.cli.main, granjet.analysis.report, granjet.studies.paper
from granjet.analysis import euler_report, plots
ax = plots.series([1, 2], [[1, 2]], [[0.1, 0.1]], xlabel="x", ylabel="y", labels=["a"])
plots.save(ax, r"{tmp_path / 's.png'}")
euler_report.euler_report(1.0, plot=r"{tmp_path / 'e.png'}")
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "s.png").stat().st_size > 5_000
    assert (tmp_path / "e.png").stat().st_size > 50_000


def test_plot_functions_draw_into_a_given_axes():
    fig, (a1, a2) = plots.figure(1, 2)
    got = plots.series([1, 2], [[1, 2]], [[0.1, 0.1]], xlabel="x", ylabel="y",
                       labels=["a"], ax=a2)
    assert got is a2 and len(a2.lines) + len(a2.containers) > 0 and not a1.has_data()


# -- maps ---------------------------------------------------------------------------------

def _ring_field(n=20):
    """A half-jet field on (n, n) bins of 0.1 D_jet: 1e-3..1e-2 inside, 10 in a one-bin
    ring at its edge (a free surface), NaN outside; and the interior mask."""
    x = (np.arange(n) + 0.5) * 0.1
    y = (np.arange(n) + 0.5) * 0.1 - 0.5
    X, Y = np.meshgrid(x, y)
    rng = np.random.default_rng(1)
    inside = X < 1.0
    interior = X < 0.9
    f = np.where(inside, 10 ** rng.uniform(-3, -2, X.shape), np.nan)
    f[inside & ~interior] = 10.0
    return x, y, f, interior


GEO = dict(target_ratio=1.0, thickness_ratio=0.1)


def test_colour_limits_exclude_free_surface_bins():
    x, y, f, interior = _ring_field()
    # all bins: the ring sets the top of the range
    assert plots.colour_limits(f, log=True)[1] == pytest.approx(10.0)
    ax = plots.field_map(x, y, f, label="f", log=True, interior=interior, **GEO)
    norm = ax.images[0].norm
    # interior only: 2nd-98th percentiles of values drawn from [1e-3, 1e-2]
    assert 1e-3 <= norm.vmin < 2e-3 and 7e-3 < norm.vmax <= 1e-2


def test_map_is_the_full_jet_and_fills_its_canvas():
    x, y, f, interior = _ring_field()
    ax = plots.field_map(x, y, f, label="f", log=True, interior=interior, **GEO)
    x0, x1, _, _ = ax.images[0].get_extent()
    assert x0 == pytest.approx(-x1)          # mirrored about the axis
    assert ax.get_xlim()[0] < -0.9 and ax.get_aspect() == 1.0
    fig = ax.figure
    fig.canvas.draw()
    w, h = ax.get_position().width, ax.get_position().height
    # the map takes a good part of its figure (the old half-jet strip: 0.14)
    assert w * h > 0.3


def test_feed_is_blank_and_hatched_on_maps_and_profiles():
    x, y, f, interior = _ring_field()
    flux = 1.0
    ax = plots.field_map(x, y, f, label="f", log=True, interior=interior, flux_line=flux,
                         **GEO)
    img = np.ma.masked_invalid(ax.images[0].get_array())
    rows = y > flux
    assert img[rows].mask.all() and not img[~rows].mask.all()
    feed = [p for p in ax.patches if p.get_gid() == "feed"]
    assert len(feed) == 1 and feed[0].get_hatch()
    assert ax.get_ylim()[1] == pytest.approx(flux + 0.5)  # half a D_jet of feed in view

    prof = {"y": np.linspace(0.05, 2, 20), "dem": np.linspace(0, 1, 20),
            "euler": np.linspace(0, 1, 20), "dem_err": np.full(20, 0.05)}
    ax = plots.centreline(prof, label="|u| / U0", flux_line=flux)
    assert [p.get_gid() for p in ax.patches].count("feed") == 1

    dem = np.where(np.isfinite(f), 0.5, np.nan)
    ax = plots.contours(x, y, dem, dem, levels=(0.3,), flux_line=flux, **GEO)
    assert [p.get_gid() for p in ax.patches].count("feed") == 1


def test_marked_levels_are_labelled_on_the_map_and_the_colour_bar():
    x = (np.arange(30) + 0.5) * 0.1
    y = (np.arange(30) + 0.5) * 0.1
    X, Y = np.meshgrid(x, y)
    f = 10 ** (-4 + 3 * Y / Y.max())        # from 1e-4 up to 1e-1: crosses both levels
    levels = [(1e-3, "0.1 %", "the paper's small", "solid"),
              (2e-2, "floor", "noise floor", "dotted")]
    ax = plots.field_map(x, y, f, label="f", log=True, levels=levels, **GEO)
    texts = [t.get_text() for t in ax.texts]
    assert "0.1 %" in texts and "floor" in texts
    cbar = ax.images[0].colorbar.ax
    marks = sorted(line.get_ydata()[0] for line in cbar.lines)
    assert marks == pytest.approx([1e-3, 2e-2])


def test_contour_levels_are_labelled():
    x = (np.arange(20) + 0.5) * 0.1
    y = (np.arange(30) + 0.5) * 0.1
    X, Y = np.meshgrid(x, y)
    dem = np.clip(Y / 3, 0, 1)
    ax = plots.contours(x, y, dem, dem * 0.95, levels=(0.3, 0.6, 0.9), **GEO)
    texts = {t.get_text() for t in ax.texts}
    assert {"0.3", "0.6", "0.9"} <= texts


def test_centreline_error_band_is_one_error_bar_wide():
    y = np.linspace(0.05, 2, 20)
    err = np.linspace(0.01, 0.1, 20)
    ax = plots.centreline({"y": y, "dem": np.ones(20), "euler": np.ones(20),
                           "dem_err": err}, label="|u| / U0")
    band = [c for c in ax.collections if c.get_gid() == "error_band"]
    assert len(band) == 1
    xs = band[0].get_paths()[0].vertices[:, 0]
    assert xs.max() - 1 == pytest.approx(err.max())
    assert 1 - xs.min() == pytest.approx(err.max())


def _overlaps_data(ax):
    """The legend's box intersects the box of the axes (in display coordinates)."""
    ax.figure.canvas.draw()
    leg = ax.get_legend().get_window_extent()
    return leg.overlaps(ax.get_window_extent())


def test_legends_are_off_the_data():
    t = np.linspace(0, 1, 30)
    line = np.column_stack([0.5 + t, t])
    ax = plots.free_surface([line], [(0.5 + t, t - 0.05)], **GEO)
    assert not _overlaps_data(ax)
    ax = plots.target_pressure([0.1, 0.3], [0.5, 0.4], [0.01, 0.01], [0.0, 0.2, 0.4],
                               [0.5, 0.47, 0.4], strip=0.2)
    assert not _overlaps_data(ax)


def test_target_pressure_draws_euler_as_a_curve_and_dem_as_strips():
    curve_x = np.linspace(0, 0.5, 101)
    ax = plots.target_pressure([0.125, 0.375], [0.45, 0.3], [0.01, 0.02], curve_x,
                               0.5 * (1 - 4 * curve_x ** 2), strip=0.25)
    euler = [line for line in ax.get_lines() if len(line.get_xdata()) == 101]
    assert len(euler) == 1  # the curve, not a polyline through the strip centres
    # each DEM point spans its strip: horizontal error bars of half the strip's width
    bars = [c for c in ax.collections if len(c.get_segments()) == 2]
    widths = sorted({round(float(abs(seg[1][0] - seg[0][0])), 6)
                     for c in bars for seg in c.get_segments()})
    assert 0.25 in widths


def test_free_surface_near_target_drops_the_jet_top():
    # a half-jet outline: up the jet's side to its top edge at y = 6, across it
    side = np.column_stack([np.full(50, 0.5), np.linspace(0, 6, 50)])
    top = np.column_stack([np.linspace(0.5, 0, 10), np.full(10, 6.0)])
    pieces = plots.near_target([np.concatenate([side, top])], **GEO)
    pts = np.concatenate(pieces)
    assert pts[:, 1].max() < 1.6 and len(pieces) == 1
    # and where the contour runs along the domain's side (x = 1.2 here), cut at a box
    sheet = np.column_stack([np.linspace(0.5, 1.2, 20), np.linspace(0, -0.5, 20)])
    wall = np.column_stack([np.full(10, 1.2), np.linspace(-0.5, 0.2, 10)])
    pieces = plots.near_target([np.concatenate([sheet, wall])], box=(-9, 1.1, -9, 9), **GEO)
    assert np.concatenate(pieces)[:, 0].max() <= 1.1


# -- the report of an analysed run ----------------------------------------------------

@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """The report of test_analysis's synthetic run: {name: Figure} and the paths."""
    sys.path.insert(0, str(Path(__file__).parent))
    from test_analysis import make_run

    from granjet.analysis.pipeline import analyze
    from granjet.analysis.report import report

    run_dir = make_run(tmp_path_factory.mktemp("plots") / "tiny", frames=12)
    analyze(run_dir, figures=False)
    figures = {}
    save = plots.save

    def capture(fig, path, provenance=None, dpi=130):
        figures[Path(path).stem] = getattr(fig, "figure", fig)
        return save(fig, path, provenance, dpi)

    mp = pytest.MonkeyPatch()
    mp.setattr(plots, "save", capture)
    try:
        paths = report(run_dir)
    finally:
        mp.undo()
    return run_dir, figures, paths


def test_report_figures_are_non_trivial(drawn):
    _, figures, paths = drawn
    assert {p.stem for p in paths} == set(figures)
    for p in paths:
        # a blank canvas with axes and a colour bar is ~10-20 kB; these hold data
        assert p.stat().st_size > 25_000, p


def test_report_divergence_and_vorticity_share_one_scale(drawn):
    run_dir, figures, _ = drawn
    a = json.loads((run_dir / "summary.json").read_text())["analysis"]
    norms = []
    for name in ("divergence", "vorticity"):
        ax = figures[name].axes[0]
        im = ax.images[0]
        norms.append((im.norm.vmin, im.norm.vmax, im.get_cmap().name))
        cbar_marks = [line.get_ydata()[0] for line in im.colorbar.ax.lines]
        assert plots.SMALL[name] in cbar_marks
        assert any(m == pytest.approx(a[f"{name}_median_floor"]) for m in cbar_marks)
    assert norms[0] == norms[1]
    assert type(figures["divergence"].axes[0].images[0].norm).__name__ == "LogNorm"


def test_report_feed_shaded_on_every_map_and_profile(drawn):
    _, figures, _ = drawn
    for name in ("snapshot", "temperature", "divergence", "vorticity", "speed_contours",
                 "pressure_contours"):
        axes = [ax for ax in figures[name].axes if ax.get_label() != "<colorbar>"]
        for ax in axes:
            assert any(p.get_gid() == "feed" for p in ax.patches), (name, ax)


def test_report_centreline_has_error_bands(drawn):
    _, figures, _ = drawn
    for name in ("speed_contours", "pressure_contours"):
        profile = figures[name].axes[1]
        band = [c for c in profile.collections if c.get_gid() == "error_band"]
        assert band and np.ptp(band[0].get_paths()[0].vertices[:, 0]) > 0


# -- granjet euler ------------------------------------------------------------------------

def _euler(*args, cwd):
    return subprocess.run([sys.executable, "-m", "granjet.cli", "euler", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_euler_writes_a_figure_only_when_asked(tmp_path):
    out = _euler("--target-ratio", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert list(tmp_path.iterdir()) == [] and "figure" not in out.stdout
    out = _euler("--target-ratio", "1", "--plot", "f/e.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "f" / "e.png").read_bytes()[:4] == b"\x89PNG"
    assert "f/e.png" in out.stdout


# -- the studies' figures (made from a sweep table) ---------------------------------------

def test_study_figures_from_a_synthetic_table(tmp_path):
    from granjet.studies import figures as studies

    def point(**kw):
        p = {"seeds": [1, 2], "jet.width": 20.0, "psi0_euler_deg": 54.24}
        for k in ("psi0_deg", "temperature_warm", "temperature_hot", "exit_speed",
                  "euler_speed_rms", "euler_pressure_rms", "dead_zone_height"):
            p[k], p[k + "_err"] = 1e-3 * (1 + len(kw)) + 0.01 * kw.get("v", 1), 1e-4
        p["psi0_deg_err"] = 0.1
        p.update(kw)
        return p

    table = {"versions": {}, "points": [
        point(grain_to_target=g, **{"target.width_ratio": r, "grains.friction": f,
                                    "target.kind": k, "v": v})
        for g, r, f, k, v in ((0.05, 1.0, 0.1, "slip", 1), (0.025, 2.0, 0.3, "stick", 2),
                              (0.0125, 0.5, 0.5, "slip", 3))]}
    for make in (lambda p: studies.grain_size(table, p),
                 lambda p: studies.target_width(table, p),
                 lambda p: studies.parameter(table, "grains.friction", p, "friction"),
                 lambda p: studies.stick_slip(table, p)):
        path, numbers = make(tmp_path / "s.png")
        assert path.stat().st_size > 20_000 and numbers
