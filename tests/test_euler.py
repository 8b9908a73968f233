"""The exact Euler jet-impact solution checked through its own identities."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from granjet.errors import ConfigError
from granjet.euler import JetImpact

RATIOS = (0.2, 1.0, 5.0)


@pytest.fixture(scope="module", params=RATIOS, ids=lambda r: f"R={r:g}")
def jet(request):
    return JetImpact(request.param)


# ---------------------------------------------------------------- the ejecta angle
def _ratio_by_quadrature(alpha):
    """D_tar/D_jet = 2 x(zeta=1), integrating dz/dzeta = K (1-s^2)/((1+s^2)(s^4+2 t_A s^2+1))
    along the plate with adaptive quadrature: no partial fractions, no logarithms.

    The quartic is written (1 - s^2)^2 + 2 (1 + t_A) s^2 with 1 + t_A = 2 sin^2(alpha) so
    that it keeps its digits when alpha ~ 1e-13; near s = 1 the variable is
    u = -log(1 - s), in which the alpha-wide peak becomes a smooth step at u = log(1/alpha).
    """
    K = (4 / math.pi) * math.cos(alpha) ** 2
    one_p_tA = 2 * math.sin(alpha) ** 2

    def f(s, one_m_s2):
        return K * one_m_s2 / ((1 + s * s) * (one_m_s2 ** 2 + 2 * one_p_tA * s * s))

    def g(u):
        eps = math.exp(-u)
        return f(1 - eps, eps * (2 - eps)) * eps

    ua = max(math.log(1 / alpha), math.log(2))
    opts = dict(epsabs=1e-15, epsrel=1e-13, limit=200)
    total = (quad(lambda s: f(s, 1 - s * s), 0, 0.5, **opts)[0]
             + quad(g, math.log(2), ua, **opts)[0] + quad(g, ua, ua + 60, **opts)[0])
    return 2 * total


def test_ejecta_angle_matches_independent_quadrature():
    for ratio in np.geomspace(0.05, 20, 17):
        # root-find in v = -log(alpha): alpha spans 1.4 down to 2e-13 over the range
        v = brentq(lambda v, ratio=ratio: _ratio_by_quadrature(math.exp(-v)) - ratio,
                   -0.45, 200, xtol=1e-14, rtol=1e-15)
        psi_quad = math.pi / 2 - math.exp(-v)
        # quad's 1e-13 relative error on the width moves Psi0 by < 1e-12 rad (dR/dPsi0 > 0.4)
        assert abs(JetImpact(ratio).ejecta_angle - psi_quad) < 1e-9, ratio


def test_ejecta_angle_known_values():
    # 54.24 deg is quoted to 2 decimals: half a unit of the last digit
    assert abs(math.degrees(JetImpact(1).ejecta_angle) - 54.24) < 0.005
    # the angle grows with the plate: a small plate barely deflects, a wide one turns the
    # jet nearly parallel to it
    angles = [JetImpact(r).ejecta_angle for r in (0.05, 0.2, 1, 5, 20)]
    assert all(np.diff(angles) > 0)
    assert math.degrees(angles[0]) < 15 and math.pi / 2 - angles[-1] < 1e-12


def test_closed_form_of_design_md():
    # DESIGN.md's form in Psi0 (fine while artanh(sin Psi0) keeps its digits, ratio <~ 2)
    for ratio in (0.05, 0.3, 1.0, 2.0):
        p = JetImpact(ratio).ejecta_angle
        r = 1 - math.cos(p) + (2 / math.pi) * math.sin(p) * math.atanh(math.sin(p))
        assert abs(r - ratio) < 1e-12 * (1 + ratio)  # rounding, amplified by atanh near 1


@pytest.mark.parametrize("bad", [-1, 0.0, 0.04, 20.5, float("nan"), float("inf"), "abc", None,
                                 True])
def test_bad_ratio_raises_config_error(bad):
    with pytest.raises(ConfigError, match=r"target_ratio = .*\[0\.05, 20\]"):
        JetImpact(bad)


# ---------------------------------------------------------------- the map itself
def test_map_is_consistent_dz_dw_is_one_over_zeta(jet):
    # z(w) and zeta(w) are computed separately; dz/dw = 1/zeta ties them together
    w = np.array([-6 + 0.25j, -1 + 0.49j, -0.2 + 0.01j, 0.01 + 0.005j, 0.4 + 0.3j,
                  jet.phi_edge + 0.05 + 0.02j, 6 + 0.1j])
    h = 1e-5
    zeta, _ = jet.zeta_z_of_w(w)
    _, zp = jet.zeta_z_of_w(w + h)
    _, zm = jet.zeta_z_of_w(w - h)
    # central difference: truncation h^2 |z'''| ~ 1e-9, rounding 1e-16 |z| / h ~ 1e-11
    np.testing.assert_allclose((zp - zm) / (2 * h) * zeta, 1, atol=1e-7)
    # and with the rational dz/dzeta from the partial fractions
    np.testing.assert_allclose(jet.z_of_zeta(zeta[1:-1]), jet.zeta_z_of_w(w[1:-1])[1],
                               atol=1e-11)


def test_plate_edge_is_at_half_the_target_width(jet):
    # two routes to x(zeta = 1): the closed form and Gauss-Legendre quadrature of dz/dzeta
    assert abs(jet.z_of_zeta(1.0) - jet.target_ratio / 2) < 1e-12
    assert abs(jet.plate_half_width_from_map() - jet.target_ratio / 2) < 1e-12


# ---------------------------------------------------------------- identities of the flow
def test_plate_force_is_momentum_flux(jet):
    expected = 1 - math.cos(jet.ejecta_angle)
    # 600 Gauss-Legendre nodes on smooth integrands: error at rounding level
    assert abs(jet.plate_force() - expected) < 1e-12
    # the same through the field: p on the plate, x = (R/2)(1 - tau^2) to smooth the
    # sqrt(R/2 - x) behaviour at the edge; 200 nodes leave ~1e-14 (measured), the bound
    # allows for the 1e-13 Newton tolerance amplified near the edge
    g, gw = np.polynomial.legendre.leggauss(200)
    tau = 0.5 * (g + 1)
    x = 0.5 * jet.target_ratio * (1 - tau ** 2)
    p = jet.plate_pressure(x)
    force = 2 * np.sum(0.5 * gw * p * jet.target_ratio * tau)
    assert abs(force - expected) < 1e-10


def test_wide_plate_sheet_runs_along_the_plate():
    # ratio 20: alpha = 2e-13, where the map must not be built from zeta - a^2 differences
    jet = JetImpact(20)
    f = jet.free_surfaces(upstream=6, downstream=3, n=2001)
    on = (f.outer_x > 6) & (f.outer_x < 9)
    assert on.sum() > 100
    # a uniform sheet 1/2 thick along the plate: the stagnation region's disturbance
    # decays like exp(-pi x), 2e-8 at x = 6 (measured 1.9e-8)
    np.testing.assert_allclose(f.outer_y[on], 0.5, atol=1e-7)
    np.testing.assert_allclose(jet.speed(f.outer_x[on], f.outer_y[on]), 1, atol=1e-12)
    assert np.all(f.inner_y <= 1e-12) and np.all(np.diff(f.inner_x) > 0)
    assert abs(jet.plate_force() - 1) < 1e-12   # 1 - cos Psi0 with cos Psi0 = 2e-13


def test_far_upstream_half_width_and_speed(jet):
    f = jet.free_surfaces(upstream=10)
    # the approach to the uniform jet is exponential, ~exp(-pi y / D_jet) = 2e-14 at y = 10
    assert abs(f.outer_x[0] - 0.5) < 1e-11
    assert f.outer_y[0] > 9
    deficit = 1 - jet.centerline(np.array([6.0, 10.0]))
    assert abs(deficit[1]) < 1e-11
    assert 0 < deficit[0] < 1e-7
    assert jet.inside(0.499, 6.0) and not jet.inside(0.501, 6.0)
    assert jet.inside(-0.499, 6.0) and not jet.inside(-0.501, 6.0)


def test_sheet_width_and_direction_far_downstream(jet):
    f = jet.free_surfaces(downstream=12, n=5)
    # the end points (equal phi) face each other across the sheet; 12 D_jet past the edge
    # the corrections, ~exp(-pi s), are 4e-17
    sx, sy = jet.sheet_direction()
    dx, dy = f.outer_x[-1] - f.inner_x[-1], f.outer_y[-1] - f.inner_y[-1]
    assert f.outer_phi[-1] == f.inner_phi[-1]
    assert abs(math.hypot(dx, dy) - 0.5) < 1e-9
    assert abs(dx * sx + dy * sy) < 1e-9          # across the sheet, not along it
    # direction of the inner streamline far down: Psi0 from the geometry alone
    g = jet.free_surfaces(downstream=12, n=41)
    tx, ty = g.inner_x[-1] - g.inner_x[-2], g.inner_y[-1] - g.inner_y[-2]
    angle = math.atan2(tx, -ty)           # from the downward axis
    assert abs(angle - jet.ejecta_angle) < 1e-9


def test_speed_is_one_on_free_surfaces_and_inside_is_sharp(jet):
    f = jet.free_surfaces(upstream=3, downstream=3, n=61)
    for xs, ys in ((f.outer_x, f.outer_y), (f.inner_x[1:], f.inner_y[1:])):
        # the points are on the boundary: Newton lands on the strip edge, residual ~1e-15
        np.testing.assert_allclose(jet.speed(xs, ys), 1, atol=1e-9)
        np.testing.assert_allclose(jet.speed(-xs, ys), 1, atol=1e-9)
        # normal to the curve, 1e-3 either side: in and out of the fluid
        tx, ty = np.gradient(xs), np.gradient(ys)
        nx, ny = ty / np.hypot(tx, ty), -tx / np.hypot(tx, ty)
        a = jet.inside(xs[1:-1] + 1e-3 * nx[1:-1], ys[1:-1] + 1e-3 * ny[1:-1])
        b = jet.inside(xs[1:-1] - 1e-3 * nx[1:-1], ys[1:-1] - 1e-3 * ny[1:-1])
        assert np.all(a != b)


def test_stagnation_point(jet):
    assert jet.speed(0.0, 0.0) < 1e-12
    assert abs(jet.pressure(0.0, 0.0) - 0.5) < 1e-12
    # linear near the stagnation point: |u| = |z| / K, K = (4/pi) sin^2 Psi0 = dz/dzeta(0)
    K = (4 / math.pi) * math.sin(jet.ejecta_angle) ** 2
    r = 1e-4
    np.testing.assert_allclose(jet.speed(r * np.array([0, 0.6, 1]), r * np.array([1, 0.8, 0])),
                               r / K, rtol=1e-3)  # next term is O(r/K) relative


def test_symmetry_boundaries_and_coverage(jet):
    y = np.linspace(0.01, 4, 50)
    ux, uy = jet.velocity(np.zeros_like(y), y)
    assert np.all(np.abs(ux) < 1e-12) and np.all(uy < 0)   # the axis is a streamline
    x = np.linspace(0.01, 0.999, 50) * jet.target_ratio / 2
    ux, uy = jet.velocity(x, np.zeros_like(x))
    assert np.all(np.abs(uy) < 1e-12) and np.all(ux > 0)    # no flow through the plate
    # mirror image: ux odd, uy even in x (the left half is not computed separately from
    # the right half's map, but from |x| -- check the sign flip is right)
    ux1, uy1 = jet.velocity(0.3, 1.0)
    ux2, uy2 = jet.velocity(-0.3, 1.0)
    assert ux1 > 0 and abs(ux1 + ux2) < 1e-14 and abs(uy1 - uy2) < 1e-14
    # no spurious NaN in the incoming column, and nothing behind the plate
    X, Y = np.meshgrid(np.linspace(-0.45, 0.45, 31), np.linspace(0.0, 4, 41))
    assert np.all(np.isfinite(jet.speed(X, Y)))
    X, Y = np.meshgrid(np.linspace(-0.95, 0.95, 21) * jet.target_ratio / 2,
                       np.linspace(-1, -0.01, 11))
    assert not np.any(jet.inside(X, Y))
    assert np.all(np.isnan(jet.pressure(X, Y)))


def test_euler_equations_by_finite_differences(jet):
    pts = np.array([[0.1, 0.3], [0.3, 0.05], [0.2, 1.0], [0.05, 0.1],
                    [jet.target_ratio / 2 + 0.1, -0.05]])
    pts = pts[jet.inside(pts[:, 0], pts[:, 1])]
    assert len(pts) >= 4
    h = 1e-4
    x, y = pts[:, 0], pts[:, 1]
    uxp, uyp = jet.velocity(x + h, y)
    uxm, uym = jet.velocity(x - h, y)
    vxp, vyp = jet.velocity(x, y + h)
    vxm, vym = jet.velocity(x, y - h)
    dux_dx, duy_dx = (uxp - uxm) / (2 * h), (uyp - uym) / (2 * h)
    dux_dy, duy_dy = (vxp - vxm) / (2 * h), (vyp - vym) / (2 * h)
    # truncation h^2 |u'''| ~ 1e-7 near the edge; Newton residual 1e-13 / h ~ 1e-9
    assert np.all(np.abs(dux_dx + duy_dy) < 1e-5)          # incompressible
    assert np.all(np.abs(duy_dx - dux_dy) < 1e-5)          # irrotational
    # steady Euler: grad p = -(u . grad) u, with p from .pressure (Bernoulli)
    dp_dx = (jet.pressure(x + h, y) - jet.pressure(x - h, y)) / (2 * h)
    dp_dy = (jet.pressure(x, y + h) - jet.pressure(x, y - h)) / (2 * h)
    ux, uy = jet.velocity(x, y)
    assert np.all(np.abs(dp_dx + ux * dux_dx + uy * dux_dy) < 1e-5)
    assert np.all(np.abs(dp_dy + ux * duy_dx + uy * duy_dy) < 1e-5)
    np.testing.assert_allclose(jet.pressure(x, y), 0.5 * (1 - ux ** 2 - uy ** 2), atol=1e-14)


def test_broadcasting_and_nan_input():
    jet = JetImpact(1.0)
    s = jet.speed(np.linspace(-1, 1, 5)[:, None], np.linspace(-1, 3, 7)[None, :])
    assert s.shape == (5, 7)
    assert np.isnan(jet.speed(np.nan, 1.0))
    assert jet.pressure(0.0, np.array([[1.0]])).shape == (1, 1)
    assert np.isnan(jet.plate_pressure(np.array([0.6]))[0])


# ---------------------------------------------------------------- the CLI
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "granjet.cli", *args],
                          capture_output=True, text=True, timeout=120)


def test_cli_euler_json(tmp_path):
    plot = tmp_path / "e" / "f.png"
    out = _cli("euler", "--target-ratio", "1", "--json", "--plot", str(plot))
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert abs(data["ejecta_angle_deg"] - 54.24) < 0.005
    assert abs(data["plate_force"] - (1 - math.cos(data["ejecta_angle_rad"]))) < 1e-12
    assert data["figure"] == str(plot)
    with open(data["figure"], "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert "granjet" in data["versions"]


@pytest.mark.parametrize("bad", ["-1", "nan", "abc"])
def test_cli_euler_bad_ratio(bad, tmp_path):
    out = _cli("euler", f"--target-ratio={bad}", "--plot", str(tmp_path / "e.png"))
    assert out.returncode != 0
    assert "Traceback" not in out.stderr
    errors = [line for line in out.stderr.splitlines() if "error" in line]
    assert len(errors) == 1
    assert "--target-ratio" in errors[0] and "[0.05, 20]" in errors[0]
