"""Coarse-graining grains into time-averaged continuum fields on a square bin grid.

Two layers, as in freud and MDAnalysis:

* array kernels (:func:`fold_half`, :func:`bin_sums`, :func:`derive`,
  :func:`noise_floor`, :func:`edge_region`) that take plain arrays (positions,
  velocities, masses, radii, contact virials) and import no reader;
* :class:`CoarseGrain`, an analysis in MDAnalysis's AnalysisBase shape (parameters in
  ``__init__``, ``_prepare`` / ``_single_frame`` / ``_conclude``, ``run()`` returns self,
  results in ``.results`` which raise until computed) that feeds the kernels one frame
  at a time.

Per frame only raw sums are accumulated (count, mass, disk area, momentum, m v v,
contact virial, and the position moments of a linear fit of the velocity in each bin,
so the kinetic stress is taken about the local mean field rather than the bin's single
mean); every mean is taken at the end, so sums of blocks of frames add up and
error bars come from block averages (:func:`block_error`).

Conventions: lengths in d, speeds in U0, stresses in rho_jet U0^2, positive in
compression. A grain belongs to the bin holding its centre (so the packing fraction is
a centre-in-bin estimate: sum of disk areas of the grains whose centres fall in the bin,
over the bin's area; it is unbiased on average but blurs edges by up to a grain radius).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from granjet.config.contact import GRAIN_DENSITY
from granjet.errors import GranjetError

SUMS = ("count", "mass", "area", "px", "py", "mvxx", "mvyy", "mvxy", "sxx", "syy", "sxy",
        "mdx", "mdy", "mdxx", "mdyy", "mdxy", "mvxdx", "mvxdy", "mvydx", "mvydy")
"""Raw per-bin sums over grains and frames, in this order along the sums' first axis:
grain samples, mass, disk area pi r^2, momentum m v (x, y), m v v (xx, yy, xy), the
LAMMPS contact virial S (xx, yy, xy; negative in compression), and the moments that fit
a linear velocity field inside each bin: with (dx, dy) the grain's offset from its bin's
centre (d, after folding), m dx, m dy, m dx^2, m dy^2, m dx dy, m vx dx, m vx dy,
m vy dx, m vy dy. The first eleven are in their historical order, so older sums (and
arrays of shape (11, ny, nx)) still index the same way."""

_I = {name: i for i, name in enumerate(SUMS)}


class ResultsNotComputed(GranjetError, AttributeError):
    """An analysis's results were asked for before ``run()``."""


# -- the grid -------------------------------------------------------------------------

