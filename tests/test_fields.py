"""Coarse-graining kernels and the CoarseGrain analysis, checked on synthetic grains
whose fields are known exactly or to a stated sampling error."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from granjet.fields.coarse import (SUMS, CoarseGrain, Grid, ResultsNotComputed, bin_sums,
    block_error, derive, fold_half)

H = 2.0  # bin side, d


def _lattice(grid, per_side=2):
    """per_side^2 grains per bin, placed symmetrically about each bin centre, so each
    bin's mean grain position is its centre exactly."""
    offsets = (np.arange(per_side) + 0.5) / per_side - 0.5
    ox, oy = np.meshgrid(offsets * grid.bin_size, offsets * grid.bin_size)
    X, Y = grid.mesh()
    x = (X.ravel()[:, None] + ox.ravel()[None, :]).ravel()
    y = (Y.ravel()[:, None] + oy.ravel()[None, :]).ravel()
    return np.column_stack([x, y])


def _frame(pos, vel, mass=None, radius=None, virial=None, step=0):
    n = len(pos)
    return SimpleNamespace(pos=pos, vel=vel, step=step, types=np.ones(n, int),
                           mass=np.ones(n) if mass is None else mass,
                           radius=np.full(n, 0.5) if radius is None else radius,
                           virial=np.zeros((n, 3)) if virial is None else virial)


def test_grid_edges_on_multiples_of_bin():
    g = Grid.covering((-11.0, 11.0, -5.0, 23.0), 2.5)
    assert 0.0 in g.x_edges and 0.0 in g.y_edges
    assert g.x_edges[0] <= -11 and g.x_edges[-1] >= 11 and g.y_edges[-1] >= 23
    f = Grid.covering((-11.0, 11.0, -5.0, 23.0), 2.5, fold=True)
    assert f.x_edges[0] == 0.0 and f.x_edges[-1] >= 11 and f.shape[0] == g.shape[0]


@pytest.mark.parametrize("fold", [False, True])
def test_linear_velocity_field_divergence_and_curl(fold):
    # u = A x + b. Folding needs a mirror-symmetric flow (ux odd, uy even in x), so the
    # folded case uses a diagonal A.
    A = np.array([[0.3, 0.0], [0.0, -0.1]]) if fold else np.array([[0.3, -0.7], [0.2, -0.1]])
    b = np.array([0.0, -1.0])
    grid = Grid.covering((-10, 10, -6, 8), H, fold=fold)
    full = Grid.covering((-10, 10, -6, 8), H)
    pos = _lattice(full)
    vel = pos @ A.T + b
    D_tar = 7.0
    f = derive(bin_sums(grid, pos, vel, np.ones(len(pos)), np.full(len(pos), 0.3),
                        np.zeros((len(pos), 3))), 1, grid, target_width=D_tar)
    inner = np.isfinite(f["divergence"])
    # Interior bins: all but the outer ring (no neighbour there); with folding the x = 0
    # column has its mirror neighbour, so only the far x edge is lost.
    assert inner.sum() == (grid.shape[0] - 2) * (grid.shape[1] - (1 if fold else 2))
    # The bin means of a linear field at the bins' centroids are exact and centred
    # differences of a linear function are exact: only float64 round-off remains.
    np.testing.assert_allclose(f["divergence"][inner], D_tar * np.trace(A), atol=1e-12)
    np.testing.assert_allclose(f["curl"][inner], D_tar * (A[1, 0] - A[0, 1]), atol=1e-12)
    np.testing.assert_allclose(f["vorticity"][inner], D_tar * abs(A[1, 0] - A[0, 1]),
                               atol=1e-12)


