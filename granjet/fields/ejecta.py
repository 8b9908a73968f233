"""The ejecta angle Psi0: the direction of the two outgoing streams.

Two estimators. **Flux** (the headline, :func:`flux_sums`): the momentum the two sheets
carry out of the control box around the target (:func:`granjet.fields.budget.control_box`:
its sides and bottom, half a jet width inside the simulation box), per unit time, the
contact stress across the box's sides counted: ``Psi0 = atan2(F_x, -F_y)`` with ``F_x``
the outward x-momentum flux (left sheet mirrored) and ``F_y`` the y-momentum flux through
the sides and the bottom, and the exit speed ``|F| / Mdot``. In a steady flow with no
force outside the target these fluxes are the same through any such box (what the
target's force balances), so the estimate does not depend on where the box is: measured
on the D_jet = 10 d jet, 50.95, 51.06 and 50.85 deg with the box's side at 1.25 and 2.5
D_jet and its bottom at 2.5 (2026-12-17; docs/results.md).

**Region** (:func:`stream_sums`, ``psi0_region_deg``): the direction of the mean
velocity of the grains inside a region past the target. It weights each grain by how
long it stays in the region, not by what it carries out, so it depends on the region:
45.3, 50.2 and 46.3 deg on the same three boxes. It was granjet's Psi0 before.

The region's streams are the grains that have passed the target: beyond its edge by a margin
(``|x| > D_tar/2 + margin``), below its surface by the same margin (``y < -margin``),
mobile (type 1) and moving away from the axis (``sign(x) vx > 0``). Without gravity they
fly straight once there, so the direction of their mean velocity (mass-weighted) is the
sheet's asymptotic direction. Psi0 is its angle from the downward jet axis -y, with the
left stream mirrored onto the right one: ``Psi0 = atan2(sum m |vx|, -sum m vy)``.

The margin defaults to D_jet/4: far enough from the edge that the streams have turned
(the free streamlines straighten within about half a jet width), near enough that the
streams are still in the box. The criterion misses sheets that do not go below the
target surface, i.e. Psi0 close to 90 deg (D_tar/D_jet >~ 5).
"""

from __future__ import annotations

import math

import numpy as np

from granjet.fields.budget import NORMALS, control_box, strips
from granjet.fields.coarse import FrameAnalysis, Results, block_error, correlated_error

#: the streams' margin beyond the target's edge and below its surface, in D_jet
EJECTA_MARGIN = 0.25


def ejecta_margin(jet_width: float) -> float:
    """The margin (d) of the streams of a jet ``jet_width`` d wide (the module docstring)."""
    return EJECTA_MARGIN * float(jet_width)


STREAM_SUMS = ("count", "mass", "mvx_out", "mvy")
"""Per side (right, left): grain samples, mass, outward momentum sign(x) m vx, m vy."""


def stream_sums(pos, vel, mass, types, target_width, margin) -> np.ndarray:
    """Raw sums over the grains of the two outgoing streams of one frame.

    Parameters
    ----------
    pos, vel : ndarray, shape (N, 2)
        Positions (d) and velocities (U0).
    mass : ndarray, shape (N,)
    types : ndarray, shape (N,)
        Grain types; only type 1 (mobile) grains count.
    target_width : float
        D_tar in d.
    margin : float
        Distance past the target edge and below its surface, in d.

    Returns
    -------
    ndarray, shape (2, len(STREAM_SUMS))
        Row 0 the right stream (x > 0), row 1 the left one.
    """
    x, y = pos[:, 0], pos[:, 1]
    side = np.sign(x)
    vx_out = side * vel[:, 0]
    sel = ((np.abs(x) > 0.5 * target_width + margin) & (y < -margin) & (vx_out > 0)
           & (np.asarray(types) == 1))
    out = np.zeros((2, len(STREAM_SUMS)))
    for row, s in enumerate((1.0, -1.0)):
        k = sel & (side == s)
        m = mass[k]
        out[row] = (k.sum(), m.sum(), (m * vx_out[k]).sum(), (m * vel[k, 1]).sum())
    return out


