"""Boundary-integral solver for a free jet hitting a flat target normally (ideal fluid).

A jet of speed ``U0 = 1`` and width (planar) or diameter (axisymmetric) ``D_jet = 1`` comes
from ``y = +inf`` moving in ``-y`` and hits a target lying on ``y = 0``: a plate of width
``D_tar`` (planar, x-y) or a coaxial disk of diameter ``D_tar`` (axisymmetric, r-z with the
axial coordinate called ``y`` here). The flow is steady, inviscid, irrotational,
incompressible and gravity-free; the free streamlines have zero pressure, hence speed 1
(Bernoulli), detach from the target's edge, and the fluid leaves in a sheet whose far
direction makes the angle ``Psi0`` with the downward jet axis (90 deg: parallel to the
target).

Units: ``D_jet = U0 = rho = 1``; lengths in D_jet, speeds in U0, pressures in rho U0^2,
forces in rho U0^2 A with ``A = D_jet`` (planar, per unit depth) or ``A = pi D_jet^2/4``.

Formulation (docs/euler.md has the details and the measured accuracy)
---------------------------------------------------------------------
The velocity potential ``phi`` solves Laplace's equation in the half meridian domain
``x >= 0`` bounded by the target's wetted face, the two free streamlines of one side (the
*outer* one, the jet's boundary that becomes the sheet's outer face, and the *inner* one,
which leaves the target's edge), a cut across the sheet at a finite distance down it, and a
cut across the jet at the height ``jet_height``. The boundary-integral equation

    c phi(x) + int phi dG/dn' dA' = int G dphi/dn' dA'

uses ``G = -(1/2 pi) [log|x - x'| + log|x - x'*|]`` (planar, with the mirror image ``x'*``
of the source across the axis) or the ring-source kernel
``G = r' K(m) / (pi sqrt((r + r')^2 + dz^2))`` (axisymmetric, ``K`` and ``E`` the complete
elliptic integrals of parameter ``m = 4 r r'/((r + r')^2 + dz^2)``), discretised with
straight panels carrying constant values, collocated at the panel midpoints. The
logarithmic singularity of both kernels on the self-panel is subtracted and integrated
analytically; near panels use composite Gauss rules.

Boundary conditions: ``dphi/dn = 0`` on the target, ``dphi/dn = -1`` on the upstream cut
(uniform stream), ``dphi/dn = +1`` on the downstream cut (a uniform sheet at speed 1
leaving normal to it; the cut is laid normal to the sheet's direction ``beta``) and, on
each free streamline, ``phi = s - L`` with ``s`` the arc length from its start and ``L`` its
length (speed exactly 1 along it: Bernoulli with p = 0). The kinematic condition
``dphi/dn = 0`` on the free streamlines is what the iteration enforces: the normal velocity
``u_n`` from the solve rotates each free-surface panel by ``-atan(u_n)`` (so that it
follows the computed velocity) and the streamlines are rebuilt from their anchors (the
target's edge for the inner one, ``(1/2, jet_height)`` for the outer one): streamline
tracing. The first inner panel obeys the regular separation law ``alpha ~ c1 s^(1/2) +
c2 s`` and ``u_n = 0`` on it (smooth separation, a Kutta-like condition) sets ``beta``;
Anderson mixing accelerates the fixed point, coarse-edge passes and, for small
axisymmetric ratios, continuation in the ratio make it start reliably.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field as dc_field, fields

import numpy as np
from scipy import special
from scipy.optimize import brentq

from granjet.errors import ConfigError
from granjet.euler.exact import check_ratio

GEOMETRIES = ("planar", "axisymmetric")
RATIO_MIN = 0.3
RATIO_MAX = 5.0
RESOLUTION_MAX = 8

_DEFAULTS = {
    "jet_height": 3.0,      # D_jet: upstream cut; jet perturbations decay like exp(-pi y)
    "sheet_length": 2.5,    # D_jet of arc length along the inner streamline past the edge
    "tol": 1e-8,            # U0: max |u_n| on the free surfaces at convergence
    "max_iter": 400,
    "relax": 1.0,           # fraction of the streamline-tracing rotation applied per step
    "verbose": False,
}

_TWO_PI = 2.0 * math.pi
_GL4 = np.polynomial.legendre.leggauss(4)
_GL8 = np.polynomial.legendre.leggauss(8)
_GL16 = np.polynomial.legendre.leggauss(16)

# panel kinds, in the order of the closed counter-clockwise boundary contour
_PLATE, _INNER, _EXIT, _OUTER, _TOP = range(5)


# ---------------------------------------------------------------------------- result
class Interior:
    """The converged flow inside the fluid, from the boundary solution by the
    representation formula with the same kernels (ring kernels for the round jet).

    ``speed_pressure(x, y)`` (D_jet; x is r for the round jet, ``|x|`` is taken) gives
    ``|u|`` (U0) and ``p = (1 - |u|^2)/2`` (rho U0^2), NaN outside the fluid: the velocity
    is the gradient of the potential by central differences of step :attr:`STEP`. Above the
    upstream cut (``y >= jet_height``) the jet is the uniform stream (speed 1, p = 0) for
    ``|x| <= 1/2``: its disturbance decays like ``exp(-pi y)`` up the jet. Within
    :attr:`STEP` of the boundary (where the stencil leaves the fluid) the values are NaN.
    """

    #: D_jet: the finite-difference step. The representation formula's quadrature error
    #: changes where a panel's near-field rule switches (its number of subpanels), so the
    #: step is not made smaller than the ~1e-8 potential error allows
    STEP = 1e-3

    def __init__(self, geometry, a, b, phi, q, slope, height):
        self.geometry, self.height = geometry, float(height)
        self.a, self.b, self.phi, self.q, self.slope = a, b, phi, q, slope
        # the closed contour's vertices (the axis closes it: top cut's end to the plate's start)
        self._poly = np.concatenate([a, b[-1:]])

    def potential(self, pts):
        g, h, h1 = _influence(self.geometry, pts, self.a, self.b)
        return g @ self.q - h @ self.phi - h1 @ self.slope

    def inside(self, x, y):
        """True where ``(|x|, y)`` is inside the closed boundary (even-odd rule)."""
        x, y = np.abs(np.asarray(x, float)).ravel(), np.asarray(y, float).ravel()
        px, py = self._poly[:, 0], self._poly[:, 1]
        qx, qy = np.roll(px, -1), np.roll(py, -1)
        crosses = (py[None, :] > y[:, None]) != (qy[None, :] > y[:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = px[None, :] + (y[:, None] - py[None, :]) * (qx - px)[None, :] / (qy - py)[None, :]
        inside = np.count_nonzero(crosses & (x[:, None] < xc), axis=1) % 2 == 1
        return inside

    def velocity(self, x, y):
        """``(u_x, u_y)`` (U0) at points inside the fluid (D_jet), NaN elsewhere."""
        x, y = np.broadcast_arrays(np.abs(np.asarray(x, float)), np.asarray(y, float))
        shape = x.shape
        x, y = x.ravel(), y.ravel()
        h = self.STEP
        ok = (self.inside(np.maximum(x - h, 0.0), y) & self.inside(x + h, y)
              & self.inside(x, y - h) & self.inside(x, y + h) & (y + h < self.height))
        ux, uy = np.full(x.size, np.nan), np.full(x.size, np.nan)
        if ok.any():
            xs, ys = x[ok], y[ok]
            # on (or within h of) the axis the radial derivative is one-sided by symmetry:
            # phi is even in x, so u_x = (phi(x + h) - phi(|x - h|)) / 2h still holds
            pts = np.concatenate([np.stack([xs + h, ys], 1), np.stack([np.abs(xs - h), ys], 1),
                                  np.stack([xs, ys + h], 1), np.stack([xs, ys - h], 1)])
            pot = self.potential(pts).reshape(4, -1)
            ux[ok] = (pot[0] - pot[1]) / (2 * h)
            uy[ok] = (pot[2] - pot[3]) / (2 * h)
        jet = (y + h >= self.height) & (x <= 0.5)   # the uniform stream above the cut
        ux[jet], uy[jet] = 0.0, -1.0
        return ux.reshape(shape), uy.reshape(shape)

    def speed_pressure(self, x, y):
        ux, uy = self.velocity(x, y)
        speed = np.hypot(ux, uy)
        return speed, 0.5 * (1.0 - speed * speed)


@dataclass(frozen=True)
class Solution:
    """Converged free-streamline flow (all quantities in D_jet, U0, rho units).

    Attributes
    ----------
    geometry : str
        ``"planar"`` or ``"axisymmetric"``.
    target_ratio : float
        ``D_tar/D_jet``.
    resolution : int
        Panel multiplier used.
    psi0_deg : float
        Ejecta angle ``Psi0`` (deg from the downward axis): the direction of the outflow,
        normal to the downstream cut (the sheet's faces are symmetric about it).
    plate_force : float
        Force on the target from the integrated surface pressure ``p = (1 - |u|^2)/2``,
        over ``rho U0^2 A`` (``A = D_jet`` planar, ``pi D_jet^2/4`` axisymmetric).
    momentum_force : float
        ``1 - cos Psi0``: the same force from the momentum balance.
    plate_x, plate_pressure : ndarray
        Panel midpoints on the target from the centre to the edge (D_jet) and the pressure
        there (rho U0^2).
    free_surface_x, free_surface_y : ndarray
        Outer free streamline (the jet's boundary, then the sheet's outer face), from the
        upstream cut to the downstream cut, ``x >= 0`` (D_jet).
    inner_surface_x, inner_surface_y : ndarray
        Inner free streamline, from the target's edge ``(target_ratio/2, 0)`` to the
        downstream cut (D_jet).
    centerline_y, centerline_speed : ndarray
        Heights on the axis (D_jet) and the speed there (U0).
    sheet_thickness : float
        Width of the sheet at the downstream cut (D_jet).
    sheet_flux : float
        Flux through the sheet at the cut, ``thickness`` (planar, one side, exact 1/2) or
        ``2 pi r_mid thickness`` (axisymmetric, exact pi/4), with speed 1 (U0 D_jet^k).
    iterations : int
        Fixed-point iterations, summed over the mesh passes.
    residual : float
        Final ``max | |u| - 1 |`` and ``max |u_n|`` on the free-surface panels (U0):
        ``|u_t| = 1`` holds there by construction (Dirichlet data), so ``|u| - 1 ~ u_n^2/2``
        and the value reported is the larger, ``max |u_n|``.
    converged : bool
        Whether ``residual <= tol``.
    n_panels : int
        Boundary panels of the final mesh.
    jet_height, sheet_length : float
        Truncation lengths used (D_jet).
    runtime_s : float
        Wall-clock time of the solve (s).
    """

    geometry: str
    target_ratio: float
    resolution: int
    psi0_deg: float
    plate_force: float
    momentum_force: float
    plate_x: np.ndarray
    plate_pressure: np.ndarray
    free_surface_x: np.ndarray
    free_surface_y: np.ndarray
    inner_surface_x: np.ndarray
    inner_surface_y: np.ndarray
    centerline_y: np.ndarray
    centerline_speed: np.ndarray
    sheet_thickness: float
    sheet_flux: float
    iterations: int
    residual: float
    converged: bool
    n_panels: int
    jet_height: float
    sheet_length: float
    runtime_s: float
    #: the flow inside the fluid (:class:`Interior`); not in :meth:`to_dict`
    interior: Interior | None = dc_field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """JSON-ready dict: arrays as lists of floats, numpy scalars as Python scalars."""
        out = {}
        for f in fields(self):
            if f.name == "interior":
                continue
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                out[f.name] = [float(e) for e in v]
            elif isinstance(v, (bool, np.bool_)):
                out[f.name] = bool(v)
            elif isinstance(v, (int, np.integer)):
                out[f.name] = int(v)
            elif isinstance(v, (float, np.floating)):
                out[f.name] = float(v)
            else:
                out[f.name] = v
        return out


# ---------------------------------------------------------------------------- kernels
def _kernel_planar(tx, ty, sx, sy, nx, ny):
    """Planar free-space kernels at source points ``(sx, sy)`` with normals ``(nx, ny)``.

    Returns ``G = -(1/2 pi) log rho`` and ``H = dG/dn' = (x - x').n' / (2 pi rho^2)``.
    """
    dx = tx - sx
    dy = ty - sy
    r2 = dx * dx + dy * dy
    return -np.log(r2) / (2.0 * _TWO_PI), (dx * nx + dy * ny) / (_TWO_PI * r2)


def _kernel_ring(tr, tz, sr, sz, nr, nz):
    """Axisymmetric ring kernels (3-D ``1/(4 pi R)`` integrated over the source ring).

    ``G = r' K(m)/(pi rho+)`` and ``H = dG/dn'`` with ``rho+^2 = (r + r')^2 + dz^2``,
    ``rho-^2 = (r - r')^2 + dz^2``, ``1 - m = rho-^2/rho+^2``. ``1 - m`` is formed directly
    and ``K`` taken from ``ellipkm1`` (K of parameter ``1 - p``), because ``m = 1 - p``
    would round away the small ``p`` that the logarithmic singularity is about.
    """
    dz = tz - sz
    rp2 = (tr + sr) ** 2 + dz * dz
    rm2 = (tr - sr) ** 2 + dz * dz
    p = rm2 / rp2
    kk = special.ellipkm1(p)
    ee = special.ellipe(1.0 - p)
    rp = np.sqrt(rp2)
    g = sr * kk / (math.pi * rp)
    h = (-nr * (ee * (sr * sr - tr * tr - dz * dz) / (2.0 * rm2) + 0.5 * kk)
         + sr * nz * dz * ee / rm2) / (math.pi * rp)
    return g, h


def _kernel(geometry, tx, ty, sx, sy, nx, ny):
    if geometry == "planar":
        return _kernel_planar(tx, ty, sx, sy, nx, ny)
    return _kernel_ring(tx, ty, sx, sy, nx, ny)


def _segment_distance(pts, a, b):
    """Distance (M, N) from points (M, 2) to segments ``a -> b`` (N, 2)."""
    d = b - a
    l2 = np.einsum("ij,ij->i", d, d)
    rel = pts[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("mnk,nk->mn", rel, d) / l2, 0.0, 1.0)
    c = rel - t[..., None] * d[None, :, :]
    return np.sqrt(np.einsum("mnk,mnk->mn", c, c))


def _panel_rule(nsub, gl):
    """Composite Gauss rule on ``u in [0, 1]``: nodes and weights (sum 1)."""
    g, w = gl
    k = np.arange(nsub)[:, None]
    u = ((k + 0.5 * (g + 1.0)) / nsub).ravel()
    return u, np.tile(0.5 * w / nsub, nsub)


def _influence(geometry, targets, a, b, self_of_target=None, chunk=256):
    """Single- and double-layer influence matrices of straight constant panels.

    Parameters
    ----------
    geometry : str
    targets : ndarray (M, 2)
        Collocation or field points (D_jet).
    a, b : ndarray (N, 2)
        Panel end points (D_jet), boundary traversed counter-clockwise (fluid on the left).
    self_of_target : ndarray (M,) of int, optional
        For each target, the index of the panel whose midpoint it is (-1 if none): that
        entry gets the singular (self-panel) treatment.

    Returns
    -------
    G, H, H1 : ndarray (M, N)
        ``int_panel G dA'``, ``int_panel dG/dn' dA'`` (per unit depth or, axisymmetric,
        including the ``2 pi r'`` ring) and ``int_panel dG/dn' (s' - s_mid) dA'``, the first
        moment that carries a linear variation of known Dirichlet data along the panel
        (``s'`` the arc length from ``a`` towards ``b``).
    """
    m_t = targets.shape[0]
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    tang = d / length[:, None]
    normal = np.stack([tang[:, 1], -tang[:, 0]], axis=1)   # outward: fluid on the left
    copies = [(a, b, normal)]
    if geometry == "planar":
        # mirror across the axis x = 0: the image of the right half closes the contour and
        # makes the axis a symmetry line without panels on it
        flip = np.array([-1.0, 1.0])
        copies.append((a * flip, b * flip, normal * flip))
    g_all = np.zeros((m_t, a.shape[0]))
    h_all = np.zeros_like(g_all)
    h1_all = np.zeros_like(g_all)
    u4, w4 = _panel_rule(1, _GL4)
    for ci, (ca, cb, cn) in enumerate(copies):
        gc = np.empty_like(g_all)
        hc = np.empty_like(g_all)
        h1c = np.empty_like(g_all)
        # far field: 4-point Gauss, ample for panels farther than 2.5 lengths
        qx = ca[:, 0, None] + (cb[:, 0] - ca[:, 0])[:, None] * u4[None, :]
        qy = ca[:, 1, None] + (cb[:, 1] - ca[:, 1])[:, None] * u4[None, :]
        wq = length[:, None] * w4[None, :]
        tq = wq * (u4[None, :] - 0.5) * length[:, None]
        for i0 in range(0, m_t, chunk):
            sl = slice(i0, min(m_t, i0 + chunk))
            tx = targets[sl, 0, None, None]
            ty = targets[sl, 1, None, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                gk, hk = _kernel(geometry, tx, ty, qx[None], qy[None],
                                 cn[None, :, 0, None], cn[None, :, 1, None])
            gc[sl] = np.sum(gk * wq[None], axis=2)
            hc[sl] = np.sum(hk * wq[None], axis=2)
            h1c[sl] = np.sum(hk * tq[None], axis=2)
        dist = _segment_distance(targets, ca, cb)
        ratio = dist / length[None, :]
        is_self = np.zeros_like(ratio, dtype=bool)
        if ci == 0 and self_of_target is not None:
            rows = np.nonzero(self_of_target >= 0)[0]
            is_self[rows, self_of_target[rows]] = True
        near_i, near_j = np.nonzero((ratio < 2.5) & ~is_self)
        if near_i.size:
            # subpanels no longer than ~ the distance: the near-singular integrand is then
            # smooth on each of them at 8 Gauss points
            nsub = np.clip(np.ceil(2.0 / np.maximum(ratio[near_i, near_j], 1e-6)), 2, 96)
            nsub = nsub.astype(int)
            for ns in np.unique(nsub):
                sel = nsub == ns
                ii, jj = near_i[sel], near_j[sel]
                u, w = _panel_rule(int(ns), _GL8)
                px = ca[jj, 0, None] + (cb[jj, 0] - ca[jj, 0])[:, None] * u[None, :]
                py = ca[jj, 1, None] + (cb[jj, 1] - ca[jj, 1])[:, None] * u[None, :]
                gk, hk = _kernel(geometry, targets[ii, 0, None], targets[ii, 1, None], px, py,
                                 cn[jj, 0, None], cn[jj, 1, None])
                ww = length[jj, None] * w[None, :]
                gc[ii, jj] = np.sum(gk * ww, axis=1)
                hc[ii, jj] = np.sum(hk * ww, axis=1)
                h1c[ii, jj] = np.sum(hk * ww * (u[None, :] - 0.5) * length[jj, None], axis=1)
        rows = np.nonzero(is_self.any(axis=1))[0]
        if rows.size:
            jj = self_of_target[rows]
            gs, hs, h1s = _self_integrals(geometry, targets[rows], ca[jj], cb[jj], cn[jj],
                                          length[jj])
            gc[rows, jj] = gs
            hc[rows, jj] = hs
            h1c[rows, jj] = h1s
        g_all += gc
        h_all += hc
        h1_all += h1c
    return g_all, h_all, h1_all


def _self_integrals(geometry, mid, a, b, n, length):
    """Self-panel integrals, the logarithmic singularity subtracted and done analytically.

    Near its own midpoint ``t = 0`` each kernel is ``A(t) log|t| + smooth``, with
    ``A(0) = -1/(2 pi)`` for ``G`` (planar and ring kernels alike: ``K(m) ~ log(4 rho+/rho-)``
    and ``rho+ = 2r``) and ``A(0) = n_r/(4 pi r)`` for the ring ``H`` (zero for the planar
    ``H``, whose ``(x - x').n'`` vanishes on a straight panel). The quadrature takes
    ``kernel - A(0) log|t|`` on the two half panels (16 Gauss points each, symmetric about
    ``t = 0``, so the odd ``t log|t|`` part of the remainder cancels exactly and only a
    ``t^2 log|t|`` remains) and adds ``A(0) int log|t| dt = A(0) L (log(L/2) - 1)``.
    Returns the self entries of ``G``, ``H`` and the first moment ``H1``.
    """
    g, w = _GL16
    u = np.concatenate([0.25 * (g + 1.0), 0.5 + 0.25 * (g + 1.0)])
    wu = np.concatenate([0.25 * w, 0.25 * w])
    px = a[:, 0, None] + (b[:, 0] - a[:, 0])[:, None] * u[None, :]
    py = a[:, 1, None] + (b[:, 1] - a[:, 1])[:, None] * u[None, :]
    t = np.abs(u - 0.5)[None, :] * length[:, None]
    gk, hk = _kernel(geometry, mid[:, 0, None], mid[:, 1, None], px, py, n[:, 0, None],
                     n[:, 1, None])
    log_t = np.log(t)
    a_g = -1.0 / _TWO_PI
    if geometry == "planar":
        a_h = np.zeros_like(length)
    else:
        a_h = n[:, 0] / (4.0 * math.pi * mid[:, 0])
    wl = length[:, None] * wu[None, :]
    log_int = length * (np.log(0.5 * length) - 1.0)
    gs = np.sum((gk - a_g * log_t) * wl, axis=1) + a_g * log_int
    hs = np.sum((hk - a_h[:, None] * log_t) * wl, axis=1) + a_h * log_int
    # first moment: A(0) t log|t| is odd and integrates to zero, exactly so on this rule
    t_signed = (u - 0.5)[None, :] * length[:, None]
    h1s = np.sum(hk * t_signed * wl, axis=1)
    return gs, hs, h1s


# ---------------------------------------------------------------------------- geometry
def _thickness(geometry, r):
    """Local sheet/film thickness scale (D_jet) at distance ``r`` from the axis.

    Planar: 1/2 (each side carries half the flux at speed 1). Axisymmetric: the flux
    ``pi/4`` spread over ``2 pi r``, i.e. ``1/(8 r)``, capped at the jet radius 1/2.
    """
    r = np.asarray(r, float)
    if geometry == "planar":
        return np.full_like(r, 0.5)
    return np.minimum(0.5, 1.0 / (8.0 * np.maximum(r, 1e-12)))


def _distribute(s, size, scale):
    """Nodes on ``[s[0], s[-1]]`` whose spacing follows ``size(s)/scale`` (sampled)."""
    dens = scale / np.maximum(size, 1e-12)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(s))])
    n = max(2, int(math.ceil(cum[-1])))
    return np.interp(np.linspace(0.0, cum[-1], n + 1), cum, s)


def _polyline(anchor, ds, alpha):
    """Nodes of a polyline from ``anchor`` with panel lengths ``ds`` and angles ``alpha``."""
    steps = np.stack([ds * np.cos(alpha), ds * np.sin(alpha)], axis=1)
    return anchor[None, :] + np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])


def _resample(nodes, s_new):
    """Chord angles and lengths of the polyline ``nodes`` re-sampled at arc lengths."""
    seg = np.diff(nodes, axis=0)
    s_old = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    pts = np.stack([np.interp(s_new, s_old, nodes[:, 0]),
                    np.interp(s_new, s_old, nodes[:, 1])], axis=1)
    d = np.diff(pts, axis=0)
    return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0]), pts


def _planar_psi0(ratio):
    """Exact planar (Kirchhoff) ``Psi0`` (rad) for ``D_tar/D_jet = ratio``."""
    def width(psi):
        return 1 - math.cos(psi) + (2 / math.pi) * math.sin(psi) * math.atanh(math.sin(psi))
    return brentq(lambda p: width(p) - ratio, 1e-6, math.pi / 2 - 1e-7, xtol=1e-14)


class _Mesh:
    """Mutable discretised state: target nodes and the two free streamlines.

    The inner streamline starts at the edge ``E = (X/2, 0)``: panel lengths ``ds2`` and
    angles ``al2`` (rad, from +x). The outer one starts at ``T = (1/2, H)``: ``ds1``, ``al1``
    in flow order. Angles are what the iteration changes; the lengths of the inner one are
    fixed, those of the outer one are rescaled so that its end faces the inner one's end.
    """

    def __init__(self, geometry, ratio, height, sheet_length, resolution):
        self.geometry = geometry
        self.ratio = ratio
        self.height = height
        self.sheet_length = sheet_length
        self.res = resolution
        self.edge = np.array([0.5 * ratio, 0.0])
        self.top = np.array([0.5, height])
        # panel-size parameters at resolution 1 (D_jet); each is divided by ``res``
        self.d_max = 0.08       # largest panel
        self.grow = 0.15        # size growth per unit distance from the edge
        self.c_thick = 0.6      # panel / local sheet thickness
        self.c_curv = 0.12      # panel turning angle (rad)
        self.edge_factor = 1.0  # > 1 on the first passes: a milder edge singularity
        self.n_exit = 4
        self.n_top = 5
        self.d_edge = 0.0002 * min(1.0, float(_thickness(geometry, 0.5 * ratio)) / 0.5)

    # size function along a free streamline (nodes pts, curvature kappa at the nodes)
    def _size(self, pts, kappa=None):
        de = np.hypot(pts[:, 0] - self.edge[0], pts[:, 1] - self.edge[1])
        size = np.minimum(self.d_max, self.d_edge * self.edge_factor + self.grow * de)
        size = np.minimum(size, self.c_thick * _thickness(self.geometry, pts[:, 0]))
        if kappa is not None:
            size = np.minimum(size, self.c_curv / np.maximum(np.abs(kappa), 1e-9))
        return size

    def build_plate(self):
        x = np.linspace(0.0, 0.5 * self.ratio, 4001)
        size = np.minimum(self.d_max,
                          self.d_edge * self.edge_factor + self.grow * (0.5 * self.ratio - x))
        size = np.minimum(size, self.c_thick * _thickness(self.geometry, x))
        self.plate_nodes = _distribute(x, size, self.res)

    def initial_guess(self):
        """Crude shape: inner line turning from 0 to the planar Psi0; outer = offset."""
        psi = _planar_psi0(self.ratio)
        al_inf = psi - 0.5 * math.pi
        h_edge = float(_thickness(self.geometry, self.edge[0]))
        s = np.linspace(0.0, self.sheet_length, 2001)
        al = al_inf * (1.0 - np.exp(-s / (0.3 * h_edge)))
        inner = _polyline(self.edge, np.diff(s), 0.5 * (al[1:] + al[:-1]))
        # the dividing streamline (plate, then inner) offset by the local thickness
        xp = np.linspace(0.0, self.edge[0], 400, endpoint=False)
        base = np.concatenate([np.stack([xp, np.zeros_like(xp)], axis=1), inner])
        seg = np.diff(base, axis=0)
        tang = seg / np.hypot(seg[:, 0], seg[:, 1])[:, None]
        tang = np.concatenate([tang, tang[-1:]])
        left = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
        offset = base + _thickness(self.geometry, base[:, 0])[:, None] * left
        k = int(np.nonzero(offset[:, 0] >= 0.6)[0][0])
        join, d_join = offset[k], tang[k]
        v = np.array([0.5, join[1] + (join[0] - 0.5) + 0.2])
        lam = 0.4 * np.hypot(*(join - v))
        c = np.linspace(0.0, 1.0, 200)[:, None]
        p0, p1, p2, p3 = v, v + lam * np.array([0.0, -1.0]), join - lam * d_join, join
        bez = ((1 - c) ** 3 * p0 + 3 * (1 - c) ** 2 * c * p1 + 3 * (1 - c) * c ** 2 * p2
               + c ** 3 * p3)
        vert = np.stack([np.full(50, 0.5), np.linspace(self.height, v[1], 50)], axis=1)
        outer = np.concatenate([vert[:-1], bez[:-1], offset[k:]])
        self.remesh(inner, outer)

    def remesh(self, inner, outer):
        """New panels along the polylines ``inner`` and ``outer`` (node arrays)."""
        for name, nodes in (("2", inner), ("1", outer)):
            seg = np.diff(nodes, axis=0)
            ds = np.hypot(seg[:, 0], seg[:, 1])
            s = np.concatenate([[0.0], np.cumsum(ds)])
            al = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
            smid = 0.5 * (s[1:] + s[:-1])
            kap = np.gradient(al, smid) if al.size > 2 else np.zeros_like(al)
            # curvature at nodes, taking the larger neighbour (robust to noise)
            kn = np.abs(np.concatenate([[kap[0]], np.maximum(np.abs(kap[1:]),
                                                             np.abs(kap[:-1])), [kap[-1]]]))
            sf = np.linspace(0.0, s[-1], 4001)
            pts = np.stack([np.interp(sf, s, nodes[:, 0]), np.interp(sf, s, nodes[:, 1])], 1)
            size = self._size(pts, np.interp(sf, s, kn))
            s_new = _distribute(sf, size, self.res)
            dsn, aln, _ = _resample(nodes, s_new)
            if name == "2":
                self.ds2, self.al2 = dsn, aln
                if not hasattr(self, "beta"):
                    self.beta = float(aln[-1])
            else:
                self.ds1, self.al1, self.ds1_ref = dsn, aln, dsn.copy()
        self.close()

    def inner_nodes(self):
        return _polyline(self.edge, self.ds2, self.al2)

    def outer_nodes(self):
        return _polyline(self.top, self.ds1, self.al1)

    def constrain(self):
        """Smooth separation at the edge: the first inner panel follows the regular law.

        Near the edge the free streamline leaves tangentially with
        ``alpha ~ c1 s^(1/2) + c2 s`` (Kirchhoff); the first panel's angle is that
        expansion fitted to panels 1 and 2. Without it the discrete problem keeps the
        singular separation mode ``alpha ~ s^(-1/2)`` (infinite edge speed on the target)
        as a near-null direction, coupled to a rotation of the whole sheet.
        """
        s = np.cumsum(self.ds2) - 0.5 * self.ds2
        basis = np.array([[math.sqrt(s[1]), s[1]], [math.sqrt(s[2]), s[2]]])
        c = np.linalg.solve(basis, self.al2[1:3])
        self.al2[0] = c[0] * math.sqrt(s[0]) + c[1] * s[0]

    def close(self):
        """Stretch the outer streamline uniformly so that it ends on the downstream cut.

        The cut is the line through the inner end normal to the sheet's direction
        ``beta`` (an unknown of its own); the uniform outflow crosses it normally and both
        streamlines must end on it. The outer panel lengths are
        ``lam * ds1_ref`` with one factor ``lam`` (linear condition), so the closed shape is
        a smooth function of the panel angles, which the accelerated iteration needs
        (re-interpolating the angles onto a moved grid would not be).
        """
        p2 = self.inner_nodes()[-1]
        d2 = np.array([math.cos(self.beta), math.sin(self.beta)])
        steps = self.ds1_ref[:, None] * np.stack([np.cos(self.al1), np.sin(self.al1)], 1)
        den = float(np.sum(steps, axis=0) @ d2)
        if den <= 0:
            raise RuntimeError("free-surface iteration failed: the outer streamline does "
                               "not reach the downstream cut")
        self.ds1 = self.ds1_ref * (float((p2 - self.top) @ d2) / den)

    def panels(self):
        """Panel end points and kinds along the closed counter-clockwise contour."""
        xp = self.plate_nodes
        plate = np.stack([xp, np.zeros_like(xp)], axis=1)
        inner = self.inner_nodes()
        outer = self.outer_nodes()
        t = np.linspace(0.0, 1.0, self.n_exit * self.res + 1)[:, None]
        cut = inner[-1] + t * (outer[-1] - inner[-1])
        rt = np.linspace(0.5, 0.0, self.n_top * self.res + 1)
        topc = np.stack([rt, np.full_like(rt, self.height)], axis=1)
        parts = [(plate, _PLATE), (inner, _INNER), (cut, _EXIT), (outer[::-1], _OUTER),
                 (topc, _TOP)]
        a = np.concatenate([p[:-1] for p, _ in parts])
        b = np.concatenate([p[1:] for p, _ in parts])
        kind = np.concatenate([np.full(len(p) - 1, k) for p, k in parts])
        return a, b, kind


# ---------------------------------------------------------------------------- solver
def _slope_operator(lengths, lo, hi):
    """Derivative along a chain of panels from their midpoint values.

    Parameters
    ----------
    lengths : ndarray (n,)
        Panel lengths, in contour order.
    lo, hi : tuple
        End conditions: ``("mirror",)`` (even about the end point, i.e. the axis) or
        ``("value", v)`` (known value ``v`` at the end point).

    Returns
    -------
    cmat : ndarray (n, n)
        ``slope = cmat @ values + known``: 3-point Lagrange derivative at each midpoint.
    known : ndarray (n,)
    """
    n = lengths.size
    s = np.cumsum(lengths) - 0.5 * lengths
    # extended abscissae: ghost point before and after
    s_lo = -s[0] if lo[0] == "mirror" else 0.0
    s_end = float(np.sum(lengths))
    s_hi = 2 * s_end - s[-1] if hi[0] == "mirror" else s_end
    se = np.concatenate([[s_lo], s, [s_hi]])
    x0, x1, x2 = se[:-2], se[1:-1], se[2:]
    c0 = (x1 - x2) / ((x0 - x1) * (x0 - x2))
    c1 = (2 * x1 - x0 - x2) / ((x1 - x0) * (x1 - x2))
    c2 = (x1 - x0) / ((x2 - x0) * (x2 - x1))
    cmat = np.zeros((n, n))
    known = np.zeros(n)
    rows = np.arange(n)
    cmat[rows, rows] += c1
    cmat[rows[1:], rows[1:] - 1] += c0[1:]
    cmat[rows[:-1], rows[:-1] + 1] += c2[:-1]
    if lo[0] == "mirror":
        cmat[0, 0] += c0[0]
    else:
        known[0] += c0[0] * lo[1]
    if hi[0] == "mirror":
        cmat[n - 1, n - 1] += c2[-1]
    else:
        known[n - 1] += c2[-1] * hi[1]
    return cmat, known


class _Field:
    """One boundary-integral solve on the current mesh."""

    def __init__(self, mesh: _Mesh):
        self.mesh = mesh
        a, b, kind = mesh.panels()
        self.a, self.b, self.kind = a, b, kind
        self.mid = 0.5 * (a + b)
        n = a.shape[0]
        g, h, h1 = _influence(mesh.geometry, self.mid, a, b, np.arange(n))
        # free term from the constant-potential identity (the contour is closed): exact
        # 1/2 on a smooth surface, and any quadrature error of H cancels in it
        c = -np.sum(h, axis=1)
        self.free_term = c
        h = h + np.diag(c)
        dirichlet = np.isin(kind, (_INNER, _OUTER))
        phi = np.zeros(n)
        q = np.zeros(n)
        l2 = float(np.sum(mesh.ds2))
        l1 = float(np.sum(mesh.ds1))
        s2 = np.cumsum(mesh.ds2) - 0.5 * mesh.ds2
        s1 = np.cumsum(mesh.ds1) - 0.5 * mesh.ds1
        phi[kind == _INNER] = s2 - l2
        phi[kind == _OUTER] = (s1 - l1)[::-1]
        # the free-surface data are linear along each panel (phi = arc length): their slope
        # along the contour enters through the first moment H1. With constant data only,
        # a panel next to a corner would see an O(L phi') error against an O(L) single
        # layer, i.e. an O(1) error in u_n there (the cut's corners)
        slope = np.zeros(n)
        slope[kind == _INNER] = 1.0
        slope[kind == _OUTER] = -1.0              # traversed against the flow
        q[kind == _TOP] = -1.0                    # uniform inflow u = (0, -1)
        # uniform outflow at speed 1 normal to the cut. (phi = 0 there instead leaves the
        # exit pressure free: the sheet's direction is then fixed only through the corner
        # panels, a near-singular mode with an O(h) error)
        q[kind == _EXIT] = 1.0
        mat = np.where(dirichlet[None, :], -g, h)
        rhs = (-(h[:, dirichlet] @ phi[dirichlet]) - h1 @ slope
               + g[:, ~dirichlet] @ q[~dirichlet])
        # the unknown phi on the Neumann parts varies too: its slope, from a 3-point
        # derivative of the panel values (ends: the mirror image at the axis, the known
        # free-surface value at the target's edge and at the jet's corner), enters the
        # same way, which gives the scheme the consistency of linear elements there
        s_len = np.hypot(*(b - a).T)
        for part, lo, hi in ((_PLATE, ("mirror",), ("value", -l2)),
                             (_EXIT, ("value", 0.0), ("value", 0.0)),
                             (_TOP, ("value", -l1), ("mirror",))):
            idx = np.nonzero(kind == part)[0]
            cmat, known = _slope_operator(s_len[idx], lo, hi)
            mat[:, idx] += h1[:, idx] @ cmat
            rhs -= h1[:, idx] @ known
        x = np.linalg.solve(mat, rhs)
        phi[~dirichlet] = x[~dirichlet]
        q[dirichlet] = x[dirichlet]
        for part, lo, hi in ((_PLATE, ("mirror",), ("value", -l2)),
                             (_EXIT, ("value", 0.0), ("value", 0.0)),
                             (_TOP, ("value", -l1), ("mirror",))):
            idx = np.nonzero(kind == part)[0]
            cmat, known = _slope_operator(s_len[idx], lo, hi)
            slope[idx] = cmat @ phi[idx] + known
        self.phi, self.q, self.slope = phi, q, slope
        self.q_inner = q[kind == _INNER]
        self.q_outer = q[kind == _OUTER][::-1]     # flow order, top to cut

    def potential(self, pts):
        """Potential at interior points ``pts`` (M, 2) from the representation formula."""
        g, h, h1 = _influence(self.mesh.geometry, pts, self.a, self.b)
        return g @ self.q - h @ self.phi - h1 @ self.slope


def _residual(fld):
    """max |u_n| (U0) over all free-surface panels."""
    return float(max(np.max(np.abs(fld.q_inner)), np.max(np.abs(fld.q_outer))))


def _state(mesh):
    return np.concatenate([mesh.al1, mesh.al2, [mesh.beta]])


def _set_state(mesh, x):
    n1 = mesh.al1.size
    mesh.al1 = x[:n1].copy()
    mesh.al2 = x[n1:-1].copy()
    mesh.beta = float(x[-1])
    mesh.close()


def _edge_gain(mesh, fld, step=1e-6):
    """d u_n(first inner panel) / d(angle of the sheet's end), by a finite difference."""
    mesh.beta += step
    mesh.close()
    q0 = _Field(mesh).q_inner[0]
    mesh.beta -= step
    mesh.close()
    return (q0 - fld.q_inner[0]) / step


def _pretrace(mesh, max_iter, tol, relax, verbose, label):
    """Plain streamline tracing from a rough shape, all panels, cut normal to the inner end.

    Robust far from the solution (the first-panel edge condition is not: it reacts like
    ``s^(-1/2)`` to a wrong shape), but it does not converge: one mode, the sheet's
    direction coupled to the singular separation mode, has a multiplier ~1.01 (more in
    axisymmetric mode). So it only brings the shape to ``max |u_n| < tol``, or as far as
    the residual keeps decreasing, before :func:`_iterate` takes over.
    Returns the number of iterations.
    """
    last = math.inf
    saved = None
    for it in range(max_iter):
        fld = _Field(mesh)
        res = _residual(fld)
        if verbose:
            print(f"[{label}] trace {it:3d}  max|u_n| = {res:.3e}")
        if res > last:
            # the unstable mode has taken over: back to the best shape
            mesh.al1, mesh.al2, mesh.beta = saved
            mesh.close()
            return it
        if res <= tol:
            return it
        last = res
        saved = (mesh.al1.copy(), mesh.al2.copy(), mesh.beta)
        d1 = np.arctan(fld.q_outer)
        d2 = -np.arctan(fld.q_inner)
        scale = relax * min(1.0, 0.1 / max(np.max(np.abs(d1)), np.max(np.abs(d2))))
        mesh.al1 = mesh.al1 + scale * d1
        mesh.al2 = mesh.al2 + scale * d2
        mesh.beta = float(mesh.al2[-1])
        mesh.close()
    return max_iter


def _iterate(mesh, tol, max_iter, relax, verbose, label, memory=8, max_turn=0.1,
             max_pre=40, pre_tol=3e-3):
    """Coupled fixed point on the shape and the sheet direction, Anderson-accelerated.

    Unknowns: the panel angles of both free streamlines; equations: ``u_n = 0`` on their
    panels except the inner streamline's last (blind) one. Each outer panel and inner
    panels ``1 .. n-2`` rotate by ``-atan(u_n)`` onto the computed velocity (the trace of
    the true streamline); the first inner panel follows the regular separation law
    (:meth:`_Mesh.constrain`); and ``u_n = 0`` on the first inner panel, the discrete
    Kutta-like condition of smooth separation that selects the sheet's direction, turns
    the sheet's end (the last inner panel, to which the cut is normal) by
    ``-u_n / gain``, the gain being measured by a finite difference (refreshed whenever
    the residual has dropped tenfold). Measured at X = 1 (finite-difference Jacobian)
    this map contracts every mode by <= 0.3 per step near the solution. Anderson mixing
    over the last ``memory`` steps accelerates it; a step that breaks the geometry or
    raises the residual 30-fold over the best so far is rejected (back to the best
    shape, a plain step damped by halving, a fresh history); rotations are capped at
    ``max_turn`` rad.

    Returns the last field, its residual and the number of iterations.
    """
    it = _pretrace(mesh, max_pre, pre_tol, relax, verbose, label)
    x = _state(mesh)
    hist_f, hist_g = [], []
    best_res, best_x, best_g = math.inf, None, None
    damp = 1.0
    gain, gain_res = None, math.inf
    while True:
        try:
            _set_state(mesh, x)
            fld = _Field(mesh)
            res = _residual(fld)
        except (RuntimeError, np.linalg.LinAlgError):
            res = math.inf            # the step broke the geometry
        if not math.isfinite(res) or res > 30 * best_res:
            # safeguard: back to the best shape, a damped plain step, a fresh history
            if best_x is None or damp < 1e-3:
                raise RuntimeError(f"free-surface iteration diverged at iteration {it}")
            hist_f, hist_g = [], []
            damp *= 0.5
            x = best_x + damp * (best_g - best_x)
            it += 1
            continue
        if verbose:
            print(f"[{label}] it {it:3d}  max|u_n| = {res:.3e}  edge u_n = "
                  f"{fld.q_inner[0]:+.3e}  Psi_end = {math.degrees(mesh.beta) + 90:.5f}")
        if res <= tol or it >= max_iter:
            return fld, res, it
        if gain is None or res < 0.1 * gain_res:
            gain, gain_res = _edge_gain(mesh, fld), res
        # the outward normal is right of the flow on the inner line and left of it on the
        # outer one, hence the opposite signs
        d1 = np.arctan(fld.q_outer)
        d2 = np.concatenate([[0.0], -np.arctan(fld.q_inner[1:])])
        db = -fld.q_inner[0] / gain
        scale = relax * min(1.0, max_turn / max(np.max(np.abs(d1)), np.max(np.abs(d2)),
                                                abs(db)))
        mesh.al1 = mesh.al1 + scale * d1
        mesh.al2 = mesh.al2 + scale * d2
        mesh.beta = mesh.beta + scale * db
        mesh.constrain()
        mesh.close()
        g = _state(mesh)
        f = g - x
        if res < best_res:
            best_res, best_x, best_g = res, x.copy(), g.copy()
            damp = min(1.0, 2.0 * damp)
        hist_f.append(f)
        hist_g.append(g)
        if len(hist_f) > memory + 1:
            hist_f.pop(0)
            hist_g.pop(0)
        if len(hist_f) >= 2:
            df = np.diff(np.array(hist_f), axis=0).T
            dg = np.diff(np.array(hist_g), axis=0).T
            gamma = np.linalg.lstsq(df, f, rcond=None)[0]
            x = g - dg @ gamma
        else:
            x = g
        it += 1


def _check_inputs(target_ratio, geometry, resolution, options):
    if geometry not in GEOMETRIES:
        raise ConfigError(f"geometry = {geometry!r}: must be one of {GEOMETRIES}")
    ratio = check_ratio(target_ratio, RATIO_MIN, RATIO_MAX)
    if (isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer))
            or not 1 <= resolution <= RESOLUTION_MAX):
        raise ConfigError(f"resolution = {resolution!r}: must be an integer in "
                         f"[1, {RESOLUTION_MAX}]")
    unknown = sorted(set(options) - set(_DEFAULTS))
    if unknown:
        raise ConfigError(f"options {unknown}: unknown; allowed are {sorted(_DEFAULTS)}")
    opts = dict(_DEFAULTS, **options)
    for key in ("jet_height", "sheet_length", "tol", "relax"):
        v = opts[key]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(v)) or float(v) <= 0:
            raise ConfigError(f"{key} = {v!r}: must be a finite positive number")
    if opts["jet_height"] < 1.0 or opts["sheet_length"] < 0.5:
        raise ConfigError(f"jet_height = {opts['jet_height']!r}, sheet_length = "
                         f"{opts['sheet_length']!r}: must be >= 1 and >= 0.5 D_jet")
    if not isinstance(opts["max_iter"], (int, np.integer)) or opts["max_iter"] < 1:
        raise ConfigError(f"max_iter = {opts['max_iter']!r}: must be a positive integer")
    return ratio, int(resolution), opts


def solve(target_ratio: float, geometry: str = "axisymmetric", resolution: int = 1,
          **options) -> Solution:
    """Free-streamline flow of a jet (speed 1, width/diameter 1) on a flat target.

    Parameters
    ----------
    target_ratio : float
        ``X = D_tar/D_jet``, in ``[0.3, 5]``.
    geometry : {"axisymmetric", "planar"}
        Round jet on a coaxial disk (ring-source kernels) or 2-D jet on a plate.
    resolution : int
        Multiplies the number of boundary panels (1 = default, ~200 panels), in ``[1, 8]``.
    **options
        ``jet_height`` (D_jet, default 3): height of the upstream cut.
        ``sheet_length`` (D_jet, default 2.5): arc length of the inner streamline from the
        target's edge to the downstream cut.
        ``tol`` (U0, default 1e-8): max normal velocity on the free surfaces to stop.
        ``max_iter`` (default 400) per mesh pass; ``relax`` (default 1): step factor;
        ``verbose`` (default False): print the iteration history.

    Returns
    -------
    Solution

    Raises
    ------
    ConfigError
        If ``target_ratio`` is not a finite number in range, ``geometry`` is unknown,
        ``resolution`` is not an integer in range, or an option is unknown or invalid.
    """
    ratio, res, opts = _check_inputs(target_ratio, geometry, resolution, options)
    t0 = time.perf_counter()
    height = float(opts["jet_height"])
    length = float(opts["sheet_length"])
    tol = float(opts["tol"])
    kw = dict(max_iter=int(opts["max_iter"]), relax=float(opts["relax"]),
              verbose=bool(opts["verbose"]))
    # grid continuation: the first passes use a coarse edge, where the free streamline's
    # s^(1/2) separation is only loosely resolved and the iteration from the rough start
    # is tame; each pass re-meshes the previous shape, so the final mesh (curvature-,
    # thickness- and edge-graded) is laid on an already converged shape
    try:
        if geometry == "axisymmetric" and ratio < 0.75:
            raise RuntimeError("start by continuation")   # measured: direct start fails
        mesh, total = _first_pass(geometry, ratio, height, length, kw)
    except RuntimeError:
        # a rough start too far off (small axisymmetric ratios): continuation in the
        # ratio from X = 1, each step starting from the previous converged shape
        mesh, total = None, 0
        for x_step in _continuation_path(ratio):
            mesh, n_it = _first_pass(geometry, x_step, height, length, kw, start=mesh)
            total += n_it
    schedule = [(1, 25.0, 1e-3), (1, 5.0, 1e-4), (res, 1.0, tol)]
    fld = None
    res_final = math.inf
    for level, (r, factor, t) in enumerate(schedule):
        if level == 0:
            continue                      # done by _first_pass
        inner, outer = mesh.inner_nodes(), mesh.outer_nodes()
        mesh.res = r
        mesh.edge_factor = factor
        mesh.build_plate()
        mesh.remesh(inner, outer)
        fld, res_final, n_it = _iterate(mesh, t, label=f"pass {level} res {r}", **kw)
        total += n_it
    return _postprocess(mesh, fld, total, res_final, tol, time.perf_counter() - t0)


def _lagrange_derivative(xs, fs, x0):
    """Derivative at ``x0`` of the Lagrange polynomial through ``(xs, fs)``."""
    total = 0.0
    n = xs.size
    for j in range(n):
        others = [m for m in range(n) if m != j]
        denom = np.prod([xs[j] - xs[m] for m in others])
        num = 0.0
        for k in others:
            num += np.prod([x0 - xs[m] for m in others if m != k])
        total += fs[j] * num / denom
    return total


def _continuation_path(ratio, step=0.1):
    """Ratios from 1 to ``ratio`` (inclusive) in steps of at most ``step``."""
    n = max(1, int(math.ceil(abs(ratio - 1.0) / step)))
    return list(np.linspace(1.0, ratio, n + 1))


def _first_pass(geometry, ratio, height, length, kw, start=None):
    """Coarse-edge pass to ``max |u_n| <= 1e-3`` from the rough guess or from ``start``.

    ``start`` is a converged mesh at a nearby ratio: its inner streamline is re-anchored
    at the new edge, its outer one shifted by the edge's displacement below the jet
    (blended to zero up the jet), its sheet direction kept.
    """
    mesh = _Mesh(geometry, ratio, height, length, 1)
    mesh.edge_factor = 25.0
    mesh.build_plate()
    if start is None:
        mesh.initial_guess()
    else:
        inner = _polyline(mesh.edge, start.ds2, start.al2)
        outer = start.outer_nodes()
        shift = mesh.edge[0] - start.edge[0]
        w = np.clip((0.8 - outer[:, 1]) / 0.8, 0.0, 1.0)
        outer = outer + np.stack([shift * w, np.zeros_like(w)], axis=1)
        mesh.beta = start.beta
        mesh.remesh(inner, outer)
    kw = dict(kw, max_iter=min(kw["max_iter"], 150))
    fld, res, n_it = _iterate(mesh, 1e-3, label=f"pass 0 X {ratio:.3g}", **kw)
    if res > 1e-3:
        raise RuntimeError(f"first pass did not converge at target_ratio = {ratio:g}")
    return mesh, n_it


def _postprocess(mesh, fld, iterations, residual, tol, elapsed):
    geometry = mesh.geometry
    kind = fld.kind
    # plate: tangential velocity dphi/dx, differentiated in sigma = sqrt(X/2 - x). Near the
    # edge phi = phi_e - d + c d^(3/2) + ... (d = X/2 - x, u -> 1 with a square root), which
    # is a polynomial in sigma, and a function smooth in x is smooth in sigma too. Points:
    # the mirror image of the first midpoint (phi is even), the midpoints, and the edge,
    # where phi equals the inner streamline's start value. 5-point Lagrange derivative.
    xm = fld.mid[kind == _PLATE, 0]
    ph = fld.phi[kind == _PLATE]
    half = mesh.edge[0]
    xe = np.concatenate([[-xm[1], -xm[0]], xm, [half]])
    fe = np.concatenate([[ph[1], ph[0]], ph, [-float(np.sum(mesh.ds2))]])
    sig = np.sqrt(half - xe)
    u = np.empty_like(xm)
    for i in range(xm.size):
        k = i + 2                       # index in the extended arrays
        lo = max(0, min(k - 2, sig.size - 5))
        sl = slice(lo, lo + 5)
        dfds = _lagrange_derivative(sig[sl], fe[sl], sig[k])
        u[i] = -dfds / (2.0 * sig[k])   # d/dx = -(1/(2 sigma)) d/dsigma
    p = 0.5 * (1.0 - u * u)
    lp = np.hypot(*(fld.b - fld.a)[kind == _PLATE].T)
    if geometry == "planar":
        force = 2.0 * float(np.sum(p * lp))               # both halves, over rho U0^2 D_jet
    else:
        force = float(np.sum(p * 2 * math.pi * xm * lp)) / (math.pi / 4)
    inner = mesh.inner_nodes()
    outer = mesh.outer_nodes()
    # the outflow's direction, normal to the cut; the faces' mid-line agrees with it
    psi0 = math.degrees(mesh.beta + 0.5 * math.pi)
    thick = float(np.hypot(*(outer[-1] - inner[-1])))
    if geometry == "planar":
        flux = thick
    else:
        flux = 2 * math.pi * 0.5 * (outer[-1, 0] + inner[-1, 0]) * thick
    # centre line: speed = |dphi/dy| from the representation formula (central differences)
    yc = np.linspace(0.02, 0.9 * mesh.height, 60)
    dy = 1e-4
    pts = np.concatenate([np.stack([np.zeros_like(yc), yc + dy], 1),
                          np.stack([np.zeros_like(yc), yc - dy], 1)])
    pot = fld.potential(pts)
    speed = np.abs(pot[:yc.size] - pot[yc.size:]) / (2 * dy)
    return Solution(
        geometry=geometry, target_ratio=mesh.ratio, resolution=mesh.res, psi0_deg=psi0,
        plate_force=force, momentum_force=1.0 - math.cos(math.radians(psi0)),
        plate_x=xm, plate_pressure=p,
        free_surface_x=outer[:, 0], free_surface_y=outer[:, 1],
        inner_surface_x=inner[:, 0], inner_surface_y=inner[:, 1],
        centerline_y=np.concatenate([[0.0], yc]),
        centerline_speed=np.concatenate([[0.0], speed]),
        sheet_thickness=thick, sheet_flux=float(flux), iterations=int(iterations),
        residual=float(residual), converged=bool(residual <= tol),
        n_panels=int(fld.a.shape[0]), jet_height=mesh.height,
        sheet_length=mesh.sheet_length, runtime_s=elapsed,
        interior=Interior(geometry, fld.a, fld.b, fld.phi, fld.q, fld.slope, mesh.height))
