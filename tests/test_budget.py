"""The control-box budgets (granjet.fields.budget) on inputs with known answers."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from granjet.fields.budget import (BUDGET_SUMS, SIDES, ControlBudget, control_box,
                                   side_sums)

BOX = (-45.0, 45.0, -25.0, 110.0)   # a 20 d jet's simulation box (domain 1.25 D_jet)
D_JET = D_TAR = 20.0


def _column(rng, n=4000, speed=1.0, stress=0.0, spin=0.0, vx=0.0):
    """A rigid column of grains, |x| < D_jet/2, spanning the control box, moving down
    at ``speed`` (plus ``vx``) under a uniform virial ``stress`` (negative: compression)."""
    pos = np.column_stack([rng.uniform(-D_JET / 2, D_JET / 2, n), rng.uniform(-22, 60, n)])
    vel = np.column_stack([np.full(n, vx), np.full(n, -speed)])
    radius = rng.uniform(0.4, 0.6, n)
    mass = np.pi * radius ** 2
    virial = np.column_stack([np.full(n, stress), np.full(n, stress), np.zeros(n)])
    return SimpleNamespace(pos=pos, vel=vel, omega=np.full(n, spin), radius=radius,
                           mass=mass, virial=virial)


def test_the_box_lies_inside_the_simulation_box_below_the_feed():
    half, depth, top = control_box(D_TAR, D_JET, BOX)
    assert half == 35.0 and depth == 15.0 and top == 40.0


def test_a_rigid_column_carries_out_what_it_brings_in():
    rng = np.random.default_rng(1)
    # many frames of a column crossing top and bottom: mass, momentum and energy in equal
    # out; under a uniform stress the stress terms cancel between top and bottom too
    frames = [_column(rng, stress=-0.3, spin=0.5) for _ in range(40)]
    b = ControlBudget(frames, D_TAR, D_JET, BOX, blocks=4).run()
    r = b.results
    # the strip holds ~ n w / 82 grains a frame (~100): the sums' sampling error over 40
    # frames is ~1/sqrt(4000) = 1.6 %; 5 sigma
    assert r.mass_out_over_in == pytest.approx(1.0, abs=0.08)
    assert r.energy_out_over_in == pytest.approx(1.0, abs=0.08)
    assert abs(r.dissipation) < 0.08
    # momentum: the column's flux in and out cancel, and so does a uniform stress:
    # a net outflow within the sampling error of the inflowing momentum flux
    assert abs(r.momentum_out) < 0.08 * r.inflow_mass
    # the inflow is the column's own: rho U0 D_jet with rho = sum m / area
    f = frames[0]
    rho = f.mass.sum() / (D_JET * 82.0)
    assert r.inflow_mass == pytest.approx(rho * D_JET, rel=0.08)


def test_stress_work_and_rotation_are_counted_with_their_signs():
    rng = np.random.default_rng(2)
    f = _column(rng, n=20000, stress=-0.2, spin=1.0)
    s = side_sums(f.pos, f.vel, f.omega, f.radius, f.mass, f.virial, 35.0, 15.0, 40.0, 2.0)
    top = s[SIDES.index("top")]
    # entering downward at U0 through the top: outward flux negative, rotation's share
    # of the kinetic energy r^2 omega^2 / 2 / |v|^2 ~ 0.13 (r^2 ~ 0.25)
    k = {name: top[i] for i, name in enumerate(BUDGET_SUMS)}
    assert k["mass"] < 0 and k["energy_translation"] < 0 and k["energy_rotation"] < 0
    assert 0.08 < k["energy_rotation"] / k["energy_translation"] < 0.2
    # compression (S < 0) pushing a column that moves in: the grains outside work on
    # those inside, an energy inflow: outward -(S v).n = -S_yy v_y = -0.2 per grain (/w)
    assert k["energy_stress"] == pytest.approx(-0.2 * f.pos[
        (np.abs(f.pos[:, 1] - 40.0) < 1.0)].shape[0] / 2.0, rel=1e-12)
    # nothing crosses the sides of a column narrower than the box
    for side in ("right", "left"):
        assert np.all(s[SIDES.index(side)][:-1] == 0)


@pytest.mark.parametrize("folded", [False, True])
def test_mean_flow_outflux_of_a_uniform_spreading_flow(folded):
    """density 0.8, u = (sign(x) 0.6, -0.5): out through each side 0.8 (0.61/2) 0.6 H,
    through the bottom 0.8 (0.61/2) 0.5 2W (H the sides' height, W the half width)."""
    from granjet.fields.budget import mean_flow_outflux
    from granjet.fields.coarse import Grid

    grid = Grid.covering((-40, 40, -30, 30), 2.5, fold=folded)
    X, _ = np.meshgrid(grid.x, grid.y)
    density = np.full(X.shape, 0.8)
    ux, uy = 0.6 * np.sign(X), np.full(X.shape, -0.5)
    W, depth, top = 30.0, 20.0, 24.0
    e = 0.8 * 0.5 * (0.36 + 0.25)
    expected = 2 * e * 0.6 * (depth + top) + e * 0.5 * 2 * W
    assert mean_flow_outflux(density, ux, uy, grid, W, depth, top) == pytest.approx(
        expected, rel=1e-9)


@pytest.mark.parametrize("phi", [0.0, 0.8])
def test_the_budgets_error_is_that_of_its_frames_with_their_correlation_time(phi):
    """Per-frame sums with a known noise: the energy inflow 1 through the top every
    frame, an outflow 0.5 + x_t through the right side, x_t AR(1) with coefficient phi
    and stationary sd sigma. The dissipated fraction's error is then sigma sqrt(2 tau /
    n), tau = (1 + phi) / (2 (1 - phi)) (1/2 for independent frames). Its frames estimate
    must be that to 15 % (the estimate's own scatter: about sqrt(2 (2M + 1) / n) in tau,
    Sokal, i.e. 3-9 % here for n = 4000), and the quoted error the larger of it and the
    four blocks' scatter."""
    from granjet.fields.budget import budget_results

    rng = np.random.default_rng(3)
    n, sigma = 4000, 0.05
    x = np.empty(n)
    x[0] = rng.normal(0.0, sigma)
    for t in range(1, n):  # stationary AR(1): innovations of sd sigma sqrt(1 - phi^2)
        x[t] = phi * x[t - 1] + rng.normal(0.0, sigma * np.sqrt(1 - phi * phi))
    energy = BUDGET_SUMS.index("energy_translation")
    mass = BUDGET_SUMS.index("mass")
    frames = np.zeros((n, len(SIDES), len(BUDGET_SUMS)))
    frames[:, SIDES.index("top"), energy] = -1.0
    frames[:, SIDES.index("right"), energy] = 0.5 + x
    frames[:, SIDES.index("top"), mass] = -1.0
    frames[:, SIDES.index("right"), mass] = 1.0
    blocks = frames.reshape(4, n // 4, len(SIDES), len(BUDGET_SUMS)).sum(axis=1)
    r = budget_results(blocks, [n // 4] * 4, frame_sums=frames)
    tau = (1 + phi) / (2 * (1 - phi))
    expected = sigma * np.sqrt(2 * tau / n)
    assert r["dissipation"] == pytest.approx(0.5 - x.mean(), abs=1e-12)
    assert r["dissipation_err_frames"] == pytest.approx(expected, rel=0.15)
    assert r["dissipation_err"] == max(r["dissipation_err_frames"], r["dissipation_err_blocks"])
    assert r["mass_out_over_in_err"] == 0.0  # no noise in the mass
    # without frame sums: the blocks' error alone
    assert budget_results(blocks, [n // 4] * 4)["dissipation_err"] == \
        r["dissipation_err_blocks"]
