"""Reading a run's dump frames: one LAMMPS text dump per file, one frame per file.

The number of grains changes between frames (grains enter and leave the box), which
MDAnalysis cannot read as one trajectory, so every frame is its own file
``dumps/dump.<step>.txt`` and is read on its own. The default reader is MDAnalysis's
:class:`~MDAnalysis.coordinates.LAMMPS.DumpReader`; a plain numpy parser
(``reader="numpy"``) reads the same files several times faster and gives the same
numbers (see ``bench/bench_analysis.py``).

Columns (the run-directory contract)::

    id type radius mass x y vx vy omegaz sxx syy sxy

with x, y in d, vx, vy in U0, and sxx, syy, sxy the per-atom contact virial of LAMMPS's
``compute stress/atom NULL pair`` (pressure x area; negative in compression). A z (and
vz) column may be present and is ignored. LAMMPS dumps also hold ``wfx wfy wcx wcy``: the
target's force on the grain and the contact point (zero without a contact), from
``fix wall/gran/region ... contacts``. ``compute stress/atom`` has no wall term, so the
reader adds the grain's target contact to its virial, ``-(x - x_c) (x) F_wall``, the same
convention as a pair contact (:attr:`Frame.virial`); LIGGGHTS dumps lack these columns
and their virial keeps only the grain-grain contacts.

Every failure to read a frame (missing, truncated, malformed, non-finite) raises
:class:`~granjet.errors.InputFileError` naming the file and the frame's step.
"""

from __future__ import annotations

import io
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from .errors import InputFileError

COLUMNS = ("id", "type", "radius", "mass", "x", "y", "vx", "vy", "omegaz", "sxx", "syy", "sxy")
"""Columns every dump must hold, in the order :func:`write_dump` writes them."""

WALL_COLUMNS = ("wfx", "wfy", "wcx", "wcy")
"""Optional columns: the target's force on the grain and the contact point."""

READERS = ("mdanalysis", "numpy")

_NAME = re.compile(r"^dump\.(\d+)\.txt$")


@dataclass(frozen=True)
class Frame:
    """One dump frame as float64 arrays, ordered by grain id.

    Attributes
    ----------
    step : int
        Time step of the frame.
    time : float
        ``step * dt``, in d/U0.
    box : tuple of float
        ``(xlo, xhi, ylo, yhi)`` in d, as in the dump header.
    ids, types : ndarray, shape (N,), int
        Grain ids and types (1 mobile, 2 stuck to a stick target).
    radius, mass : ndarray, shape (N,)
        Radii in d and masses (grain density x pi r^2).
    pos, vel : ndarray, shape (N, 2)
        Positions in d (the box's own frame) and velocities in U0.
    omega : ndarray, shape (N,)
        Angular velocities about z, in U0/d.
    virial : ndarray, shape (N, 3)
        Per-atom contact virial ``(sxx, syy, sxy)`` as LAMMPS writes it (pressure x
        area, negative in compression), with the grain's target contact added when the
        dump holds it: ``-(x - x_c)_a F_wall,b`` for the contact point x_c (so the grains
        on the target carry its load, as a pair contact's half of ``-r_ij (x) F_ij``).
    wall_force : ndarray, shape (N, 2)
        The target's force on each grain (zero without a contact, or without the
        columns: see ``has_wall``).
    has_wall : bool
        Whether the dump held the wall columns.
    """

    step: int
    time: float
    box: tuple[float, float, float, float]
    ids: np.ndarray
    types: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    virial: np.ndarray
    wall_force: np.ndarray | None = None
    has_wall: bool = False

    @property
    def n_atoms(self) -> int:
        return len(self.ids)


def dump_path(dump_dir: str | Path, step: int) -> Path:
    """The file of the frame at ``step``."""
    return Path(dump_dir) / f"dump.{int(step)}.txt"


def list_dumps(dump_dir: str | Path) -> list[tuple[int, Path]]:
    """``(step, path)`` of every ``dump.<step>.txt`` in ``dump_dir``, by step.

    Raises
    ------
    InputFileError
        If ``dump_dir`` does not exist.
    """
    dump_dir = Path(dump_dir)
    if not dump_dir.is_dir():
        raise InputFileError(f"dump directory {dump_dir}: not found")
    found = []
    for path in dump_dir.iterdir():
        m = _NAME.match(path.name)
        if m:
            found.append((int(m.group(1)), path))
    return sorted(found)


