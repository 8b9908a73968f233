"""Reading a run's dump frames: one LAMMPS dump per file, one frame per file.

The number of grains changes between frames (grains enter and leave the box), which
MDAnalysis cannot read as one trajectory, so every frame is its own file and is read on
its own. Three formats (``output.dump_format``, :data:`FORMATS`):

* ``text``: ``dumps/dump.<step>.txt``, LAMMPS's text dump (the default);
* ``gzip``: ``dumps/dump.<step>.txt.gz``, the same text gzipped (LAMMPS's ``dump
  custom/gz``), which MDAnalysis reads as it is;
* ``binary``: ``dumps/dump.<step>.bin``, LAMMPS's native binary dump (doubles, with
  the column names in the header). MDAnalysis cannot read it; granjet's numpy reader does.

Readers: MDAnalysis's :class:`~MDAnalysis.coordinates.LAMMPS.DumpReader`
(``reader="mdanalysis"``, text and gzip) and granjet's own (``reader="numpy"``: numpy's
loadtxt on the text, or the binary file's doubles as they are), which gives the same
numbers several times faster (see ``bench/bench_analysis.py``). ``reader="auto"`` (the
default) takes MDAnalysis for text and gzip and numpy for binary dumps.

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

import gzip
import io
import math
import re
import struct
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from granjet.errors import GranjetError, InputFileError

COLUMNS = ("id", "type", "radius", "mass", "x", "y", "vx", "vy", "omegaz", "sxx", "syy", "sxy")
"""Columns every dump must hold, in the order :func:`write_dump` writes them."""

WALL_COLUMNS = ("wfx", "wfy", "wcx", "wcy")
"""Optional columns: the target's force on the grain and the contact point."""

READERS = ("auto", "mdanalysis", "numpy")

FORMATS = {"text": ".txt", "gzip": ".txt.gz", "binary": ".bin"}
"""Dump formats (``output.dump_format``) and the suffix of their files,
``dump.<step><suffix>``."""

_NAME = re.compile(r"^dump\.(\d+)(\.txt|\.txt\.gz|\.bin)$")
_SUFFIX_FORMAT = {suffix: fmt for fmt, suffix in FORMATS.items()}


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
    wall_point : ndarray, shape (N, 2), or None
        The target contact's point on each grain in contact (without the wall columns:
        None).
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
    wall_point: np.ndarray | None = None

    @property
    def n_atoms(self) -> int:
        return len(self.ids)


def dump_path(dump_dir: str | Path, step: int, fmt: str = "text") -> Path:
    """The file of the frame at ``step`` in format ``fmt`` (a key of :data:`FORMATS`)."""
    if fmt not in FORMATS:
        raise GranjetError(f"dump format {fmt!r}: must be one of " + ", ".join(FORMATS))
    return Path(dump_dir) / f"dump.{int(step)}{FORMATS[fmt]}"


def parse_name(name: str) -> tuple[int, str] | None:
    """``(step, format)`` of a dump file's name (``dump.1200.bin`` -> (1200, "binary")),
    None if the name is not a dump frame's."""
    m = _NAME.match(name)
    return (int(m.group(1)), _SUFFIX_FORMAT[m.group(2)]) if m else None


def list_dumps(dump_dir: str | Path) -> list[tuple[int, Path]]:
    """``(step, path)`` of every dump frame in ``dump_dir`` (any of :data:`FORMATS`), by
    step.

    Raises
    ------
    InputFileError
        If ``dump_dir`` does not exist, or holds one step in two formats.
    """
    dump_dir = Path(dump_dir)
    if not dump_dir.is_dir():
        raise InputFileError(f"dump directory {dump_dir}: not found")
    found: dict[int, Path] = {}
    for path in dump_dir.iterdir():
        parsed = parse_name(path.name)
        if parsed is None:
            continue
        step = parsed[0]
        if step in found:
            a, b = sorted([found[step].name, path.name])
            raise InputFileError(f"dump directory {dump_dir}: the frame at step {step} is "
                                 f"there twice, as {a} and {b}; keep one of them")
        found[step] = path
    return sorted(found.items())


