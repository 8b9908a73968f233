"""The boundary-integral free-streamline solver (granjet.euler.axisymmetric): its planar
mode against the exact conformal-map solution, its convergence, and the identities any
solution satisfies (momentum, mass). Solutions are cached per module (one solve per
ratio, geometry and resolution), so the whole file costs about a minute of one core.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from granjet.errors import ConfigError
from granjet.euler import axisymmetric as bi
from granjet.euler.exact import JetImpact

try:  # the machine's BLAS may use both (busy) cores: one is enough for these sizes
    from threadpoolctl import threadpool_limits
    threadpool_limits(1)
except ImportError:  # pragma: no cover
    pass


def planar_psi0_deg(ratio):
    """Kirchhoff: D_tar/D_jet = 1 - cos Psi0 + (2/pi) sin Psi0 artanh(sin Psi0)."""
    def width(p):
        return 1 - math.cos(p) + (2 / math.pi) * math.sin(p) * math.atanh(math.sin(p))
    return math.degrees(brentq(lambda p: width(p) - ratio, 1e-6, math.pi / 2 - 1e-7,
                               xtol=1e-15))


@functools.lru_cache(maxsize=None)
def solved(ratio, geometry, resolution=1, **kw):
    return bi.solve(ratio, geometry, resolution, **kw)


def solved_kw(ratio, geometry, **kw):
    return _solved_kw(ratio, geometry, tuple(sorted(kw.items())))


@functools.lru_cache(maxsize=None)
def _solved_kw(ratio, geometry, items):
    return bi.solve(ratio, geometry, 1, **dict(items))


# ------------------------------------------------------------------ 0. the BEM core
def test_ring_kernel_matches_direct_azimuthal_quadrature():
    # reference: 1/(4 pi R) and its normal derivative integrated over the ring with a
    # 200000-point periodic trapezoid rule (spectrally accurate away from the ring);
    # the closed forms with K, E agree to rounding (1e-12)
    th = np.linspace(0, 2 * np.pi, 200001)[:-1]
    cases = [(0.3, 0.2, 0.7, -0.1, 0.6, 0.8), (0.0, 0.5, 0.4, 0.1, -0.6, 0.8)]
    for tr, tz, sr, sz, nr, nz in cases:
        dx, dy, dz = tr - sr * np.cos(th), -sr * np.sin(th), tz - sz
        rr = np.sqrt(dx ** 2 + dy ** 2 + dz ** 2)
        g_ref = sr * np.mean(1 / rr) / 2
        h_ref = sr * np.mean((dx * nr * np.cos(th) + dy * nr * np.sin(th) + dz * nz) / rr ** 3) / 2
        g, h = bi._kernel_ring(*(np.array(v) for v in (tr, tz, sr, sz, nr, nz)))
        assert g == pytest.approx(g_ref, rel=1e-10)
        assert h == pytest.approx(h_ref, rel=1e-10)


@pytest.mark.parametrize("geometry", ["planar", "axisymmetric"])
def test_mixed_problem_with_known_harmonic_solution(geometry):
    # closed contour (box 0.5 x 1, axis by symmetry/ring kernel), Neumann on the bottom,
    # Dirichlet elsewhere, the way the solver treats target and free surfaces. The
    # potential's error is O(h^2) (constant panels, midpoint collocation, linear data);
    # 20 panels per unit length give ~4e-5, hence 2e-4
    if geometry == "planar":
        def phi_f(x, y):
            return x ** 2 - y ** 2 + 0.3 * y

        def grad_f(x, y):
            return 2 * x, 0.3 - 2 * y
    else:
        def phi_f(r, z):
            return z ** 2 - r ** 2 / 2 + 0.5 * z

        def grad_f(r, z):
            return -r, 2 * z + 0.5
    n = 20
    xs = np.linspace(0, 0.5, n + 1)
    ys = np.linspace(0, 1, 2 * n + 1)
    pts = np.concatenate([np.stack([xs, 0 * xs], 1)[:-1], np.stack([0.5 + 0 * ys, ys], 1)[:-1],
                          np.stack([xs[::-1], 1 + 0 * xs], 1)])
    a, b = pts[:-1], pts[1:]
    mid = 0.5 * (a + b)
    t = (b - a) / np.hypot(*(b - a).T)[:, None]
    nn = np.stack([t[:, 1], -t[:, 0]], 1)
    g, h, h1 = bi._influence(geometry, mid, a, b, np.arange(len(a)))
    h = h + np.diag(-h.sum(1))
    phi = phi_f(*mid.T)
    gx, gy = grad_f(*mid.T)
    q, slope = gx * nn[:, 0] + gy * nn[:, 1], gx * t[:, 0] + gy * t[:, 1]
    neu = np.arange(len(a)) < n
    mat = np.where(neu[None, :], h, -g)
    rhs = -(h[:, ~neu] @ phi[~neu]) - h1[:, ~neu] @ slope[~neu] + g[:, neu] @ q[neu]
    cmat, known = bi._slope_operator(np.hypot(*(b - a)[neu].T), ("mirror",),
                                     ("value", phi_f(0.5, 0.0)))
    mat[:, neu] += h1[:, neu] @ cmat
    rhs -= h1[:, neu] @ known
    sol = np.linalg.solve(mat, rhs)
    assert np.max(np.abs(sol[neu] - phi[neu])) < 2e-4


# ------------------------------------------------------------------ 1. planar vs exact
@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
def test_planar_reproduces_kirchhoff(ratio):
    s = solved(ratio, "planar")
    assert s.converged
    # Psi0: measured errors <= 0.011 deg at resolution 1 (discretisation, mostly the
    # s^(1/2) separation at the edge; truncation contributes < 1e-4 deg)
    assert abs(s.psi0_deg - planar_psi0_deg(ratio)) < 0.1
    exact = JetImpact(ratio)
    p_exact = exact.plate_pressure(s.plate_x)
    # 1 % of p_max = 1/2 at every panel midpoint from the centre to 0.9995 of the
    # half-width; the worst is the last panel, where p ~ sqrt(distance to the edge)
    # (measured 0.0043 at X = 0.5, <= 0.0025 elsewhere)
    assert np.max(np.abs(s.plate_pressure - p_exact)) < 0.01 * 0.5
    assert s.plate_pressure[0] == pytest.approx(0.5, abs=2e-3)   # stagnation, x ~ 0.02


def test_planar_centerline_speed():
    s = solved(1.0, "planar")
    y = s.centerline_y[1:]
    far = y >= 0.1
    # speed from central differences of the representation formula. Closer to the plate
    # than ~one plate panel (0.08 D_jet at the centre) the constant-panel potential is
    # only O(h) accurate (measured 2.9e-3 at y = 0.02 where the speed is 0.024); above,
    # measured <= 4e-4
    assert np.max(np.abs(s.centerline_speed[1:][far] - JetImpact(1.0).centerline(y[far]))) < 1e-3
    assert s.centerline_speed[0] == 0.0 and s.centerline_y[0] == 0.0


# ------------------------------------------------------------------ 2. convergence
@pytest.mark.parametrize("geometry", ["planar", "axisymmetric"])
def test_resolution_doubling(geometry):
    # measured: 0.006 deg (planar) and 0.006 deg (axisymmetric) between resolution 1
    # and 2; the brief's bound is 0.05 deg
    s1, s2 = solved(1.0, geometry, 1), solved(1.0, geometry, 2)
    assert s2.converged and s2.n_panels > 1.8 * s1.n_panels
    assert abs(s2.psi0_deg - s1.psi0_deg) < 0.05


@pytest.mark.parametrize("geometry", ["planar", "axisymmetric"])
def test_truncation_lengths_do_not_matter(geometry):
    # the jet's perturbation decays like exp(-pi y) (planar; faster in axisymmetric),
    # the sheet's like exp(-pi s / thickness): moving both cuts changes Psi0 by
    # < 1e-3 deg (measured); 0.02 deg leaves room for the mesh being laid differently
    base = solved(1.0, geometry)
    longer = solved_kw(1.0, geometry, jet_height=4.5, sheet_length=4.0)
    assert abs(longer.psi0_deg - base.psi0_deg) < 0.02
    assert abs(longer.plate_force - base.plate_force) < 1e-3


# ------------------------------------------------------------------ 3. momentum
@pytest.mark.parametrize("geometry", ["planar", "axisymmetric"])
@pytest.mark.parametrize("ratio", [1.0, 2.0])
def test_plate_force_equals_momentum_balance(geometry, ratio):
    s = solved(ratio, geometry)
    # integrated pressure (midpoint rule, p from a 5-point derivative of phi in
    # sqrt(edge distance)) vs 1 - cos Psi0: measured <= 0.15 % (axisymmetric X = 2,
    # the thin film at the edge); 0.5 % is the brief's bound
    assert s.plate_force == pytest.approx(1 - math.cos(math.radians(s.psi0_deg)), rel=5e-3)
    assert s.momentum_force == pytest.approx(1 - math.cos(math.radians(s.psi0_deg)))


# ------------------------------------------------------------------ 4. trend in X
@pytest.mark.parametrize("geometry", ["planar", "axisymmetric"])
def test_psi0_rises_with_ratio_towards_90(geometry):
    psi = [solved(x, geometry).psi0_deg for x in (0.5, 1.0, 2.0, 4.0)]
    assert all(b > a for a, b in zip(psi, psi[1:]))
    # planar exact at X = 4 is 89.0 deg; anything above 75 is "nearly parallel"
    assert 75.0 < psi[-1] < 90.0
    if geometry == "planar":
        assert psi[-1] == pytest.approx(planar_psi0_deg(4.0), abs=0.1)


def test_axisymmetric_beside_clanet_fit():
    # Clanet's water-bell fit cos Psi0 = 1 - 0.352 X^2 (X < 1) is a reference, not a
    # target: the ideal-fluid solver lands within ~2.5 deg of it (measured: 26.0 vs
    # 24.2 deg at X = 0.5, 51.8 vs 49.6 deg at X = 1)
    for x in (0.5, 1.0):
        clanet = math.degrees(math.acos(1 - 0.352 * x * x))
        assert abs(solved(x, "axisymmetric").psi0_deg - clanet) < 4.0


# ------------------------------------------------------------------ 5. mass
@pytest.mark.parametrize("geometry", ["planar", "axisymmetric"])
@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0, 4.0])
def test_sheet_carries_the_jet_flux(geometry, ratio):
    s = solved(ratio, geometry)
    exact = 0.5 if geometry == "planar" else math.pi / 4
    # sheet width at the cut times the speed 1 (times 2 pi r_mid): a property of the
    # converged free-surface shape, not imposed; measured <= 1e-4 relative (the cut's
    # corner panels); 1e-3
    assert s.sheet_flux == pytest.approx(exact, rel=1e-3)
    assert s.residual < 1e-7


# ------------------------------------------------------------------ 6. input checks
@pytest.mark.parametrize("bad, word", [
    (dict(target_ratio=float("nan")), "target_ratio"),
    (dict(target_ratio=float("inf")), "target_ratio"),
    (dict(target_ratio=0.1), "target_ratio"),
    (dict(target_ratio=7.0), "target_ratio"),
    (dict(target_ratio="1"), "target_ratio"),
    (dict(target_ratio=True), "target_ratio"),
    (dict(target_ratio=1.0, geometry="spherical"), "geometry"),
    (dict(target_ratio=1.0, resolution=0), "resolution"),
    (dict(target_ratio=1.0, resolution=1.5), "resolution"),
    (dict(target_ratio=1.0, jet_height=-1.0), "jet_height"),
    (dict(target_ratio=1.0, panels=3), "panels"),
])
def test_bad_input_raises_a_config_error_naming_the_argument(bad, word):
    with pytest.raises(ConfigError, match=word) as info:
        bi.solve(**bad)
    msg = str(info.value)
    if word == "target_ratio":
        assert "0.3" in msg and "5" in msg            # what is allowed
    if word == "geometry":
        assert "spherical" in msg and "planar" in msg and "axisymmetric" in msg


def test_to_dict_is_json_ready():
    s = solved(1.0, "planar")
    d = s.to_dict()
    text = json.dumps(d)
    back = json.loads(text)
    assert back["psi0_deg"] == pytest.approx(s.psi0_deg)
    assert len(back["plate_x"]) == len(s.plate_x) == len(back["plate_pressure"])
    assert back["geometry"] == "planar" and isinstance(back["iterations"], int)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.psi0_deg = 0.0


# ------------------------------------------------------------------ 4. the interior field
def test_interior_field_planar_matches_the_exact_field():
    """The field inside the fluid (representation formula, central differences) against
    the conformal map's, on a grid over the whole right half near the plate."""
    s = solved(1.0, "planar")
    x, y = np.meshgrid(np.linspace(0.02, 1.4, 40), np.linspace(0.02, 2.9, 50))
    speed, pressure = s.interior.speed_pressure(x, y)
    exact, _ = JetImpact(1.0).speed_pressure(x, y)
    exact = np.asarray(exact, float)
    both = np.isfinite(speed) & np.isfinite(exact)
    # the two agree on which points are in the fluid (measured: 1 of 901 differs, a point
    # within 1e-3 D_jet of the free surface, where the stencil leaves the fluid)
    assert np.count_nonzero(np.isfinite(speed) != np.isfinite(exact)) <= 3
    assert both.sum() > 800
    pts = np.column_stack([x[both], y[both]])
    dist = bi._segment_distance(pts, s.interior.a, s.interior.b).min(axis=1)
    err = np.abs(speed[both] - exact[both])
    # constant panels: O(panel) accurate within a panel of the boundary (measured max
    # 0.012 within 0.01 D_jet of it); beyond 0.03 D_jet measured max 1.2e-3, rms 1.0e-4
    # beyond 0.1 D_jet, rms 5.7e-4 over all
    assert np.max(err[dist > 0.03]) < 2e-3
    assert np.sqrt(np.mean(err ** 2)) < 1e-3
    assert np.allclose(pressure[both], 0.5 * (1 - speed[both] ** 2))