def flux_sums(pos, vel, mass, types, virial, half_width: float, depth: float, top: float,
              strip: float = 2.0) -> np.ndarray:
    """The two sheets' outflow from the control box ``|x| <= half_width``, ``-depth <= y
    <= top`` in one frame, per unit time, shaped like :func:`stream_sums` (row 0 the right
    sheet: the right side and the bottom's x > 0; row 1 the left): grains in the strips,
    mass flux, outward x-momentum flux ``sign(x) (m v_x v_n - S_xn)`` and y-momentum flux
    ``m v_y v_n - S_yn``. A grain within ``strip/2`` of a side carries across it ``m v_n /
    strip`` (the strips of :func:`granjet.fields.budget.strips`, the box budgets' own);
    ``virial`` is ``(sxx, syy, sxy)``, pressure x area, negative in compression; mobile
    grains (type 1) only. A round jet's sheet is summed by the same function in its
    meridian plane (:func:`granjet.fields.axisym.flux_sums`)."""
    x, y = pos[:, 0], pos[:, 1]
    vx, vy = vel[:, 0], vel[:, 1]
    sxx, syy, sxy = virial[:, 0], virial[:, 1], virial[:, 2]
    mobile = np.asarray(types) == 1
    at = strips(x, y, half_width, depth, top, strip)
    out = np.zeros((2, len(STREAM_SUMS)))
    for kind in ("side", "bottom"):
        for row, (sign, side) in enumerate(((1.0, "right"), (-1.0, "left"))):
            face = side if kind == "side" else "bottom"
            k = at[face] & mobile & (np.sign(x) == sign)
            m = mass[k]
            nx, ny = NORMALS[face]
            vn = vx[k] * nx + vy[k] * ny
            fx = sign * (m * vx[k] * vn - (sxx[k] * nx + sxy[k] * ny))
            fy = m * vy[k] * vn - (sxy[k] * nx + syy[k] * ny)
            out[row] += (k.sum(), np.sum(m * vn) / strip, fx.sum() / strip, fy.sum() / strip)
    return out


def speed_from_sums(sums: np.ndarray) -> float:
    """Speed of the streams' mean velocity, in U0, from stream sums (NaN if empty)."""
    count, mass, mvx, mvy = sums
    if count == 0:
        return math.nan
    return math.hypot(mvx, mvy) / mass


def angle_from_sums(sums: np.ndarray) -> float:
    """Psi0 in radians from stream sums of shape (len(STREAM_SUMS),) (NaN if empty)."""
    count, _, mvx, mvy = sums
    if count == 0:
        return math.nan
    return math.atan2(mvx, -mvy)


class EjectaAngle(FrameAnalysis):
    """Ejecta angle Psi0 of the two outgoing streams, with a block-average error bar.

    Parameters
    ----------
    frames : sequence of Frame
    target_width : float
        D_tar in d.
    jet_width : float
        D_jet in d.
    margin : float, optional
        Past the target edge and below its surface, in d; default D_jet/4.
    blocks : int
        Blocks of frames for the error bar.

    Attributes
    ----------
    results.psi0 : float
        Both streams together, radians from the downward axis.
    results.psi0_deg, results.psi0_err_deg : float
        The same and its error bar, degrees: the largest of the block error
        (``psi0_err_blocks_deg``: std over blocks / sqrt(blocks - 1), what granjet quoted
        before), half the sheets' difference (``psi0_err_sheets_deg``) and the per-frame
        series' correlation-time error (``psi0_err_frames_deg``), see :data:`ERROR_RULE`.
    results.psi0_err_lower_bound : bool
        Whether that error is only a lower bound: the frame series is too short to
        measure its own correlation time (or there is none).
    results.psi0_right_deg, results.psi0_left_deg : float
        Each stream alone (a symmetry check), degrees.
    results.block_psi0_deg : list of float
    results.exit_speed, results.exit_speed_err : float
        Speed of the streams' mean velocity (the exit speed; U0 in a perfect fluid), in
        U0, and its error by the same rule (``exit_speed_err_blocks``, ``_sheets``,
        ``_frames``).
    results.samples : int
        Grain samples in the streams over all frames.
    results.sums : ndarray, shape (blocks, 2, len(STREAM_SUMS))
    """

    def __init__(self, frames, target_width, jet_width, margin=None, blocks=4, box=None):
        super().__init__(frames, blocks)
        self.target_width = float(target_width)
        self.margin = ejecta_margin(jet_width) if margin is None else float(margin)
        #: with the simulation box: the flux estimator through the control box inside it
        self.control = None if box is None else control_box(target_width, jet_width, box)

    def _prepare(self):
        self._sums = np.zeros((self.n_blocks, 2, len(STREAM_SUMS)))
        self._frame_sums = []

    def _single_frame(self):
        f = self._frame
        if self.control is None:
            s = stream_sums(f.pos, f.vel, f.mass, f.types, self.target_width, self.margin)
        else:
            s = flux_sums(f.pos, f.vel, f.mass, f.types, f.virial, *self.control)
        self._sums[self._block] += s
        self._frame_sums.append(s)

    def _conclude(self):
        self._results = ejecta_results(self._sums, self.margin, self.n_frames,
                                       frame_sums=np.array(self._frame_sums),
                                       method="region" if self.control is None else "flux")