def test_masked_neighbours_mask_gradients():
    grid = Grid.covering((0, 10, 0, 10), H)
    pos = _lattice(grid)
    keep = ~((pos[:, 0] > 4) & (pos[:, 0] < 6) & (pos[:, 1] > 4) & (pos[:, 1] < 6))
    pos = pos[keep]
    f = derive(bin_sums(grid, pos, pos * 0.1, np.ones(len(pos)), np.ones(len(pos)),
                        np.zeros((len(pos), 3))), 1, grid)
    # The emptied bin (2, 2) and its four neighbours have no centred difference.
    assert not f["valid"][2, 2]
    for j, i in [(2, 2), (1, 2), (3, 2), (2, 1), (2, 3)]:
        assert np.isnan(f["divergence"][j, i])
    assert np.isfinite(f["divergence"][1, 1])


def test_maxwellian_temperature():
    rng = np.random.default_rng(7)
    grid = Grid.covering((0, 8, 0, 8), H)  # 16 bins
    per_bin, frames, s, u0 = 50, 40, 0.05, np.array([0.2, -1.0])
    m = 0.8
    sums = 0
    for _ in range(frames):
        pos = rng.uniform(0, 8, size=(16 * per_bin, 2))
        vel = u0 + rng.normal(0, s, size=pos.shape)
        sums = sums + bin_sums(grid, pos, vel, np.full(len(pos), m), np.full(len(pos), 0.5),
                               np.zeros((len(pos), 3)))
    rho = m * 16 * per_bin / 64.0  # mean mass per area
    f = derive(sums, frames, grid, rho_jet=rho)
    # T_G = rho (<u^2> - <u>^2)/2 = rho s^2 (two components of variance s^2), so in
    # units of rho U0^2 with rho_jet = rho: T = s^2 * (local rho / mean rho). The local
    # density fluctuates (Poisson), so compare T / density with s^2 bin by bin.
    ratio = f["temperature"] / f["density"] / s ** 2
    n = sums[SUMS.index("count")]
    # Sample variance of 2n normal values: relative std sqrt(1/n) per bin (n ~ 2000),
    # mean bias -3/n from removing the fitted local linear mean field (3 parameters per
    # component); 5 sigma per bin and for the mean.
    assert np.all(np.abs(ratio - 1) < 5 / np.sqrt(n))
    assert abs(ratio.mean() - 1) < 5 / np.sqrt(n.sum())
    np.testing.assert_allclose(f["ux"], u0[0], atol=5 * s / np.sqrt(n.min()))


def test_uniform_contact_virial_gives_its_pressure():
    grid = Grid.covering((-6, 6, 0, 6), H)
    pos = _lattice(grid, per_side=3)
    n_per_bin, P0, rho_jet = 9, 0.37, 0.8
    # Each grain carries S = -P0 A_bin / n (LAMMPS sign: negative in compression).
    virial = np.zeros((len(pos), 3))
    virial[:, :2] = -P0 * grid.area / n_per_bin
    virial[:, 2] = 0.1 * P0 * grid.area / n_per_bin  # a shear part, does not enter p
    frames = 3
    sums = sum(bin_sums(grid, pos, np.zeros_like(pos), np.ones(len(pos)),
                        np.full(len(pos), 0.4), virial) for _ in range(frames))
    f = derive(sums, frames, grid, rho_jet=rho_jet)
    # Motionless grains: no kinetic stress; sums of identical terms: round-off only.
    np.testing.assert_allclose(f["pressure"], P0 / rho_jet, rtol=1e-12)
    np.testing.assert_allclose(f["sigma_xy"], -0.1 * P0 / rho_jet, rtol=1e-12)
    np.testing.assert_allclose(f["p_over_pmax"], 1.0, rtol=1e-12)
    assert f["p_max"] == pytest.approx(P0 / rho_jet, rel=1e-12)
    # Packing fraction: 9 disks of radius 0.4 per 4 d^2 bin.
    np.testing.assert_allclose(f["packing_fraction"], 9 * math.pi * 0.16 / 4, rtol=1e-12)