def write_dump(path: str | Path, step: int, box: Sequence[float], *, ids, types, radius,
               mass, pos, vel, omega=None, virial=None, wall_force=None,
               wall_point=None) -> Path:
    """Write one frame in the contract's format (for tests, benches and fixtures).

    Parameters
    ----------
    path : path
        File to write.
    step : int
        Time step written in the header.
    box : sequence of 4 float
        ``(xlo, xhi, ylo, yhi)`` in d.
    ids, types : array_like, shape (N,)
    radius, mass : array_like, shape (N,)
    pos, vel : array_like, shape (N, 2)
    omega : array_like, shape (N,), optional
        Zero if omitted.
    virial : array_like, shape (N, 3), optional
        ``(sxx, syy, sxy)`` (the pair part only); zero if omitted.
    wall_force, wall_point : array_like, shape (N, 2), optional
        The target's force on each grain and the contact point: written as the wall
        columns if given (both or neither).
    """
    n = len(ids)
    omega = np.zeros(n) if omega is None else np.asarray(omega, float)
    virial = np.zeros((n, 3)) if virial is None else np.asarray(virial, float)
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    columns = [ids, types, radius, mass, pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1], omega,
               virial[:, 0], virial[:, 1], virial[:, 2]]
    names = list(COLUMNS)
    if wall_force is not None:
        wf, wp = np.asarray(wall_force, float), np.asarray(wall_point, float)
        columns += [wf[:, 0], wf[:, 1], wp[:, 0], wp[:, 1]]
        names += WALL_COLUMNS
    table = np.column_stack(columns)
    xlo, xhi, ylo, yhi = box
    header = (f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{n}\n"
              f"ITEM: BOX BOUNDS ff ff pp\n{xlo:.16g} {xhi:.16g}\n{ylo:.16g} {yhi:.16g}\n"
              f"-0.5 0.5\nITEM: ATOMS {' '.join(names)}\n")
    fmt = ["%d", "%d"] + ["%.10g"] * (len(names) - 2)
    path = Path(path)
    with open(path, "w") as f:
        f.write(header)
        np.savetxt(f, table, fmt=fmt)
    return path


# -- MDAnalysis reader ----------------------------------------------------------------

def _planar_dump_reader():
    from MDAnalysis.coordinates.LAMMPS import DumpReader

    class PlanarDumpReader(DumpReader):
        """DumpReader that also accepts 2D dumps without a z column.

        MDAnalysis insists on three coordinate columns (x y z) or it raises "No
        coordinate information detected"; a 2D LAMMPS dump may hold only x and y. The
        extra "planar" convention lets it read such files (its z slot repeats y and is
        never used: granjet takes x and y from ``ts.data`` in float64 and in the box's
        own frame, whereas ``ts.positions`` is float32 and shifted to the box origin).
        """

        _coordtype_column_names = {**DumpReader._coordtype_column_names,
                                   "planar": ["x", "y", "y"]}

    return PlanarDumpReader


_READER_CLASS = None


def _read_mdanalysis(path: Path, dt: float) -> dict:
    global _READER_CLASS
    if _READER_CLASS is None:
        _READER_CLASS = _planar_dump_reader()
    with warnings.catch_warnings():
        # A missing column is checked below with the file's name; MDAnalysis's own
        # warning would only say "some columns".
        warnings.simplefilter("ignore", UserWarning)
        reader = _READER_CLASS(str(path), dt=dt,
                               additional_columns=list(COLUMNS + WALL_COLUMNS))
    try:
        ts = reader.ts
        data = {key: ts.data[key] for key in COLUMNS + WALL_COLUMNS if key in ts.data}
        data["step"] = int(ts.data["step"])
        lx, ly = float(ts.dimensions[0]), float(ts.dimensions[1])
    finally:
        reader.close()
    data["box"] = _box_from_header(path, lx, ly)
    return data


def _box_from_header(path: Path, lx: float, ly: float) -> tuple[float, float, float, float]:
    # DumpReader keeps only the box lengths; the origin is on header lines 6-7.
    with open(path) as f:
        lines = [f.readline() for _ in range(7)]
    xlo = float(lines[5].split()[0])
    ylo = float(lines[6].split()[0])
    return (xlo, xlo + lx, ylo, ylo + ly)