#: How the quoted errors of Psi0 and the exit speed are made (summary.json's
#: definitions). Blocks of one run are a few D_tar/U0 long, so their scatter understates
#: the error (default run: +-0.034 deg from the blocks, while its two sheets differ by
#: 0.53 deg and reruns scatter by 0.3 deg). What the blocks miss is the flow's own slow
#: fluctuation, not the packing: on the small jet (seed 7) run for 24 D_tar/U0 with its
#: 36 d packing fed over and over, successive 3 D_tar/U0 windows scatter by 0.65 deg, as
#: seeds do (0.67), and windows of 1, 2, 3, 6 D_tar/U0 by 0.93, 0.77, 0.65, 0.59 deg (not
#: as 1/sqrt(length)); the per-frame series' correlation time over the 24 is 13 frames
#: (1.3 D_tar/U0), while a 30-frame window reads 2-3. A window a few correlation times
#: long cannot measure its own error; the frames' estimate then says so
#: (``psi0_err_lower_bound``, :func:`granjet.fields.coarse.correlated_error`'s
#: ``converged``) and replicas (``granjet run --replicas``) give the error to quote.
ERROR_RULE = ("the largest of: the block error (std over blocks / sqrt(blocks - 1), "
              "_err_blocks); half the difference of the right and left sheets (_err_sheets: "
              "two estimates made of different grains, so the mean of the two has that "
              "error if they are independent); and, with per-frame sums, the "
              "integrated-autocorrelation error of the per-frame series (_err_frames, "
              "granjet.fields.correlated_error, linearised about the mean, corrected for "
              "the series' finite length); psi0_err_lower_bound is true where that series "
              "is too short to measure its own correlation time (shorter than about 20 of "
              "them, or absent): the error is then a lower bound and replicas give the "
              "error to quote")


def _psi0_and_speed_errors(sums: np.ndarray, frame_sums) -> dict:
    """The estimates of :data:`ERROR_RULE` for Psi0 (deg) and the exit speed (U0), and
    the quoted (largest) ones, from per-block sums (blocks, 2, k) and per-frame sums
    (frames, 2, k) or None."""
    total = sums.sum(axis=0)
    blocks = [math.degrees(angle_from_sums(b.sum(axis=0))) for b in sums]
    speeds = [speed_from_sums(b.sum(axis=0)) for b in sums]
    out = {"psi0_err_blocks_deg": block_error(blocks),
           "psi0_err_sheets_deg": 0.5 * abs(math.degrees(angle_from_sums(total[0])
                                                         - angle_from_sums(total[1]))),
           "exit_speed_err_blocks": block_error(speeds),
           "exit_speed_err_sheets": 0.5 * abs(speed_from_sums(total[0])
                                              - speed_from_sums(total[1])),
           "psi0_err_frames_deg": math.nan, "exit_speed_err_frames": math.nan,
           "psi0_tau_frames": math.nan, "psi0_err_lower_bound": True}
    if frame_sums is not None and len(frame_sums) >= 4:
        f = np.asarray(frame_sums, float).sum(axis=1)       # (frames, k): both sheets
        m, mvx, mvy = f[:, 1], f[:, 2], f[:, 3]
        X, Y, M = mvx.mean(), mvy.mean(), m.mean()
        r2 = X * X + Y * Y
        if M > 0 and r2 > 0:
            # the per-frame series whose mean moves Psi0 and the speed as their ratios
            # of means do, to first order (the delta method)
            z_psi = (-Y * mvx + X * mvy) / r2
            s = math.sqrt(r2) / M
            z_speed = (X * mvx + Y * mvy) / (s * M * M) - s * m / M
            ce = correlated_error(z_psi)
            out.update(psi0_err_frames_deg=math.degrees(ce["err"]), psi0_tau_frames=ce["tau"],
                       exit_speed_err_frames=correlated_error(z_speed)["err"],
                       psi0_err_lower_bound=not ce["converged"])
    for key in ("psi0_err", "exit_speed_err"):
        unit = "_deg" if key == "psi0_err" else ""
        parts = [out[f"{key}_{k}{unit}"] for k in ("blocks", "sheets", "frames")]
        parts = [v for v in parts if math.isfinite(v)]
        out[f"{key}{unit}"] = max(parts) if parts else math.nan
    return out


