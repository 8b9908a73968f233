"""The round jet end to end: ``granjet run small3d`` (a jammed cylinder of spheres on a
coaxial disk, LAMMPS, then the (r, y) analysis), and its sphere packing. About 2.5 min on
one core shared with another run (packing 35 s, engine 90 s, analysis 40 s); the stick
disk's short run (3 D_tar/U0, the same packing) about 1.5 min more (engine 35 s, analysis
40 s, measured 30 CPU s in all on the loaded machine)."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest

from granjet import config
from granjet.packing import spheres

pytestmark = [pytest.mark.lammps, pytest.mark.slow]


@pytest.fixture(scope="module")
def small3d(tmp_path_factory, lammps_available):
    from granjet.workflow import run

    out = tmp_path_factory.mktemp("runs") / "small3d"
    run_dir = run.run(config.EXAMPLES / "small3d.toml", out=out)
    return run_dir, json.loads((run_dir / "summary.json").read_text())


@pytest.fixture(scope="module")
def small3d_stick(tmp_path_factory, lammps_available):
    """small3d on a stick disk, 2 + 1 D_tar/U0: the dead zone forms within the transient
    (measured 0.307 D_tar over this window, 0.327 +- 0.007 over small3d's 5 + 3)."""
    from granjet.workflow import run

    cfg = config.load("small3d").replace(**{"target.kind": "stick", "time.transient": 2.0,
                                            "time.average": 1.0})
    out = tmp_path_factory.mktemp("runs") / "small3d-stick"
    run_dir = run.run(cfg, out=out)
    return run_dir, json.loads((run_dir / "summary.json").read_text())


def test_the_deck_is_three_dimensional_with_a_disk(small3d):
    run_dir, _ = small3d
    deck = (run_dir / "in.jet.lmp").read_text()
    assert "dimension       3" in deck and "boundary        f f f" in deck
    assert "region          target cylinder y 0.0 0.0 3.0 -3.0 0.0 side out" in deck
    assert "fix             integrate mobile nve/sphere\n" in deck  # no `disc`, no enforce2d


def test_the_jet_is_a_jammed_cylinder_with_a_rough_surface(small3d):
    run_dir, summary = small3d
    record = json.loads((run_dir / "run.json").read_text())
    packing = record["packing"]
    # random close packing of spheres is 0.64; cut by centres, a cylinder of ~1000 of
    # them keeps it to its count's Poisson noise, 1/sqrt(1000) = 3 %
    assert 0.62 < record["packing_fraction"] < 0.66
    # the protocol stops at p/kn <= 1e-4 with overlaps a few times that (measured 4.1e-4 d
    # for this cell), within the bound it checks; read force-free, no pair overlaps
    assert packing["cylinder"] and packing["max_overlap"] <= 0.0
    assert 0.0 < packing["protocol"]["deflated_by"] < spheres.PROTOCOL_MAX_OVERLAP
    # the cell it is cut from is jammed and isostatic: z = 2 x 3 contacts per non-rattler
    # (the protocol's stopping pressure leaves a few excess contacts at most)
    assert packing["protocol"]["jammed"]
    for tile in record["tiles"]:
        rows = [line.split() for line in (run_dir / tile["file"]).read_text().splitlines()
                if len(line.split()) == 7 and line.split()[0].isdigit()]
        xyz = np.array([[float(v) for v in row[4:7]] for row in rows])
        r = np.hypot(xyz[:, 0], xyz[:, 2])
        assert r.max() < 3.0 and r.max() > 2.7  # within the cylinder, out to its surface
        assert len(rows) == tile["n"]


def test_the_run_is_steady_and_its_feed_unloaded(small3d):
    _, summary = small3d
    sim, a = summary["simulation"], summary["analysis"]
    # the window is steady: what enters leaves (measured 0.993, and 1.025 from the cell
    # made force-free; the window's slope scatters by 0.03 between its thirds, the noise
    # of grains leaving in clumps, so 2 of that)
    assert sim["flux_balance"] == pytest.approx(1.0, abs=0.06)
    assert sim["max_pair_overlap_steady"] < sim["max_overlap_bound"]
    # the rigid feed 3 D_jet up carries little of the load (measured 0.3 %)
    assert abs(a["feed_load_fraction"]) < 0.02


def test_the_cone_and_the_disk_load(small3d):
    run_dir, summary = small3d
    a = summary["analysis"]
    assert a["geometry"] == "axisymmetric"
    # the ideal fluid on a disk of D_tar = D_jet: 51.8 deg (granjet.euler.axisymmetric)
    assert a["psi0_euler_deg"] == pytest.approx(51.8, abs=0.1)
    # the DEM sheet is a cone well below the disk's plane and off the axis: by its
    # momentum flux out of the control box's surface of revolution (the planar rule)
    # measured 49.2 +- 0.6 deg at this coarse grain size; the cone (region) rule 43.3 +- 0.4
    assert a["psi0_method"] == "flux" and a["control_box"] == [6.0, 1.5, 12.0]
    assert 30.0 < a["psi0_deg"] < a["psi0_euler_deg"] and a["psi0_err_deg"] < 2.0
    assert 30.0 < a["psi0_region_deg"] < a["psi0_euler_deg"]
    # the steady momentum balance F = Mdot (U0 - u_exit cos Psi0): measured -0.037 +- 0.036
    # (with the cone rule's angle and speed it read +0.086 +- 0.04); within 4 of its sigmas
    assert abs(a["momentum_closure"]) < 0.2
    # the stagnation pressure on the disk's axis is rho U0^2 / 2 for an ideal fluid;
    # measured 0.57 +- 0.10 rho_jet U0^2 in the central annulus
    assert a["p_max"] == pytest.approx(0.5, abs=0.3)
    with h5py.File(run_dir / "fields.h5") as f:
        assert f.attrs["geometry"] == "axisymmetric"
        ut, m = f["u_t"][()], f["sums_m"][()].sum(axis=0)
    # no swirl: the mass-weighted azimuthal velocity is noise (< 1 % of U0)
    ok = np.isfinite(ut)
    assert abs(np.sum(ut[ok] * m[ok]) / np.sum(m[ok])) < 0.01
    assert (run_dir / "figures" / "fields_rz.png").stat().st_size > 10_000


def test_the_plan_counts_the_round_jet(small3d):
    from granjet.config.plan import estimate

    _, summary = small3d
    est = estimate(config.load("small3d"))
    # the estimate's ejecta constant was measured on this run: within 10 %
    assert est["grains"] == pytest.approx(summary["simulation"]["grains_steady_mean"],
                                          rel=0.1)
    assert math.isclose(est["steps"], summary["simulation"]["steps"], rel_tol=0.01)


def test_fig4_in_rz_against_the_axisymmetric_ideal_fluid(small3d):
    run_dir, summary = small3d
    a = summary["analysis"]
    for name in ("speed_contours", "pressure_contours"):
        assert (run_dir / "figures" / f"{name}.png").stat().st_size > 10_000
    with h5py.File(run_dir / "fields.h5") as f:
        euler, inside = f["euler_speed"][()], f["euler_inside"][()].astype(bool)
        y, region = f["y"][()], f["compare_region"][()].astype(bool)
    # up the jet, above the ideal fluid's upstream cut (3 D_jet), it is the uniform stream
    assert np.all(euler[(y > 3.2 * 6.0)[:, None] & inside] == 1.0)
    # the stagnation point: |u| -> 0 on the axis just above the disk (first bin centre,
    # 0.083 D_jet up, r = 0.5 d: a stagnation flow's speed there, measured 0.19 U0)
    assert euler[np.argmin(np.abs(y - 0.5)), 0] < 0.25
    # a 6-sphere jet decelerates well above the disk (the paper's early deceleration at
    # coarse grains): measured rms 0.19-0.20 U0 in speed, 0.22 +- 0.05 in p/p_max (seed 1)
    # over 10 bins
    assert a["euler_bins"] >= 6 and region.sum() == a["euler_bins"]
    assert 0.02 < a["euler_speed_rms"] < 0.4 and a["euler_speed_rms_err"] < 0.05
    assert 0.0 < a["euler_p_rms"] < 0.6
    # the slip disk's stagnation region: the axis speed reaches 0.1 U0 within the first
    # row of bins (measured 0.048 +- 0.006 D_tar, the ideal fluid 0.043)
    assert a["dead_zone_height"] < 0.15 and a["dead_zone_height_euler"] < 0.1


def test_a_stick_disk_holds_a_dead_zone(small3d, small3d_stick):
    _, slip = small3d
    run_dir, stick = small3d_stick
    a, b = stick["analysis"], slip["analysis"]
    assert "variable        touch atom" in (run_dir / "in.jet.lmp").read_text()  # the stick rule
    # grains that touch a stick disk stop: a cap of immobile grains over it, the axis speed
    # below 0.1 U0 up to 0.31 D_tar (measured; slip 0.048): at least 3 times the slip's
    assert a["dead_zone_height"] > 3 * b["dead_zone_height"]
    assert 0.15 < a["dead_zone_height"] < 0.6
    # the frozen grains carry no disk term in the pressure: p_max on the disk stays of the
    # order of the stagnation pressure (measured 0.70 +- 0.06 rho_jet U0^2 over 5 + 3)
    assert 0.2 < a["p_max"] < 1.5
    # the cone leaves the dead zone's rim: still a cone below the ideal fluid's angle
    assert 30.0 < a["psi0_deg"] < a["psi0_euler_deg"]
