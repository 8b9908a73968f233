"""A real LAMMPS run of a small jet (D_jet = 12 d), end to end, checked against physics.

The run is the session fixture ``small_run`` (tests/conftest.py), shared with
tests/test_reliability.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import agree

from granjet import config
from granjet.workflow import run
from granjet.fields.dumps import list_dumps, read_frame
from granjet.errors import InputFileError

pytestmark = [pytest.mark.lammps]

SMALL = config.EXAMPLES / "small.toml"


def _frames(run_dir):
    return [path for _, path in list_dumps(run_dir / "dumps")]


def test_run_directory_holds_everything(small_run):
    run_dir, summary = small_run
    for name in ("config.toml", "run.json", "in.jet.lmp", "log.lammps", "ledger.csv",
                 "tile.0.data", "target.csv", "summary.json", "fields.h5",
                 "checkpoints/state.json"):
        assert (run_dir / name).exists(), name
    assert config.load(run_dir / "config.toml") == config.load(SMALL)
    assert summary["seed"] == 7 and "lammps" in summary["versions"]
    assert json.loads((run_dir / "run.json").read_text())["status"] == "complete"


def test_steady_mass_flux_balance(small_run):
    sim = small_run[1]["simulation"]
    # in = out in steady state. The window is 3 D_tar/U0 = 36 d/U0, about 350 units of
    # mass through the jet; the box's content fluctuates by ~10 grains (8 units) as
    # grains leave one by one, so the measured ratio scatters by ~2-3 %: allow 5 %.
    assert abs(sim["flux_balance"] - 1.0) < 0.05
    # and the inflow is the jet's nominal flux rho_jet U0 D_jet (continuous rigid feed):
    # the flux line sits in the rigid feed, so only grain granularity (<1 %) remains
    assert abs(sim["flux_in"] - 1.0) < 0.02


def test_overlaps_stay_under_the_rigidity_bound(small_run):
    sim = small_run[1]["simulation"]
    # in the averaging window; the start-up impact (the whole jammed column hits the
    # target at once, not one grain at U0 as the bound assumes) goes ~20 % beyond it
    # (seen 6.1e-3 d at the wall) and is discarded with the transient
    assert sim["max_pair_overlap_steady"] < sim["max_overlap_bound"]
    assert sim["max_wall_overlap_steady"] < sim["max_overlap_bound"]
    assert sim["max_wall_overlap"] < 1.5 * sim["max_overlap_bound"]


def test_no_grain_passes_through_the_target(small_run):
    run_dir, summary = small_run
    assert summary["simulation"]["grains_inside_target_max"] == 0
    meta = json.loads((run_dir / "run.json").read_text())
    half, thick = 0.5 * meta["target_width"], meta["target_thickness"]
    for path in _frames(run_dir):
        frame = read_frame(path)
        x, y = frame.pos[:, 0], frame.pos[:, 1]
        assert not np.any((np.abs(x) < half) & (y < 0) & (y > -thick)), path


def test_grains_leave_sideways_at_a_finite_angle(small_run):
    a = small_run[1]["analysis"]
    # the paper's D_jet = 200 d jet leaves at 51 deg; a 12-d jet is coarse, so only the
    # issue's physical bracket is asserted: neither along the axis nor along the plate
    assert 30.0 < a["psi0_deg"] < 80.0
    assert math.isfinite(a["psi0_err_deg"])


def test_a_three_time_unit_window_says_its_region_psi0_error_is_a_lower_bound(small_run):
    a = small_run[1]["analysis"]
    # The region estimator's per-frame series holds a grain for its whole time in the
    # region: its correlation time is 12-13 frames (measured over 24 D_tar/U0 of this jet,
    # seed 7), so 30 frames cannot measure their own error, and it must say so (45 of 48
    # such windows of six long runs did). The flux estimator counts a grain once, as it
    # crosses the box's side: 0.5-2.3 frames, and its 3 D_tar/U0 windows mostly measure
    # their error (11 of 48 flagged); whichever it says, it says it.
    assert a["psi0_region_err_lower_bound"] is True
    assert isinstance(a["psi0_err_lower_bound"], bool)


def test_the_jet_is_jammed_and_its_inflow_does_not_repeat_within_a_block(small_run):
    run_dir, summary = small_run
    meta = json.loads((run_dir / "run.json").read_text())
    p = meta["packing"]
    # just jammed: the protocol's jamming fraction (seed-to-seed 0.836..0.845 at these
    # sizes, see tests/test_packing.py), overlaps <= 1e-5 d
    assert p["jammed"] and 0.83 < p["packing_fraction"] < 0.85
    assert p["max_overlap"] <= 1e-5
    cfg = config.load(run_dir / "config.toml")
    block = cfg.time.average / cfg.analysis.blocks * cfg.target_width
    assert meta["repeat_length"] >= block
    assert len(meta["tiles"]) >= 2


def test_target_force_closes_the_momentum_balance(small_run):
    """Force on the target = momentum flux in - out (+ the feed's push), every term
    measured: the ledger's per-step force, the mass fluxes, the ejecta's speed and angle."""
    a = small_run[1]["analysis"]
    # the balance holds for time averages of a steady flow; the window's momentum storage
    # (the box's content changes by a few grains' momentum over the window) and the exit
    # speed's spread within a sheet make it inexact by a few percent at D_jet = 12 d
    # (measured: -1.3 +- 1.0 % at D_jet = 20 d); 3 errors plus 3 % of slack
    assert abs(a["momentum_closure"]) < 3 * a["momentum_closure_err"] + 0.03
    # the control box's, with the jet's inflow from the engine (Mdot U0 + the feed's push)
    # and the outflow through its sides and bottom from the dumps: as tight
    assert abs(a["budget_momentum_closure"]) < 3 * a["budget_momentum_closure_err"] + 0.03
    # the top face carries all but the grazing contacts on the target's sides
    assert a["target_face_force"] == pytest.approx(a["target_force"], rel=0.03)
    # the target's centre pressure and p_max are one number (p_max from the contacts)
    assert a["p_max"] == pytest.approx(a["target_centre_pressure"])


def test_the_feed_carries_little_load(small_run):
    a = small_run[1]["analysis"]
    # the rigid feed starts where the Euler pressure is below 1e-3 p_max; the granular
    # jet transmits more (measured 2.5 % of the target force at D_jet = 20 d, 3 D_jet up),
    # so this is a bound on what the feed's load may be here, reported in the summary
    assert 0.0 <= a["feed_load_fraction"] < 0.05
    meta = json.loads((small_run[0] / "run.json").read_text())
    assert meta["euler_pressure_at_flux_line"] < 1e-3


def test_refuses_to_overwrite_a_run(small_run):
    run_dir, _ = small_run
    with pytest.raises(InputFileError, match="already holds a complete, analysed run .* "
                                             "analyse it again with `granjet analyze"):
        run.run(SMALL, out=run_dir)


def _consistent(a, b, name, slack):
    """Two runs agree on ``name`` within 3 combined block errors plus ``slack``."""
    return agree(a, b, f"{name}_deg", f"{name}_err_deg", slack=slack)


@pytest.mark.mpi
def test_two_mpi_ranks_agree_with_serial(small_run, small_mpi_run):
    mpi = small_mpi_run[1]
    assert mpi["simulation"]["ranks"] == 2
    assert abs(mpi["simulation"]["flux_balance"] - 1.0) < 0.05
    assert mpi["simulation"]["grains_inside_target_max"] == 0
    assert _consistent(mpi["analysis"], small_run[1]["analysis"], "psi0", slack=2.0)


@pytest.mark.liggghts
def test_liggghts_agrees_with_lammps_on_the_same_jet(small_run, tmp_path, liggghts_available):
    """The same config on LIGGGHTS: Psi0, centre-line speed and mass flux as with LAMMPS."""
    import h5py

    out = run.run(SMALL, out=tmp_path / "liggghts", engine="liggghts")
    lig = json.loads((out / "summary.json").read_text())
    lmp = small_run[1]
    assert lig["config"]["run"]["engine"] == "liggghts"
    assert "LIGGGHTS" in lig["versions"]["engine"]
    # 2 deg of slack as above; the engines also differ in grain inertia (spheres vs disks)
    assert _consistent(lig["analysis"], lmp["analysis"], "psi0", slack=2.0)
    # each flux balance scatters by ~2-3 % (see test_steady_mass_flux_balance)
    assert abs(lig["simulation"]["flux_balance"] - lmp["simulation"]["flux_balance"]) < 0.06

    def centreline(run_dir):
        with h5py.File(run_dir / "fields.h5") as f:
            y, speed = f["y"][:], f["speed"][:, 0]
            with np.errstate(invalid="ignore", divide="ignore"):  # empty bins above the jet
                blocks = (np.hypot(f["sums_px"][:, :, 0], f["sums_py"][:, :, 0])
                          / f["sums_mass"][:, :, 0])
        err = blocks.std(axis=0) / np.sqrt(len(blocks) - 1)
        keep = (y > 0) & (y < 1.5 * 12.0)
        return speed[keep], err[keep]

    a, ea = centreline(out)
    b, eb = centreline(small_run[0])
    # block errors from 4 blocks are rough, so 4 sigma of the combined spread plus 0.03 U0 for the
    # bins next to the stagnation point where the two contact laws differ most
    assert np.all(np.abs(a - b) <= 4 * np.hypot(ea, eb) + 0.03)


def test_a_serial_run_keeps_its_core_throughput_for_the_next_predictions(small_run):
    # the session's small run (its cache is the session's, conftest) recorded atom-steps
    # per CPU second; predictions now say they come from this machine
    from granjet.config import plan

    rate, source = plan.throughput()
    assert "measured on this machine" in source
    # within a factor 30 of the development machine's 17 M/s: a real rate, not a unit slip
    assert plan.THROUGHPUT / 30 < rate < plan.THROUGHPUT * 30
