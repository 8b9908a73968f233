"""Budgets through the sides of a control box around the target: the mass, y-momentum and
energy the grains carry in and out, with the work of the contact stress across the sides.

The box is ``|x| <= half_width``, ``-depth <= y <= top``: the jet enters through its top
(below the flux line, where the feed no longer holds it) and leaves through its sides and
bottom, in the two sheets and whatever scatters off them. In a frame, a grain within
``w/2`` of a side (and within the side's extent) carries across it, per unit time,

* mass ``m v_n / w``;
* y-momentum ``(m v_y v_n - S_yn) / w``;
* energy ``(m v_n (|v|^2/2 + r^2 omega^2/4) - (S . v)_n) / w`` (a disk's rotational energy
  is ``m r^2 omega^2 / 4``),

with ``n`` the side's outward normal and ``S`` the grain's contact virial from the dump
(pressure x area, negative in compression: ``docs/method.md``). Summed over the sides:
the net outflow. In a steady state the net mass outflow is zero, the net y-momentum
outflow is the force the target exerts on the grains (it is inside the box; nothing else
acts), and the net energy inflow is what the contacts dissipate inside the box: a fixed
frictionless target does no work.

Known answers (``tests/test_budget.py``): a rigid column of grains crossing the box at U0
carries as much mass, momentum and energy out as in, under any uniform stress.
"""

from __future__ import annotations

import math

import numpy as np

from granjet.fields.coarse import FrameAnalysis, Results, block_error, correlated_error

#: the quantities summed per frame and side: mass, y-momentum and energy outflow
#: (translation, rotation, and the contact stress's work), and the grains counted
BUDGET_SUMS = ("mass", "momentum_y", "energy_translation", "energy_rotation",
               "energy_stress", "grains")
#: the box's sides, in the order of their sums; their outward normals
SIDES = ("top", "right", "bottom", "left")
NORMALS = {"top": (0.0, 1.0), "right": (1.0, 0.0), "bottom": (0.0, -1.0),
            "left": (-1.0, 0.0)}


def control_box(target_width: float, jet_width: float, box) -> tuple[float, float, float]:
    """The default control box of a run: (half width, depth, top), in d.

    Its sides lie half a jet width inside the simulation box's sides and bottom (the
    sheets cross them there before the box edge removes them), and its top 2 D_jet above
    the target: half way to the feed's flux line at 4 D_jet, where the jet is free and
    the Euler pressure is 1e-3 of p_max.
    """
    xlo, xhi, ylo, _ = (float(v) for v in box)
    half = min(-xlo, xhi) - 0.5 * jet_width
    depth = -ylo - 0.5 * jet_width
    return half, depth, 2.0 * jet_width


def strips(x, y, half_width: float, depth: float, top: float, strip: float) -> dict:
    """The grains that cross each side of the box ``|x| <= half_width``, ``-depth <= y <=
    top`` (d) in a frame: {side: boolean mask} for :data:`SIDES` (outward normals
    :data:`NORMALS`), a grain within ``strip/2`` of a side and within the side's extent.
    The one selection of the box's budgets (:func:`side_sums`) and of the sheets' momentum
    flux (:func:`granjet.fields.ejecta.flux_sums`; in a round jet's meridian plane x is the
    distance r from the axis, and the left side is empty)."""
    h = 0.5 * strip
    inside_x = np.abs(x) <= half_width
    inside_y = (y >= -depth) & (y <= top)
    return {"top": (np.abs(y - top) < h) & inside_x,
            "bottom": (np.abs(y + depth) < h) & inside_x,
            "right": (np.abs(x - half_width) < h) & inside_y,
            "left": (np.abs(x + half_width) < h) & inside_y}


