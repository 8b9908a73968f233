"""What LIGGGHTS writes, made into granjet's run-directory contract: the ``GRANJET``
lines of its output (ledger rows, checkpoints), its ERROR lines, and its dump frames
(headers made LAMMPS's, frames before the window dropped, the ledger's pair overlaps
filled from them).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from granjet.files import atomic_file, write_text_atomic
from granjet.rundir import DUMPS_DIR, LEDGER_COLUMNS, LEDGER_FILE
from granjet.engines.lammps_driver import max_pair_overlap
from granjet.deck.liggghts import (_RAW_COLUMNS, _RAW_COLUMNS_3D, DUMP_COLUMNS,
                                   DUMP_COLUMNS_3D, TYPE_STUCK)
from granjet.fields.dumps import list_dumps, read_columns, read_frame

_LEDGER = re.compile(r"^GRANJET ledger" + r" (\S+)" * 9)
_CHECKPOINT = re.compile(r"^GRANJET checkpoint (\d+) (\S+)")


def last_error(text: str) -> str | None:
    """LIGGGHTS's own last ERROR (or 'ERROR on proc N') line in its output, if any."""
    found = None
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("ERROR") or "ERROR:" in stripped:
            found = stripped
    return found


_RAW_HEADER = "ITEM: ATOMS " + " ".join(_RAW_COLUMNS)
_HEADER = "ITEM: ATOMS " + " ".join(DUMP_COLUMNS)
#: a round jet's (3D) frame header, as LIGGGHTS writes it and as LAMMPS names it
_RAW_HEADER_3D = "ITEM: ATOMS " + " ".join(_RAW_COLUMNS_3D)
_HEADER_3D = "ITEM: ATOMS " + " ".join(DUMP_COLUMNS_3D)


def disk_contact_points(pos: np.ndarray, force: np.ndarray, radius: float,
                        thickness: float) -> np.ndarray:
    """The contact points of grains on the disk x^2 + z^2 <= radius^2, -thickness <= y <=
    0, as LAMMPS's wall/gran/region writes them (the point of the wall's surface nearest to
    the grain's centre; (0, 0, 0) for a grain not touching it, force 0): for a centre
    outside the closed cylinder, its radial distance and height clamped to the disk's."""
    x, y, z = pos.T
    r = np.hypot(x, z)
    scale = np.divide(np.minimum(r, radius), r, out=np.zeros_like(r), where=r > 0)
    point = np.column_stack([x * scale, np.clip(y, -thickness, 0.0), z * scale])
    touching = np.any(force != 0.0, axis=1)
    return np.where(touching[:, None], point, 0.0)


def _with_contact_points(rest: str, disk: tuple[float, float]) -> str:
    """A round jet's atom lines with wcx wcy wcz appended (:func:`disk_contact_points`)."""
    lines = [ln.split() for ln in rest.split("\n") if ln.strip()]
    if not lines:
        return rest
    try:
        table = np.array([[float(v) for v in ln] for ln in lines])
    except ValueError:  # a frame cut short by a dying engine: left as it is (the run's
        return rest     # error says why), never a traceback of its own
    col = {name: k for k, name in enumerate(DUMP_COLUMNS_3D)}
    pos = table[:, [col["x"], col["y"], col["z"]]]
    force = table[:, [col["wfx"], col["wfy"], col["wfz"]]]
    points = disk_contact_points(pos, force, *disk)
    return "".join(" ".join(ln) + " " + " ".join(f"{v:.9g}" for v in p) + "\n"
                   for ln, p in zip(lines, points))


