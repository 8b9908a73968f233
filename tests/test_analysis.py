"""End to end: analyze() on a tiny synthetic run directory, and the Euler comparison.

The synthetic run is the Euler solution itself sampled by grains: a jittered hexagonal
packing filling the Euler fluid, each grain moving with the Euler velocity at its centre
(plus a little noise) and carrying the contact virial of the Euler pressure. Its
analysis must then agree with Euler up to the binning and sampling errors.
"""

import dataclasses
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from granjet.euler import compare
from granjet.analysis.pipeline import analyze
from granjet.analysis.report import report
from granjet.fields.dumps import dump_path, write_dump
from granjet.errors import InputFileError
from granjet.deck.prepare import run_record
from granjet.euler import JetImpact
from granjet.rundir import write_run
from granjet.fields.coarse import Grid, derive

D_JET = 10.0
RADIUS = 0.475
CELL = math.sqrt(3) / 2           # area per grain of a unit hexagonal lattice, d^2
PHI = math.pi * RADIUS ** 2 / CELL
DT, EVERY, START = 0.002, 4000, 20000

CONFIG = f"""seed = 4242
[jet]
width = {D_JET}
packing_fraction = 0.82
tile_length = 10.0
[target]
width_ratio = 1.0
kind = "slip"
[domain]
upstream = 1.0
side = 0.6
below = 0.6
[time]
transient = 4.0
average = 8.0
[output]
dump_interval = 0.8
log_interval = 0.4
[analysis]
bin_size = 1.25
min_samples = 5
blocks = 3
"""


def _grains(jet, rng, box, noise=0.01):
    xlo, xhi, ylo, yhi = box
    i, j = np.meshgrid(np.arange(-30, 31), np.arange(-15, 50))
    x = i + 0.5 * (j % 2) + rng.uniform(0, 1)
    y = j * math.sqrt(3) / 2 + rng.uniform(0, math.sqrt(3))
    pos = np.column_stack([x.ravel(), y.ravel()])
    pos = pos[(pos[:, 0] > xlo) & (pos[:, 0] < xhi) & (pos[:, 1] > ylo) & (pos[:, 1] < yhi)]
    ux, uy = jet.velocity(pos[:, 0] / D_JET, pos[:, 1] / D_JET)
    keep = np.isfinite(ux)
    pos, vel = pos[keep], np.column_stack([ux[keep], uy[keep]])
    vel += rng.normal(0, noise, vel.shape)
    p = jet.pressure(pos[:, 0] / D_JET, pos[:, 1] / D_JET)  # rho U0^2, rho = PHI
    virial = np.zeros((len(pos), 3))
    virial[:, :2] = -(p * PHI * CELL)[:, None]
    n = len(pos)
    return dict(ids=np.arange(1, n + 1), types=np.ones(n, int), radius=np.full(n, RADIUS),
                mass=np.full(n, math.pi * RADIUS ** 2), pos=pos, vel=vel, virial=virial)


def make_run(run_dir: Path, frames=20, seed=0) -> Path:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.toml").write_text(CONFIG)
    from granjet.config import load

    cfg = load(run_dir / "config.toml")
    box = cfg.box
    jet = JetImpact(1.0)
    rng = np.random.default_rng(seed)
    (run_dir / "dumps").mkdir(exist_ok=True)
    steps = [START - 2 * EVERY, START - EVERY] + [START + k * EVERY for k in range(frames)]
    for step in steps:
        g = _grains(jet, rng, box)
        if step < START:  # transient frames, outside the window: would spoil everything
            g["vel"] = -g["vel"]
        write_dump(dump_path(run_dir / "dumps", step), step, box, **g)
    # the record prepare would write, with the synthetic run's steps and box
    record = run_record(cfg, {}, PHI, cfg.tile_length, [dict(file="tile.0.data", n=0,
                                                             mass=1.0)])
    record = dataclasses.replace(
        record, dt=DT, time_unit=D_JET, avg_start_step=START, end_step=steps[-1],
        dump_every=EVERY, jet_density=PHI, packing_fraction=PHI, box=list(box),
        status="complete")
    write_run(run_dir, record)
    (run_dir / "summary.json").write_text(json.dumps({"engine": {"steps": steps[-1]},
                                                      "wall_time": 12.5}))
    return run_dir


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    run_dir = make_run(tmp_path_factory.mktemp("run") / "tiny")
    return run_dir, analyze(run_dir)