def side_sums(pos, vel, omega, radius, mass, virial, half_width: float, depth: float,
              top: float, strip: float) -> np.ndarray:
    """The outflow through each side of the box in one frame, shape (4, len(BUDGET_SUMS)).

    Parameters
    ----------
    pos, vel : ndarray, shape (N, 2)
        Positions (d) and velocities (U0).
    omega, radius, mass : ndarray, shape (N,)
    virial : ndarray, shape (N, 3)
        ``(sxx, syy, sxy)``, pressure x area, negative in compression.
    half_width, depth, top : float
        The box ``|x| <= half_width``, ``-depth <= y <= top`` (d).
    strip : float
        Width ``w`` (d) of the strip about each side whose grains cross it.
    """
    x, y = pos[:, 0], pos[:, 1]
    vx, vy = vel[:, 0], vel[:, 1]
    sxx, syy, sxy = virial[:, 0], virial[:, 1], virial[:, 2]
    out = np.zeros((len(SIDES), len(BUDGET_SUMS)))
    at = strips(x, y, half_width, depth, top, strip)
    ke = 0.5 * (vx * vx + vy * vy)
    rot = 0.25 * radius * radius * omega * omega
    for k, side in enumerate(SIDES):
        sel = at[side]
        nx, ny = NORMALS[side]
        vn = vx[sel] * nx + vy[sel] * ny
        m = mass[sel]
        s_yn = sxy[sel] * nx + syy[sel] * ny             # (S n)_y
        sv_n = (sxx[sel] * vx[sel] + sxy[sel] * vy[sel]) * nx \
            + (sxy[sel] * vx[sel] + syy[sel] * vy[sel]) * ny   # (S v) . n
        out[k] = (np.sum(m * vn), np.sum(m * vy[sel] * vn - s_yn),
                  np.sum(m * vn * ke[sel]), np.sum(m * vn * rot[sel]), -np.sum(sv_n),
                  sel.sum() * strip)
    return out / strip


class ControlBudget(FrameAnalysis):
    """Mass, momentum and energy budgets of the control box (see the module).

    Parameters
    ----------
    frames : sequence of frames
        Dump frames (positions, velocities, angular velocities, radii, masses, virials).
    target_width, jet_width : float
        D_tar and D_jet, in d.
    box : sequence of 4 float
        The simulation box (xlo, xhi, ylo, yhi), d: the control box lies inside it
        (:func:`control_box`).
    strip : float
        Width of the strip about each side, d (default: 2 d, two grain diameters).
    blocks : int

    Attributes
    ----------
    results.sums : ndarray, shape (blocks, 4, len(BUDGET_SUMS))
        Per block and side, the outflow summed over the block's frames.
    results.frames_per_block : ndarray
    results.inflow_mass, results.inflow_energy : float
        Through the top, per unit time (grain mass x U0 / d and x U0^3 / d).
    results.mass_out_over_in, results.energy_out_over_in : float
        Through the sides and bottom over through the top, with errors ``_err``: the
        larger of the block error (``_err_blocks``) and the per-frame series' error with
        its correlation time (``_err_frames``, :func:`budget_results`).
    results.momentum_out : float
        The net y-momentum outflow of the box (the target's force on the grains in a
        steady state), grain mass x U0^2 / d, with its error (as above).
    results.momentum_out_sides : float
        The same through the sides and bottom alone (the top's inflow left out: the
        engine knows it better, see :func:`granjet.analysis.pipeline._budget_numbers`).
    results.momentum_per_mass_out : float
        That over the mass outflow through the sides and bottom (U0): what a unit of
        mass carries out, whose block error does not hold the blocks' varying mass
        outflow.
    results.dissipation : float
        Net energy inflow over the energy inflow through the top (0: nothing dissipated),
        with its error (as above).
    results.half_width, results.depth, results.top, results.strip : float
    """

    def __init__(self, frames, target_width, jet_width, box, strip: float = 2.0,
                 blocks: int = 4):
        super().__init__(frames, blocks)
        self.half_width, self.depth, self.top = control_box(target_width, jet_width, box)
        self.strip = float(strip)

    def _prepare(self):
        self._sums = np.zeros((self.n_blocks, len(SIDES), len(BUDGET_SUMS)))
        self._frame_sums = []

    def _single_frame(self):
        f = self._frame
        s = side_sums(f.pos, f.vel, f.omega, f.radius, f.mass, f.virial, self.half_width,
                      self.depth, self.top, self.strip)
        self._sums[self._block] += s
        self._frame_sums.append(s)

    def _conclude(self):
        self._results = budget_results(self._sums, self.frames_per_block,
                                       frame_sums=np.array(self._frame_sums))
        self._results.update(half_width=self.half_width, depth=self.depth, top=self.top,
                             strip=self.strip)