# -- numpy reader -----------------------------------------------------------------------

def _read_numpy(path: Path, dt: float) -> dict:
    with open(path) as f:
        text = f.read()
    head = text.split("\n", 9)
    if len(head) < 10 or not head[0].startswith("ITEM: TIMESTEP") \
            or not head[8].startswith("ITEM: ATOMS"):
        raise ValueError("header is not a LAMMPS dump header")
    step = int(head[1])
    n = int(head[3])
    xlo, xhi = map(float, head[5].split()[:2])
    ylo, yhi = map(float, head[6].split()[:2])
    names = head[8].split()[2:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "no data": checked just below
        try:
            table = np.loadtxt(io.StringIO(head[9]), ndmin=2) if n else np.zeros((0, len(names)))
        except ValueError as exc:  # keep numpy's reason, not its advice ("use `usecols`")
            raise ValueError(f"atom lines: {str(exc).split(';')[0]}") from None
    if table.shape != (n, len(names)):
        raise ValueError(f"expected {n} atoms x {len(names)} columns, found "
                         f"{table.shape[0]} x {table.shape[1]}")
    order = np.argsort(table[:, names.index("id")], kind="stable") if "id" in names else None
    data = {key: table[order, names.index(key)] for key in COLUMNS + WALL_COLUMNS
            if key in names}
    data["step"] = step
    data["box"] = (xlo, xhi, ylo, yhi)
    return data


def read_frame(path: str | Path, dt: float = 1.0, reader: str = "mdanalysis",
               step: int | None = None) -> Frame:
    """Read one dump file.

    Parameters
    ----------
    path : path
        A ``dump.<step>.txt`` file.
    dt : float
        Time per step, in d/U0.
    reader : {"mdanalysis", "numpy"}
        MDAnalysis's DumpReader (default) or the plain numpy parser.
    step : int, optional
        The step the file is expected to hold (from its name); named in errors and
        checked against the header.

    Returns
    -------
    Frame

    Raises
    ------
    InputFileError
        If the file is missing, truncated or malformed, lacks a column, holds
        non-finite values or a step other than ``step``.
    """
    path = Path(path)
    if step is None:
        m = _NAME.match(path.name)
        step = int(m.group(1)) if m else None
    where = f"dump file {path} (frame at step {step if step is not None else '?'})"
    if reader not in READERS:
        raise InputFileError(f"{where}: unknown reader {reader!r}; must be one of "
                             + ", ".join(READERS))
    if not path.is_file():
        raise InputFileError(f"{where}: not found")
    if path.stat().st_size == 0:
        raise InputFileError(f"{where}: empty (0 bytes)")
    try:
        data = _read_mdanalysis(path, dt) if reader == "mdanalysis" else _read_numpy(path, dt)
    except EOFError:
        raise InputFileError(f"{where}: truncated (fewer lines than the header's atom "
                             "count)") from None
    except (ValueError, IndexError, KeyError, TypeError, OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{where}: truncated or malformed ({exc})") from None
    missing = [key for key in COLUMNS if key not in data]
    if missing:
        raise InputFileError(f"{where}: missing column(s) {', '.join(missing)}; "
                             f"a dump must hold {' '.join(COLUMNS)}")
    if step is not None and data["step"] != step:
        raise InputFileError(f"{where}: its header says step {data['step']}")
    numeric = [data[key] for key in COLUMNS]
    if not all(np.isfinite(col).all() for col in numeric):
        bad = [key for key in COLUMNS if not np.isfinite(data[key]).all()]
        raise InputFileError(f"{where}: non-finite values in column(s) {', '.join(bad)}")
    pos = np.column_stack([data["x"], data["y"]])
    virial = np.column_stack([data["sxx"], data["syy"], data["sxy"]]).astype(float)
    has_wall = all(key in data for key in WALL_COLUMNS)
    if has_wall:
        if not all(np.isfinite(data[key]).all() for key in WALL_COLUMNS):
            raise InputFileError(f"{where}: non-finite values in the wall columns")
        wall = np.column_stack([data["wfx"], data["wfy"]]).astype(float)
        # a grain stuck to a stick target (type 2) is frozen in its overlap: its wall
        # force is a constant spring, not a load, so it gets no wall term
        moving = (data["type"] != 2)[:, None]
        virial += wall_virial(pos, np.where(moving, wall, 0.0),
                              np.column_stack([data["wcx"], data["wcy"]]))
    else:
        wall = np.zeros((len(data["id"]), 2))
    return Frame(
        step=data["step"], time=data["step"] * dt, box=tuple(data["box"]),
        ids=data["id"].astype(np.int64), types=data["type"].astype(np.int64),
        radius=np.asarray(data["radius"], float), mass=np.asarray(data["mass"], float),
        pos=pos, vel=np.column_stack([data["vx"], data["vy"]]),
        omega=np.asarray(data["omegaz"], float), virial=virial, wall_force=wall,
        has_wall=has_wall)


def wall_virial(pos, wall_force, wall_point) -> np.ndarray:
    """The target contact's part of each grain's virial, in LAMMPS's convention.

    ``-(x - x_c)_a F_b`` for (xx, yy, xy), with x the grain's centre, x_c the contact
    point and F the target's force on the grain (zero without a contact); like a pair
    contact's ``-1/2 r_ij (x) F_ij`` it is negative in compression. The grain gets the
    whole branch vector: the target is not a grain to share it with.

    Parameters
    ----------
    pos, wall_force, wall_point : ndarray, shape (N, 2)

    Returns
    -------
    ndarray, shape (N, 3)
    """
    pos, f, xc = (np.asarray(a, float) for a in (pos, wall_force, wall_point))
    touching = np.any(f != 0.0, axis=1)
    branch = np.where(touching[:, None], pos - xc, 0.0)
    return -np.column_stack([branch[:, 0] * f[:, 0], branch[:, 1] * f[:, 1],
                             branch[:, 0] * f[:, 1]])


class DumpSeries:
    """The frames of a run's averaging window, read lazily one file at a time.

    A sequence of :class:`Frame`: ``len`` is the number of files in the window and
    iterating reads them in step order. With ``skip_broken`` an unreadable frame is
    left out and recorded in :attr:`dropped` instead of raising.

    Parameters
    ----------
    dump_dir : path
        Directory holding ``dump.<step>.txt`` files.
    dt : float
        Time per step, in d/U0.
    first_step, last_step : int, optional
        The window: frames with ``first_step <= step <= last_step``.
    skip_broken : bool
        Skip (and count) broken frames instead of raising InputFileError.
    reader : {"mdanalysis", "numpy"}

    Raises
    ------
    InputFileError
        If the window holds no dump, naming the directory and the window.
    """

    def __init__(self, dump_dir, dt=1.0, first_step=None, last_step=None, skip_broken=False,
                 reader="mdanalysis"):
        self.dump_dir = Path(dump_dir)
        self.dt = float(dt)
        self.skip_broken = skip_broken
        self.reader = reader
        lo = -math.inf if first_step is None else first_step
        hi = math.inf if last_step is None else last_step
        self.files = [(s, p) for s, p in list_dumps(self.dump_dir) if lo <= s <= hi]
        if not self.files:
            raise InputFileError(
                f"dump directory {self.dump_dir}: no dump.<step>.txt in the window "
                f"{_fmt(lo)} <= step <= {_fmt(hi)}")
        self.dropped: dict[int, str] = {}
        """Step -> reason of every frame skipped as broken."""

    @property
    def steps(self) -> list[int]:
        return [s for s, _ in self.files]

    def __len__(self) -> int:
        return len(self.files)

    def read(self, index: int) -> Frame:
        step, path = self.files[index]
        return read_frame(path, self.dt, self.reader, step=step)

    def iter_frames(self, indices) -> Iterator[tuple[int, Frame]]:
        """``(index, frame)`` for each index; broken frames are skipped if allowed."""
        for i in indices:
            try:
                yield i, self.read(i)
            except InputFileError as exc:
                if not self.skip_broken:
                    raise
                self.dropped[self.files[i][0]] = str(exc)

    def __iter__(self) -> Iterator[Frame]:
        for _, frame in self.iter_frames(range(len(self))):
            yield frame


def _fmt(v) -> str:
    return str(int(v)) if math.isfinite(v) else ("-inf" if v < 0 else "inf")