def write_dump(path: str | Path, step: int, box: Sequence[float], *, ids, types, radius,
               mass, pos, vel, omega=None, virial=None, wall_force=None,
               wall_point=None) -> Path:
    """Write one frame in the contract's format (for tests, benches and fixtures).

    Parameters
    ----------
    path : path
        File to write; its name says the format (:data:`FORMATS`): ``*.txt.gz`` gzipped
        text, ``*.bin`` LAMMPS's binary dump (revision 2, one chunk), else text.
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
    table = np.column_stack(columns).astype(float)
    path = Path(path)
    if path.suffix == ".bin":
        path.write_bytes(_binary_frame(int(step), box, names, table))
        return path
    xlo, xhi, ylo, yhi = box
    header = (f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{n}\n"
              f"ITEM: BOX BOUNDS ff ff pp\n{xlo:.16g} {xhi:.16g}\n{ylo:.16g} {yhi:.16g}\n"
              f"-0.5 0.5\nITEM: ATOMS {' '.join(names)}\n")
    fmt = ["%d", "%d"] + ["%.10g"] * (len(names) - 2)
    # gzip: zlib's default level 6, as LAMMPS's dump custom/gz
    with (gzip.open(path, "wt", compresslevel=6) if path.suffix == ".gz" else open(path, "w")) \
            as f:
        f.write(header)
        np.savetxt(f, table, fmt=fmt)
    return path


def _binary_frame(step: int, box, names, table: np.ndarray) -> bytes:
    """One frame as LAMMPS's ``dump custom`` writes it to a ``*.bin`` file (serial: one
    chunk; box ff ff pp, z in [-0.5, 0.5], units lj, no time)."""
    xlo, xhi, ylo, yhi = map(float, box)
    magic, units, cols = b"DUMPCUSTOM", b"lj", " ".join(names).encode()
    n, size_one = table.shape
    return (struct.pack(f"=q{len(magic)}sii", -len(magic), magic, 1, BINARY_REVISION)
            + struct.pack("=qqi6i6di", step, n, 0, 1, 1, 1, 1, 0, 0,
                          xlo, xhi, ylo, yhi, -0.5, 0.5, size_one)
            + struct.pack(f"=i{len(units)}sb", len(units), units, 0)
            + struct.pack(f"=i{len(cols)}sii", len(cols), cols, 1, table.size)
            + np.ascontiguousarray(table, np.float64).tobytes())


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
    with (gzip.open(path, "rt") if path.suffix == ".gz" else open(path)) as f:
        lines = [f.readline() for _ in range(7)]
    xlo = float(lines[5].split()[0])
    ylo = float(lines[6].split()[0])
    return (xlo, xlo + lx, ylo, ylo + ly)


# -- numpy reader -----------------------------------------------------------------------

def _columns(table: np.ndarray, names: list[str], step: int, box) -> dict:
    """The contract's columns of a frame's (N, columns) table, ordered by grain id, as
    views of the table (kept as ``data["table"]``, its column names ``data["names"]``)."""
    if "id" in names and len(table) > 1:
        ids = table[:, names.index("id")]
        if not np.all(ids[1:] > ids[:-1]):  # LAMMPS's `sort id` leaves nothing to do
            table = table[np.argsort(ids, kind="stable")]
    data = {key: table[:, names.index(key)] for key in COLUMNS + WALL_COLUMNS if key in names}
    data.update(step=step, box=tuple(box), table=table, names=names)
    return data


def _block(data: dict, keys) -> np.ndarray:
    """The columns ``keys`` side by side, shape (N, len(keys)): a view of the numpy
    reader's table where they are adjacent in it (the deck's x y, vx vy, sxx syy sxy),
    else a new array."""
    names = data.get("names")
    if names is not None and all(k in names for k in keys):
        first = names.index(keys[0])
        if list(names[first:first + len(keys)]) == list(keys):
            return data["table"][:, first:first + len(keys)]
    return np.column_stack([data[k] for k in keys])


def _parse_text(text: str) -> dict:
    """A text dump frame, parsed by numpy's loadtxt (in C). Measured here on 20 000 atoms
    x 16 columns, the machine loaded: loadtxt 36 ms, ``np.fromstring(sep=" ")`` 40-50 ms,
    pandas' C parser 48 ms: text is ~100 ns a value whichever parses it."""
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
    return _columns(table, names, step, (xlo, xhi, ylo, yhi))