def test_interior_field_axisymmetric_stagnation_and_free_surface():
    s = solved(1.0, "axisymmetric")
    fld = s.interior
    # stagnation point: p = 1/2 rho U0^2 (Bernoulli with u = 0); measured 0.49988 at
    # y = 0.003 D_jet above the disk's centre
    _, p = fld.speed_pressure(np.array([0.0]), np.array([0.003]))
    assert p[0] == pytest.approx(0.5, abs=1e-3)
    # |u| -> U0 on the free surface: points 0.005 D_jet inside the outer streamline along
    # its normal. |u| - 1 there is the curvature times the distance plus the constant
    # panels' O(panel) error next to the boundary: measured max 0.0056 (where the jet
    # turns, curvature ~ 3/D_jet), median 1.3e-5 (0.015 and 8e-5 at 0.01 D_jet)
    fx, fy = s.free_surface_x, s.free_surface_y
    tx, ty = np.gradient(fx), np.gradient(fy)
    n = np.hypot(tx, ty)
    nx, ny = ty / n, -tx / n            # towards the fluid (the outer line runs downstream)
    near = fld.speed_pressure(fx + 0.005 * nx, fy + 0.005 * ny)[0]
    ok = np.isfinite(near)
    assert ok.sum() >= fx.size - 2     # the last point is on the downstream cut
    assert np.max(np.abs(near[ok] - 1.0)) < 0.01
    assert np.median(np.abs(near[ok] - 1.0)) < 1e-4
    # on the axis it is the solution's own centre-line speed (one formula, two paths)
    yc = s.centerline_y[5:40]
    assert np.allclose(fld.speed_pressure(np.zeros_like(yc), yc)[0],
                       s.centerline_speed[5:40], atol=2e-3)
    # above the upstream cut: the uniform stream
    assert fld.speed_pressure(np.array([0.2]), np.array([5.0]))[0][0] == 1.0
