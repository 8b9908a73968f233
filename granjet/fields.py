"""Coarse-graining grains into time-averaged continuum fields on a square bin grid.

Two layers, as in freud and MDAnalysis:

* array kernels (:func:`fold_half`, :func:`bin_sums`, :func:`derive`) that take plain
  arrays (positions, velocities, masses, radii, contact virials) and import no reader;
* :class:`CoarseGrain`, an analysis in MDAnalysis's AnalysisBase shape (parameters in
  ``__init__``, ``_prepare`` / ``_single_frame`` / ``_conclude``, ``run()`` returns self,
  results in ``.results`` which raise until computed) that feeds the kernels one frame
  at a time.

Per frame only raw sums are accumulated (count, mass, disk area, momentum, m v v,
contact virial); every mean is taken at the end, so sums of blocks of frames add up and
error bars come from block averages (:func:`block_error`).

Conventions: lengths in d, speeds in U0, stresses in rho_jet U0^2, positive in
compression. A grain belongs to the bin holding its centre (so the packing fraction is
a centre-in-bin estimate: sum of disk areas of the grains whose centres fall in the bin,
over the bin's area; it is unbiased on average but blurs edges by up to a grain radius).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import GranjetError

SUMS = ("count", "mass", "area", "px", "py", "mvxx", "mvyy", "mvxy", "sxx", "syy", "sxy")
"""Raw per-bin sums over grains and frames, in this order along the sums' first axis:
grain samples, mass, disk area pi r^2, momentum m v (x, y), m v v (xx, yy, xy), and the
LAMMPS contact virial S (xx, yy, xy; negative in compression)."""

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
    left = pos[:, 0] < 0
    pos[left, 0] *= -1
    vel[left, 0] *= -1
    virial[left, 2] *= -1
    return pos, vel, virial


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
    if grid.folded:
        pos, vel, virial = fold_half(pos, vel, virial)
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    mass, radius = np.asarray(mass, float), np.asarray(radius, float)
    virial = np.asarray(virial, float)
    ny, nx = grid.shape
    h = grid.bin_size
    ix = np.floor((pos[:, 0] - grid.x_edges[0]) / h).astype(np.int64)
    iy = np.floor((pos[:, 1] - grid.y_edges[0]) / h).astype(np.int64)
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    flat = (iy * nx + ix)[inside]
    m, vx, vy = mass[inside], vel[inside, 0], vel[inside, 1]
    weights = (np.ones_like(m), m, math.pi * radius[inside] ** 2, m * vx, m * vy,
               m * vx * vx, m * vy * vy, m * vx * vy,
               virial[inside, 0], virial[inside, 1], virial[inside, 2])
    out = np.empty((len(SUMS), ny * nx))
    for k, w in enumerate(weights):
        out[k] = np.bincount(flat, weights=w, minlength=ny * nx)
    return out.reshape(len(SUMS), ny, nx)


def _gradients(f, grid: Grid, odd: bool):
    """Centred differences d f/dx, d f/dy on the bin grid; NaN where the bin or a
    neighbour is NaN or missing. On a folded grid the bin left of x = 0 is the mirror image of the first
    column (``odd``: f(-x) = -f(x), as for ux; else even, as for uy)."""
    h = grid.bin_size
    p = np.full((f.shape[0] + 2, f.shape[1] + 2), np.nan)
    p[1:-1, 1:-1] = f
    if grid.folded:
        p[1:-1, 0] = -f[:, 0] if odd else f[:, 0]
    own = np.where(np.isnan(f), np.nan, 0.0)
    dfdx = (p[1:-1, 2:] - p[1:-1, :-2]) / (2 * h) + own
    dfdy = (p[2:, 1:-1] - p[:-2, 1:-1]) / (2 * h) + own
    return dfdx, dfdy


def centre_pressure_bins(grid: Grid) -> np.ndarray:
    """Mask, shape (ny, nx), of the bins where p_max is read: the bins touching x = 0
    in the first row above the target surface y = 0 (two bins, or one if folded)."""
    X, Y = grid.mesh()
    h = grid.bin_size
    return (np.abs(X) < h) & (Y > 0) & (Y < h)


def derive(sums: np.ndarray, frames: int, grid: Grid, *, rho_jet: float = 1.0,
           target_width: float = 1.0, min_samples: int = 1, valid=None) -> dict:
    """Continuum fields from raw sums.

    Parameters
    ----------
    sums : ndarray, shape (len(SUMS), ny, nx)
        Raw sums over ``frames`` frames (:func:`bin_sums` added up).
    frames : int
        Number of frames summed.
    grid : Grid
        On a folded grid each bin stands for itself and its mirror image, so densities
        and stresses are divided by twice the bin area.
    rho_jet : float
        Mass per area of the incoming jet; stresses and temperatures are in
        rho_jet U0^2.
    target_width : float
        D_tar in d; divergence and vorticity are in U0/D_tar.
    min_samples : int
        Bins with fewer grain samples (count summed over frames) are masked (NaN).
    valid : ndarray of bool, shape (ny, nx), optional
        Use this mask instead of ``count >= min_samples`` (a block of frames uses the
        whole window's mask, so blocks and window cover the same bins).

    Returns
    -------
    dict of ndarray, shape (ny, nx)
        ``valid``; ``number_density`` (1/d^2), ``packing_fraction`` (both unmasked, zero
        where no grain came); masked where not valid: ``density`` (rho/rho_jet), ``ux``,
        ``uy``, ``speed`` (U0); ``temperature`` T_G/(rho_jet U0^2) with
        T_G = rho (<u^2> - <u>^2)/2 (mass-weighted); stresses ``sigma_xx``, ``sigma_yy``,
        ``sigma_xy`` = contact + kinetic, and their parts ``contact_xx``... and
        ``kinetic_xx``...; ``pressure`` (sigma_xx + sigma_yy)/2; ``p_over_pmax``;
        ``divergence`` D_tar div<u>/U0, ``curl`` D_tar (curl<u>)_z/U0 and
        ``vorticity`` its absolute value. Scalar ``p_max`` (rho_jet U0^2) is the mean
        pressure of :func:`centre_pressure_bins`.
    """
    s = {name: sums[_I[name]] for name in SUMS}
    # A folded bin holds the grains of itself and of its mirror image: twice its area.
    norm = grid.area * max(int(frames), 1) * (2 if grid.folded else 1)
    if valid is None:
        valid = s["count"] >= min_samples
    valid = valid & (s["mass"] > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        M = np.where(valid, s["mass"], np.nan)
        ux, uy = s["px"] / M, s["py"] / M
        # Kinetic stress: sum m (v - <v>)(v - <v>) = sum m v v - (sum m v)^2 / sum m,
        # with <v> the window's (or block's) mean velocity of the bin.
        kxx = (s["mvxx"] - s["px"] * ux) / norm / rho_jet
        kyy = (s["mvyy"] - s["py"] * uy) / norm / rho_jet
        kxy = (s["mvxy"] - s["px"] * uy) / norm / rho_jet
        cxx, cyy, cxy = (np.where(valid, -s[k], np.nan) / norm / rho_jet
                         for k in ("sxx", "syy", "sxy"))
    out = {
        "valid": valid,
        "number_density": s["count"] / norm,
        "packing_fraction": s["area"] / norm,
        "density": M / norm / rho_jet,
        "ux": ux, "uy": uy, "speed": np.hypot(ux, uy),
        "temperature": 0.5 * (kxx + kyy),
        "kinetic_xx": kxx, "kinetic_yy": kyy, "kinetic_xy": kxy,
        "contact_xx": cxx, "contact_yy": cyy, "contact_xy": cxy,
        "sigma_xx": cxx + kxx, "sigma_yy": cyy + kyy, "sigma_xy": cxy + kxy,
    }
    out["pressure"] = 0.5 * (out["sigma_xx"] + out["sigma_yy"])
    centre = centre_pressure_bins(grid) & valid
    p_max = float(np.mean(out["pressure"][centre])) if centre.any() else math.nan
    out["p_max"] = p_max
    out["p_over_pmax"] = out["pressure"] / p_max if p_max else out["pressure"] * np.nan
    dux_dx, dux_dy = _gradients(ux, grid, odd=True)
    duy_dx, duy_dy = _gradients(uy, grid, odd=False)
    out["divergence"] = target_width * (dux_dx + duy_dy)
    out["curl"] = target_width * (duy_dx - dux_dy)
    out["vorticity"] = np.abs(out["curl"])
    return out


FIELD_UNITS = {
    "number_density": ("grains per d^2", "1/d^2"),
    "packing_fraction": ("area fraction of grains (centre-in-bin estimate)", "1"),
    "density": ("mass density rho/rho_jet", "rho_jet"),
    "ux": ("mean velocity x", "U0"), "uy": ("mean velocity y", "U0"),
    "speed": ("|<u>|/U0", "U0"),
    "temperature": ("granular temperature T_G = rho(<u^2>-<u>^2)/2", "rho_jet U0^2"),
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
    :class:`granjet.dumps.DumpSeries`, or a list of objects with ``pos``, ``vel``,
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
        E.g. a :class:`granjet.dumps.DumpSeries`.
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
        D_tar in d (normalises divergence and vorticity).

    Attributes
    ----------
    results.grid : Grid
    results.sums : ndarray, shape (blocks, len(SUMS), ny, nx)
        Raw sums per block.
    results.frames_per_block : ndarray, shape (blocks,)
    results.fields : dict
        :func:`derive` of the whole window.
    results.block_fields : list of dict
        :func:`derive` of each block, on the window's mask.
    results.n_frames : int
    results.outside : int
        Grain samples that fell outside the grid.
    """

    def __init__(self, frames, box, bin_size=2.5, fold=True, blocks=4, min_samples=20,
                 rho_jet=1.0, target_width=1.0):
        super().__init__(frames, blocks)
        self.grid = Grid.covering(box, bin_size, fold)
        self.min_samples = int(min_samples)
        self.rho_jet = float(rho_jet)
        self.target_width = float(target_width)

    def _prepare(self):
        self._sums = np.zeros((self.n_blocks, len(SUMS)) + self.grid.shape)
        self._outside = 0

    def _single_frame(self):
        f = self._frame
        s = bin_sums(self.grid, f.pos, f.vel, f.mass, f.radius, f.virial)
        self._sums[self._block] += s
        self._outside += len(f.mass) - int(s[_I["count"]].sum())

    def _conclude(self):
        kw = dict(rho_jet=self.rho_jet, target_width=self.target_width)
        total = self._sums.sum(axis=0)
        fields = derive(total, self.n_frames, self.grid, min_samples=self.min_samples, **kw)
        blocks = [derive(self._sums[b], self.frames_per_block[b], self.grid,
                         valid=fields["valid"], **kw)
                  for b in range(self.n_blocks) if self.frames_per_block[b] > 0]
        self._results = Results(grid=self.grid, sums=self._sums,
                                frames_per_block=self.frames_per_block.copy(),
                                fields=fields, block_fields=blocks,
                                n_frames=self.n_frames, steps=list(self.frame_steps),
                                outside=self._outside)
