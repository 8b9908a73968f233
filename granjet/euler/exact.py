"""The exact 2D perfect-fluid (Euler) solution of a jet hitting a flat plate normally.

A jet of width ``D_jet`` and speed ``U0`` comes from ``y = +inf`` moving in ``-y`` and hits
a plate of width ``D_tar`` lying on ``y = 0``, centred at ``x = 0``. The flow is steady,
inviscid, irrotational and gravity-free; the free streamlines (speed ``U0``) detach from
the plate edges and the fluid leaves in two sheets of width ``D_jet/2`` at the angle
``Psi0`` from the downward jet axis (90 deg would be a sheet parallel to the plate).

Units: ``D_jet = U0 = rho = 1``, so lengths are in ``D_jet``, speeds in ``U0``, pressures
in ``rho U0^2`` and forces per unit depth in ``rho U0^2 D_jet``.

Derivation (Kirchhoff / hodograph method), right half of the flow ``x >= 0``
-----------------------------------------------------------------------------
``w = phi + i psi`` is the complex potential and ``zeta = dw/dz = u_x - i u_y`` the
complex conjugate velocity. On the right half:

* ``zeta`` fills the quarter disk ``|zeta| <= 1, 0 <= arg zeta <= pi/2``: centre line =
  imaginary axis (``zeta = i|u_y|``), plate = real segment ``[0, 1]``, both free
  streamlines = unit arc, far upstream ``zeta = i``, stagnation point ``zeta = 0``, plate
  edge ``zeta = 1``, outgoing sheet ``zeta = a = exp(i alpha)`` with
  ``alpha = pi/2 - Psi0`` (the velocity there is ``(sin Psi0, -cos Psi0)``).
* ``w`` fills the strip ``0 <= psi <= 1/2``: ``psi = 0`` on centre line + plate + inner
  free streamline (the one leaving the plate edge), ``psi = 1/2`` on the outer free
  streamline. ``phi -> -inf`` far upstream, ``+inf`` far down the sheet, ``w = 0`` at
  the stagnation point, and ``phi`` is the arc length along either free streamline.
* Both map to the upper half ``t``-plane: ``t = -(zeta^2 + zeta^-2)/2`` (upstream
  ``t = 1``, edge ``t = -1``, sheet ``t = t_A = cos 2 Psi0``, stagnation ``t = inf``) and
  ``w = (1/(2 pi)) log((t - 1)/(t - t_A))`` (a source of flux 1/2 at ``t = 1``, a sink at
  ``t_A``).

Then ``dz/dzeta = (dw/dt)(dt/dzeta)/zeta`` is rational, and by partial fractions

    dz/dzeta = (2/pi)/(zeta^2 + 1) - (1/pi)/(zeta^2 - a^2) - (1/pi)/(zeta^2 - conj(a)^2),

    z(zeta) = (1/(i pi)) log((i - zeta)/(i + zeta)) - (1/(2 pi a)) log((a - zeta)/(a + zeta))
              - (1/(2 pi conj(a))) log((conj(a) - zeta)/(conj(a) + zeta)),

with principal logarithms (each ratio has a positive real part inside the unit disk),
so ``z(0) = 0``. ``z(1) = D_tar/2`` fixes ``Psi0``:

    D_tar/D_jet = 1 - cos Psi0 + (2/pi) sin Psi0 artanh(sin Psi0),

which is the closed form quoted in DESIGN.md (derived here independently; it agrees).
Near the stagnation point ``dz/dzeta -> K = (4/pi) sin^2 Psi0``: the map is regular
there (no logarithm), and ``w ~ K zeta^2/2``.

Numerics
--------
Every quantity is computed from ``w`` through ``t - 1``, ``t + 1``, ``t - t_A``, ``1 + xi``,
``xi - 1``, ``xi - a^2`` (``xi = zeta^2``), each written so that none is formed by
cancellation. This keeps ``z(w)``, ``zeta(w)`` and ``p = (1 - |xi|)/2`` accurate to a few
ulp from far upstream (``zeta -> i``) to far down the sheet (``zeta -> a``), for
``|phi| <= 100``, also for wide plates where ``a^2 = 1 + 2i alpha`` with ``alpha ~ 1e-13``
and ``zeta`` itself equals 1 to double precision along most of the plate.

A physical point is mapped back by Newton's method in ``sigma = sqrt(w)``, in which ``z``
is regular and univalent at the stagnation point (``z ~ sqrt(2K) sigma``) as well as in the
far field (``z ~ -i sigma^2`` upstream). The start comes from bilinear interpolation of a
table of ``sigma`` on a 1/32-spaced grid of ``0 <= x <= 4, -3 <= y <= 5`` (built once per
instance, ~0.4 s), or outside that box from the nearest node of ``z`` on a mesh of the
strip. Iterates are clamped to the strip; a point whose iteration ends with a residual
(pinned to the strip's edge) is outside the fluid, and so is a point whose table cell has
no node in the fluid. Near the plate edge ``zeta - 1 ~ sqrt(w - phi_edge)``, so ``zeta``
there is only as accurate as ``sqrt`` of the position's rounding.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from granjet.errors import ConfigError

RATIO_MIN = 0.05
RATIO_MAX = 20.0
PHI_MAX = 100.0          # |phi| bound: exp(2 pi phi) stays finite in double precision
_NEWTON_TOL = 1e-13      # |z - z0| at convergence (in D_jet), a few ulp of |z| ~ 10
_INSIDE_TOL = 1e-9       # residual above which a point is declared outside the fluid
_MAX_ITER = 60


def width_ratio(alpha):
    """D_tar/D_jet as a function of ``alpha = pi/2 - Psi0`` (closed form).

    Parameters
    ----------
    alpha : float
        Complement of the ejecta angle, radians, in ``(0, pi/2]``.

    Returns
    -------
    float
        ``1 - sin(alpha) - (2/pi) cos(alpha) log(tan(alpha/2))``, i.e.
        ``1 - cos Psi0 + (2/pi) sin Psi0 artanh(sin Psi0)``. Written in ``alpha`` because
        for wide plates ``alpha`` is tiny (``~2e-13`` at ratio 20) and ``artanh(sin Psi0)``
        would lose all its digits.
    """
    return 1.0 - math.sin(alpha) - (2.0 / math.pi) * math.cos(alpha) * math.log(math.tan(alpha / 2))


def check_ratio(value, lo: float = RATIO_MIN, hi: float = RATIO_MAX) -> float:
    """``target_ratio`` as a float, or a ConfigError naming it and the range [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"target_ratio = {value!r}: must be a number in [{lo:g}, {hi:g}]")
    value = float(value)
    if not math.isfinite(value) or not lo <= value <= hi:
        raise ConfigError(f"target_ratio = {value:g}: must be a number in [{lo:g}, {hi:g}]")
    return value


