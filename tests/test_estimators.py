"""Estimators built on the coarse-grained sums: the granular temperature about the local
mean field, the wall's mirror rows for gradients, the blocks' noise floor of |div| and
|curl|, and the hot-spot region at the target edge. Checked on synthetic grains whose
fields are known exactly or to a stated sampling error."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from granjet.errors import GranjetError
from granjet.euler import JetImpact
from granjet.fields.coarse import (SUMS, CoarseGrain, Grid, bin_sums, derive, edge_region,
    fold_half, noise_floor)
from test_fields import _lattice  # the shared symmetric lattice of grains per bin


def _sums(grid, pos, vel, mass=None):
    n = len(pos)
    return bin_sums(grid, pos, vel, np.ones(n) if mass is None else mass,
                    np.full(n, 0.4), np.zeros((n, 3)))


# -- 1. temperature about the local mean field ------------------------------------------

D_JET = D_TAR = 20.0  # d
EULER_BIN = 2.5       # d


@pytest.fixture(scope="module")
def euler_fields():
    """A noise-free run from the exact Euler field of JetImpact(1): ~1 grain/d^2 at
    uniform random positions inside the fluid near the target, 40 frames, each grain
    moving with the Euler velocity at its centre; masses pi r^2, r in [0.4, 0.6]."""
    jet = JetImpact(D_TAR / D_JET)
    rng = np.random.default_rng(20)
    box = (-15.0, 15.0, -2.5, 10.0)
    grid = Grid.covering(box, EULER_BIN, fold=True)
    area = (box[1] - box[0]) * (box[3] - box[2])
    sums = 0
    for _ in range(40):
        n = rng.poisson(area)
        pos = np.column_stack([rng.uniform(box[0], box[1], n),
                               rng.uniform(box[2], box[3], n)])
        pos = pos[jet.inside(pos[:, 0] / D_JET, pos[:, 1] / D_JET)]
        vel = np.column_stack(jet.velocity(pos[:, 0] / D_JET, pos[:, 1] / D_JET))
        r = rng.uniform(0.4, 0.6, len(pos))
        sums = sums + bin_sums(grid, pos, vel, math.pi * r ** 2, r,
                               np.zeros((len(pos), 3)))
    rho_jet = math.pi * (0.25 + 0.2 ** 2 / 12)  # 1 grain/d^2 of mass pi <r^2>
    f = derive(sums, 40, grid, rho_jet=rho_jet, target_width=D_TAR, min_samples=20)
    X, Y = grid.mesh()
    warm = f["valid"] & (np.abs(X) < D_TAR / 2) & (Y > 0) & (Y < D_TAR / 4)
    hot = f["valid"] & edge_region(grid, D_TAR, D_TAR / 8)
    # Distance from the edge (D_tar/2, 0) to the nearest point of each bin.
    h = EULER_BIN
    gap = np.hypot(np.maximum(np.abs(X - D_TAR / 2) - h / 2, 0),
                   np.maximum(np.abs(Y) - h / 2, 0))
    return SimpleNamespace(f=f, warm=warm, hot=hot, gap=gap, grid=grid)


def test_euler_field_has_no_temperature_away_from_the_edge(euler_fields):
    e = euler_fields
    T, T_bin = e.f["temperature"], e.f["temperature_binmean"]
    away = e.warm & (e.gap > EULER_BIN)
    assert away.sum() == 5 and e.f["local_fit"][e.warm].all()
    # The premise: about its bin mean the smooth Euler field reads as T ~ rho |grad u|^2
    # h^2/24 ~ 1e-3 here (measured 1.7e-3 to 2.1e-3), the fake trend the fit removes.
    assert np.all(T_bin[away] > 1e-4)
    # About the fitted linear field only the curvature is left, ~ rho |H|^2 h^4/1000
    # (measured 0.2e-6 to 4.1e-6 on these bins): the bound asked for, 1e-5.
    assert np.all(np.abs(T[away]) < 1e-5)


def test_euler_field_edge_residual_is_the_edge_singularity(euler_fields):
    # At the plate edge the Euler field is singular: along the plate 1 - |u| ~ 1.74
    # sqrt(s / D_jet) (exponent 0.47 measured at s = 0.01 to 0.3 d), so its gradient
    # diverges as s^-1/2 and no polynomial fit in a bin touching the edge removes it;
    # the residual falls only ~ h / D_jet (measured for the bins touching the edge at
    # h = 5, 2.5, 1.25, 0.625 d: 4.1, 2.7, 1.6, 0.9 e-4 and 6.6, 3.9, 2.3, 1.3 e-4).
    # So 1e-5 is not reachable at h = 2.5 d in the hot region or in the bins next to it
    # (measured there 1.1e-5 to 2.4e-5); what is physical is a floor ~3e-4 (h/2.5 d)
    # (20 d/D_jet) at the edge, ~15 times below the bin-mean estimate.
    e = euler_fields
    T, T_bin = e.f["temperature"], e.f["temperature_binmean"]
    assert e.hot.sum() == 2 and e.f["local_fit"][e.hot].all()
    assert np.all(T_bin[e.hot] > 1e-4)  # measured 3.9e-3, 5.9e-3
    # Measured 2.4e-4 and 3.3e-4 (mean 2.9e-4 here, 3.3e-4 with 400 000 samples):
    # bound 3 times the measured mean, and the fit must beat the bin mean tenfold.
    assert np.mean(T[e.hot]) < 1e-3
    assert np.mean(T[e.hot]) < 0.1 * np.mean(T_bin[e.hot])
    # Bins sharing a side with the edge's bins: the s^-1/2 gradient is still felt.
    near = e.warm & (e.gap <= EULER_BIN) & ~e.hot
    # Measured 1.1e-5 and 1.4e-5 (2.4e-5 beyond the edge): bound twice the largest.
    assert np.all(np.abs(T[near]) < 3e-5)
    assert np.all(T_bin[near] > 1e-4)


def test_shear_plus_maxwellian_temperature_is_the_maxwellian():
    rng = np.random.default_rng(8)
    h, L = 2.0, 8.0
    grid = Grid.covering((0, L, 0, L), h)  # 16 bins
    per_bin, frames, s, u0, shear, m = 50, 40, 0.05, np.array([0.2, -1.0]), 0.1, 0.8
    sums = 0
    for _ in range(frames):
        pos = rng.uniform(0, L, size=(16 * per_bin, 2))
        vel = u0 + np.column_stack([shear * pos[:, 1], 0 * pos[:, 1]])
        vel = vel + rng.normal(0, s, size=pos.shape)
        sums = sums + _sums(grid, pos, vel, np.full(len(pos), m))
    rho = m * 16 * per_bin / L ** 2
    f = derive(sums, frames, grid, rho_jet=rho)
    n = sums[SUMS.index("count")]
    assert f["local_fit"].all()
    # T = rho s^2 about the local field; compare T / density with s^2 bin by bin. Sample
    # variance of 2n normal values: relative std sqrt(1/n) (n ~ 2000), bias -3/n from the
    # three fitted parameters: 5 sigma per bin and for the mean.
    ratio = f["temperature"] / f["density"] / s ** 2
    assert np.all(np.abs(ratio - 1) < 5 / np.sqrt(n))
    assert abs(ratio.mean() - 1) < 5 / np.sqrt(n.sum())
    # About the bin mean the shear adds var(shear y) / 2 = shear^2 h^2 / 24 (67 % of s^2
    # here): the premise, to the same sampling error plus that of the positions' spread
    # (relative sqrt(0.8 / n) on h^2/12 for uniform positions).
    extra = shear ** 2 * h ** 2 / 24 / s ** 2
    ratio_bin = f["temperature_binmean"] / f["density"] / s ** 2
    assert np.all(np.abs(ratio_bin - 1 - extra) < 5 * (1 + extra) / np.sqrt(n))


def test_collinear_samples_and_old_sums_fall_back_to_the_bin_mean():
    grid = Grid.covering((0, 4, 0, 2), 2.0)
    rng = np.random.default_rng(1)
    # Bin 0: grains on a line y = 1 (G singular); bin 1: spread over the bin.
    pos = np.vstack([np.column_stack([rng.uniform(0, 2, 30), np.ones(30)]),
                     rng.uniform([2, 0], [4, 2], (30, 2))])
    vel = rng.normal(size=pos.shape) + np.column_stack([pos[:, 0], 0 * pos[:, 0]])
    sums = _sums(grid, pos, vel)
    f = derive(sums, 1, grid)
    assert list(f["local_fit"][0]) == [False, True]
    # Same sums, same formula: round-off only.
    assert f["temperature"][0, 0] == pytest.approx(f["temperature_binmean"][0, 0],
                                                   rel=1e-12)
    assert f["temperature"][0, 1] < f["temperature_binmean"][0, 1]
    old = derive(sums[:11], 1, grid)  # sums written before the moments were added
    assert not old["local_fit"].any()
    np.testing.assert_allclose(old["temperature"], f["temperature_binmean"], rtol=1e-12)


def test_moment_sums_are_per_bin_offsets_after_folding_and_blocks_add_up():
    rng = np.random.default_rng(5)
    grid = Grid.covering((-6, 6, 0, 6), 2.0, fold=True)
    frames = []
    for k in range(6):
        n = 300
        pos = rng.uniform([-6, 0], [6, 6], (n, 2))
        frames.append(SimpleNamespace(pos=pos, vel=rng.normal(size=(n, 2)), step=k,
                                      mass=rng.uniform(0.5, 1.5, n),
                                      radius=rng.uniform(0.4, 0.6, n),
                                      virial=rng.normal(size=(n, 3)), types=np.ones(n)))
    # Brute force, grain by grain, for one frame: fold, then offsets from the centre.
    f0 = frames[0]
    s = bin_sums(grid, f0.pos, f0.vel, f0.mass, f0.radius, f0.virial)
    p, v, _ = fold_half(f0.pos, f0.vel, f0.virial)
    i, j = (p[:, 0] // 2).astype(int), (p[:, 1] // 2).astype(int)
    dx, dy = p[:, 0] - grid.x[i], p[:, 1] - grid.y[j]
    m = f0.mass
    want = {"mdx": m * dx, "mdy": m * dy, "mdxx": m * dx * dx, "mdyy": m * dy * dy,
            "mdxy": m * dx * dy, "mvxdx": m * v[:, 0] * dx, "mvxdy": m * v[:, 0] * dy,
            "mvydx": m * v[:, 1] * dx, "mvydy": m * v[:, 1] * dy}
    for name, w in want.items():
        brute = np.zeros(grid.shape)
        np.add.at(brute, (j, i), w)
        # The same terms summed in another order: float64 round-off.
        np.testing.assert_allclose(s[SUMS.index(name)], brute, rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    # Blocks of frames add up to the window, and the window's fields are those of all
    # the grains at once (sums per frame, division only at the end).
    r = CoarseGrain(frames, (-6, 6, 0, 6), bin_size=2.0, fold=True, blocks=3,
                    min_samples=1).run().results
    direct = sum(bin_sums(grid, f.pos, f.vel, f.mass, f.radius, f.virial) for f in frames)
    np.testing.assert_allclose(r.sums.sum(axis=0), direct, rtol=1e-12, atol=1e-12)
    assert list(r.block_frames) == [2, 2, 2]
    cat = [np.concatenate([getattr(f, a) for f in frames]) for a in
           ("pos", "vel", "mass", "radius", "virial")]
    once = derive(bin_sums(grid, *cat), 6, grid, min_samples=1)
    for name in ("temperature", "temperature_binmean", "kinetic_xy"):
        np.testing.assert_allclose(r.fields[name], once[name], rtol=1e-10, err_msg=name)


# -- 2a. mirror rows at the target ------------------------------------------------------

@pytest.mark.parametrize("fold", [False, True])
def test_slip_wall_recovers_the_first_row_of_a_stagnation_flow(fold):
    # u = (x, -y): div 0, curl 0, u_y = 0 on the wall, u_x even and u_y odd in y (slip).
    full = Grid.covering((-10, 10, 0, 8), 2.0)
    grid = Grid.covering((-10, 10, 0, 8), 2.0, fold=fold)
    pos = _lattice(full)
    vel = np.column_stack([pos[:, 0], -pos[:, 1]])
    D_tar = 12.0
    before = derive(_sums(grid, pos, vel), 1, grid, target_width=D_tar)
    after = derive(_sums(grid, pos, vel), 1, grid, target_width=D_tar, wall="slip")
    over = np.abs(grid.x) < D_tar / 2
    inner_x = np.isfinite(before["divergence"][1])  # columns with both x-neighbours
    row = over & inner_x
    assert row.sum() == (3 if fold else 6)
    assert np.all(np.isnan(before["divergence"][0])) and np.all(np.isnan(before["curl"][0]))
    # Bin means of a linear field at the bins' centroids and centred differences of it
    # are exact, and the mirror ghost of (x, -y) is the field itself: round-off only.
    np.testing.assert_allclose(after["divergence"][0, row], 0.0, atol=1e-12)
    np.testing.assert_allclose(after["curl"][0, row], 0.0, atol=1e-12)
    # Bins beyond the target keep no neighbour below; the rest is unchanged.
    assert np.all(np.isnan(after["divergence"][0, ~over]))
    np.testing.assert_array_equal(after["divergence"][1:], before["divergence"][1:])


def test_stick_wall_mirrors_both_components():
    # Simple shear u = (y, 0) satisfies no slip: u_x, u_y odd in y; curl = -1, div = 0.
    grid = Grid.covering((-10, 10, 0, 8), 2.0)
    pos = _lattice(grid)
    vel = np.column_stack([pos[:, 1], 0 * pos[:, 1]])
    D_tar = 12.0
    stick = derive(_sums(grid, pos, vel), 1, grid, target_width=D_tar, wall="stick")
    slip = derive(_sums(grid, pos, vel), 1, grid, target_width=D_tar, wall="slip")
    row = np.isfinite(stick["curl"][0])
    assert row.sum() == 6  # centres -5, -3, ..., 5 over |x| < 6, all with x-neighbours
    # Exact for a linear field with the right parity: round-off only.
    np.testing.assert_allclose(stick["curl"][0, row], -D_tar, atol=1e-12)
    np.testing.assert_allclose(stick["divergence"][0, row], 0.0, atol=1e-12)
    # The slip ghost (u_x even) is wrong for this flow: d u_x/dy reads half.
    np.testing.assert_allclose(slip["curl"][0, row], -D_tar / 2, atol=1e-12)
    with pytest.raises(GranjetError):
        derive(_sums(grid, pos, vel), 1, grid, target_width=D_tar, wall="rough")
    with pytest.raises(GranjetError):  # no bin centre over a target narrower than a bin
        derive(_sums(grid, pos, vel), 1, grid, target_width=1.0, wall="slip")


# -- 2b. the blocks' noise floor --------------------------------------------------------

def _noise_run(rng, grid, frames_per_block, s, mean=None):
    pos = _lattice(grid)
    n = len(pos)
    u = np.zeros((n, 2)) if mean is None else mean(pos)
    block_sums = [sum(_sums(grid, pos, u + rng.normal(0, s, (n, 2))) for _ in range(k))
                  for k in frames_per_block]
    return block_sums, sum(block_sums)


@pytest.mark.parametrize("frames_per_block", [[2, 2, 2, 2], [3, 3, 1, 1]])
def test_noise_floor_matches_the_windows_own_noise(frames_per_block):
    rng = np.random.default_rng(9)
    L, h, s, D_tar = 60.0, 1.0, 0.1, 10.0
    grid = Grid.covering((0, L, 0, L), h)
    block_sums, total = _noise_run(rng, grid, frames_per_block, s)
    F = sum(frames_per_block)
    window = derive(total, F, grid, target_width=D_tar)
    blocks = [derive(b, k, grid, target_width=D_tar, valid=window["valid"])
              for b, k in zip(block_sums, frames_per_block)]
    region = np.zeros(grid.shape, bool)
    region[1:-1, 1:-1] = True  # 3364 bins with all four neighbours
    floor = noise_floor(blocks, grid, region, D_tar, frames=frames_per_block)
    assert floor["patterns"] == 3 and floor["samples"] == 3 * region.sum()
    signal_div = np.median(np.abs(window["divergence"][region]))
    signal_curl = np.median(window["vorticity"][region])
    # Both are medians of |Gaussian| over 3364 correlated bins: the ratio floor/window
    # scatters by 3 % (measured over 40 seeds, either block split): 5 sigma.
    assert floor["divergence_median"] == pytest.approx(signal_div, rel=0.15)
    assert floor["vorticity_median"] == pytest.approx(signal_curl, rel=0.15)
    # And both are the noise of centred differences of bin means of 4F samples of std s:
    # D_tar div has std D_tar sigma / h, sigma = s / sqrt(4F), median 0.674 of that and
    # 90th percentile 1.645 (of |Gaussian|); measured scatter 2 %, 5 sigma.
    sigma = D_tar * s / math.sqrt(4 * F) / h
    assert floor["divergence_median"] == pytest.approx(0.6745 * sigma, rel=0.10)
    assert floor["vorticity_p90"] == pytest.approx(1.6449 * sigma, rel=0.10)


def test_noise_floor_of_a_noise_free_linear_field_is_zero():
    A = np.array([[0.3, -0.7], [0.2, -0.1]])
    D_tar = 7.0
    grid = Grid.covering((-10, 10, -6, 8), 2.0)
    rng = np.random.default_rng(0)
    block_sums, total = _noise_run(rng, grid, [3, 2, 2, 1, 1], 0.0,
                                   mean=lambda p: p @ A.T + [0.0, -1.0])
    window = derive(total, 9, grid, target_width=D_tar)
    blocks = [derive(b, k, grid, target_width=D_tar, valid=window["valid"])
              for b, k in zip(block_sums, [3, 2, 2, 1, 1])]
    region = np.isfinite(window["divergence"])
    floor = noise_floor(blocks, grid, region, D_tar, frames=[3, 2, 2, 1, 1])
    assert floor["patterns"] == 10  # 5 blocks: choose 3 of them to be +
    # The blocks' means are the same field to round-off (~1e-16 U0, over h = 2 d).
    for key in ("divergence_median", "divergence_p90", "vorticity_median", "vorticity_p90"):
        assert floor[key] < 1e-12, key
    np.testing.assert_allclose(window["divergence"][region], D_tar * np.trace(A), atol=1e-12)
    with pytest.raises(GranjetError):
        noise_floor(blocks[:1], grid, region, D_tar, frames=[9])


# -- 3. the hot-spot region -------------------------------------------------------------

def test_edge_region_is_the_bins_near_the_edges_above_the_target():
    grid = Grid.covering((-20, 20, -5, 10), 1.0)
    D_tar, radius = 16.0, 2.0
    mask = edge_region(grid, D_tar, radius)
    X, Y = grid.mesh()
    assert np.all(Y[mask] > 0)
    d = np.minimum(np.hypot(X - 8, Y), np.hypot(X + 8, Y))
    assert np.all(d[mask] <= radius)
    # Centres (x +- 0.5, 0.5 + k) within 2 of the edge, y > 0: per edge, rows y = 0.5
    # (|dx| <= 1.94: 4 bins), 1.5 (|dx| <= 1.32: 2), so 6 per edge, mirror symmetric.
    assert mask.sum() == 12 and np.array_equal(mask, mask[:, ::-1])
    folded = edge_region(Grid.covering((-20, 20, -5, 10), 1.0, fold=True), D_tar, radius)
    assert folded.sum() == 6


# -- the early deceleration on the axis ------------------------------------------------------

def _axis_rows():
    """Bin-centre heights of a 2.5 d bin column on a 20 d jet, in D_jet, and Euler's
    centre-line speed there."""
    y = (np.arange(40) + 0.5) * 2.5 / 20.0
    return y, JetImpact(1.0).centerline(y)


def test_departure_height_finds_a_known_step_and_ignores_the_feed():
    from granjet.analysis.pipeline import departure_height

    y, euler = _axis_rows()
    rng = np.random.default_rng(3)
    dem = euler + rng.normal(0, 0.003, y.size)  # noise a seventh of the 0.02 U0 threshold
    dem[y < 1.5] -= 0.05                        # decelerated below 1.5 D_jet
    dem[y > 4.0] += 0.5                         # the rigid feed above the flux line
    h = departure_height(dem, euler, y, below=4.0)
    # the crossing is interpolated between the two rows that straddle the step (centres
    # 1.4375 and 1.5625 D_jet): within half a bin (0.0625 D_jet) of it
    assert 1.4375 <= h <= 1.5625
    # Euler against itself (the exact field sampled without noise): no departure
    assert math.isnan(departure_height(euler, euler, y, below=4.0))


def test_axis_profile_and_pressure_excess_of_a_known_field():
    from granjet.analysis.pipeline import axis_profile

    # a field that is 2 on the axis columns and 7 elsewhere: the axis mean is 2
    field = np.full((5, 6), 7.0)
    axis = np.zeros((5, 6), bool)
    axis[:, :2] = True
    field[:, :2] = 2.0
    axis[0] = False  # a row without axis bins is NaN, not 0
    prof = axis_profile(field, axis)
    assert math.isnan(prof[0]) and np.all(prof[1:] == 2.0)


# -- mu(I) ------------------------------------------------------------------------------------

def test_mu_and_inertial_of_a_simple_shear_with_a_known_friction():
    from granjet.fields.coarse import mu_and_inertial

    # simple shear u_x = g y under a pressure P and a shear stress tau = 0.4 P, on top of
    # any normal-stress difference: mu = sqrt(N^2 + tau^2)/P, I = g / sqrt(P / rho)
    g, P, rho = 0.3, 0.05, 0.84
    for N in (0.0, 0.01):
        sxx, syy, sxy = np.full(4, P + N), np.full(4, P - N), np.full(4, 0.4 * P)
        zero = np.zeros(4)
        mu, inertial = mu_and_inertial(sxx, syy, sxy, zero, np.full(4, g), zero, zero,
                                       p_scale=1 / rho)
        np.testing.assert_allclose(mu, np.hypot(N, 0.4 * P) / P, rtol=1e-12)
        np.testing.assert_allclose(inertial, g / np.sqrt(P / rho), rtol=1e-12)
    # a rigid rotation has no strain rate (I = 0), and no pressure gives NaN, not inf
    mu, inertial = mu_and_inertial(np.array([P, 0.0]), np.array([P, 0.0]), np.zeros(2),
                                   np.zeros(2), np.full(2, -g), np.full(2, g), np.zeros(2),
                                   p_scale=1.0)
    assert inertial[0] == 0 and mu[0] == 0 and np.isnan(mu[1]) and np.isnan(inertial[1])


def test_derived_inertial_number_of_a_linear_shear_flow():
    # grains moving with u_x = g y (no noise): derive's gradients give gamma_dot = g in the
    # interior bins, so I = g / sqrt(p / rho) there; p is the kinetic stress only (no
    # contacts) and comes from the fit residual, so the check is on I * sqrt(p / rho) = g
    rng = np.random.default_rng(4)
    h, L, g = 2.0, 12.0, 0.1
    grid = Grid.covering((0, L, 0, L), h)
    sums = 0
    for _ in range(20):
        pos = rng.uniform(0, L, size=(36 * 60, 2))
        vel = np.column_stack([g * pos[:, 1], np.zeros(len(pos))]) \
            + rng.normal(0, 0.02, size=pos.shape)
        sums = sums + _sums(grid, pos, vel, np.ones(len(pos)))
    f = derive(sums, 20, grid, rho_jet=1.0)
    inner = np.zeros(f["speed"].shape, bool)
    inner[1:-1, 1:-1] = True  # centred differences need both neighbours
    gamma = f["inertial_number"][inner] * np.sqrt(f["pressure"][inner])
    # the mean field is fitted from noisy samples (sd 0.02 over ~2400 a bin): the
    # gradient's error is ~0.02 / sqrt(n) / h ~ 2e-4, i.e. 0.2 % of g; 2 % per bin
    np.testing.assert_allclose(gamma, g, rtol=0.02)