def test_analyze_numbers(analysed):
    run_dir, a = analysed
    assert a["frames_used"] == 20 and a["frames_dropped"] == 0
    assert a["window_steps"] == [START, START + 19 * EVERY]
    # Psi0: the grains past the edge and below y = -D_jet/4 move with the Euler velocity,
    # which there is within ~0.5 deg of the asymptotic sheet direction (the streams are
    # still turning a little this close to the edge); few grains, so allow 1 deg.
    assert a["psi0_deg"] == pytest.approx(a["psi0_euler_deg"], abs=1.0)
    assert a["psi0_euler_deg"] == pytest.approx(54.2387, abs=1e-3)
    # Speed: bin means of a smooth field differ from its value at the bin centre by
    # ~ h^2 |u''| / 24 plus noise 0.01/sqrt(samples): a few 1e-3; seen 0.002-0.003.
    assert a["euler_speed_rms"] < 0.01
    assert a["euler_bins"] > 25
    # Pressure: a 1.25 d bin holds 1-3 lattice grains, so its virial sum fluctuates by
    # ~30 % per frame, ~5 % over 20 frames x 2 mirror halves; p_max is one such bin
    # (Euler mean over it: 0.49) and divides every p/p_max. Seen 0.47-0.53, rms 0.04-0.09.
    assert a["p_max"] == pytest.approx(0.49, abs=0.07)
    assert a["euler_p_rms"] < 0.15
    # Noise 0.01 U0 per component gives T_G ~ rho s^2 = 1e-4; the velocity change across
    # a bin adds ~ (h du/dx)^2/24 ~ 2e-3 near the stagnation point. Seen 2.4-2.8e-3.
    assert 0 < a["temperature_warm"] < 5e-3
    assert a["temperature_hot"] >= a["temperature_warm"] * 0.5
    # The Euler flow has zero divergence and vorticity: what remains is the noise and
    # the centred-difference error (h^2/6 times the third derivative): seen medians
    # ~0.015 U0/D_tar.
    assert a["divergence_median"] < 0.05 and a["vorticity_median"] < 0.05
    # The half-packing contour against the Euler free streamline: bins are 0.125 D_jet,
    # the contour is interpolated within one; seen medians 0.003-0.01 D_jet.
    assert a["free_surface_offset_median"] < 0.03
    for key in ("psi0_err_deg", "temperature_warm_err", "euler_speed_rms_err"):
        assert a[key] is not None and a[key] >= 0


def test_summary_keeps_other_keys(analysed):
    run_dir, a = analysed
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["wall_time"] == 12.5 and s["engine"] == {"steps": START + 19 * EVERY}
    assert s["analysis"]["psi0_deg"] == pytest.approx(a["psi0_deg"])


def test_fields_h5(analysed):
    run_dir, _ = analysed
    with h5py.File(run_dir / "fields.h5", "r") as f:
        assert h5py.h5ds.is_scale(f["x"].id) and h5py.h5ds.is_scale(f["y"].id)
        for name in ("speed", "pressure", "temperature", "divergence", "vorticity",
                     "packing_fraction", "euler_speed", "compare_region"):
            ds = f[name]
            assert ds.shape == (len(f["y"]), len(f["x"]))
            assert ds.dims[0][0].name == "/y" and ds.dims[1][0].name == "/x"
            assert "units" in ds.attrs
        assert f["sums_mass"].shape == (3, len(f["y"]), len(f["x"]))
        assert f["x"][0] > 0  # folded half jet
        assert f.attrs["seed"] == 4242
        assert "width = 10.0" in f.attrs["config_toml"]
        versions = json.loads(f.attrs["versions"])
        assert "MDAnalysis" in versions and "granjet" in versions
    assert not list(run_dir.glob("*.tmp"))


def test_figures(analysed):
    run_dir, a = analysed
    paths = [Path(p) for p in a["figures"]]
    assert {p.stem for p in paths} == {"snapshot", "temperature", "divergence", "vorticity",
                                       "speed_contours", "pressure_contours", "free_surface"}
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [Path(p) for p in report(run_dir)] == paths


def test_broken_frame_fails_or_is_skipped(tmp_path):
    run_dir = make_run(tmp_path / "broken", frames=6)
    bad = dump_path(run_dir / "dumps", START + 2 * EVERY)
    bad.write_text(bad.read_text()[:-200])
    with pytest.raises(InputFileError) as err:
        analyze(run_dir, figures=False)
    assert str(bad) in str(err.value) and f"step {START + 2 * EVERY}" in str(err.value)
    a = analyze(run_dir, complete_frames=True, figures=False)
    assert a["frames_used"] == 5 and a["frames_dropped"] == 1
    assert a["dropped_steps"] == [START + 2 * EVERY]


