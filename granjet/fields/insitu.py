"""In-situ coarse-graining: the analysis's raw sums, accumulated while the engine runs.

With ``output.fields = "insitu"`` (or ``"both"``) the LAMMPS driver does at every frame
step of the averaging window what the post-hoc analysis does to that frame's dump: it
takes the grains' positions, velocities, masses, radii, contact virials (``c_sa``, plus
the target contact's term, as :func:`granjet.fields.dumps.read_frame` adds it) and types
from the engine's own per-atom arrays, and adds :func:`granjet.fields.coarse.bin_sums`
(folded as :func:`granjet.fields.coarse.fold_half` folds),
:func:`granjet.fields.ejecta.flux_sums` (the sheets' momentum flux out of the control box,
:func:`granjet.fields.budget.control_box`, the contact stress across its sides counted:
Psi0 and the exit speed, ``psi0_method = "flux"`` as from dumps) and
:func:`granjet.fields.ejecta.stream_sums` (the region estimator) of them to the frame's
block, the same block the post-hoc analysis would put the frame in. Each MPI rank bins
its own grains; rank 0 adds the ranks' sums. Nothing per grain is written: only these
sums, ``insitu.h5`` (a few bytes per bin and block, whatever the number of grains or
frames), from which
:mod:`granjet.analysis.pipeline` derives the same fields with the same
:func:`granjet.fields.coarse.derive` and noise code.

The kernels are the post-hoc ones, so the two paths differ only by what a dump loses:
its text precision (``format float %.9g``).

Layout of ``insitu.h5`` (and of the partial sums checkpointed beside each restart file,
``checkpoints/insitu.<step>.h5``, so a resumed run carries on with exactly the sums of
the frames before its checkpoint):

* ``sums`` (blocks, len(SUMS), ny, nx), ``x_edges`` (nx + 1,), ``y_edges`` (ny + 1,):
  the raw sums (:data:`granjet.fields.coarse.SUMS`) on the analysis's grid;
* ``streams`` (blocks, 2, len(STREAM_SUMS)): the ejecta's stream sums (right, left);
* ``fluxes`` (blocks, 2, len(STREAM_SUMS)) and ``flux_frames`` (frames, 2,
  len(STREAM_SUMS)): the sheets' flux sums per block and per frame (the per-frame series
  gives the correlation-time error, as from dumps); absent in sums written before they
  were kept (then, and on a run resumed from such sums, Psi0 is the region estimator's);
* ``frames_per_block`` (blocks,), ``steps`` (frames,): the frames summed;
* ``outside`` (): grain samples outside the grid;
* attributes: ``sums`` and ``stream_sums`` (the names, in order), ``folded``,
  ``bin_size``, ``first_step``, ``dump_every``, ``last_step`` (the window's frames),
  ``margin`` (of the ejecta, d), ``control`` (the control box: half width, depth, top,
  d; with ``fluxes``), ``step`` (the last step simulated when written), and the
  provenance: ``config_toml``, ``config``, ``seed``, ``versions``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from granjet.fields.budget import control_box
from granjet.fields.dumps import wall_virial
from granjet.fields.ejecta import STREAM_SUMS, flux_sums, stream_sums
from granjet.errors import InputFileError
from granjet.fields.coarse import SUMS, Grid, bin_sums
from granjet.files import atomic_file

FORMAT_VERSION = 1

#: output.fields values that keep per-grain dumps / in-situ sums
WITH_DUMPS = ("dumps", "both")
WITH_INSITU = ("insitu", "both")


@dataclass(frozen=True)
class Window:
    """The frames of the averaging window and the blocks they fall in.

    Frames are at ``first_step, first_step + every, ..., last_step``; frame k of n goes in
    block ``k * blocks // n``, as :class:`granjet.fields.coarse.FrameAnalysis` splits a complete
    set of dump frames."""

    first_step: int
    every: int
    last_step: int
    blocks: int

    @property
    def frames(self) -> int:
        return (self.last_step - self.first_step) // self.every + 1

    def block(self, step: int) -> int | None:
        """The block of the frame at ``step``; None if ``step`` holds no frame."""
        k, rest = divmod(int(step) - self.first_step, self.every)
        if rest or not 0 <= k < self.frames:
            return None
        return k * self.blocks // self.frames


def window(meta: dict, cfg) -> Window:
    """The window of a run from its run.json (``meta``) and config: the frames the dumps
    would hold, in ``min(analysis.blocks, frames)`` blocks (as :mod:`granjet.analysis`)."""
    s = meta.steps
    first, every, last = int(s["avg_start"]), int(s["dump_every"]), int(s["end"])
    frames = (last - first) // every + 1
    return Window(first, every, last, min(int(cfg.analysis.blocks), frames))


def grid(meta: dict, cfg) -> Grid:
    """The analysis's grid of a run (as :func:`granjet.analysis.pipeline.analyze` builds it)."""
    return Grid.covering(meta.box, cfg.analysis.bin_size, cfg.analysis.fold)