class FreeSurface(NamedTuple):
    """The two free streamlines of the right half jet, as arrays of shape (n,), in D_jet.

    ``outer_x, outer_y``: the outer free streamline (``psi = 1/2``), from far upstream
    (``x -> 1/2``) past the plate edge into the outer side of the right sheet.
    ``inner_x, inner_y``: the inner free streamline (``psi = 0``), from the plate edge
    ``(D_tar/2, 0)`` into the inner side of the right sheet.
    ``outer_phi, inner_phi``: the potential at each point; on a free streamline it is the
    arc length (speed 1), and points with equal ``phi`` face each other across the sheet.
    """

    outer_x: np.ndarray
    outer_y: np.ndarray
    inner_x: np.ndarray
    inner_y: np.ndarray
    outer_phi: np.ndarray
    inner_phi: np.ndarray


class JetImpact:
    """Free-streamline flow of a 2D jet hitting a flat plate normally.

    Parameters
    ----------
    target_ratio : float
        ``D_tar/D_jet``, in ``[0.05, 20]``.

    Raises
    ------
    ConfigError
        If ``target_ratio`` is not a finite number in ``[0.05, 20]``.

    Attributes
    ----------
    target_ratio : float
        ``D_tar/D_jet``.
    ejecta_angle : float
        ``Psi0``, radians from the downward jet axis.
    alpha : float
        ``pi/2 - Psi0``, radians, kept separately because it is tiny for wide plates.

    Notes
    -----
    Units ``D_jet = U0 = rho = 1``; plate on ``y = 0`` for ``|x| <= target_ratio/2``; the
    jet comes from ``+y``. Field methods take ``x, y`` arrays of any broadcastable shape,
    return arrays of the broadcast shape, and give NaN outside the fluid (and beyond
    ``|phi| = 100``, i.e. ~100 D_jet upstream or down the sheets).
    """

    def __init__(self, target_ratio):
        self.target_ratio = check_ratio(target_ratio)
        self.alpha = brentq(lambda al: width_ratio(al) - self.target_ratio,
                            1e-300, math.pi / 2, xtol=1e-300, rtol=4 * np.finfo(float).eps,
                            maxiter=500)
        self.ejecta_angle = math.pi / 2 - self.alpha
        self._a = complex(math.cos(self.alpha), math.sin(self.alpha))
        self._ac = self._a.conjugate()
        self._e = self._a * self._a                      # a^2, the sheet in xi = zeta^2
        self._ec = self._e.conjugate()
        # 1 - a^2 = -2i sin(alpha) a, exact even when alpha ~ 1e-13
        self._one_m_e = -2j * math.sin(self.alpha) * self._a
        self._one_m_ec = self._one_m_e.conjugate()
        self._tA = -math.cos(2 * self.alpha)              # cos(2 Psi0)
        self._one_m_tA = 2.0 * math.cos(self.alpha) ** 2  # 1 - t_A without cancellation
        self._K = (4 / math.pi) * math.cos(self.alpha) ** 2  # dz/dzeta at the stagnation point
        # the plate edge: t = -1, so exp(2 pi w) = 2/(1 + t_A) = 1/sin^2(alpha)
        self._phi_edge = -math.log(math.sin(self.alpha)) / math.pi
        self._tree = None

    def __repr__(self):
        return (f"JetImpact(target_ratio={self.target_ratio:g}) "
                f"# Psi0 = {math.degrees(self.ejecta_angle):.6f} deg")

    # ------------------------------------------------------------------ the map
    def zeta_z_of_w(self, w):
        """Conjugate velocity and position at complex potential ``w`` (right half).

        Parameters
        ----------
        w : complex array_like
            Points of the strip ``0 <= Im w <= 1/2``, any shape, ``|Re w| <= 100``.

        Returns
        -------
        zeta : complex ndarray
            ``u_x - i u_y`` in U0, same shape.
        z : complex ndarray
            ``x + i y`` in D_jet, same shape.
        """
        zeta, z, _ = self._map(w)
        return zeta, z

    def _map(self, w):
        """``(zeta, z, p)`` at ``w``; ``p = (1 - |zeta|^2)/2`` kept accurate near |zeta| = 1."""
        w = np.asarray(w, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ep = np.expm1(2 * np.pi * w)                  # exp(2 pi w) - 1
            em = -ep / np.exp(2 * np.pi * w)              # exp(-2 pi w) - 1, no cancellation
            tm1 = self._one_m_tA / em                     # t - 1
            tmA = -self._one_m_tA / ep                    # t - t_A
            # t + 1 vanishes at the plate edge, w = phi_edge: factor that zero out
            tp1 = 2 * np.expm1(2 * np.pi * (w - self._phi_edge)) / ep
            t = self._tA + tmA
            # sqrt(t - 1) sqrt(t + 1) is the branch analytic in the upper half t-plane
            # (~ t at infinity); force Im >= 0 so rounding never puts t below the cut.
            rm = np.sqrt(tm1.real + 1j * (np.abs(tm1.imag) + 0.0))
            rp = np.sqrt(tp1.real + 1j * (np.abs(tp1.imag) + 0.0))
            tP = t + rm * rp
            xi = -1.0 / tP                                 # the root with |xi| <= 1
            one_p_xi = rm * (rm + rp) / tP                 # 1 + xi, small far upstream
            xi_m1 = -rp * (rp + rm) / tP                   # xi - 1, small near the edge
            # xi - a^2 and xi - conj(a)^2 from xi - 1 (wide plates: a^2 ~ 1 + 2i alpha);
            # (xi - a^2)(xi - conj(a)^2) = -2 (t - t_A) xi gives the small one near the sheet
            d1 = xi_m1 + self._one_m_e
            d2 = xi_m1 + self._one_m_ec
            near1 = np.abs(d1) < np.abs(d2)
            d1 = np.where(near1, -2 * tmA * xi / d2, d1)
            d2 = np.where(near1, d2, -2 * tmA * xi / d1)
            zeta = np.sqrt(xi)
            zeta = np.abs(zeta.real) + 1j * np.abs(zeta.imag)  # first quadrant
            z = ((1 / (1j * np.pi)) * np.log(-one_p_xi / ((1j + zeta) * (1j + zeta)))
                 - (1 / (2 * np.pi * self._a)) * np.log(-d1 / ((self._a + zeta) ** 2))
                 - (1 / (2 * np.pi * self._ac)) * np.log(-d2 / ((self._ac + zeta) ** 2)))
            # 1 - |xi| = -(2 Re(xi - 1) + |xi - 1|^2) / (1 + |xi|), no cancellation
            p = -0.5 * (2 * xi_m1.real + np.abs(xi_m1) ** 2) / (1 + np.abs(xi))
            stag = ~np.isfinite(tP) | (w == 0)
        if np.any(stag):
            zeta = np.where(stag, 0j, zeta)
            z = np.where(stag, 0j, z)
            p = np.where(stag, 0.5, p)
        return zeta, z, p

    def z_of_zeta(self, zeta):
        """Position as a function of the conjugate velocity (right half), closed form.

        Parameters
        ----------
        zeta : complex array_like
            Points of the quarter disk, any shape.

        Returns
        -------
        complex ndarray
            ``z`` in D_jet, same shape. Loses accuracy near ``zeta = i`` and ``zeta = a``
            (far field); use :meth:`zeta_z_of_w` there.
        """
        zeta = np.asarray(zeta, dtype=complex)
        a, ac = self._a, self._ac
        with np.errstate(divide="ignore", invalid="ignore"):
            return ((1 / (1j * np.pi)) * np.log((1j - zeta) / (1j + zeta))
                    - (1 / (2 * np.pi * a)) * np.log((a - zeta) / (a + zeta))
                    - (1 / (2 * np.pi * ac)) * np.log((ac - zeta) / (ac + zeta)))

    def dz_dzeta(self, zeta):
        """``dz/dzeta`` (rational), same shape as ``zeta``, in D_jet/U0."""
        zeta = np.asarray(zeta, dtype=complex)
        z2 = zeta * zeta
        return (2 / np.pi) / (z2 + 1) - (1 / np.pi) / (z2 - self._e) - (1 / np.pi) / (z2 - self._ec)

    def _mesh(self):
        """KD-tree of z on a mesh of the strip, for Newton's starting points."""
        if self._tree is None:
            u = np.linspace(-1, 1, 481)
            # dense near the stagnation point w = 0 and the plate edge, sparse far away
            phi = np.unique(np.concatenate([
                30 * np.sinh(6 * u) / np.sinh(6.0),
                self._phi_edge + np.linspace(-1, 1, 81) ** 3]))
            psi = 0.25 * (1 - np.cos(np.pi * np.linspace(0, 1, 41)))
            W = phi[:, None] + 1j * psi[None, :]
            W = W.ravel()
            W = W[W != 0]
            _, Z = self.zeta_z_of_w(W)
            good = np.isfinite(Z)
            self._tree = cKDTree(np.column_stack([Z[good].real, Z[good].imag]))
            self._tree_sigma = np.sqrt(W[good])
        return self._tree

    def _newton(self, target, sigma):
        """Newton in ``sigma = sqrt(w)`` on ``z(sigma^2) = target`` from ``sigma``.

        Returns ``(zeta, w, ok, p)`` as flat arrays; ``ok`` is False where the iteration
        ends with a residual (outside the fluid); ``p`` is the pressure.
        """
        sigma = np.array(sigma, dtype=complex)
        res = np.full(target.size, np.inf)
        zeta_f = np.full(target.size, np.nan + 0j)
        w_f = np.full(target.size, np.nan + 0j)
        p_f = np.full(target.size, np.nan)
        prev = np.full(target.size, np.nan + 0j)
        active = np.flatnonzero(np.isfinite(sigma))
        sqrt2K = math.sqrt(2 * self._K)
        for _ in range(_MAX_ITER):
            if active.size == 0:
                break
            s = sigma[active]
            w = s * s
            # keep the iterate in the strip (and |phi| <= PHI_MAX): a point outside the
            # fluid then ends pinned to the strip's edge with a non-zero residual
            w = (np.clip(w.real, -PHI_MAX, PHI_MAX)
                 + 1j * (np.clip(w.imag, 0.0, 0.5) + 0.0))
            s = np.sqrt(w)
            moved = ~(np.abs(s - prev[active]) <= 1e-14 * (1 + np.abs(s)))
            prev[active] = s
            zeta, z, pp = self._map(w)
            r = z - target[active]
            res[active] = np.abs(r)
            zeta_f[active] = zeta
            w_f[active] = w
            p_f[active] = pp
            with np.errstate(divide="ignore", invalid="ignore"):
                dzds = np.where(np.abs(zeta) > 1e-150, 2 * s / zeta, sqrt2K)
                step = r / dzds
                # cap the step: a jump far across the strip only lands on its edge
                size = np.abs(step)
                step = np.where(size > 0.5, 0.5 * step / size, step)
            step = np.where(np.isfinite(step), step, 0.0)
            sigma[active] = s - step
            tol = _NEWTON_TOL * (1 + np.abs(target[active]))
            # stop when converged, or when the clamp held the iterate still (pinned on
            # the strip's edge: the point is outside the fluid)
            active = active[(res[active] > tol) & moved]
        ok = res <= _INSIDE_TOL * (1 + np.abs(target))
        zeta_f[~ok] = np.nan
        w_f[~ok] = np.nan
        p_f[~ok] = np.nan
        return zeta_f, w_f, ok, p_f

    def _table(self):
        """sigma on a regular grid of the right half of the domain of interest.

        Bilinear interpolation of it gives Newton a start a few digits from the root,
        and a cell whose four nodes are all outside the fluid is outside (no feature of
        the flow is thinner than a cell: the sheets are 1/2 wide).
        """
        if getattr(self, "_tab", None) is None:
            h = 1 / 32
            xs = np.arange(0, 4 + h / 2, h)
            ys = np.arange(-3, 5 + h / 2, h)
            Z = (xs[None, :] + 1j * ys[:, None]).ravel()
            _, nearest = self._mesh().query(np.column_stack([Z.real, Z.imag]))
            _, w, ok, _ = self._newton(Z, self._tree_sigma[nearest])
            self._tab = (xs[0], ys[0], h, xs.size, ys.size,
                         np.sqrt(w).reshape(ys.size, xs.size))
        return self._tab

    def _invert(self, z0):
        """Solve ``z(w) = z0`` for points of the right half (``Re z0 >= 0``).

        Returns ``(zeta, w, ok, p)`` as flat arrays (see :meth:`_newton`).
        """
        z0 = np.asarray(z0, dtype=complex).ravel()
        x0, y0, h, nx, ny, tab = self._table()
        fx = (z0.real - x0) / h
        fy = (z0.imag - y0) / h
        with np.errstate(invalid="ignore"):
            ix = np.floor(fx)
            iy = np.floor(fy)
            inbox = (ix >= 0) & (ix < nx - 1) & (iy >= 0) & (iy < ny - 1)
        sigma = np.full(z0.size, np.nan + 0j)
        b = np.flatnonzero(inbox)
        i, j = iy[b].astype(int), ix[b].astype(int)
        tx, ty = fx[b] - j, fy[b] - i
        c00, c01, c10, c11 = tab[i, j], tab[i, j + 1], tab[i + 1, j], tab[i + 1, j + 1]
        guess = ((1 - ty) * ((1 - tx) * c00 + tx * c01) + ty * ((1 - tx) * c10 + tx * c11))
        # a cell cut by a free surface: start from a node inside the fluid
        for c in (c11, c10, c01, c00):
            guess = np.where(np.isfinite(guess), guess, c)
        sigma[b] = guess
        far = np.flatnonzero(~inbox & np.isfinite(z0))
        if far.size:
            _, nearest = self._mesh().query(np.column_stack([z0[far].real, z0[far].imag]))
            sigma[far] = self._tree_sigma[nearest]
        return self._newton(z0, sigma)

    # ------------------------------------------------------------------ fields
    def _zeta_full(self, x, y):
        """``(zeta, inside, p)`` anywhere (mirrored for x < 0), NaN outside; broadcast shape."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        shape = x.shape
        zeta, _, ok, p = self._invert(np.abs(x).ravel() + 1j * y.ravel())
        # mirror x -> -x flips u_x, i.e. zeta -> -conj(zeta)
        zeta = np.where(x.ravel() < 0, -zeta.conjugate(), zeta)
        return zeta.reshape(shape), ok.reshape(shape), p.reshape(shape)

    def velocity(self, x, y):
        """Velocity field.

        Parameters
        ----------
        x, y : array_like
            Positions in D_jet, broadcastable.

        Returns
        -------
        ux, uy : ndarray
            Velocity components in U0, broadcast shape, NaN outside the fluid.
        """
        zeta, _, _ = self._zeta_full(x, y)
        return zeta.real, -zeta.imag

    def speed(self, x, y):
        """Speed ``|u|`` in U0 at ``(x, y)`` (D_jet); broadcast shape, NaN outside."""
        zeta, _, _ = self._zeta_full(x, y)
        return np.abs(zeta)

    def pressure(self, x, y):
        """Pressure ``p = (1 - |u|^2)/2`` in rho U0^2 at ``(x, y)``; NaN outside.

        Gauge: ``p = 0`` on the free surfaces; ``p = 1/2`` at the stagnation point.
        """
        return self._zeta_full(x, y)[2]

    def speed_pressure(self, x, y):
        """``(speed, pressure)`` from one inversion of the map (see :meth:`speed`)."""
        zeta, _, p = self._zeta_full(x, y)
        return np.abs(zeta), p

    def inside(self, x, y):
        """True where ``(x, y)`` (D_jet) is in the fluid (closed: free surfaces count)."""
        return self._zeta_full(x, y)[1]

    def potential(self, x, y):
        """Complex potential ``w`` (D_jet U0) of the right half, mirrored for ``x < 0``.

        ``psi = Im w`` runs from 0 on the centre line to 1/2 on the outer free surface in
        each half; NaN outside the fluid.
        """
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        _, w, _, _ = self._invert(np.abs(x).ravel() + 1j * y.ravel())
        return w.reshape(x.shape)

    def centerline(self, y):
        """Speed on the axis ``x = 0`` at heights ``y >= 0`` (D_jet); shape of ``y``, in U0.

        NaN where ``y < 0``.
        """
        y = np.asarray(y, float)
        out = self.speed(np.zeros_like(y), y)
        return np.where(y >= 0, out, np.nan)

    def plate_pressure(self, x):
        """Pressure on the wetted face of the plate, ``y = 0+``, in rho U0^2.

        Parameters
        ----------
        x : array_like
            Positions in D_jet; NaN where ``|x| > target_ratio/2``.
        """
        x = np.asarray(x, float)
        p = self.pressure(x, np.zeros_like(x))
        return np.where(np.abs(x) <= self.target_ratio / 2, p, np.nan)

    def plate_force(self):
        """Integrated plate pressure, in rho U0^2 D_jet (per unit depth).

        Computed on the plate's own parametrisation ``zeta = s in [0, 1]``:
        ``F = 2 int_0^1 (1 - s^2)/2 x'(s) ds`` with ``x'(s) = dz/dzeta`` (real there),
        by Gauss-Legendre quadrature in ``s = 1 - exp(-v)``, which resolves the
        ``~alpha``-wide layer at the plate edge. Momentum balance says it equals
        ``1 - cos Psi0``.
        """
        return _plate_integral(self, lambda s: 1 - s * s)  # 2 halves x p = (1 - s^2)/2

    def plate_half_width_from_map(self):
        """``x(zeta = 1)`` computed by quadrature of ``dz/dzeta`` (a check of the closed form)."""
        return _plate_integral(self, lambda s: np.ones_like(s))

    # ------------------------------------------------------------------ curves
    def free_surfaces(self, upstream=6.0, downstream=6.0, n=801):
        """The right half jet's free streamlines.

        Parameters
        ----------
        upstream : float
            The outer streamline starts at potential ``phi = -upstream``, which is about
            ``upstream`` D_jet above the plate (``phi = 0`` at the stagnation point and
            ``phi ~ -y`` far upstream).
        downstream : float
            Arc length in D_jet past the plate edge: both streamlines end at
            ``phi = phi_edge + downstream``, facing each other across the sheet.
        n : int
            Points per streamline.

        Returns
        -------
        FreeSurface
            Arrays of shape ``(n,)``: the outer streamline over
            ``-upstream <= phi <= phi_edge + downstream`` (uniform in arc length), the
            inner one over ``phi_edge <= phi <= phi_edge + downstream`` from the edge
            ``(target_ratio/2, 0)``. On a free streamline ``phi`` is arc length (speed 1).
        """
        end = self._phi_edge + downstream
        po = np.linspace(-upstream, end, n)
        pi_ = np.linspace(self._phi_edge, end, n)
        _, zo = self.zeta_z_of_w(po + 0.5j)
        _, zi = self.zeta_z_of_w(pi_ + 0j)
        return FreeSurface(zo.real, zo.imag, zi.real, zi.imag, po, pi_)

    def full_free_surfaces(self, upstream=6.0, downstream=6.0, n=801):
        """All four free streamlines of the full jet, as a list of ``(x, y)`` arrays.

        Order: right outer, right inner, left outer, left inner (mirrors ``x -> -x``);
        each array has shape ``(n,)``, in D_jet. Arguments as :meth:`free_surfaces`.
        """
        f = self.free_surfaces(upstream, downstream, n)
        return [(f.outer_x, f.outer_y), (f.inner_x, f.inner_y),
                (-f.outer_x, f.outer_y), (-f.inner_x, f.inner_y)]

    @property
    def phi_edge(self):
        """Potential at the plate edge, ``-log(cos Psi0)/pi``, in U0 D_jet."""
        return self._phi_edge

    def sheet_direction(self):
        """Unit vector ``(sin Psi0, -cos Psi0)`` of the right sheet's velocity."""
        return math.cos(self.alpha), -math.sin(self.alpha)


def _plate_integral(jet, weight):
    """``int_0^1 weight(s) x'(s) ds`` along the right half plate (``zeta = s``).

    Quadrature: Gauss-Legendre on ``s in [0, 1/2]`` and, for ``s = 1 - exp(-v)``, on
    ``v in [log 2, log(1/alpha)]`` and ``[log(1/alpha), log(1/alpha) + 40]``: ``x'`` has a
    peak of width ``~alpha`` at ``s = 1`` (poles at ``zeta = exp(+-i alpha)``).
    """
    g, gw = np.polynomial.legendre.leggauss(200)

    def gl(f, lo, hi):
        if hi <= lo:
            return 0.0
        m, h = 0.5 * (hi + lo), 0.5 * (hi - lo)
        return h * float(np.sum(gw * f(m + h * g)))

    def xprime_s(s):
        return jet.dz_dzeta(s + 0j).real

    def xprime_v(v):
        eps = np.exp(-v)
        s = 1 - eps
        # (s^2 - a^2)(s^2 - conj(a)^2) with s^2 - 1 = -eps (2 - eps), free of cancellation
        c = math.cos(jet.alpha)
        sm = -eps * (2 - eps) + 2 * math.sin(jet.alpha) ** 2
        den = sm * sm + (2 * math.sin(jet.alpha) * c) ** 2
        xp = jet._K * eps * (2 - eps) / ((1 + s * s) * den)
        return weight(s) * xp * eps

    va = math.log(1 / jet.alpha)
    vb = max(va, math.log(2))
    return (gl(lambda s: weight(s) * xprime_s(s), 0.0, 0.5)
            + gl(xprime_v, math.log(2), vb) + gl(xprime_v, vb, vb + 40))