def _random_grains(rng, n, box=(-10, 10, -5, 15)):
    pos = np.column_stack([rng.uniform(box[0], box[1], n), rng.uniform(box[2], box[3], n)])
    return (pos, rng.normal(size=(n, 2)), rng.uniform(0.5, 1.5, n), rng.uniform(0.4, 0.6, n),
            rng.normal(size=(n, 3)))


def test_sums_conserve_mass_and_momentum():
    rng = np.random.default_rng(3)
    pos, vel, mass, radius, virial = _random_grains(rng, 5000)
    grid = Grid.covering((-10, 10, -5, 15), 2.5)
    s = bin_sums(grid, pos, vel, mass, radius, virial)
    total = {name: s[k].sum() for k, name in enumerate(SUMS)}
    # Sums of the same terms in another order: float64 round-off (~1e-13 relative).
    assert total["count"] == len(pos)
    assert total["mass"] == pytest.approx(mass.sum(), rel=1e-12)
    assert total["px"] == pytest.approx((mass * vel[:, 0]).sum(), rel=1e-12)
    assert total["py"] == pytest.approx((mass * vel[:, 1]).sum(), rel=1e-12)
    assert total["mvxy"] == pytest.approx((mass * vel[:, 0] * vel[:, 1]).sum(), rel=1e-12)
    assert total["sxx"] == pytest.approx(virial[:, 0].sum(), rel=1e-12)
    assert total["area"] == pytest.approx((math.pi * radius ** 2).sum(), rel=1e-12)


def test_folding_conserves_mass_and_flips_the_odd_components():
    rng = np.random.default_rng(4)
    pos, vel, mass, radius, virial = _random_grains(rng, 4000)
    left = pos[:, 0] < 0
    fp, fv, fs = fold_half(pos, vel, virial)
    assert np.all(fp[:, 0] >= 0)
    np.testing.assert_array_equal(fp[:, 1], pos[:, 1])
    np.testing.assert_array_equal(fv[left, 0], -vel[left, 0])
    np.testing.assert_array_equal(fv[:, 1], vel[:, 1])
    np.testing.assert_array_equal(fs[left, 2], -virial[left, 2])
    np.testing.assert_array_equal(fs[:, :2], virial[:, :2])
    grid = Grid.covering((-10, 10, -5, 15), 2.5, fold=True)
    s = bin_sums(grid, pos, vel, mass, radius, virial)
    sign = np.where(left, -1.0, 1.0)
    # Round-off only, as above.
    assert s[SUMS.index("count")].sum() == len(pos)
    assert s[SUMS.index("mass")].sum() == pytest.approx(mass.sum(), rel=1e-12)
    assert s[SUMS.index("px")].sum() == pytest.approx((sign * mass * vel[:, 0]).sum(),
                                                       rel=1e-12)
    assert s[SUMS.index("py")].sum() == pytest.approx((mass * vel[:, 1]).sum(), rel=1e-12)
    assert s[SUMS.index("mvxx")].sum() == pytest.approx((mass * vel[:, 0] ** 2).sum(),
                                                         rel=1e-12)
    assert s[SUMS.index("mvxy")].sum() == pytest.approx(
        (sign * mass * vel[:, 0] * vel[:, 1]).sum(), rel=1e-12)
    assert s[SUMS.index("sxy")].sum() == pytest.approx((sign * virial[:, 2]).sum(), rel=1e-12)


def _noisy_frames(rng, frames, n=64, s=0.1):
    out = []
    for k in range(frames):
        pos = rng.uniform(0, 4, size=(n, 2))
        out.append(_frame(pos, np.array([0.0, -1.0]) + rng.normal(0, s, (n, 2)), step=k))
    return out