def control(meta) -> tuple[float, float, float]:
    """The control box of a run's sheets' flux sums (as the post-hoc analysis takes it,
    :func:`granjet.fields.budget.control_box`), from its run.json (``meta``)."""
    return control_box(meta.target_width, meta.jet_width, meta.box)


def frame_sums(grid: Grid, *, pos, vel, mass, radius, pair_virial, types, wall_force,
               wall_point, target_width: float, margin: float, control) -> np.ndarray:
    """The raw sums of one frame's grains, flattened into one vector.

    The same sums the post-hoc analysis takes from the frame's dump: the grains' virial
    is the pair part plus the target contact's term of the moving grains
    (:func:`granjet.fields.dumps.wall_virial`, as :func:`granjet.fields.dumps.read_frame` adds it).

    Parameters
    ----------
    grid : Grid
    pos, vel : ndarray, shape (N, 2)
    mass, radius : ndarray, shape (N,)
    pair_virial : ndarray, shape (N, 3)
        ``compute stress/atom NULL pair``'s (xx, yy, xy).
    types : ndarray, shape (N,)
    wall_force, wall_point : ndarray, shape (N, 2)
        The target's force on each grain and the contact point (zero without a contact).
    target_width, margin : float
        D_tar and the ejecta's margin, in d (:class:`granjet.fields.ejecta.EjectaAngle`).
    control : (float, float, float)
        The control box (half width, depth, top), d
        (:func:`granjet.fields.budget.control_box`).

    Returns
    -------
    ndarray, shape (len(SUMS) * ny * nx + 4 * len(STREAM_SUMS) + 1,)
        :func:`granjet.fields.coarse.bin_sums`, :func:`granjet.fields.ejecta.stream_sums`,
        :func:`granjet.fields.ejecta.flux_sums` and the number of grains outside the grid,
        flattened so that the ranks of an MPI run add
        theirs in one reduction (:meth:`InSituSums.add`).
    """
    moving = (np.asarray(types) != 2)[:, None]
    virial = np.asarray(pair_virial, float) + wall_virial(
        pos, np.where(moving, wall_force, 0.0), wall_point)
    s = bin_sums(grid, pos, vel, mass, radius, virial)
    streams = stream_sums(pos, vel, mass, types, target_width, margin)
    fluxes = flux_sums(pos, vel, mass, types, virial, *control)
    outside = len(mass) - s[0].sum()
    return np.concatenate([s.ravel(), streams.ravel(), fluxes.ravel(), [outside]])