@dataclass(frozen=True)
class Grid:
    """Square bins whose edges are multiples of ``bin_size`` (so x = 0 and the target
    surface y = 0 are bin edges).

    Attributes
    ----------
    x_edges : ndarray, shape (nx + 1,)
    y_edges : ndarray, shape (ny + 1,)
        Bin edges, in d.
    folded : bool
        True for a half jet (x >= 0) made by folding x -> -x.
    """

    x_edges: np.ndarray
    y_edges: np.ndarray
    folded: bool = False

    @classmethod
    def covering(cls, box: Sequence[float], bin_size: float, fold: bool = False) -> "Grid":
        """The grid of bins of side ``bin_size`` (d) that covers ``box`` = (xlo, xhi,
        ylo, yhi); with ``fold`` only x >= 0, out to the farther side of the box."""
        xlo, xhi, ylo, yhi = map(float, box)
        h = float(bin_size)
        if not (h > 0 and xhi > xlo and yhi > ylo):
            raise GranjetError(f"cannot build bins of side {h:g} d on the box {tuple(box)}")
        if fold:
            i0, i1 = 0, math.ceil(max(abs(xlo), abs(xhi)) / h - 1e-9)
        else:
            i0, i1 = math.floor(xlo / h + 1e-9), math.ceil(xhi / h - 1e-9)
        j0, j1 = math.floor(ylo / h + 1e-9), math.ceil(yhi / h - 1e-9)
        return cls(h * np.arange(i0, i1 + 1), h * np.arange(j0, j1 + 1), bool(fold))

    @property
    def bin_size(self) -> float:
        return float(self.x_edges[1] - self.x_edges[0])

    @property
    def area(self) -> float:
        """Area of one bin, in d^2."""
        return self.bin_size ** 2

    @property
    def x(self) -> np.ndarray:
        """Bin centres along x, shape (nx,), in d."""
        return 0.5 * (self.x_edges[1:] + self.x_edges[:-1])

    @property
    def y(self) -> np.ndarray:
        """Bin centres along y, shape (ny,), in d."""
        return 0.5 * (self.y_edges[1:] + self.y_edges[:-1])

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx): fields are indexed [y, x]."""
        return len(self.y_edges) - 1, len(self.x_edges) - 1

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """Bin-centre coordinates X, Y, each of shape (ny, nx), in d."""
        return np.meshgrid(self.x, self.y)


# -- kernels --------------------------------------------------------------------------

def fold_half(pos, vel, virial):
    """Mirror grains with x < 0 onto x > 0 (the reflection x -> -x).

    Under the reflection x, vx and the off-diagonal virial sxy change sign; y, vy, sxx,
    syy do not (so m vx vy flips and m vx vx, m vy vy stay, once computed from the
    reflected velocity).

    Parameters
    ----------
    pos, vel : ndarray, shape (N, 2)
    virial : ndarray, shape (N, 3)
        ``(sxx, syy, sxy)``.

    Returns
    -------
    pos, vel, virial : new arrays of the same shapes.
    """
    pos, vel, virial = np.array(pos, float), np.array(vel, float), np.array(virial, float)
    pos[:, 0], vel[:, 0], virial[:, 2] = _folded(pos[:, 0], vel[:, 0], virial[:, 2])
    return pos, vel, virial


def _folded(x, vx, sxy):
    """x, vx and sxy under the fold: their signs flipped where x < 0 (new arrays)."""
    sign = np.where(x < 0, -1.0, 1.0)
    return x * sign, vx * sign, sxy * sign


def bin_sums(grid: Grid, pos, vel, mass, radius, virial) -> np.ndarray:
    """Raw per-bin sums of one frame (see :data:`SUMS`).

    Parameters
    ----------
    grid : Grid
        Bins; a folded grid folds the grains first (:func:`fold_half`).
    pos, vel : ndarray, shape (N, 2)
        Positions (d) and velocities (U0).
    mass, radius : ndarray, shape (N,)
    virial : ndarray, shape (N, 3)
        LAMMPS per-atom contact virial ``(sxx, syy, sxy)``, pressure x area.

    Returns
    -------
    ndarray, shape (len(SUMS), ny, nx)
        Grains whose centres lie outside the grid are not counted.
    """
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    mass, radius = np.asarray(mass, float), np.asarray(radius, float)
    virial = np.asarray(virial, float)
    x, y, vx, vy = pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1]
    sxx, syy, sxy = virial[:, 0], virial[:, 1], virial[:, 2]
    if grid.folded:  # fold_half's reflection, on the columns it changes only
        x, vx, sxy = _folded(x, vx, sxy)
    ny, nx = grid.shape
    h = grid.bin_size
    ix = np.floor((x - grid.x_edges[0]) / h).astype(np.int64)
    iy = np.floor((y - grid.y_edges[0]) / h).astype(np.int64)
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    m, area = mass, math.pi * radius ** 2
    if not inside.all():  # a run's grid covers its box: usually every grain is in
        ix, iy, x, y, vx, vy, m, area, sxx, syy, sxy = (
            a[inside] for a in (ix, iy, x, y, vx, vy, m, area, sxx, syy, sxy))
    flat = iy * nx + ix
    # Offsets from the bin centre (not absolute positions): the moments of a bin then
    # stay O(h^2) wherever the bin is, so the local fit in derive is well conditioned.
    dx = x - grid.x[ix]
    dy = y - grid.y[iy]
    mvx, mvy, mdx, mdy = m * vx, m * vy, m * dx, m * dy  # (m a) b is m * a * b, bit for bit
    weights = (None, m, area, mvx, mvy, mvx * vx, mvy * vy, mvx * vy, sxx, syy, sxy,
               mdx, mdy, mdx * dx, mdy * dy, mdx * dy, mvx * dx, mvx * dy, mvy * dx, mvy * dy)
    out = np.empty((len(SUMS), ny * nx))
    for k, w in enumerate(weights):
        out[k] = np.bincount(flat, weights=w, minlength=ny * nx)  # None: the counts
    return out.reshape(len(SUMS), ny, nx)


WALLS = {"slip": (False, True), "stick": (True, True)}
"""Mirror parities (ux odd, uy odd) of the velocity across the target surface y = 0:
at a slip (frictionless) wall u_y(-y) = -u_y(y) and u_x is even; at a stick (no-slip)
wall both components are odd."""

_FIT_MIN_SAMPLES = 6
"""Fewest grain samples in a bin for the local linear fit (3 parameters per velocity
component; below twice that the residual has too few degrees of freedom to mean much)."""

_FIT_MIN_SPREAD = 1e-6
"""Smallest eigenvalue of the bins' position covariance, in bin_size^2, for the local
fit (a uniformly filled bin has 1/12): below it the samples are collinear to round-off
and the fit's gradient is undetermined, so the bin falls back to its mean."""


def _wall_rows(grid: Grid, target_width: float, wall):
    """Where the target's mirror ghost replaces the bin below: ``(row, columns, ux_odd,
    uy_odd)`` with ``row`` the index of the first row of bins above y = 0 and
    ``columns`` the bool mask, shape (nx,), of the bins whose centre is over the target
    (|x| < D_tar/2); None without a wall."""
    if wall is None:
        return None
    if wall not in WALLS:
        raise GranjetError(f"wall = {wall!r}: must be one of {sorted(WALLS)} or None")
    h = grid.bin_size
    rows = np.flatnonzero(np.abs(grid.y_edges[:-1]) < 1e-9 * h)
    columns = np.abs(grid.x) < 0.5 * float(target_width)
    if rows.size == 0 or not columns.any():
        raise GranjetError(
            f"wall = {wall!r}: no bin row starts at the target surface y = 0 or no bin "
            f"centre lies over the target |x| < {0.5 * float(target_width):g} d (D_tar is "
            f"target_width, in d)")
    return (int(rows[0]), columns) + WALLS[wall]