def test_block_error_bars_shrink_as_one_over_sqrt_frames():
    rng = np.random.default_rng(11)
    blocks, s, n = 64, 0.1, 64
    errors = {}
    for frames in (128, 2048):
        cg = CoarseGrain(_noisy_frames(rng, frames, n, s), (0, 4, 0, 4), bin_size=4.0,
                         fold=False, blocks=blocks, min_samples=1).run()
        ux = [b["ux"][0, 0] for b in cg.results.block_fields]
        errors[frames] = block_error(ux)
        # The mean of frames * n samples of std s has error s / sqrt(frames n); the
        # block estimate of it has relative scatter 1/sqrt(2 (blocks - 1)) ~ 9 %: 4 sigma.
        assert errors[frames] == pytest.approx(s / math.sqrt(frames * n), rel=0.36)
    # 16 times more frames: error bars 4 times smaller, up to the same scatter (~13 %
    # for the ratio): 4 sigma.
    assert errors[128] / errors[2048] == pytest.approx(4.0, rel=0.5)


def test_coarse_grain_blocks_add_up_and_results_raise_until_run():
    rng = np.random.default_rng(2)
    frames = _noisy_frames(rng, 10)
    cg = CoarseGrain(frames, (0, 4, 0, 4), bin_size=2.0, fold=False, blocks=3, min_samples=1)
    with pytest.raises(ResultsNotComputed):
        cg.results  # noqa: B018 - the access itself must raise
    r = cg.run().results
    assert r.n_frames == 10 and list(r.frames_per_block) == [4, 3, 3]
    direct = sum(bin_sums(r.grid, f.pos, f.vel, f.mass, f.radius, f.virial) for f in frames)
    np.testing.assert_allclose(r.sums.sum(axis=0), direct, rtol=1e-12)
    r2 = CoarseGrain(frames, (0, 4, 0, 4), bin_size=2.0, fold=False, blocks=2,
                     min_samples=1).run(start=2, step=2).results
    assert r2.steps == [2, 4, 6, 8]