#: LAMMPS's binary dump header, from its format revision 2 on (tools/binary2txt.cpp):
#: -len(magic) (int64), magic, endian flag 1 (int32), revision (int32), step, atoms
#: (int64), triclinic (int32), boundary flags (6 int32), box bounds (6 double; 3 more tilt
#: factors if triclinic), columns per atom (int32), unit style (int32 length + chars),
#: time flag (char; a double follows if 1), column names (int32 length + chars), chunks
#: (int32); then per chunk its number of doubles (int32) and the doubles, atom by atom.
BINARY_REVISION = 2


class _Bytes:
    """Reads native-order numbers off a bytes buffer, raising ValueError past its end."""

    def __init__(self, buf: bytes):
        self.buf, self.at = buf, 0

    def take(self, fmt: str, what: str):
        size = struct.calcsize("=" + fmt)
        if self.at + size > len(self.buf):
            raise ValueError(f"the file ends inside the header ({what}) after {len(self.buf)} "
                             "bytes")
        out = struct.unpack_from("=" + fmt, self.buf, self.at)
        self.at += size
        return out if len(out) > 1 else out[0]

    def text(self, what: str, longest: int = 4096) -> str:
        n = self.take("i", what)
        if not 0 <= n <= longest:
            raise ValueError(f"not a LAMMPS binary dump ({what}: length {n})")
        return self.take(f"{n}s", what).decode("ascii", errors="replace") if n else ""


def _parse_binary(buf: bytes) -> dict:
    """A LAMMPS binary dump frame (``dump custom`` to a ``*.bin`` file), with its column
    names in the header (format revision 2, LAMMPS since 2022)."""
    b = _Bytes(buf)
    first = b.take("q", "format")
    if first >= 0:
        raise ValueError("a binary dump without column names (LAMMPS's format before "
                         "revision 2, as older LAMMPS and LIGGGHTS write it); granjet reads "
                         f"revision {BINARY_REVISION} on")
    if -first > 64:
        raise ValueError("not a LAMMPS binary dump (no magic string)")
    magic = b.take(f"{-first}s", "magic string")
    endian, revision = b.take("ii", "endian flag, revision")
    if not magic.startswith(b"DUMP"):
        raise ValueError(f"not a LAMMPS binary dump (magic string {magic!r})")
    if endian != 1:
        raise ValueError("written on a machine of the other byte order")
    if revision < BINARY_REVISION:
        raise ValueError(f"binary dump format revision {revision}: has no column names; "
                         f"granjet reads revision {BINARY_REVISION} on")
    step, n, triclinic = b.take("qqi", "step, atoms")
    b.take("6i", "boundary")
    xlo, xhi, ylo, yhi, _, _ = b.take("6d", "box")
    if triclinic:
        b.take("3d", "tilt")
    size_one = b.take("i", "columns per atom")
    b.text("unit style")
    if b.take("b", "time flag"):
        b.take("d", "time")
    names = b.text("column names").split()
    if len(names) != size_one or n < 0:
        raise ValueError(f"header names {len(names)} columns for {size_one} per atom")
    chunks = []
    for _ in range(b.take("i", "chunks")):
        count = b.take("i", "chunk size")
        if count < 0 or b.at + 8 * count > len(buf):
            raise ValueError(f"the file ends inside the atoms: {len(buf)} bytes, expected "
                             f"{b.at + 8 * max(count, 0)} or more for {n} atoms x {size_one} "
                             "columns")
        chunks.append(np.frombuffer(buf, np.float64, count, b.at))
        b.at += 8 * count
    if b.at != len(buf):
        raise ValueError(f"{len(buf) - b.at} bytes after the frame's atoms (one frame per "
                         "file)")
    values = chunks[0] if len(chunks) == 1 else np.concatenate(chunks or [np.zeros(0)])
    if values.size != n * size_one:
        raise ValueError(f"expected {n} atoms x {size_one} columns = {n * size_one} values, "
                         f"found {values.size}")
    return _columns(values.reshape(n, size_one), names, step, (xlo, xhi, ylo, yhi))


def _read_numpy(path: Path, dt: float) -> dict:
    if _is_binary(path):
        buf = bytearray(path.stat().st_size)  # writable, so the frame's arrays are too
        with open(path, "rb") as f:
            got = f.readinto(buf)
        return _parse_binary(buf[:got] if got != len(buf) else buf)
    if path.suffix == ".gz":
        with gzip.open(path, "rt") as f:  # EOFError if the stream is cut short
            return _parse_text(f.read())
    with open(path) as f:
        return _parse_text(f.read())