def _numbers(s: np.ndarray, frames: int) -> dict:
    """The budget's numbers from sums over ``frames`` frames, shape (4, len(BUDGET_SUMS))."""
    per = s / max(frames, 1)
    mass, mom = BUDGET_SUMS.index("mass"), BUDGET_SUMS.index("momentum_y")
    energy = [BUDGET_SUMS.index(k) for k in ("energy_translation", "energy_rotation",
                                             "energy_stress")]
    top, rest = per[0], per[1:]
    m_in = -top[mass]
    e_in = -top[energy].sum()
    e_out = rest[:, energy].sum()
    with np.errstate(divide="ignore", invalid="ignore"):
        return {"inflow_mass": m_in, "inflow_energy": e_in,
                "mass_out_over_in": rest[:, mass].sum() / m_in,
                "energy_out_over_in": e_out / e_in,
                "momentum_out": per[:, mom].sum(),
                "momentum_out_sides": rest[:, mom].sum(),
                "momentum_per_mass_out": rest[:, mom].sum() / rest[:, mass].sum(),
                "dissipation": (e_in - e_out) / e_in,
                "energy_out_rotation": rest[:, energy[1]].sum() / e_in,
                "energy_out_stress": rest[:, energy[2]].sum() / e_in}


#: the budget's numbers that get errors
ERROR_KEYS = ("mass_out_over_in", "energy_out_over_in", "momentum_out", "momentum_out_sides",
              "momentum_per_mass_out", "dissipation")


def _frame_series(frame_sums, total: dict) -> dict:
    """Per key of :data:`ERROR_KEYS`, the per-frame series whose mean moves that number
    as the ratio of means does, to first order (the delta method: for R = A/B, ``(a_i -
    R b_i) / mean(b)``), from per-frame sums (frames, 4, len(BUDGET_SUMS))."""
    f = np.asarray(frame_sums, float)
    mass, mom = BUDGET_SUMS.index("mass"), BUDGET_SUMS.index("momentum_y")
    energy = [BUDGET_SUMS.index(k) for k in ("energy_translation", "energy_rotation",
                                             "energy_stress")]
    m_in, m_out = -f[:, 0, mass], f[:, 1:, mass].sum(axis=1)
    e_in, e_out = -f[:, 0][:, energy].sum(axis=1), f[:, 1:][:, :, energy].sum(axis=(1, 2))
    p_sides = f[:, 1:, mom].sum(axis=1)

    def ratio(a, b, r):
        return (a - r * b) / b.mean()

    energy_ratio = ratio(e_out, e_in, total["energy_out_over_in"])
    return {"mass_out_over_in": ratio(m_out, m_in, total["mass_out_over_in"]),
            "energy_out_over_in": energy_ratio,
            "dissipation": -energy_ratio,
            "momentum_out": f[:, :, mom].sum(axis=1),
            "momentum_out_sides": p_sides,
            "momentum_per_mass_out": ratio(p_sides, m_out, total["momentum_per_mass_out"])}


