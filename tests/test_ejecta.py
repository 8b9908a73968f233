"""Ejecta angle from synthetic outgoing streams at a known angle."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from granjet.fields.ejecta import EjectaAngle, stream_sums

D_JET, D_TAR = 20.0, 20.0


def _frame(rng, psi, n_stream=300, noise=0.02, step=0):
    """Two sheets leaving the target edges at psi from -y, plus an incoming jet above the
    target and a few stuck (type 2) grains, which must not count."""
    d = np.array([math.sin(psi), -math.cos(psi)])
    parts = []
    for side in (1.0, -1.0):
        s = rng.uniform(0.3 * D_JET, 1.5 * D_JET, n_stream)      # distance along the sheet
        w = rng.uniform(0, 0.5 * D_JET, n_stream)                 # across it
        normal = np.array([math.cos(psi), math.sin(psi)])
        pos = np.array([0.5 * D_TAR, 0.0]) + s[:, None] * d + w[:, None] * normal
        vel = d + rng.normal(0, noise, (n_stream, 2))
        pos[:, 0] *= side
        vel[:, 0] *= side
        parts.append((pos, vel, np.ones(n_stream, int)))
    jet = np.column_stack([rng.uniform(-10, 10, 400), rng.uniform(1, 30, 400)])
    parts.append((jet, np.tile([0.0, -1.0], (400, 1)), np.ones(400, int)))
    stuck = np.column_stack([rng.uniform(11, 40, 50), rng.uniform(-20, -6, 50)])
    parts.append((stuck, np.tile([0.7, -0.1], (50, 1)), np.full(50, 2)))
    pos = np.concatenate([p[0] for p in parts])
    vel = np.concatenate([p[1] for p in parts])
    types = np.concatenate([p[2] for p in parts])
    return SimpleNamespace(pos=pos, vel=vel, mass=np.ones(len(pos)), types=types, step=step)


@pytest.mark.parametrize("psi_deg", [30.0, 54.24, 70.0])
def test_known_angle(psi_deg):
    rng = np.random.default_rng(int(psi_deg))
    frames = [_frame(rng, math.radians(psi_deg), step=k) for k in range(8)]
    r = EjectaAngle(frames, D_TAR, D_JET, blocks=4).run().results
    # Velocity noise 0.02 U0 per component over ~ 8 x 2 x 200 selected grains: the mean
    # direction scatters by 0.02/sqrt(3000) rad ~ 0.02 deg; 0.1 deg is 5 sigma.
    assert r.psi0_deg == pytest.approx(psi_deg, abs=0.1)
    assert r.psi0_right_deg == pytest.approx(psi_deg, abs=0.15)
    assert r.psi0_left_deg == pytest.approx(psi_deg, abs=0.15)
    assert 0 < r.psi0_err_deg < 0.1
    assert r.samples > 500  # at 70 deg only part of each sheet is below y = -D_jet/4


def test_selection_excludes_jet_stuck_and_inward_grains():
    pos = np.array([[16.0, -10.0], [16.0, -10.0], [5.0, 10.0], [-16.0, -10.0], [16.0, -10.0]])
    vel = np.array([[0.8, -0.6], [-0.8, -0.6], [0.0, -1.0], [-0.8, -0.6], [0.8, -0.6]])
    types = np.array([1, 1, 1, 1, 2])
    s = stream_sums(pos, vel, np.ones(5), types, D_TAR, 0.25 * D_JET)
    assert s[0, 0] == 1 and s[1, 0] == 1          # one outgoing grain on each side
    assert s[0, 2] == pytest.approx(0.8) and s[1, 2] == pytest.approx(0.8)


def _asymmetric_frame(rng, psi_right, psi_left, n=200, noise=0.02, step=0):
    """Two sheets at different angles (a run whose sheets disagree)."""
    parts = []
    for side, psi in ((1.0, psi_right), (-1.0, psi_left)):
        d = np.array([math.sin(psi), -math.cos(psi)])
        s = rng.uniform(0.3 * D_JET, 1.5 * D_JET, n)
        pos = np.array([0.5 * D_TAR, 0.0]) + s[:, None] * d
        vel = d + rng.normal(0, noise, (n, 2))
        pos[:, 0] *= side
        vel[:, 0] *= side
        parts.append((pos, vel))
    pos = np.concatenate([p[0] for p in parts])
    vel = np.concatenate([p[1] for p in parts])
    return SimpleNamespace(pos=pos, vel=vel, mass=np.ones(len(pos)),
                           types=np.ones(len(pos), int), step=step)


def test_sheets_that_disagree_set_the_error_not_the_blocks():
    # Right sheet at 50 deg, left at 48 deg, steady: the blocks agree to ~0.01 deg, the
    # sheets say the angle is known to 1 deg (half their difference).
    rng = np.random.default_rng(5)
    frames = [_asymmetric_frame(rng, math.radians(50.0), math.radians(48.0), step=k)
              for k in range(16)]
    r = EjectaAngle(frames, D_TAR, D_JET, blocks=4).run().results
    assert r.psi0_err_blocks_deg < 0.05
    # the sheets' angles are exact up to the velocity noise (0.02 U0 over 3200 grains per
    # sheet: 0.02 deg), so half their difference is 1 deg to that
    assert r.psi0_err_sheets_deg == pytest.approx(1.0, abs=0.02)
    assert r.psi0_err_deg == max(r.psi0_err_blocks_deg, r.psi0_err_sheets_deg,
                                 r.psi0_err_frames_deg)
    assert r.psi0_err_deg == pytest.approx(1.0, abs=0.02)
    # the old error bar is kept under its own name
    from granjet.fields.coarse import block_error
    assert r.psi0_err_blocks_deg == block_error(r.block_psi0_deg)


def test_a_slow_wander_of_the_angle_is_seen_by_the_frame_series():
    # Both sheets wander together as an AR(1) series of the angle (phi = 0.95 per frame,
    # tau ~ 20 frames, sd 1 deg) over 400 frames: 4 blocks of 100 frames each hold ~5
    # correlation times, so the blocks still see it roughly, while the frame series'
    # correlation-time error follows the known error of the mean (within the 20-30 %
    # scatter of one estimate from 20 correlation times: a factor 2 is over 3 sd).
    rng = np.random.default_rng(6)
    phi, n = 0.95, 400
    wander = np.empty(n)
    wander[0] = rng.normal()
    for t in range(1, n):
        wander[t] = phi * wander[t - 1] + math.sqrt(1 - phi * phi) * rng.normal()
    frames = [_asymmetric_frame(rng, math.radians(50.0 + w), math.radians(50.0 + w),
                                noise=0.001, step=k) for k, w in enumerate(wander)]
    r = EjectaAngle(frames, D_TAR, D_JET, blocks=4).run().results
    k = np.arange(1, n)
    sem = math.sqrt((1 + 2 * np.sum((1 - k / n) * phi ** k)) / n)     # deg (sd 1 deg)
    assert 0.5 * sem < r.psi0_err_frames_deg < 2.0 * sem
    assert r.psi0_tau_frames > 5
    assert r.psi0_err_deg >= r.psi0_err_frames_deg


@pytest.mark.parametrize("folded", [True, False])
def test_sheet_thickness_of_a_synthetic_sheet(folded):
    """Straight sheets at 50 deg of thickness 0.4 D_jet, density 0.9 rho_jet, moving at
    0.8 U0 along themselves: the equivalent thickness is 0.36 D_jet and the flux
    0.288 rho_jet U0 D_jet per side. Its edges are ramps a bin wide (a bin's area inside
    it), which bilinear reading integrates exactly but at their kinks: 1 % is that bound."""
    from granjet.fields.coarse import Grid
    from granjet.fields.ejecta import sheet_thickness

    D = 20.0
    grid = Grid.covering((-80, 80, -60, 20), 1.0, fold=folded)
    X, Y = np.meshgrid(grid.x, grid.y)
    psi = math.radians(50.0)
    t = np.array([math.sin(psi), -math.cos(psi)])
    n = np.array([math.cos(psi), math.sin(psi)])
    side = np.sign(X)
    # distance across the sheet of each side from its centre line through the edge
    across = (np.abs(X) - 10.0) * n[0] + Y * n[1]
    # the fraction of each 1 d bin inside the sheet, a ramp one bin wide at its edges
    cover = np.clip(0.2 * D - np.abs(across) + 0.5, 0.0, 1.0)
    inside = cover > 0
    density = np.where(inside, 0.9 * cover, np.nan)
    ux = np.where(inside, 0.8 * t[0] * side, np.nan)
    uy = np.where(inside, 0.8 * t[1], np.nan)
    got = sheet_thickness(density, ux, uy, grid, 50.0, 2 * 10.0, D)
    assert got["thickness"] == pytest.approx(0.36, rel=0.01)
    assert got["flux"] == pytest.approx(0.288, rel=0.01)
    # a cut that leaves the grid gives no number
    assert math.isnan(sheet_thickness(density, ux, uy, grid, 50.0, 20.0, D,
                                      distance=5.0)["thickness"])


def _fan(psi_lo=40.0, psi_hi=60.0, rays=11, spacing=0.01, length=150.0, seed=3):
    """Two fanning sheets from the target's edges: straight rays at angles psi_lo..psi_hi
    from -y, the faster the steeper (u = 1 - 0.01 (psi - psi_lo)), grains evenly spaced
    along each ray (a random phase a ray), so every ray carries the same grains per unit
    length. Returns (pos, vel, the exact flux angle in deg, the exact flux speed)."""
    rng = np.random.default_rng(seed)
    pos, vel, fx, fy, mdot = [], [], 0.0, 0.0, 0.0
    for psi_deg in np.linspace(psi_lo, psi_hi, rays):
        psi, u = math.radians(psi_deg), 1.0 - 0.01 * (psi_deg - psi_lo)
        d = np.array([math.sin(psi), -math.cos(psi)])
        s = np.arange(rng.uniform(0, spacing), length, spacing)
        for side in (1.0, -1.0):
            p = np.array([0.5 * D_TAR, 0.0]) + s[:, None] * d
            v = np.tile(u * d, (s.size, 1))
            p[:, 0] *= side
            v[:, 0] *= side
            pos.append(p)
            vel.append(v)
        # a ray's fluxes per grain per unit length: mass u, momentum u^2 (sin, -cos)
        mdot, fx, fy = mdot + u, fx + u * u * math.sin(psi), fy - u * u * math.cos(psi)
    return (np.concatenate(pos), np.concatenate(vel), math.degrees(math.atan2(fx, -fy)),
            math.hypot(fx, fy) / mdot)


def test_flux_angle_is_the_fans_and_does_not_depend_on_the_box():
    """The sheets' momentum flux out of any box around the target gives the fan's
    momentum-weighted angle and speed, whatever the box; the region estimator, which
    weights a grain by its time in a region, moves with the box (why granjet's Psi0 used
    to depend on domain.side by 5 deg at D_jet = 10 d)."""
    from granjet.fields.ejecta import angle_from_sums, flux_sums, speed_from_sums

    pos, vel, psi_exact, speed_exact = _fan()
    mass, types, virial = np.ones(len(pos)), np.ones(len(pos), int), np.zeros((len(pos), 3))
    flux, region = [], []
    for half, depth in ((25.0, 15.0), (40.0, 15.0), (25.0, 35.0)):
        s = flux_sums(pos, vel, mass, types, virial, half, depth, 40.0).sum(axis=0)
        flux.append((math.degrees(angle_from_sums(s)), speed_from_sums(s)))
        inside = (np.abs(pos[:, 0]) < half) & (pos[:, 1] > -depth)
        r = stream_sums(pos[inside], vel[inside], mass[inside], types[inside], D_TAR, 5.0)
        region.append(math.degrees(angle_from_sums(r.sum(axis=0))))
    for psi, speed in flux:
        # the strip count's discreteness: a spacing of 0.01 d in a 2 d strip, 0.5 %
        assert psi == pytest.approx(psi_exact, abs=0.05)
        assert speed == pytest.approx(speed_exact, rel=5e-3)
    assert max(region) - min(region) > 1.0  # the region estimator moves with the box