def read_columns(path: str | Path) -> dict:
    """Every column of a dump frame by its name (numpy reader, any format), ordered by
    grain id, with ``step`` and ``box``: for dumps beyond the planar contract (a round
    jet's x y z vx vy vz sxx syy szz sxy sxz syz wfx wfy wfz wcx wcy wcz)."""
    path = Path(path)
    try:
        data = _read_numpy(path, 1.0)
    except (OSError, ValueError, EOFError, zlib.error) as exc:
        raise InputFileError(f"dump file {path}: cannot be read ({exc})") from None
    table, names = data["table"], data["names"]
    out = {name: table[:, k] for k, name in enumerate(names)}
    out.update(step=data["step"], box=data["box"])
    return out


def _is_binary(path: Path) -> bool:
    return path.name.endswith(FORMATS["binary"])


def resolve_reader(reader: str, path: str | Path) -> str:
    """The reader ``reader`` means for the dump file ``path``: "auto" is "numpy" for a
    binary dump (MDAnalysis cannot read one), "mdanalysis" for text and gzip."""
    if reader != "auto":
        return reader
    return "numpy" if _is_binary(Path(path)) else "mdanalysis"


def read_frame(path: str | Path, dt: float = 1.0, reader: str = "auto",
               step: int | None = None) -> Frame:
    """Read one dump file.

    Parameters
    ----------
    path : path
        A ``dump.<step>.txt``, ``dump.<step>.txt.gz`` or ``dump.<step>.bin`` file.
    dt : float
        Time per step, in d/U0.
    reader : {"auto", "mdanalysis", "numpy"}
        MDAnalysis's DumpReader (text and gzip only) or granjet's numpy reader (every
        format); "auto": numpy for binary dumps, MDAnalysis for the others.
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
    parsed = parse_name(path.name)
    if step is None:
        step = parsed[0] if parsed else None
    where = f"dump file {path} (frame at step {step if step is not None else '?'})"
    if reader not in READERS:
        raise InputFileError(f"{where}: unknown reader {reader!r}; must be one of "
                             + ", ".join(READERS))
    binary = _is_binary(path)
    reader = resolve_reader(reader, path)
    if binary and reader == "mdanalysis":
        raise InputFileError(f"{where}: a LAMMPS binary dump, which MDAnalysis cannot read; "
                             "read it with granjet's numpy reader (reader='numpy', or "
                             "`granjet analyze --reader numpy`; 'auto' picks it)")
    if not path.is_file():
        raise InputFileError(f"{where}: not found")
    if path.stat().st_size == 0:
        raise InputFileError(f"{where}: empty (0 bytes)")
    if path.suffix == ".gz":
        with open(path, "rb") as f:
            if f.read(2) != b"\x1f\x8b":  # MDAnalysis would read it as plain text
                raise InputFileError(f"{where}: not gzipped (a .gz dump must be)")
    try:
        data = _read_mdanalysis(path, dt) if reader == "mdanalysis" else _read_numpy(path, dt)
    except EOFError as exc:
        if "end-of-stream" in str(exc):  # gzip's own: the compressed stream is cut short
            raise InputFileError(f"{where}: truncated (the gzip stream ends early)") from None
        raise InputFileError(f"{where}: truncated (fewer lines than the header's atom "
                             "count)") from None
    except (ValueError, IndexError, KeyError, TypeError, OSError, UnicodeDecodeError,
            zlib.error) as exc:
        raise InputFileError(f"{where}: truncated or malformed ({exc})") from None
    missing = [key for key in COLUMNS if key not in data]
    if missing:
        raise InputFileError(f"{where}: missing column(s) {', '.join(missing)}; "
                             f"a dump must hold {' '.join(COLUMNS)}")
    if step is not None and data["step"] != step:
        raise InputFileError(f"{where}: its header says step {data['step']}")
    has_wall = all(key in data for key in WALL_COLUMNS)
    # one pass over the numpy reader's whole table; the columns one by one to name them
    if "table" not in data or not np.isfinite(data["table"]).all():
        bad = [key for key in COLUMNS if not np.isfinite(data[key]).all()]
        if bad:
            raise InputFileError(f"{where}: non-finite values in column(s) {', '.join(bad)}")
        if has_wall and not all(np.isfinite(data[key]).all() for key in WALL_COLUMNS):
            raise InputFileError(f"{where}: non-finite values in the wall columns")
    pos = _block(data, ("x", "y"))
    virial = np.array(_block(data, ("sxx", "syy", "sxy")), float)  # a copy: += below
    if has_wall:
        wall = _block(data, ("wfx", "wfy"))
        point = np.asarray(_block(data, ("wcx", "wcy")), float)
        # a grain stuck to a stick target (type 2) is frozen in its overlap: its wall
        # force is a constant spring, not a load, so it gets no wall term
        moving = (data["type"] != 2)[:, None]
        virial += wall_virial(pos, np.where(moving, wall, 0.0), point)
    else:
        wall, point = np.zeros((len(data["id"]), 2)), None
    return Frame(
        step=data["step"], time=data["step"] * dt, box=tuple(data["box"]),
        ids=data["id"].astype(np.int64), types=data["type"].astype(np.int64),
        radius=np.asarray(data["radius"], float), mass=np.asarray(data["mass"], float),
        pos=np.asarray(pos, float), vel=np.asarray(_block(data, ("vx", "vy")), float),
        omega=np.asarray(data["omegaz"], float), virial=virial,
        wall_force=np.asarray(wall, float), has_wall=has_wall, wall_point=point)


def wall_virial(pos, wall_force, wall_point) -> np.ndarray:
    """The target contact's part of each grain's virial, in LAMMPS's convention.

    ``-(x - x_c)_a F_b`` with x the grain's centre, x_c the contact point and F the
    target's force on the grain (zero without a contact); like a pair contact's
    ``-1/2 r_ij (x) F_ij`` it is negative in compression. The grain gets the whole branch
    vector: the target is not a grain to share it with.

    Parameters
    ----------
    pos, wall_force, wall_point : ndarray, shape (N, 2) or (N, 3)

    Returns
    -------
    ndarray, shape (N, 3) or (N, 6)
        LAMMPS's order of a per-atom virial: (xx, yy, xy) in 2D, (xx, yy, zz, xy, xz, yz)
        in 3D.
    """
    pos, f, xc = (np.asarray(a, float) for a in (pos, wall_force, wall_point))
    pairs = [(0, 0), (1, 1), (0, 1)] if f.shape[1] == 2 else \
        [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
    out = np.zeros((len(f), len(pairs)))
    touching = np.flatnonzero(np.any(f != 0.0, axis=1))  # a few grains of the frame
    branch, f = pos[touching] - xc[touching], f[touching]
    out[touching] = -np.column_stack([branch[:, a] * f[:, b] for a, b in pairs])
    return out


class DumpSeries:
    """The frames of a run's averaging window, read lazily one file at a time.

    A sequence of :class:`Frame`: ``len`` is the number of files in the window and
    iterating reads them in step order. With ``skip_broken`` an unreadable frame is
    left out and recorded in :attr:`dropped` instead of raising.

    Parameters
    ----------
    dump_dir : path
        Directory holding the dump frames (``dump.<step>.txt``, ``.txt.gz`` or ``.bin``).
    dt : float
        Time per step, in d/U0.
    first_step, last_step : int, optional
        The window: frames with ``first_step <= step <= last_step``.
    skip_broken : bool
        Skip (and count) broken frames instead of raising InputFileError.
    reader : {"auto", "mdanalysis", "numpy"}
        As for :func:`read_frame`.

    Raises
    ------
    InputFileError
        If the window holds no dump, naming the directory and the window.
    """

    def __init__(self, dump_dir, dt=1.0, first_step=None, last_step=None, skip_broken=False,
                 reader="auto"):
        self.dump_dir = Path(dump_dir)
        self.dt = float(dt)
        self.skip_broken = skip_broken
        self.reader = reader
        lo = -math.inf if first_step is None else first_step
        hi = math.inf if last_step is None else last_step
        self.files = [(s, p) for s, p in list_dumps(self.dump_dir) if lo <= s <= hi]
        if not self.files:
            raise InputFileError(
                f"dump directory {self.dump_dir}: no dump frame (dump.<step>.txt, .txt.gz "
                f"or .bin) in the window "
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