def test_empty_window_names_directory_and_window(tmp_path):
    run_dir = make_run(tmp_path / "empty", frames=1)
    info = json.loads((run_dir / "run.json").read_text())
    info["avg_start_step"] = 10 ** 7
    (run_dir / "run.json").write_text(json.dumps(info))
    with pytest.raises(InputFileError) as err:
        analyze(run_dir)
    assert str(run_dir / "dumps") in str(err.value) and "10000000 <= step" in str(err.value)


class FakeJet:
    """The Euler API on a made-up flow: a uniform stream u = (0, -1) everywhere in the
    strip |x| < 1/2, y > 0, with p = 0.5 (1 - y) for y < 1, NaN outside."""

    def speed(self, x, y):
        return np.where((np.abs(x) < 0.5) & (y > 0), 1.0, np.nan)

    def pressure(self, x, y):
        return np.where((np.abs(x) < 0.5) & (y > 0), 0.5 * np.clip(1 - y, 0, 1), np.nan)

    def free_surfaces(self):
        y = np.linspace(0, 3, 50)
        return np.full_like(y, 0.5), y


def test_compare_with_a_fake_solution():
    D = 10.0
    grid = Grid.covering((0, 10, -2, 30), 1.0, fold=True)
    X, Y = grid.mesh()
    fake = FakeJet()
    euler = compare.euler_on_grid(fake, grid, D)
    assert euler["euler_inside"].sum() == 5 * (grid.shape[0] - 2)  # 2 rows below y = 0
    # DEM fields equal to the fake plus a known speed offset.
    inside = euler["euler_inside"]
    fields = {"valid": inside, "packing_fraction": np.where(inside, 0.8, 0.0),
              "speed": np.where(inside, 1.0 + 0.01, np.nan),
              "p_over_pmax": euler["euler_p_over_pmax"]}
    region = compare.comparison_region(fields, euler, grid, jet_width=D, target_width=D,
                                       target_thickness=4.0, jet_packing=0.8)
    # Eroded by one bin at the free surface x = 5 (column 4 out), kept at the folded axis,
    # not eroded by the target below (a wall), within 1 D_jet = 10 bins of the target.
    assert region[:, :4].any() and not region[:, 4:].any()
    assert Y[region].min() == 0.5 and Y[region].max() == 9.5
    e = compare.error_norms(fields, euler, region)
    # Constant offset: exact up to round-off.
    assert e["speed_rms"] == pytest.approx(0.01) and e["speed_max"] == pytest.approx(0.01)
    assert e["p_rms"] == pytest.approx(0.0, abs=1e-15)
    lines = compare.dem_free_surface(fields["packing_fraction"], grid, 0.8, D, D, 4.0)
    off = compare.free_surface_offset(lines, compare.euler_free_surfaces(fake),
                                      target_ratio=1.0, thickness_ratio=0.4)
    # Half-packing contour of a step between bin centres 4.5 and 5.5 d: x = 5 d = 0.5
    # D_jet, on the fake surface: only the densification step (1e-3 D_jet) remains.
    assert off["points"] > 0 and off["max"] < 2e-3


def test_centre_pressure_bins_define_p_max():
    grid = Grid.covering((-5, 5, -2, 8), 1.0)
    X, Y = grid.mesh()
    n = grid.shape[0] * grid.shape[1]
    sums = np.zeros((11,) + grid.shape)
    sums[0] = sums[1] = 100
    # contact virial: pressure 2 at the two centre bins, 1 elsewhere
    p = np.where((np.abs(X) < 1) & (Y > 0) & (Y < 1), 2.0, 1.0)
    sums[8] = sums[9] = -p * grid.area
    f = derive(sums, 1, grid)
    assert f["p_max"] == pytest.approx(2.0)
    assert np.nanmax(f["p_over_pmax"]) == pytest.approx(1.0) and n > 0


def test_postprocess_scripts(analysed, tmp_path):
    import subprocess
    import sys

    run_dir, _ = analysed
    root = Path(__file__).resolve().parent.parent / "postprocess"
    for script, args in (("fig4_contours.py", [run_dir]),
                         ("psi0_vs_target_ratio.py", [run_dir, run_dir]),
                         ("fig2b_temperature_vs_grain_size.py", [run_dir])):
        out = subprocess.run([sys.executable, str(root / script), *map(str, args)],
                             cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        for line in out.stdout.split():
            path = Path(line) if Path(line).is_absolute() else tmp_path / line
            assert path.read_bytes()[:4] == b"\x89PNG"
