"""Axisymmetric fields of a round jet (``jet.geometry = "axisymmetric"``) from its dumps.

The jet's axis is y (it moves in -y) and the disk target is ``r = sqrt(x^2 + z^2) <=
D_tar/2``, ``-thickness <= y <= 0``. Every grain sample of the window's frames is put in a
bin of (r, y), square bins of side ``analysis.bin_size``, whose volume is its annulus's,
``pi (r_out^2 - r_in^2) dy``; a field is a sum over the samples of a bin over (the bin's
volume x the frames summed). With ``e_r = (x, 0, z)/r`` and ``e_t = (-z, 0, x)/r``:

* ``u_r``, ``u_y`` (and ``u_t``, which is 0 for a flow without swirl): mass-weighted mean
  velocities, U0;
* ``packing_fraction``: the grains' volume over the bin's (grains counted whole, at
  their centres);
* ``temperature``: T_G = (K_rr + K_tt + K_yy) / 3 over rho_jet U0^2, K the kinetic
  stress ``sum m (v - u)(v - u) / V`` about the local mean velocity field ``u`` (the
  window's mean field interpolated to each grain, linearly between bin centres, so the
  mean flow's gradient across a bin does not count as agitation; a second pass over the
  frames);
* ``pressure``: the trace of the stress over 3, contact plus kinetic, over rho_jet U0^2.
  The contact part is the per-atom virial of LAMMPS's ``compute stress/atom NULL pair``
  (columns sxx syy szz: pressure x volume, negative in compression, each contact split
  half-half between its two grains) plus the disk's contacts ``-(x - x_c) . F_wall``,
  summed over the grains of a bin and divided by the bin's volume: the atom-volume
  convention is thus the bin's, not a Voronoi or grain volume (so p is the mean stress of
  the bin's material, voids included, as in the planar fields);
* ``divergence`` ``(1/r) d(r u_r)/dr + du_y/dy`` and ``vorticity`` (azimuthal) ``du_r/dy
  - du_y/dr``, in U0/D_tar, by centred differences between bin centres.

Error bars come from blocks of consecutive frames (std over blocks / sqrt(blocks - 1));
the *noise floor* of a derivative statistic is the same statistic of a field with the
window mean's noise and no signal: the block fields' deviations from the mean with
balanced signs, summed over blocks and divided by their number.

The cone angle Psi0 (:func:`flux_sums`) is the planar rule (:mod:`granjet.fields.ejecta`)
in the meridian plane: the direction, from the downward axis, of the momentum the sheet
carries per unit time out of a closed surface of revolution around the disk (the planar
control box's side as the cylinder r = half width, its bottom the plane y = -depth; in a
box as small as small3d's the plane cuts the 3 d-thick disk, which moves Psi0 by 0.2 deg
against a surface below all of it, docs/round-jet.md), the contact stress across it
counted; the exit speed is that momentum flux over the mass flux. The cone (region) rule,
``psi0_region`` (:func:`cone_sums`), is the direction of the mass-weighted mean velocity
(``sum m u_r``, ``sum m u_y``) of the mobile grains beyond the disk's edge and lower than
its surface, both by D_jet/4 (the planar streams' margin), moving away from the axis; its
exit speed is the norm of that mean velocity.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from granjet.fields.coarse import block_error
from granjet.fields.ejecta import ejecta_margin
from granjet.fields.ejecta import flux_sums as ejecta_flux_sums

#: the raw sums of a bin: samples, mass, mass x (u_r, u_t, u_y), volume of grains,
#: contact virial trace (pressure x volume), mass x |v - u|^2 (pass 2)
SUMS = ("n", "m", "mur", "mut", "muy", "vol", "virial", "mdv2")


@dataclass(frozen=True)
class Grid:
    """Bins of (r, y): ``r_edges`` from 0 out, ``y_edges`` bottom to top, in d."""

    r_edges: np.ndarray
    y_edges: np.ndarray

    @classmethod
    def make(cls, r_max: float, y_lo: float, y_hi: float, bin_size: float) -> "Grid":
        """Bins of ``bin_size`` covering r < r_max and y_lo < y < y_hi, their y edges at
        multiples of ``bin_size`` (one of them the disk's surface y = 0)."""
        nr = max(1, int(math.ceil(r_max / bin_size - 1e-9)))
        lo = math.floor(y_lo / bin_size + 1e-9)
        ny = max(1, int(math.ceil(y_hi / bin_size - 1e-9)) - lo)
        return cls(bin_size * np.arange(nr + 1), bin_size * (lo + np.arange(ny + 1)))

    @property
    def r(self) -> np.ndarray:
        return 0.5 * (self.r_edges[1:] + self.r_edges[:-1])

    @property
    def y(self) -> np.ndarray:
        return 0.5 * (self.y_edges[1:] + self.y_edges[:-1])

    # the planar Grid's interface, for the comparisons of granjet.euler.compare: r is x,
    # and the axis is a symmetry line as a folded grid's x = 0 is
    @property
    def x(self) -> np.ndarray:
        return self.r

    folded = True

    @property
    def bin_size(self) -> float:
        return float(self.r_edges[1] - self.r_edges[0])

    def mesh(self):
        """(R, Y) of the bin centres, each shape (ny, nr)."""
        return np.meshgrid(self.r, self.y)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nr): fields are indexed [y, r], as the planar ones [y, x]."""
        return (len(self.y_edges) - 1, len(self.r_edges) - 1)

    @property
    def volumes(self) -> np.ndarray:
        """Annulus volumes ``pi (r_out^2 - r_in^2) dy`` of the bins, shape (ny, nr)."""
        ring = np.pi * np.diff(self.r_edges ** 2)
        return np.outer(np.diff(self.y_edges), ring)

    def index(self, r, y):
        """Flat bin index of each point, -1 outside the grid."""
        i = np.searchsorted(self.r_edges, r, side="right") - 1
        j = np.searchsorted(self.y_edges, y, side="right") - 1
        ny, nr = self.shape
        inside = (i >= 0) & (i < nr) & (j >= 0) & (j < ny)
        return np.where(inside, j * nr + i, -1)


def cylindrical(pos, vel):
    """(r, y, u_r, u_t, u_y) of points at ``pos`` (N, 3) moving at ``vel`` (N, 3), with y
    the axis (on the axis itself u_r is the speed across it, u_t 0)."""
    x, y, z = pos.T
    r = np.hypot(x, z)
    safe = np.where(r > 0, r, 1.0)
    cx, cz = np.where(r > 0, x / safe, 1.0), np.where(r > 0, z / safe, 0.0)
    ur = vel[:, 0] * cx + vel[:, 2] * cz
    ut = -vel[:, 0] * cz + vel[:, 2] * cx
    return r, y, ur, ut, vel[:, 1]


def frame_sums(grid: Grid, pos, vel, mass, radius, virial_trace=None, mean_field=None):
    """The raw sums (:data:`SUMS`, shape (len(SUMS), ny, nr)) of one frame's grains.

    ``virial_trace``: per grain, the trace of its contact virial (pressure x volume, sxx +
    syy + szz plus the disk's contact); ``mean_field``: a callable giving the mean (u_r,
    u_y) at (r, y), for the fluctuations (pass 2; without it ``mdv2`` is 0)."""
    r, y, ur, ut, uy = cylindrical(np.asarray(pos, float), np.asarray(vel, float))
    k = grid.index(r, y)
    ok = k >= 0
    k, m = k[ok], np.asarray(mass, float)[ok]
    size = grid.shape[0] * grid.shape[1]
    vol = 4.0 / 3.0 * np.pi * np.asarray(radius, float)[ok] ** 3
    vir = np.zeros(k.size) if virial_trace is None else np.asarray(virial_trace, float)[ok]
    if mean_field is not None:
        mr, my = mean_field(r[ok], y[ok])
        dv2 = (ur[ok] - mr) ** 2 + ut[ok] ** 2 + (uy[ok] - my) ** 2
    else:
        dv2 = np.zeros(k.size)
    cols = (np.ones(k.size), m, m * ur[ok], m * ut[ok], m * uy[ok], vol, vir, m * dv2)
    return np.stack([np.bincount(k, c, minlength=size) for c in cols]).reshape(
        (len(SUMS),) + grid.shape)


def fields_from_sums(grid: Grid, sums, frames: int, rho_jet: float, min_samples: int = 1,
                     target_width: float = 1.0) -> dict:
    """The fields (see the module docstring) of one set of raw sums over ``frames``."""
    s = dict(zip(SUMS, sums))
    vf = grid.volumes * frames
    valid = s["n"] >= min_samples
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.where(valid, s["m"], np.nan)
        ur, ut, uy = s["mur"] / m, s["mut"] / m, s["muy"] / m
        density = m / vf
        kinetic = s["mdv2"] / vf / 3.0  # (K_rr + K_tt + K_yy) / 3, grain mass U0^2 / d^3
        contact = -s["virial"] / vf / 3.0
        temperature = np.where(valid, kinetic / rho_jet, np.nan)
        pressure = np.where(valid, (contact + kinetic) / rho_jet, np.nan)
    div, vort = derivatives(grid, ur, uy)
    return dict(u_r=ur, u_t=ut, u_y=uy, speed=np.hypot(ur, uy), density=density,
                packing_fraction=np.where(valid, s["vol"] / vf, np.nan),
                temperature=temperature, pressure=pressure,
                divergence=div * target_width, vorticity=vort * target_width,
                valid=valid)


def derivatives(grid: Grid, ur, uy):
    """(divergence, azimuthal vorticity) of the mean field, in U0/d: ``(1/r) d(r u_r)/dr
    + du_y/dy`` and ``du_r/dy - du_y/dr``, centred differences between bin centres."""
    r, y = grid.r, grid.y
    if len(r) < 2 or len(y) < 2:
        nan = np.full(grid.shape, np.nan)
        return nan, nan
    d_rur = np.gradient(r[None, :] * ur, r, axis=1)
    div = d_rur / r[None, :] + np.gradient(uy, y, axis=0)
    vort = np.gradient(ur, y, axis=0) - np.gradient(uy, r, axis=1)
    return div, vort


def mean_field(grid: Grid, ur, uy):
    """A callable (r, y) -> (u_r, u_y): the mean field, linear between bin centres (and
    constant beyond the outermost ones); where a neighbour bin is empty, the bin's own
    value; outside any valid bin, 0 (a sample there has no mean to be compared with: it
    counts wholly as agitation in a bin no field is reported for)."""
    filled_r, filled_y = _fill(ur), _fill(uy)
    axes = (grid.y, grid.r)
    if len(grid.r) < 2 or len(grid.y) < 2:
        def one(r, y):
            k = grid.index(r, y)
            return filled_r.ravel()[k], filled_y.ravel()[k]
        return one
    fr = RegularGridInterpolator(axes, filled_r, bounds_error=False, fill_value=None)
    fy = RegularGridInterpolator(axes, filled_y, bounds_error=False, fill_value=None)

    def at(r, y):
        pts = np.column_stack([np.clip(y, axes[0][0], axes[0][-1]),
                               np.clip(r, axes[1][0], axes[1][-1])])
        return fr(pts), fy(pts)
    return at


def _fill(field):
    """NaN bins replaced by the mean of their valid neighbours (repeatedly), else 0."""
    out = np.array(field, float)
    for _ in range(3):
        bad = ~np.isfinite(out)
        if not bad.any():
            break
        padded = np.pad(out, 1, constant_values=np.nan)
        stack = np.stack([padded[1 + dy:padded.shape[0] - 1 + dy, 1 + dx:padded.shape[1] - 1 + dx]
                          for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx])
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN neighbourhoods
            near = np.nanmean(stack, axis=0)
        out = np.where(bad, near, out)
    return np.where(np.isfinite(out), out, 0.0)


# -- the cone ------------------------------------------------------------------------------

def cone_sums(pos, vel, mass, target_width: float, jet_width: float, mobile=None):
    """(sum m, sum m u_r, sum m u_y) of the grains of the outgoing sheet: beyond the disk's
    edge and lower than its surface, both by the planar streams' margin D_jet/4
    (:data:`granjet.fields.ejecta.EJECTA_MARGIN`), moving away from the axis."""
    r, y, ur, _, uy = cylindrical(np.asarray(pos, float), np.asarray(vel, float))
    margin = ejecta_margin(jet_width)
    sel = (r > 0.5 * target_width + margin) & (y < -margin) & (ur > 0)
    if mobile is not None:
        sel &= mobile
    m = np.asarray(mass, float)[sel]
    return np.array([m.sum(), (m * ur[sel]).sum(), (m * uy[sel]).sum()])


def meridian_virial(pos, virial) -> np.ndarray:
    """Each grain's contact virial (pressure x volume, LAMMPS's ``(xx, yy, zz, xy, xz,
    yz)``, y the axis) in the meridian plane: ``(S_rr, S_yy, S_ry)``, shape (N, 3), with
    ``e_r = (x, 0, z)/r`` (on the axis itself e_r = e_x)."""
    x, _, z = np.asarray(pos, float).T
    v = np.asarray(virial, float)
    r = np.hypot(x, z)
    safe = np.where(r > 0, r, 1.0)
    cx, cz = np.where(r > 0, x / safe, 1.0), np.where(r > 0, z / safe, 0.0)
    s_rr = cx * cx * v[:, 0] + 2.0 * cx * cz * v[:, 4] + cz * cz * v[:, 2]
    s_ry = cx * v[:, 3] + cz * v[:, 5]
    return np.column_stack([s_rr, v[:, 1], s_ry])


def flux_sums(pos, vel, mass, types, virial, half_width: float, depth: float, top: float,
              strip: float = 2.0) -> np.ndarray:
    """The round jet's sheet's outflow from the closed surface made of the cylinder ``r =
    half_width`` (``-depth <= y <= top``) and the plane ``y = -depth`` (``r <=
    half_width``), in one frame, per unit time: the planar
    :func:`granjet.fields.ejecta.flux_sums` in the meridian plane, with ``(x, y)`` ->
    ``(r, y)``, ``(v_x, v_y)`` -> ``(u_r, u_y)`` and the contact virial ``(S_rr, S_yy,
    S_ry)`` (:func:`meridian_virial` of the dump's six components ``virial``, pressure x
    volume, negative in compression, the disk's contact included). A grain within
    ``strip/2`` of the surface carries across it, summed over all azimuths, mass ``m u_n /
    strip``, radial momentum ``(m u_r u_n - S_rn) / strip`` and axial momentum ``(m u_y
    u_n - S_yn) / strip`` (a shell of thickness ``strip`` holds ``strip`` x the surface
    integral), so Psi0 = atan2(F_r, -F_y) and the exit speed |F| / Mdot. Mobile grains
    (type 1) only. Shape (2, len(STREAM_SUMS)): row 0 the sheet, row 1 empty (the planar
    left sheet).

    The axial momentum flux is the same through any such surface enclosing the disk in a
    steady flow (nothing else acts); the radial one is so where no hoop stress acts
    between the two surfaces (the radial momentum of a cylindrical frame has the sources
    ``(sigma_tt + rho <u_t^2>) / r`` per volume): in the free sheet, flying straight and
    without azimuthal agitation, it is, and not inside the dense flow on the disk."""
    r, y, ur, _, uy = cylindrical(np.asarray(pos, float), np.asarray(vel, float))
    return ejecta_flux_sums(np.column_stack([r, y]), np.column_stack([ur, uy]),
                            np.asarray(mass, float), types, meridian_virial(pos, virial),
                            half_width, depth, top, strip)


def cone_angle(sums) -> tuple[float, float]:
    """(Psi0 in degrees from the downward axis, exit speed in U0) of :func:`cone_sums`."""
    m, mur, muy = sums
    if m <= 0:
        return math.nan, math.nan
    return math.degrees(math.atan2(mur, -muy)), math.hypot(mur, muy) / m


@dataclass(frozen=True)
class Cone:
    psi0_deg: float
    psi0_err_deg: float
    exit_speed: float
    exit_speed_err: float
    samples: int


def cone_from_blocks(block_sums, samples: int = 0) -> Cone:
    """The cone's angle and exit speed from the window's sums, errors over the blocks'."""
    block_sums = np.asarray(block_sums, float)
    psi, speed = cone_angle(block_sums.sum(axis=0))
    per = [cone_angle(b) for b in block_sums]
    return Cone(psi, block_error([p for p, _ in per]), speed,
                block_error([s for _, s in per]), samples)


# -- statistics and floors -------------------------------------------------------------------

def noise_floor_field(block_fields: list[np.ndarray]) -> np.ndarray:
    """A field with the noise of the blocks' mean and no signal: the blocks' deviations
    from their mean, with balanced signs (+ - + - ...), summed and divided by their
    number (for an odd number the last block is left out)."""
    n = len(block_fields) - len(block_fields) % 2
    stack = np.stack(block_fields[:n])
    signs = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)[:, None, None]
    return np.sum(signs * (stack - stack.mean(axis=0)), axis=0) / n