def test_folded_and_unfolded_densities_agree():
    # A mirror-symmetric lattice: every folded bin holds itself and its mirror image,
    # and must report the same density, packing and pressure as the unfolded bins.
    full = Grid.covering((-6, 6, 0, 6), H)
    half = Grid.covering((-6, 6, 0, 6), H, fold=True)
    pos = _lattice(full, per_side=3)
    n = len(pos)
    virial = np.tile([-0.3, -0.5, 0.0], (n, 1))
    vel = np.column_stack([0.2 * pos[:, 0], -np.ones(n)])
    args = (vel, np.full(n, 0.7), np.full(n, 0.4), virial)
    a = derive(bin_sums(full, pos, *args), 1, full)
    b = derive(bin_sums(half, pos, *args), 1, half)
    right = slice(full.shape[1] // 2, None)
    # Identical sums over mirror pairs: round-off only.
    for name in ("number_density", "packing_fraction", "density", "pressure", "ux", "uy"):
        np.testing.assert_allclose(b[name], a[name][:, right], rtol=1e-12, err_msg=name)


# -- the error of a correlated series (correlated_error) ----------------------------------

def _ar1(rng, phi, n, series=1):
    """``series`` stationary AR(1) series x_t = phi x_{t-1} + e_t, e_t ~ N(0, 1)."""
    x = np.empty((series, n))
    x[:, 0] = rng.normal(0, 1 / math.sqrt(1 - phi * phi), series)
    e = rng.normal(0, 1, (series, n))
    for t in range(1, n):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


def _ar1_sem(phi, n):
    """Exact standard error of the mean of n values of a stationary AR(1) series."""
    k = np.arange(1, n)
    return math.sqrt((1 + 2 * np.sum((1 - k / n) * phi ** k)) / (n * (1 - phi * phi)))


@pytest.mark.parametrize("phi, n", [(0.0, 2000), (0.9, 4000)])
def test_correlated_error_matches_the_known_error_of_an_ar1_mean(phi, n):
    from granjet.fields.coarse import correlated_error

    rng = np.random.default_rng(31)
    xs = _ar1(rng, phi, n, series=100)
    est = np.array([correlated_error(x)["err"] for x in xs])
    taus = np.array([correlated_error(x)["tau"] for x in xs])
    true = _ar1_sem(phi, n)
    # One estimate scatters by sqrt(2 (2 M + 1) / n) in tau (Sokal; M ~ 5 tau): 10 % in
    # the error at phi = 0.9 (tau 9.5, measured 10 %), 2 % at phi = 0; the mean of 100 by
    # a tenth of that. The window (c = 5) truncates exp(-5 / tau...)-small tails and the
    # mean's subtraction biases tau down by ~tau/n: below 2 %. 6 % covers both at 3 sd.
    assert est.mean() == pytest.approx(true, rel=0.06)
    assert taus.mean() == pytest.approx((1 + phi) / (2 * (1 - phi)), rel=0.12)
    # the spread of the 100 series' own means agrees (its sd has 7 % scatter: 3 sd)
    assert xs.mean(axis=1).std() == pytest.approx(true, rel=0.21)
    if phi > 0:
        # blocks of 8 frames (shorter than the correlation, tau ~ 9.5 frames) understate
        # it: their means are correlated (measured: 0.57 of the true error).
        naive = np.mean([block_error(x.reshape(-1, 8).mean(axis=1)) for x in xs])
        assert naive < 0.75 * true


def test_correlated_error_corrects_the_finite_length_bias():
    # A series 32 correlation times long (AR(1), phi = 0.9, tau 9.5 frames, n = 300), as
    # a run's per-frame series is at best: measured about its own mean, its
    # autocorrelations and variance fall short by the mean's variance, so the uncorrected
    # error came out 12-15 % low (0.85-0.88 of the exact one over seeds 41-43, 400 series
    # each), while the corrected one is 1.03-1.06 of it. The mean of 400 estimates
    # scatters by ~1.5 %: 8 % holds the corrected one's residual bias, not the old one.
    from granjet.fields.coarse import correlated_error

    rng = np.random.default_rng(41)
    xs = _ar1(rng, 0.9, 300, series=400)
    r = [correlated_error(x) for x in xs]
    est = np.array([q["err"] for q in r])
    assert est.mean() == pytest.approx(_ar1_sem(0.9, 300), rel=0.08)
    # long enough to trust: measured 95 % of the series say so
    assert np.mean([q["converged"] for q in r]) > 0.85


def test_a_series_a_few_correlation_times_long_says_its_error_is_a_lower_bound():
    # 30 frames of an AR(1) series with tau 9.5 frames, like the small jet's 3 D_tar/U0
    # window (30 frames, tau ~13 measured on a 24 D_tar/U0 run): the estimate of tau reads
    # 2-3 and the error 0.38 of the exact one, whatever is done inside the series. It must
    # say so: measured 71-74 % of such series flagged (the rest look white by chance:
    # nothing inside them tells), none of 3000-frame ones; the old code flagged none.
    from granjet.fields.coarse import correlated_error

    rng = np.random.default_rng(42)
    short = [correlated_error(x) for x in _ar1(rng, 0.9, 30, series=400)]
    assert np.mean([not q["converged"] for q in short]) > 0.6
    assert np.mean([q["err"] for q in short]) < 0.5 * _ar1_sem(0.9, 30)   # a lower bound
    long = [correlated_error(x) for x in _ar1(rng, 0.9, 3000, series=20)]
    assert all(q["converged"] for q in long)


def test_correlated_error_edge_cases():
    from granjet.fields.coarse import correlated_error

    assert math.isnan(correlated_error([1.0, 2.0, 3.0])["err"])
    assert correlated_error(np.ones(10))["err"] == 0.0
    # NaNs are dropped, not propagated
    r = correlated_error([1.0, np.nan, 2.0, 1.5, 0.5, 1.2])
    assert r["n"] == 5 and math.isfinite(r["err"])