def ejecta_results(sums, margin: float, n_frames: int, frame_sums=None,
                   method: str = "region") -> Results:
    """:class:`EjectaAngle`'s results from per-block stream sums, shape (blocks, 2,
    len(STREAM_SUMS)), however they were summed (over dump frames, or in the engine:
    :mod:`granjet.fields.insitu`); ``margin`` in d. ``frame_sums``, shape (frames, 2,
    len(STREAM_SUMS)), the same per frame where they were kept (dump frames), adds the
    correlation-time estimate to the errors (:data:`ERROR_RULE`)."""
    sums = np.asarray(sums, float)
    total = sums.sum(axis=0)
    both = angle_from_sums(total.sum(axis=0))
    blocks = [math.degrees(angle_from_sums(b.sum(axis=0))) for b in sums]
    errors = _psi0_and_speed_errors(sums, frame_sums)
    return Results(
        exit_speed=speed_from_sums(total.sum(axis=0)), exit_speed_err=errors["exit_speed_err"],
        psi0=both, psi0_deg=math.degrees(both), psi0_err_deg=errors["psi0_err_deg"],
        **{k: v for k, v in errors.items() if k not in ("psi0_err_deg", "exit_speed_err")},
        psi0_right_deg=math.degrees(angle_from_sums(total[0])),
        psi0_left_deg=math.degrees(angle_from_sums(total[1])),
        block_psi0_deg=blocks, samples=int(total[:, 0].sum()), margin=float(margin),
        sums=sums.copy(), n_frames=int(n_frames), method=method)


def sheet_thickness(density, ux, uy, grid, psi0_deg: float, target_width: float,
                    jet_width: float, distance: float = 0.5, reach: float = 1.0) -> dict:
    """The outgoing sheet's thickness and mass flux across a cut, from the mean fields.

    The cut is the normal to the sheet's direction Psi0 through the point ``distance``
    D_jet from the target's edge (x, y) = (D_tar/2, 0) along that direction, ``reach``
    D_jet to either side (the default box, 1.25 D_jet beside and below the target, holds
    it); along it the fields are read bilinearly, the sheet of each side (the left one
    mirrored) in turn.

    Parameters
    ----------
    density, ux, uy : ndarray, shape grid.shape
        Mass density over rho_jet, and the mean velocity (U0); NaN bins hold no grains.
    grid : :class:`granjet.fields.coarse.Grid`
    psi0_deg : float
    target_width, jet_width : float
        D_tar and D_jet, in d.
    distance, reach : float
        Where the cut is, in D_jet from the edge along the sheet, and its half length.

    Returns
    -------
    dict
        ``thickness``: the sheet's equivalent thickness at the jet's density,
        ``integral of rho/rho_jet dn``, in D_jet (per side: mass conservation at a uniform
        speed u_exit makes it ``1 / (2 u_exit)``); ``flux``: its mass flux across the
        cut, ``integral of rho u.t dn / (rho_jet U0 D_jet)`` (1/2 per side in a steady jet
        that loses no grains); both the mean of the sides, NaN if the cut leaves the grid.
    """
    from scipy.interpolate import RegularGridInterpolator

    psi = math.radians(psi0_deg)
    if not math.isfinite(psi):
        return {"thickness": math.nan, "flux": math.nan}
    t = np.array([math.sin(psi), -math.cos(psi)])      # along the right sheet
    n = np.array([math.cos(psi), math.sin(psi)])       # across it
    centre = np.array([0.5 * target_width, 0.0]) + distance * jet_width * t
    h = 0.25 * grid.bin_size
    s = np.arange(-reach * jet_width, reach * jet_width + h, h)
    points = centre + s[:, None] * n
    sides = [points] if grid.folded else [points, points * np.array([-1.0, 1.0])]
    out = {"thickness": [], "flux": []}
    x, y = grid.x, grid.y
    rho = np.nan_to_num(np.asarray(density, float))
    fields = {"rho": rho, "mx": np.nan_to_num(rho * np.asarray(ux, float)),
              "my": np.nan_to_num(rho * np.asarray(uy, float))}
    interpolators = {name: RegularGridInterpolator((y, x), f) for name, f in fields.items()}
    for k, pts in enumerate(sides):
        if not (np.all((pts[:, 0] >= x[0]) & (pts[:, 0] <= x[-1]))
                and np.all((pts[:, 1] >= y[0]) & (pts[:, 1] <= y[-1]))):
            return {"thickness": math.nan, "flux": math.nan}
        read = {name: f(pts[:, ::-1]) for name, f in interpolators.items()}
        sign = 1.0 if k == 0 else -1.0  # the left sheet's along-direction is mirrored
        along = sign * read["mx"] * t[0] + read["my"] * t[1]
        out["thickness"].append(np.trapezoid(read["rho"], s) / jet_width)
        out["flux"].append(np.trapezoid(along, s) / jet_width)
    return {k: float(np.mean(v)) for k, v in out.items()}