def budget_results(sums, frames_per_block, frame_sums=None) -> Results:
    """:class:`ControlBudget`'s results from its per-block sums and, if given, its
    per-frame sums (frames, 4, len(BUDGET_SUMS)).

    Each number's error ``_err`` is the larger of the scatter of its block values
    (``_err_blocks``) and the error of the mean of its per-frame series with that
    series' correlation time (``_err_frames``, :func:`granjet.fields.coarse.correlated_error`;
    NaN without frame sums or with fewer than 4 frames): four blocks' scatter is itself
    uncertain by ~40 % and reads low as often as high (20 d, two seeds: the dissipated
    fraction 0.440 and 0.462 against a block error of 0.003; the frames' error, 0.0075,
    covers it), the rule Psi0 and the exit speed follow (:mod:`granjet.fields.ejecta`).
    """
    sums = np.asarray(sums, float)
    frames = np.asarray(frames_per_block)
    total = _numbers(sums.sum(axis=0), int(frames.sum()))
    blocks = [_numbers(s, int(n)) for s, n in zip(sums, frames) if n > 0]
    out = dict(total)
    series = (_frame_series(frame_sums, total)
              if frame_sums is not None and len(frame_sums) >= 4 else None)
    for key in ERROR_KEYS:
        out[f"{key}_err_blocks"] = block_error([b[key] for b in blocks])
        out[f"{key}_err_frames"] = (correlated_error(series[key])["err"]
                                    if series is not None else math.nan)
        parts = [v for v in (out[f"{key}_err_blocks"], out[f"{key}_err_frames"])
                 if math.isfinite(v)]
        out[f"{key}_err"] = max(parts) if parts else math.nan
    return Results(sums=sums, frames_per_block=frames, **out)


def mean_flow_outflux(density, ux, uy, grid, half_width: float, depth: float,
                      top: float) -> float:
    """The kinetic-energy flux of the mean flow out through the box's sides and bottom,
    ``integral of rho u_n |u|^2 / 2``, from the coarse-grained fields, in rho_jet U0^3 d
    (times the jet's density: grain mass x U0^3 / d, the budget's unit).

    The budget's translational outflow less this is what the grains carry out in their
    fluctuations about the mean flow. The fields are read bilinearly along the sides,
    where they cover them (bins without grains carry nothing); a folded grid (x >= 0)
    gives the right half and is doubled.
    """
    from scipy.interpolate import RegularGridInterpolator

    rho = np.nan_to_num(np.asarray(density, float))
    u = np.nan_to_num(np.asarray(ux, float))
    v = np.nan_to_num(np.asarray(uy, float))
    # between the outer bin centres and the grid's edges: the nearest bins' slope
    read = {name: RegularGridInterpolator((grid.y, grid.x), f, bounds_error=False,
                                          fill_value=None)
            for name, f in (("u", u), ("v", v), ("e", rho * 0.5 * (u * u + v * v)))}

    def line(lo, hi):
        return np.linspace(lo, hi, int(math.ceil((hi - lo) / (0.25 * grid.bin_size))) + 1)

    lines = [(line(-depth, top), half_width, "x", 1.0),
             (line(0.0 if grid.folded else -half_width, half_width), -depth, "y", -1.0)]
    if not grid.folded:
        lines.append((lines[0][0], -half_width, "x", -1.0))
    total = 0.0
    for s, at, axis, sign in lines:
        xy = (np.column_stack([np.full(s.size, at), s]) if axis == "x"
              else np.column_stack([s, np.full(s.size, at)]))
        ok = ((xy[:, 0] >= grid.x_edges[0]) & (xy[:, 0] <= grid.x_edges[-1])
              & (xy[:, 1] >= grid.y_edges[0]) & (xy[:, 1] <= grid.y_edges[-1]))
        if ok.sum() < 2:
            continue
        pts = xy[ok][:, ::-1]
        un = sign * read["u" if axis == "x" else "v"](pts)
        total += np.trapezoid(read["e"](pts) * un, s[ok])
    return float(2.0 * total if grid.folded else total)