def _gradients(f, grid: Grid, odd: bool, wall=None, wall_odd: bool = False):
    """Centred differences d f/dx, d f/dy on the bin grid; NaN where the bin or a
    neighbour is NaN or missing.

    On a folded grid the bin left of x = 0 is the mirror image of the first column
    (``odd``: f(-x) = -f(x), as for ux; else even, as for uy). With ``wall`` (``(row,
    columns)`` from :func:`_wall_rows`) the bin below the first row over the target is
    the mirror image of that row across y = 0 (``wall_odd``: f(-y) = -f(y)); the target
    is solid, so this replaces whatever bin lies below it.
    """
    h = grid.bin_size
    p = np.full((f.shape[0] + 2, f.shape[1] + 2), np.nan)
    p[1:-1, 1:-1] = f
    if grid.folded:
        p[1:-1, 0] = -f[:, 0] if odd else f[:, 0]
    if wall is not None:
        row, columns = wall[:2]
        # f row `row` is p row row + 1, so the bin below it is p row `row`.
        ghost = -f[row] if wall_odd else f[row]
        p[row, 1:-1] = np.where(columns, ghost, p[row, 1:-1])
    own = np.where(np.isnan(f), np.nan, 0.0)
    dfdx = (p[1:-1, 2:] - p[1:-1, :-2]) / (2 * h) + own
    dfdy = (p[2:, 1:-1] - p[:-2, 1:-1]) / (2 * h) + own
    return dfdx, dfdy


def _velocity_gradients(ux, uy, grid: Grid, wall):
    """d ux/dx, d ux/dy, d uy/dx, d uy/dy of a bin field (U0/d), with the fold's and the
    wall's mirror conditions (``wall`` from :func:`_wall_rows`)."""
    ux_odd, uy_odd = (wall[2], wall[3]) if wall is not None else (False, False)
    dux_dx, dux_dy = _gradients(ux, grid, odd=True, wall=wall, wall_odd=ux_odd)
    duy_dx, duy_dy = _gradients(uy, grid, odd=False, wall=wall, wall_odd=uy_odd)
    return dux_dx, dux_dy, duy_dx, duy_dy


def _div_curl(ux, uy, grid: Grid, target_width: float, wall):
    """D_tar div u and D_tar (curl u)_z of a bin field, shape (ny, nx) each."""
    dux_dx, dux_dy, duy_dx, duy_dy = _velocity_gradients(ux, uy, grid, wall)
    return target_width * (dux_dx + duy_dy), target_width * (duy_dx - dux_dy)


def mu_and_inertial(sxx, syy, sxy, dux_dx, dux_dy, duy_dx, duy_dy, p_scale: float):
    """The effective friction and the inertial number of a 2D stress and velocity field.

    ``mu_eff = |tau| / p`` with ``p = (sxx + syy)/2`` and ``|tau| = sqrt(((sxx - syy)/2)^2
    + sxy^2)`` the deviatoric stress's magnitude (positive in compression or not: only
    magnitudes enter); ``I = gamma_dot d / sqrt(p / rho_grain)`` with ``gamma_dot = 2
    sqrt(D'_xx^2 + D'_xy^2)``, D' the deviatoric strain rate, so that simple shear
    ``u_x = g y`` has ``gamma_dot = g``; ``d`` = 1 (the mean diameter). ``p_scale``
    turns ``p`` into ``p / rho_grain`` (rho_jet / rho_grain for stresses in rho_jet U0^2).
    Arrays of one shape; NaN where ``p <= 0`` or an input is NaN.
    """
    p = 0.5 * (np.asarray(sxx, float) + np.asarray(syy, float))
    tau = np.hypot(0.5 * (np.asarray(sxx, float) - np.asarray(syy, float)), sxy)
    gamma = 2.0 * np.hypot(0.5 * (np.asarray(dux_dx, float) - np.asarray(duy_dy, float)),
                           0.5 * (np.asarray(dux_dy, float) + np.asarray(duy_dx, float)))
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = p > 0
        mu = np.where(ok, tau / p, np.nan)
        inertial = np.where(ok, gamma / np.sqrt(np.where(ok, p, 1.0) * p_scale), np.nan)
    return mu, inertial


def centre_pressure_bins(grid: Grid) -> np.ndarray:
    """Mask, shape (ny, nx), of the bins where p_max is read: the bins touching x = 0
    in the first row above the target surface y = 0 (two bins, or one if folded)."""
    X, Y = grid.mesh()
    h = grid.bin_size
    return (np.abs(X) < h) & (Y > 0) & (Y < h)


def edge_region(grid: Grid, target_width: float, radius: float) -> np.ndarray:
    """Mask, shape (ny, nx), of the bins whose centres lie within ``radius`` (d) of a
    target edge (+-D_tar/2, 0) and above the target surface (y > 0): the hot spot where
    the jet turns round the edge. Average a field over it rather than take a max over
    noisy bins (a max of noise grows with the number of bins)."""
    X, Y = grid.mesh()
    a = 0.5 * float(target_width)
    near = np.minimum(np.hypot(X - a, Y), np.hypot(X + a, Y)) <= float(radius)
    return near & (Y > 0)