def fix_dump_header(path: Path, zero_stuck_spin: bool = False,
                    disk: tuple[float, float] | None = None) -> bool:
    """Make a LIGGGHTS dump frame byte-compatible with LAMMPS's, in place.

    LIGGGHTS 3.8's dump_modify has no ``colname``, so the header says ``c_sa[1] c_sa[2]
    c_sa[4]`` where LAMMPS's says ``sxx syy sxy`` (the values are the same: both are
    ``compute stress/atom`` pair parts, -1/2 r_ij (x) F_ij per grain, negative in
    compression); it also writes the box bounds with %g and ends every atom line with a
    space. ``zero_stuck_spin``: write omegaz = 0 for grains stuck to a stick target
    (type 2), which this LIGGGHTS cannot set in the run. A round jet's frame (``disk``:
    the disk's radius and thickness) gets the disk's contact points appended
    (:func:`disk_contact_points`). Returns whether the file changed.
    """
    with open(path) as f:
        head = [f.readline() for _ in range(9)]
        if head[8].rstrip() == _RAW_HEADER_3D:  # a round jet's frame: no spin column
            header, zero_stuck_spin = _HEADER_3D, False
            if disk is None:
                raise ValueError(f"{path}: a round jet's frame needs the disk (radius, "
                                 "thickness) for its contact points")
        elif head[8].startswith(_RAW_HEADER):
            header = _HEADER
        else:
            return False
        rest = f.read()
    if header == _HEADER_3D:
        rest = _with_contact_points(rest, disk)
    for i in (5, 6, 7):
        lo, hi = head[i].split()[:2]
        head[i] = f"{float(lo):.16e} {float(hi):.16e}\n"
    head[8] = header + "\n"
    with atomic_file(path) as tmp, open(tmp, "w") as f:
        f.write("".join(head))
        if zero_stuck_spin:
            lines = rest.split("\n")
            for i, line in enumerate(lines):
                parts = line.split()
                if len(parts) == len(DUMP_COLUMNS) and parts[1] == str(TYPE_STUCK):
                    parts[8] = "0"
                    lines[i] = " ".join(parts)
                else:
                    lines[i] = line.rstrip(" ")
            f.write("\n".join(lines))
        else:
            f.write(rest.replace(" \n", "\n"))
    return True


def finish_dumps(run_dir: Path, avg_start: int, upto: int | None = None,
                 stick: bool = False, disk: tuple[float, float] | None = None) -> int:
    """Fix the headers of finished frames and drop frames before the averaging window.

    ``upto``: only frames at steps <= upto (the frame being written is left alone).
    Returns the number of frames kept.
    """
    kept = 0
    for path in sorted((Path(run_dir) / DUMPS_DIR).glob("dump.*.txt")):
        try:
            step = int(path.name.split(".")[1])
        except ValueError:
            continue
        if upto is not None and step > upto:
            continue
        if step < avg_start:
            path.unlink()
            continue
        fix_dump_header(path, zero_stuck_spin=stick, disk=disk)
        kept += 1
    return kept


def _is_3d(path: Path) -> bool:
    """Whether a (finished) dump frame is a round jet's (it has a z column)."""
    with open(path) as f:
        head = [f.readline() for _ in range(9)]
    return head[8].rstrip() == _HEADER_3D


def pair_overlap_from_dumps(run_dir: Path) -> dict[int, float]:
    """The largest grain-grain overlap of every dump frame, by step."""
    out = {}
    for step, path in list_dumps(Path(run_dir) / DUMPS_DIR):
        if _is_3d(path):
            d = read_columns(path)
            out[step] = max_pair_overlap(d["x"], d["y"], d["radius"], d["z"])
            continue
        fr = read_frame(path, reader="numpy", step=step)
        out[step] = max_pair_overlap(fr.pos[:, 0], fr.pos[:, 1], fr.radius)
    return out


def fill_pair_overlap(run_dir: Path) -> int:
    """Fill the ledger's pair_overlap column from the dump frames (rows with a frame).

    The deck cannot compute the largest grain-grain overlap cheaply, so the ledger is
    written with NaN there; rows at steps with a dump frame (the averaging window) get the
    value from the frame afterwards. Returns the number of rows filled.
    """
    ledger = Path(run_dir) / LEDGER_FILE
    overlaps = pair_overlap_from_dumps(run_dir)
    lines = ledger.read_text().splitlines()
    col = LEDGER_COLUMNS.index("pair_overlap")
    filled = 0
    for i, line in enumerate(lines[1:], start=1):
        parts = line.split(",")
        if parts[0].isdigit() and int(parts[0]) in overlaps:
            parts[col] = f"{overlaps[int(parts[0])]:.10g}"
            lines[i] = ",".join(parts)
            filled += 1
    write_text_atomic(ledger, "\n".join(lines) + "\n")
    return filled