class InSituSums:
    """Per-block raw sums of a run's frames, accumulated one frame at a time.

    Parameters
    ----------
    grid : Grid
    window : Window
    margin : float
        The ejecta's margin, in d.
    control : (float, float, float)
        The control box of the sheets' flux sums (half width, depth, top), d.
    """

    def __init__(self, grid: Grid, window: Window, margin: float, control):
        self.grid, self.window, self.margin = grid, window, float(margin)
        self.control = tuple(float(v) for v in control)
        ny, nx = grid.shape
        self.sums = np.zeros((window.blocks, len(SUMS), ny, nx))
        self.streams = np.zeros((window.blocks, 2, len(STREAM_SUMS)))
        #: None where sums of earlier frames were made without them (an older file)
        self.fluxes: np.ndarray | None = np.zeros((window.blocks, 2, len(STREAM_SUMS)))
        self.flux_frames: list[np.ndarray] = []
        self.frames_per_block = np.zeros(window.blocks, np.int64)
        self.steps: list[int] = []
        self.outside = 0
        self.step: int | None = None  # the last step simulated, as saved (load)

    @property
    def n_frames(self) -> int:
        return len(self.steps)

    def add(self, step: int, flat: np.ndarray) -> None:
        """Add one frame's :func:`frame_sums` (summed over ranks) to its block."""
        block = self.window.block(step)
        if block is None:
            raise ValueError(f"step {step} holds no frame of the window {self.window}")
        if self.steps and step <= self.steps[-1]:
            raise ValueError(f"frame at step {step} after the frame at {self.steps[-1]}")
        n, k = self.sums[0].size, self.streams[0].size
        self.sums[block] += flat[:n].reshape(self.sums.shape[1:])
        self.streams[block] += flat[n:n + k].reshape(self.streams.shape[1:])
        if self.fluxes is not None:
            f = flat[n + k:n + 2 * k].reshape(self.streams.shape[1:])
            self.fluxes[block] += f
            self.flux_frames.append(np.array(f))
        self.outside += int(round(flat[-1]))
        self.frames_per_block[block] += 1
        self.steps.append(int(step))

    # -- files ----------------------------------------------------------------------
    def save(self, path, step: int, provenance: dict) -> Path:
        """Write the sums to ``path`` atomically (``step``: the last step simulated)."""
        path = Path(path)
        w = self.window
        with atomic_file(path) as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs["granjet_insitu_format"] = FORMAT_VERSION
                f.attrs["sums"] = " ".join(SUMS)
                f.attrs["stream_sums"] = " ".join(STREAM_SUMS)
                f.attrs["folded"] = int(self.grid.folded)
                f.attrs["bin_size"] = self.grid.bin_size
                f.attrs["first_step"], f.attrs["dump_every"] = w.first_step, w.every
                f.attrs["last_step"], f.attrs["step"] = w.last_step, int(step)
                f.attrs["margin"] = self.margin
                f.attrs["control"] = np.asarray(self.control, float)
                f.attrs["config_toml"] = provenance["config_toml"]
                f.attrs["config"] = json.dumps(provenance["config"])
                f.attrs["seed"] = provenance["seed"]
                f.attrs["versions"] = json.dumps(provenance["versions"])
                f.create_dataset("x_edges", data=self.grid.x_edges)
                f.create_dataset("y_edges", data=self.grid.y_edges)
                # mostly empty bins: gzip makes them nearly free
                f.create_dataset("sums", data=self.sums, compression="gzip",
                                 compression_opts=4)
                f.create_dataset("streams", data=self.streams)
                if self.fluxes is not None:
                    f.create_dataset("fluxes", data=self.fluxes)
                    f.create_dataset("flux_frames", data=np.asarray(
                        self.flux_frames, float).reshape((-1,) + self.fluxes.shape[1:]))
                f.create_dataset("frames_per_block", data=self.frames_per_block)
                f.create_dataset("steps", data=np.asarray(self.steps, np.int64))
                f.create_dataset("outside", data=np.int64(self.outside))
        return path

    @classmethod
    def load(cls, path) -> "InSituSums":
        """Read sums written by :meth:`save`.

        Raises
        ------
        InputFileError
            Naming the file if it is missing, not HDF5, or not in-situ sums of this
            granjet's layout.
        """
        path = Path(path)
        where = f"in-situ sums {path}"
        if not path.is_file():
            raise InputFileError(f"{where}: not found")
        try:
            with h5py.File(path, "r") as f:
                a = f.attrs
                if a.get("granjet_insitu_format") != FORMAT_VERSION:
                    raise InputFileError(f"{where}: not granjet in-situ sums (format "
                                         f"{a.get('granjet_insitu_format')!r})")
                if (_text(a["sums"]).split() != list(SUMS)
                        or _text(a["stream_sums"]).split() != list(STREAM_SUMS)):
                    raise InputFileError(f"{where}: its sums are not this granjet's "
                                         f"({_text(a['sums'])})")
                grid = Grid(f["x_edges"][()], f["y_edges"][()], bool(a["folded"]))
                sums, streams = f["sums"][()], f["streams"][()]
                win = Window(int(a["first_step"]), int(a["dump_every"]),
                             int(a["last_step"]), len(sums))
                control = tuple(a["control"]) if "control" in a else (np.nan,) * 3
                out = cls(grid, win, float(a["margin"]), control)
                out.sums, out.streams = sums, streams
                if "fluxes" in f:
                    out.fluxes = f["fluxes"][()]
                    out.flux_frames = list(f["flux_frames"][()])
                else:
                    out.fluxes, out.flux_frames = None, []
                out.frames_per_block = f["frames_per_block"][()].astype(np.int64)
                out.steps = [int(s) for s in f["steps"][()]]
                out.outside = int(f["outside"][()])
                out.step = int(a["step"])
        except InputFileError:
            raise
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise InputFileError(f"{where}: cannot be read: truncated, corrupt or not "
                                 f"HDF5 ({type(exc).__name__}: {exc})") from None
        if out.sums.shape[1:] != (len(SUMS),) + grid.shape \
                or out.frames_per_block.sum() != len(out.steps) \
                or (out.fluxes is not None and len(out.flux_frames) != len(out.steps)):
            raise InputFileError(f"{where}: inconsistent shapes or frame counts (corrupt)")
        return out


def frames_in(path) -> int:
    """How many frames the in-situ sums in ``path`` hold (0 if unreadable)."""
    try:
        with h5py.File(path, "r") as f:
            return int(f["steps"].shape[0])
    except (OSError, KeyError):
        return 0


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)