def _kinetic(s: dict, valid, h: float, moments: bool):
    """sum m (v - v_fit)_a (v - v_fit)_b per bin, about a local velocity field.

    ``v_fit`` is the mass-weighted least-squares fit v ~ a + b dx + c dy inside the bin
    where the bin has at least :data:`_FIT_MIN_SAMPLES` samples spread in both
    directions (``fit`` mask), else the bin's mean. The residual is the bin-mean sum
    minus the part of it the fitted gradient explains: with C the mass-weighted
    covariance of the positions and g_a that of positions with v_a (Schur complement of
    the fit's normal matrix G = sum m phi phi^T, phi = [1, dx, dy]),
    sum m v_a v_b - b_a^T G^-1 b_b = [sum m v_a v_b - p_a p_b / M] - M g_a^T C^-1 g_b.

    Returns
    -------
    binmean, local : tuple of 3 ndarray (xx, yy, xy), shape (ny, nx)
        The two residual sums (mass U0^2), NaN where not ``valid``.
    fit : ndarray of bool, shape (ny, nx)
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        M = np.where(valid, s["mass"], np.nan)
        ux, uy = s["px"] / M, s["py"] / M
        # sum m (v - <v>)(v - <v>) = sum m v v - (sum m v)^2 / sum m
        binmean = (s["mvxx"] - s["px"] * ux, s["mvyy"] - s["py"] * uy,
                   s["mvxy"] - s["px"] * uy)
        if not moments:
            return binmean, binmean, np.zeros(valid.shape, bool)
        # Moments per unit mass, positions in bin sides (so C of a full bin is ~1/12).
        mx, my = s["mdx"] / M / h, s["mdy"] / M / h
        cxx = s["mdxx"] / M / h ** 2 - mx * mx
        cyy = s["mdyy"] / M / h ** 2 - my * my
        cxy = s["mdxy"] / M / h ** 2 - mx * my
        lam_min = 0.5 * (cxx + cyy) - np.hypot(0.5 * (cxx - cyy), cxy)
        fit = valid & (s["count"] >= _FIT_MIN_SAMPLES) & (lam_min > _FIT_MIN_SPREAD)
        det = np.where(fit, cxx * cyy - cxy * cxy, np.nan)
        gx = (s["mvxdx"] / M / h - ux * mx, s["mvxdy"] / M / h - ux * my)
        gy = (s["mvydx"] / M / h - uy * mx, s["mvydy"] / M / h - uy * my)

        def explained(ga, gb):  # M g_a^T C^-1 g_b
            return M * (ga[0] * (cyy * gb[0] - cxy * gb[1])
                        + ga[1] * (cxx * gb[1] - cxy * gb[0])) / det

        local = tuple(np.where(fit, k - explained(ga, gb), k) for k, ga, gb in
                      zip(binmean, (gx, gy, gx), (gx, gy, gy)))
    return binmean, local, fit


def derive(sums: np.ndarray, frames: int, grid: Grid, *, rho_jet: float = 1.0,
           target_width: float = 1.0, min_samples: int = 1, valid=None,
           wall: str | None = None) -> dict:
    """Continuum fields from raw sums.

    Parameters
    ----------
    sums : ndarray, shape (len(SUMS), ny, nx)
        Raw sums over ``frames`` frames (:func:`bin_sums` added up). Older sums holding
        only the first eleven (up to ``sxy``) are accepted: the kinetic stress is then
        taken about the bin mean everywhere.
    frames : int
        Number of frames summed.
    grid : Grid
        On a folded grid each bin stands for itself and its mirror image, so densities
        and stresses are divided by twice the bin area.
    rho_jet : float
        Mass per area of the incoming jet; stresses and temperatures are in
        rho_jet U0^2.
    target_width : float
        D_tar in d; divergence and vorticity are in U0/D_tar, and with ``wall`` the
        target covers |x| < D_tar/2.
    min_samples : int
        Bins with fewer grain samples (count summed over frames) are masked (NaN).
    valid : ndarray of bool, shape (ny, nx), optional
        Use this mask instead of ``count >= min_samples`` (a block of frames uses the
        whole window's mask, so blocks and window cover the same bins).
    wall : {None, "slip", "stick"}
        Mirror condition at the target surface y = 0 for the gradients of the first row
        of bins over the target (see :data:`WALLS`); None (default) leaves those bins
        without d/dy (NaN), as any bin next to a missing one.

    Returns
    -------
    dict of ndarray, shape (ny, nx)
        ``valid``; ``number_density`` (1/d^2), ``packing_fraction`` (both unmasked, zero
        where no grain came); masked where not valid: ``density`` (rho/rho_jet), ``ux``,
        ``uy``, ``speed`` (U0), the bin's mass-weighted mean velocity; kinetic stresses
        ``kinetic_xx``, ``kinetic_yy``, ``kinetic_xy`` = sum m (v - v_fit)(v - v_fit)
        over bin area and frames, about the local linear velocity field fitted in the
        bin (``local_fit`` True) or, where too few or collinear samples, the bin mean;
        ``temperature`` T_G/(rho_jet U0^2) = (kinetic_xx + kinetic_yy)/2, i.e.
        rho (<u^2> - <u>^2)/2 with <u> the local field at each grain, and
        ``temperature_binmean`` the same about the bin's single mean (which also counts
        the mean field's variation across the bin, ~ rho |grad u|^2 h^2/24); contact
        stresses ``contact_xx``...; stresses ``sigma_xx``... = contact + kinetic;
        ``pressure`` (sigma_xx + sigma_yy)/2; ``p_over_pmax``; ``divergence``
        D_tar div<u>/U0, ``curl`` D_tar (curl<u>)_z/U0 and ``vorticity`` its absolute
        value. Scalar ``p_max`` (rho_jet U0^2) is the mean pressure of
        :func:`centre_pressure_bins`.
    """
    sums = np.asarray(sums, float)
    moments = sums.shape[0] >= len(SUMS)
    names = SUMS if moments else SUMS[:_I["sxy"] + 1]
    s = {name: sums[_I[name]] for name in names}
    # A folded bin holds the grains of itself and of its mirror image: twice its area.
    norm = grid.area * max(int(frames), 1) * (2 if grid.folded else 1)
    if valid is None:
        valid = s["count"] >= min_samples
    valid = valid & (s["mass"] > 0)
    walls = _wall_rows(grid, target_width, wall)
    binmean, local, fit = _kinetic(s, valid, grid.bin_size, moments)
    with np.errstate(invalid="ignore", divide="ignore"):
        M = np.where(valid, s["mass"], np.nan)
        ux, uy = s["px"] / M, s["py"] / M
        kxx, kyy, kxy = (k / norm / rho_jet for k in local)
        cxx, cyy, cxy = (np.where(valid, -s[k], np.nan) / norm / rho_jet
                         for k in ("sxx", "syy", "sxy"))
    out = {
        "valid": valid,
        "number_density": s["count"] / norm,
        "packing_fraction": s["area"] / norm,
        "density": M / norm / rho_jet,
        "ux": ux, "uy": uy, "speed": np.hypot(ux, uy),
        "temperature": 0.5 * (kxx + kyy),
        "temperature_binmean": 0.5 * (binmean[0] + binmean[1]) / norm / rho_jet,
        "local_fit": fit,
        "kinetic_xx": kxx, "kinetic_yy": kyy, "kinetic_xy": kxy,
        "contact_xx": cxx, "contact_yy": cyy, "contact_xy": cxy,
        "sigma_xx": cxx + kxx, "sigma_yy": cyy + kyy, "sigma_xy": cxy + kxy,
    }
    out["pressure"] = 0.5 * (out["sigma_xx"] + out["sigma_yy"])
    centre = centre_pressure_bins(grid) & valid
    p_max = float(np.mean(out["pressure"][centre])) if centre.any() else math.nan
    out["p_max"] = p_max
    out["p_over_pmax"] = out["pressure"] / p_max if p_max else out["pressure"] * np.nan
    out["divergence"], out["curl"] = _div_curl(ux, uy, grid, target_width, walls)
    out["vorticity"] = np.abs(out["curl"])
    out["mu_eff"], out["inertial_number"] = mu_and_inertial(
        out["sigma_xx"], out["sigma_yy"], out["sigma_xy"],
        *_velocity_gradients(ux, uy, grid, walls), p_scale=rho_jet / GRAIN_DENSITY)
    return out


def _balanced_patterns(n_blocks: int, max_patterns: int, seed: int) -> np.ndarray:
    """Distinct sign patterns (up to a global sign) of ``n_blocks`` blocks with as many
    + as - (one more + if the count is odd), shape (patterns, n_blocks): all of them if
    there are at most ``max_patterns``, else that many drawn with ``seed``."""
    plus = (n_blocks + 1) // 2
    total = math.comb(n_blocks, plus)
    if n_blocks % 2 == 0:
        total //= 2  # a set and its complement give opposite patterns
    if total <= max_patterns:
        sets = [c for c in itertools.combinations(range(n_blocks), plus)
                if n_blocks % 2 or 0 in c]
    else:
        rng = np.random.default_rng(seed)
        seen = set()
        while len(seen) < max_patterns:
            c = tuple(sorted(rng.choice(n_blocks, plus, replace=False)))
            if n_blocks % 2 == 0 and 0 not in c:
                c = tuple(sorted(set(range(n_blocks)) - set(c)))
            seen.add(c)
        sets = sorted(seen)
    out = -np.ones((len(sets), n_blocks))
    for k, c in enumerate(sets):
        out[k, list(c)] = 1.0
    return out


def noise_floor(block_fields: Sequence[dict], grid: Grid, region, target_width: float, *,
                frames, wall: str | None = None, max_patterns: int = 64,
                seed: int = 0) -> dict:
    """The median and 90th percentile of |div| and |curl| that noise alone would give.

    A statistic of |div u| or |curl u| over noisy bins is never zero, however
    incompressible or irrotational the flow. This measures the same statistic on a
    field with the window's noise and zero true value, made from the blocks: with block
    weights w_b = frames_b / frames (so sum w_b u_b is the window mean, of variance
    sigma^2 if a block's is sigma^2 / w_b) and a balanced sign pattern s_b,

        n = sum_b s_b w_b (u_b - sum_c w_c u_c) / sqrt(1 - S^2),   S = sum_b s_b w_b,

    has zero mean for any true field (sum_b (s_b - S) w_b = 0) and variance sigma^2,
    the window mean's. For B equal blocks S = 0 and n = sum_b s_b (u_b - u_mean) / B.
    The statistics pool the bins of all patterns (:func:`_balanced_patterns`).

    Parameters
    ----------
    block_fields : sequence of dict
        :func:`derive` of each block, on the window's mask (``CoarseGrain``'s
        ``results.block_fields``); at least two.
    grid : Grid
    region : ndarray of bool, shape (ny, nx)
        Bins whose values enter the statistics (as for the signal's).
    target_width : float
        D_tar in d: values are D_tar div n / U0 and D_tar |curl n| / U0.
    frames : sequence of int, shape (blocks,)
        Frames summed in each block, in the order of ``block_fields``
        (``CoarseGrain``'s ``results.block_frames``).
    wall : {None, "slip", "stick"}
        As for :func:`derive` (use the same as for the signal).
    max_patterns : int
        Most sign patterns used (all distinct ones if there are no more).
    seed : int
        Seed of the patterns drawn when there are more than ``max_patterns``.

    Returns
    -------
    dict
        ``divergence_median``, ``divergence_p90`` (of |D_tar div n| / U0),
        ``vorticity_median``, ``vorticity_p90`` (of D_tar |curl n| / U0), NaN if no bin
        of ``region`` has a value; ``patterns`` (int) and ``samples`` (int, pooled
        bin values per statistic).
    """
    B = len(block_fields)
    w = np.asarray(frames, float)
    if B < 2 or w.shape != (B,) or np.any(w <= 0):
        raise GranjetError(f"noise_floor: needs >= 2 blocks with frames > 0 each, got "
                           f"{B} blocks and frames {list(np.atleast_1d(frames))}")
    w = w / w.sum()
    walls = _wall_rows(grid, target_width, wall)
    region = np.asarray(region, bool)
    u = {c: np.stack([np.asarray(b[c], float) for b in block_fields]) for c in ("ux", "uy")}
    dev = {c: u[c] - np.tensordot(w, u[c], axes=1) for c in u}
    div, curl = [], []
    patterns = _balanced_patterns(B, int(max_patterns), int(seed))
    for sign in patterns:
        S = float(sign @ w)
        scale = w * sign / math.sqrt(1.0 - S * S)
        nx_, ny_ = (np.tensordot(scale, dev[c], axes=1) for c in ("ux", "uy"))
        d, c = _div_curl(nx_, ny_, grid, target_width, walls)
        div.append(np.abs(d[region]))
        curl.append(np.abs(c[region]))
    div, curl = np.concatenate(div), np.concatenate(curl)
    div, curl = div[np.isfinite(div)], curl[np.isfinite(curl)]

    def q(v, p):
        return float(np.percentile(v, p)) if v.size else math.nan

    return {"divergence_median": q(div, 50), "divergence_p90": q(div, 90),
            "vorticity_median": q(curl, 50), "vorticity_p90": q(curl, 90),
            "patterns": len(patterns), "samples": int(min(div.size, curl.size))}


def bin_errors(block_fields: Sequence[dict], frames, mean: dict, names) -> dict:
    """Each bin's error of the window mean of each field in ``names``, from the blocks.

    With block weights w_b = frames_b / frames (a block's variance sigma^2 / w_b if the
    window mean's is sigma^2), ``sum_b w_b (f_b - f)^2 / (B - 1)`` has expectation
    sigma^2 for any true field when f is the blocks' weighted mean; the window's fields
    are ratios of the summed sums (a velocity is momentum over mass), which differ from
    that mean by far less than the noise. For B equal blocks it is the squared standard
    error of their mean. ``mean`` holds the window's fields (f); NaN where a block or the mean
    is NaN, or with fewer than two blocks. Like every block error this is low when the
    blocks are correlated (the fields' slow fluctuations: docs/results.md measures by
    how much, from reruns with other seeds).
    """
    B = len(block_fields)
    w = np.asarray(frames, float)
    out = {}
    for name in names:
        f = np.asarray(mean[name], float)
        if B < 2 or w.shape != (B,):
            out[name] = np.full(f.shape, np.nan)
            continue
        dev = np.stack([np.asarray(b[name], float) for b in block_fields]) - f
        out[name] = np.sqrt(np.tensordot(w / w.sum(), dev ** 2, axes=1) / (B - 1))
    return out


FIELD_UNITS = {
    "number_density": ("grains per d^2", "1/d^2"),
    "packing_fraction": ("area fraction of grains (centre-in-bin estimate)", "1"),
    "density": ("mass density rho/rho_jet", "rho_jet"),
    "ux": ("mean velocity x", "U0"), "uy": ("mean velocity y", "U0"),
    "speed": ("|<u>|/U0", "U0"),
    "temperature": ("granular temperature T_G = rho(<u^2>-<u>^2)/2 about the local "
                    "linear mean field", "rho_jet U0^2"),
    "temperature_binmean": ("T_G about the bin's single mean velocity (biased by the "
                            "mean field's variation across the bin)", "rho_jet U0^2"),
    "local_fit": ("kinetic stress taken about a linear fit in the bin (else its mean)",
                  "1"),
    "sigma_xx": ("stress xx, contact + kinetic, positive in compression", "rho_jet U0^2"),
    "sigma_yy": ("stress yy, contact + kinetic, positive in compression", "rho_jet U0^2"),
    "sigma_xy": ("stress xy, contact + kinetic", "rho_jet U0^2"),
    "contact_xx": ("contact stress xx", "rho_jet U0^2"),
    "contact_yy": ("contact stress yy", "rho_jet U0^2"),
    "contact_xy": ("contact stress xy", "rho_jet U0^2"),
    "kinetic_xx": ("kinetic stress xx", "rho_jet U0^2"),
    "kinetic_yy": ("kinetic stress yy", "rho_jet U0^2"),
    "kinetic_xy": ("kinetic stress xy", "rho_jet U0^2"),
    "pressure": ("pressure (sigma_xx+sigma_yy)/2", "rho_jet U0^2"),
    "p_over_pmax": ("pressure over its value at the target centre", "p_max"),
    "divergence": ("D_tar div<u> / U0", "U0/D_tar"),
    "curl": ("D_tar (curl <u>)_z / U0", "U0/D_tar"),
    "vorticity": ("D_tar |curl <u>| / U0", "U0/D_tar"),
    "mu_eff": ("effective friction |tau|/p, tau the deviatoric stress", "1"),
    "inertial_number": ("inertial number I = gamma_dot d / sqrt(p / rho_grain)", "1"),
}
"""(long name, unit) of every field :func:`derive` returns, for files and figures."""


def block_error(values) -> float:
    """Error bar of a mean from block values: std over blocks / sqrt(blocks - 1).

    NaN blocks are left out; NaN if fewer than two blocks remain.
    """
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return math.nan
    return float(np.std(v) / math.sqrt(v.size - 1))


def correlated_error(series, c: float = 5.0) -> dict:
    """Error of the mean of a correlated series, from its integrated autocorrelation time.

    ``tau = 1/2 + sum_{t=1}^{M} rho(t)`` with rho the normalised autocorrelation of the
    series about its mean, summed up to the first window M >= c tau(M) (Sokal's
    automatic window: long enough to hold the correlation, short enough that the noise
    of rho at large t is not summed); ``err = sqrt(2 tau var / n)``. Unlike block errors
    over a few long blocks, or many short ones, this needs no block length chosen in
    advance: blocks shorter than the correlation time understate the error (their
    means are correlated), and that is what block errors of one run do when the
    correlation time is a good part of a block.

    Measured about its own mean, a series of n values underestimates every
    autocovariance, and its variance, by about the variance of that mean, ``2 tau var /
    n`` (Priestley 1981, sec. 5.3): the sum over 2M + 1 lags falls short by a fraction
    ``(2M + 1) / n`` of itself. That is undone here, ``tau = tau_M / (1 - (2M + 1) / n)``
    and ``var / (1 - 2 tau / n)``: without it, a series 10-30 correlation times long
    gives an error 12-35 % low (AR(1), phi = 0.9: pull sd 1.24-1.34 at n = 300, 1.84-1.94
    at 100; with it 1.02-1.16 and 1.63). The correction is trusted (``converged``) only when Sokal's
    window was reached and the lags summed are at most half the series, ``2M + 1 <=
    n / 2`` (the correction at most doubles tau): a series shorter than about 20
    correlation times cannot measure its own correlation time (its tau comes out a
    fraction of the true one: AR(1) tau 9.5 read as 2-3 from 30 values), and then the
    uncorrected error is returned, a lower bound, with ``converged`` False.

    For an AR(1) series ``x_t = phi x_{t-1} + noise``, ``tau = (1 + phi) / (2 (1 - phi))``.
    The estimate of tau has a relative standard deviation of about ``sqrt(2 (2M + 1) /
    n)`` (Sokal), so it needs a series many correlation times long.

    Parameters
    ----------
    series : array_like, shape (n,)
        One value per frame, in time order (NaNs are dropped).
    c : float
        Window factor (5 is Sokal's; larger is less biased, noisier).

    Returns
    -------
    dict
        ``err`` (NaN with fewer than 4 finite values), ``tau`` (in frames, >= 1/2, the
        corrected one where ``converged``), ``window`` (M), ``n``, ``converged``.
    """
    x = np.asarray(series, float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n < 4:
        return {"err": math.nan, "tau": math.nan, "window": 0, "n": n, "converged": False}
    d = x - x.mean()
    var = float(np.mean(d * d))
    if var == 0.0:
        return {"err": 0.0, "tau": 0.5, "window": 0, "n": n, "converged": True}
    # autocorrelation by FFT, zero-padded so it is not circular
    f = np.fft.rfft(d, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / (n * var)
    tau, window, reached = 0.5, 0, False
    for m in range(1, n):
        tau += float(acf[m])
        window = m
        if m >= c * tau:
            reached = True
            break
    tau = max(tau, 0.5)
    short = 1.0 - (2 * window + 1) / n      # the fraction of the sum the mean leaves
    converged = reached and short >= 0.5
    if converged:
        tau /= short
        var /= 1.0 - 2.0 * tau / n          # > 0: 2 tau / n <= (2M + 1) / n <= 1/2 here
    return {"err": float(math.sqrt(2.0 * tau * var / n)), "tau": tau, "window": window,
            "n": n, "converged": converged}


# -- the analysis-class layer ---------------------------------------------------------

class Results(dict):
    """A dict whose keys are also attributes (like MDAnalysis's Results)."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


class FrameAnalysis:
    """Base of granjet's analyses, in the shape of MDAnalysis's AnalysisBase.

    MDAnalysis's AnalysisBase needs one trajectory of fixed atom count; a jet's dumps
    change N from frame to frame, so this base iterates any sequence of frames (e.g.
    :class:`granjet.fields.dumps.DumpSeries`, or a list of objects with ``pos``, ``vel``,
    ``mass``, ``radius``, ``virial``, ``types``).

    Frames are split into ``blocks`` consecutive blocks by their position in the
    selection (a skipped broken frame does not shift the others); subclasses add each
    frame's raw sums to block ``self._block``.

    Subclasses implement ``_prepare()``, ``_single_frame()`` (the frame is
    ``self._frame``) and ``_conclude()``, which fills ``self._results``.
    """

    def __init__(self, frames, blocks: int = 1):
        if int(blocks) < 1:
            raise GranjetError(f"blocks = {blocks}: must be >= 1")
        self._frames = frames
        self.n_blocks = int(blocks)
        self._results = None

    @property
    def results(self) -> Results:
        if self._results is None:
            raise ResultsNotComputed(
                f"{type(self).__name__}.results: not computed yet; call run() first")
        return self._results

    def _setup(self, n_selected: int):
        self._n_selected = n_selected
        self.n_frames = 0
        self.frame_steps = []
        self.frames_per_block = np.zeros(self.n_blocks, dtype=np.int64)
        self._prepare()

    def _feed(self, position: int, frame):
        self._frame = frame
        self._block = position * self.n_blocks // self._n_selected
        self.frames_per_block[self._block] += 1
        self.n_frames += 1
        self.frame_steps.append(getattr(frame, "step", position))
        self._single_frame()

    def _prepare(self):
        pass

    def _single_frame(self):
        raise NotImplementedError

    def _conclude(self):
        pass

    def run(self, start=None, stop=None, step=None):
        """Analyse frames ``start:stop:step``; returns self."""
        run_together([self], start, stop, step)
        return self


def run_together(analyses: Sequence[FrameAnalysis], start=None, stop=None, step=None):
    """Run several analyses over the same frames, reading each frame once.

    All analyses must share one frame sequence (the same object).
    """
    frames = analyses[0]._frames
    if any(a._frames is not frames for a in analyses):
        raise GranjetError("run_together: the analyses must share one frame sequence")
    indices = range(len(frames))[slice(start, stop, step)]
    if len(indices) == 0:
        raise GranjetError(f"no frame selected by start={start}, stop={stop}, step={step} "
                           f"out of {len(frames)}")
    for a in analyses:
        a._setup(len(indices))
    position = {i: k for k, i in enumerate(indices)}
    if hasattr(frames, "iter_frames"):
        pairs = frames.iter_frames(indices)
    else:
        pairs = ((i, frames[i]) for i in indices)
    for i, frame in pairs:
        for a in analyses:
            a._feed(position[i], frame)
    if analyses[0].n_frames == 0:
        raise GranjetError(f"none of the {len(indices)} selected frames could be read")
    for a in analyses:
        a._conclude()
    return analyses


class CoarseGrain(FrameAnalysis):
    """Time-averaged fields of a jet on square bins.

    Parameters
    ----------
    frames : sequence of Frame
        E.g. a :class:`granjet.fields.dumps.DumpSeries`.
    box : sequence of 4 float
        ``(xlo, xhi, ylo, yhi)`` in d, the region to cover with bins.
    bin_size : float
        Side of the bins, in d.
    fold : bool
        Fold x -> -x into a half jet.
    blocks : int
        Blocks of frames for error bars.
    min_samples : int
        Bins with fewer grain samples over the window are masked.
    rho_jet : float
        Mass per area of the jet (normalises stresses and T_G).
    target_width : float
        D_tar in d (normalises divergence and vorticity; with ``wall`` the target's
        width).
    wall : {None, "slip", "stick"}
        Mirror condition at the target surface for the gradients of the first row of
        bins (see :func:`derive`).

    Attributes
    ----------
    results.grid : Grid
    results.sums : ndarray, shape (blocks, len(SUMS), ny, nx)
        Raw sums per block.
    results.frames_per_block : ndarray, shape (blocks,)
    results.fields : dict
        :func:`derive` of the whole window.
    results.block_fields : list of dict
        :func:`derive` of each block that has frames, on the window's mask.
    results.block_frames : ndarray, shape (len(block_fields),)
        Frames of each of ``block_fields`` (weights for :func:`noise_floor`).
    results.n_frames : int
    results.outside : int
        Grain samples that fell outside the grid.
    """

    def __init__(self, frames, box, bin_size=2.5, fold=True, blocks=4, min_samples=20,
                 rho_jet=1.0, target_width=1.0, wall=None):
        super().__init__(frames, blocks)
        self.grid = Grid.covering(box, bin_size, fold)
        self.min_samples = int(min_samples)
        self.rho_jet = float(rho_jet)
        self.target_width = float(target_width)
        self.wall = wall

    def _prepare(self):
        self._sums = np.zeros((self.n_blocks, len(SUMS)) + self.grid.shape)
        self._outside = 0

    def _single_frame(self):
        f = self._frame
        s = bin_sums(self.grid, f.pos, f.vel, f.mass, f.radius, f.virial)
        self._sums[self._block] += s
        self._outside += len(f.mass) - int(s[_I["count"]].sum())

    def _conclude(self):
        self._results = coarse_grain_results(
            self.grid, self._sums, self.frames_per_block, steps=self.frame_steps,
            outside=self._outside, min_samples=self.min_samples, rho_jet=self.rho_jet,
            target_width=self.target_width, wall=self.wall)


def coarse_grain_results(grid: Grid, sums, frames_per_block, *, steps, outside: int = 0,
                         min_samples: int = 20, rho_jet: float = 1.0,
                         target_width: float = 1.0, wall=None) -> Results:
    """:class:`CoarseGrain`'s results from raw per-block sums, however they were summed
    (over dump frames here, or in the engine: :mod:`granjet.fields.insitu`).

    Parameters
    ----------
    grid : Grid
    sums : ndarray, shape (blocks, len(SUMS), ny, nx)
    frames_per_block : ndarray of int, shape (blocks,)
    steps : sequence of int
        The steps of the frames summed.
    outside : int
        Grain samples that fell outside the grid.
    min_samples, rho_jet, target_width, wall
        As for :class:`CoarseGrain`.
    """
    frames_per_block = np.asarray(frames_per_block, np.int64)
    n_frames = int(frames_per_block.sum())
    kw = dict(rho_jet=rho_jet, target_width=target_width, wall=wall)
    fields = derive(sums.sum(axis=0), n_frames, grid, min_samples=min_samples, **kw)
    used = np.flatnonzero(frames_per_block > 0)
    blocks = [derive(sums[b], frames_per_block[b], grid, valid=fields["valid"], **kw)
              for b in used]
    return Results(grid=grid, sums=sums, frames_per_block=frames_per_block.copy(),
                   fields=fields, block_fields=blocks,
                   block_frames=frames_per_block[used].copy(), n_frames=n_frames,
                   steps=list(steps), outside=int(outside))
