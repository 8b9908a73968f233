"""LIGGGHTS as a second engine: the same jet, from the same prepared run directory.

LIGGGHTS 3.8 (Debian) has no Python module and exits (or calls MPI_Abort) on any input
error, so it runs as a subprocess under a pseudo-terminal (otherwise an MPI_Abort loses
its last words), and the whole run loop lives in the deck
(``inputs/liggghts/jet.liggghts.j2``): chunks of ``log_every`` steps joined by
``label``/``jump``, tiles of jet added between chunks, one ``GRANJET ledger`` line per
chunk that this module turns into the same ``ledger.csv`` as the LAMMPS driver, and
checkpoints. Every decision in the loop follows from the step count alone, exactly as in
the LAMMPS driver, so granjet computes the schedule (feed steps, checkpoint steps) up
front and writes it into the deck as index variables.

Files this engine adds to a run directory prepared by :func:`granjet.run.prepare`:

``in.jet.liggghts``
    the rendered deck (``in.resume.liggghts`` when resuming);
``plate.stl``
    the target outline as a triangle mesh (LIGGGHTS's finite walls are meshes);
``feed.dump``
    every tile of jet the run will add: one dump snapshot per feed step, its grains
    already shifted to their place (``read_dump ... add yes`` in the deck). LIGGGHTS 3.8
    has no ``read_data ... add``, and its ``read_dump`` resets the time step to the
    snapshot's, so each snapshot carries the step it is read at;
``stick.liggghts``
    (stick target) the commands that stop grains touching the target;
``log.liggghts``, ``liggghts.out``
    LIGGGHTS's log and everything it printed;
``ledger.csv``, ``dumps/``, ``checkpoints/``
    as for LAMMPS.

Differences from the LAMMPS engine (all documented in :func:`liggghts_contact` and
below):

* grains are spheres for their rotation (LIGGGHTS 2D keeps I = 2/5 m r^2; LAMMPS's
  ``nve/sphere disc`` uses the disk's I = 1/2 m r^2). Masses are the same: in 2D
  LIGGGHTS's ``set density rho`` gives mass rho pi r^2, so rho = 1 = granjet's areal
  density;
* LIGGGHTS's hooke/stiffness damping is ``m_eff * gamman``, LAMMPS's restitution-based
  damping ``~ sqrt(m_eff kn)``: matched exactly at a reference pair, the restitution of
  other pairs differs slightly (:func:`restitution_spread`);
* LIGGGHTS checks the Coulomb limit on the spring force alone and drops the tangential
  damping while sliding; LAMMPS includes the damping in the check;
* the target is a mesh (type 3) instead of a region; its contacts are frictionless
  (``coefficientFriction`` 0 for every pair with type 3), the grain-target damping is
  matched at m_eff = m_ref;
* the box's periodic z spans ``[-ZHALF, ZHALF]`` (LIGGGHTS's mesh neighbour lists need
  a z-thickness above r_max + cutoff/2), so the dump header's z bounds differ;
* ``pair_overlap`` in the ledger: LIGGGHTS's in-deck variables cannot compute it cheaply;
  it is NaN before the averaging window and filled from the dump frames (every row with a
  frame) after the run (:func:`fill_pair_overlap`);
* above the flux line forces are zeroed with ``fix setforce ... region`` (LAMMPS: a
  dynamic group, which this LIGGGHTS lacks); stray grains there are deleted between
  chunks with ``group ... variable`` + ``delete_atoms group`` (same rule as LAMMPS);
* the ledger row of a chunk is printed before that step's stray removal and feed (after
  ``read_dump`` no compute is current); granjet adds the fed tiles (known exactly) and
  subtracts the removed strays from the atom count;
* stick target: touching grains become type 2 (``group touch variable``), get zero
  velocity and ``fix freeze``; this ``set`` cannot zero omega, so the dumps get
  omegaz = 0 for type-2 grains afterwards;
* MPI: not available. ``read_dump ... add yes`` segfaults under OpenMPI in
  ``FixContactHistoryMesh::unpack_exchange`` (mesh target's contact history) when it
  migrates the new grains; ranks > 1 raise a GranjetError saying so.
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import shutil
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import config as config_mod
from .. import decks
from ..errors import ConfigError, EngineError, GranjetError, InputFileError, Stopped
from ..files import atomic_file, write_json_atomic, write_text_atomic
from .base import Engine
from .checkpoint import full_disk_error, load_state, truncate_after
from .lammps_driver import LEDGER_COLUMNS, max_pair_overlap

#: the LIGGGHTS binary (Debian's package)
LIGGGHTS = "/usr/bin/liggghts"
#: half-thickness of the periodic z of the box (see the module docstring)
ZHALF = 10.0
#: grain types: moving, stuck to a stick target, and the target mesh
TYPE_MOBILE, TYPE_STUCK, TYPE_TARGET = 1, 2, 3
#: the dump columns, as the LAMMPS deck names them (dump_modify colname)
DUMP_COLUMNS = ("id", "type", "radius", "mass", "x", "y", "vx", "vy", "omegaz",
                "sxx", "syy", "sxy")
#: what LIGGGHTS writes in the dump header for them (it has no colname)
_RAW_COLUMNS = ("id", "type", "radius", "mass", "x", "y", "vx", "vy", "omegaz",
                "c_sa[1]", "c_sa[2]", "c_sa[4]")
#: one dump line, as LAMMPS's ``format float %.9g``
DUMP_FORMAT = "%d %d" + " %.9g" * (len(DUMP_COLUMNS) - 2)
#: ids of the grains in feed.dump: above any id the run hands out, so read_dump adds them
#: (a matching id would be taken as an existing grain) and numbers them consecutively
FEED_ID_BASE = 1_000_000_000


def liggghts_binary() -> str:
    """Path of the LIGGGHTS binary, or a GranjetError saying how to install it."""
    path = shutil.which("liggghts") or (LIGGGHTS if os.path.exists(LIGGGHTS) else None)
    if path is None:
        raise GranjetError("LIGGGHTS is not installed (no `liggghts` on PATH, no "
                           f"{LIGGGHTS}); install it with `apt-get install -y liggghts`")
    return path


# -- the contact law ----------------------------------------------------------------------

@dataclass(frozen=True)
class LiggghtsContact:
    """hooke/stiffness parameters matched to :func:`granjet.decks.contact`.

    LAMMPS (``pair_style granular hooke kn e ... damping coeff_restitution``) damps the
    normal contact with ``c_n = 2 beta sqrt(m_eff kn)``, ``beta = -ln e / sqrt(pi^2 +
    ln^2 e)``, which gives every pair the same restitution e; its tangential damping is
    ``xgammat * c_n``. LIGGGHTS's hooke/stiffness damps with ``c_n = m_eff * gamman``
    (``absolute_damping off``) and ``c_t = m_eff * gammat``. They agree at the reference
    effective mass ``m_ref`` when ``gamman = 2 beta sqrt(kn / m_ref)`` and ``gammat =
    xgammat * gamman``. For grain pairs m_ref = m_mean/2 (two grains of the mean mass
    pi <r^2>), for grain-target contacts m_ref = m_mean (LAMMPS's wall m_eff is the
    grain's mass). kn and kt are the same numbers as LAMMPS's.
    """

    kn: float
    kt: float
    friction: float
    restitution: float
    gamman_pair: float
    gammat_pair: float
    gamman_wall: float
    gammat_wall: float
    mass_mean: float
    beta: float


def liggghts_contact(cfg: config_mod.Config) -> LiggghtsContact:
    c = decks.contact(cfg)
    a = cfg.jet.polydispersity
    # diameters uniform in [1-a, 1+a]: <r^2> = (1 + a^2/3) / 4
    m_mean = decks.GRAIN_DENSITY * math.pi * 0.25 * (1.0 + a * a / 3.0)
    ln_e = math.log(c.restitution)
    beta = -ln_e / math.sqrt(math.pi**2 + ln_e**2)
    g_pair = 2.0 * beta * math.sqrt(c.kn / (0.5 * m_mean))
    g_wall = 2.0 * beta * math.sqrt(c.kn / m_mean)
    return LiggghtsContact(kn=c.kn, kt=c.kt, friction=c.friction, restitution=c.restitution,
                           gamman_pair=g_pair, gammat_pair=c.xgammat * g_pair,
                           gamman_wall=g_wall, gammat_wall=c.xgammat * g_wall,
                           mass_mean=m_mean, beta=beta)


def restitution_spread(cfg: config_mod.Config) -> dict[str, tuple[float, float]]:
    """The range of restitution coefficients LIGGGHTS's damping gives, per contact kind.

    With ``c_n = m_eff gamman`` the damping ratio is ``zeta = gamman sqrt(m_eff/kn)/2``
    and ``e = exp(-pi zeta / sqrt(1 - zeta^2))``; m_eff runs over the lightest to the
    heaviest pair (grain pairs) or grain (target).
    """
    lc = liggghts_contact(cfg)
    c = decks.contact(cfg)

    def e(gamman, m_eff):
        zeta = 0.5 * gamman * math.sqrt(m_eff / lc.kn)
        return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))

    return dict(pair=(e(lc.gamman_pair, 0.5 * c.mass_max), e(lc.gamman_pair, 0.5 * c.mass_min)),
                wall=(e(lc.gamman_wall, c.mass_max), e(lc.gamman_wall, c.mass_min)))


def _matrix(pair: float, wall: float) -> str:
    """A 3x3 peratomtypepair matrix: grains (types 1, 2) among themselves, and the target (3)."""
    rows = [[pair, pair, wall], [pair, pair, wall], [wall, wall, wall]]
    return " ".join(f"{v:.12g}" for row in rows for v in row)


# -- the schedule -------------------------------------------------------------------------

@dataclass(frozen=True)
class Schedule:
    """Every step-count decision of a run, made up front (as the LAMMPS driver makes them).

    ``feeds`` maps a step to the pieces added at its end (step 0: the initial column), as
    (bottom edge, piece index) pairs; ``checkpoints`` lists the checkpoint steps,
    ``inserted_mass`` the total mass inserted up to and including each feed step.
    """

    end: int
    log_every: int
    feeds: dict[int, list[tuple[float, int]]]
    checkpoints: list[int]
    tile_masses: tuple[float, ...]

    def inserted_mass(self, step: int) -> float:
        return sum(self.tile_masses[k] for s, added in self.feeds.items() if s <= step
                   for _, k in added)


def schedule(cfg: config_mod.Config, meta: dict) -> Schedule:
    s = meta["steps"]
    feed = decks.feed(cfg, meta["tile_length"])
    n_pieces = len(meta["tiles"])
    end, log_every, ck = s["end"], s["log_every"], s["checkpoint_every"]
    feeds: dict[int, list[tuple[float, int]]] = {}
    last = None
    count = 0

    def add(step):
        nonlocal last, count
        bottoms = feed.due(last, step)
        if bottoms:
            feeds[step] = [(b, (count + i) % n_pieces) for i, b in enumerate(bottoms)]
            count += len(bottoms)
            last = (bottoms[-1], step)

    add(0)
    checkpoints = []
    step = 0
    while step < end:
        step += min(log_every, end - step)
        add(step)
        if step % ck == 0 or step == end:
            checkpoints.append(step)
    return Schedule(end=end, log_every=log_every, feeds=feeds, checkpoints=checkpoints,
                    tile_masses=tuple(t["mass"] for t in meta["tiles"]))


# -- files the deck reads -----------------------------------------------------------------

def read_tile(path: str | Path) -> dict[str, np.ndarray]:
    """The packing tile of a run directory (``tile.data``, atom_style sphere lines).

    Returns ``diameter``, ``x``, ``y`` arrays in d, in the file's order.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputFileError(f"packing tile {path}: unreadable ({exc.strerror})") from None
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip().startswith("Atoms")) + 1
        rows = [ln.split() for ln in lines[start:] if ln.strip()]
        table = np.array([[float(v) for v in r[:7]] for r in rows])
        n = int(next(ln.split()[0] for ln in lines if ln.strip().endswith("atoms")))
    except (StopIteration, ValueError, IndexError):
        raise InputFileError(f"packing tile {path}: not a LAMMPS data file with an Atoms "
                             "section (atom-ID atom-type diameter density x y z)") from None
    if table.shape != (n, 7):
        raise InputFileError(f"packing tile {path}: header says {n} atoms, found "
                             f"{len(table)} lines")
    order = np.argsort(table[:, 0], kind="stable")
    return dict(diameter=table[order, 2], x=table[order, 4], y=table[order, 5])


def write_feed_dump(path: Path, tiles: list[dict], sched: Schedule, box,
                    after: int = -1) -> None:
    """One dump snapshot per feed step later than ``after``, grains shifted into place."""
    xlo, xhi, ylo, yhi = box
    with atomic_file(path) as tmp, open(tmp, "w") as f:
        for step in sorted(sched.feeds):
            if step <= after:
                continue
            added = [(b, tiles[k]) for b, k in sched.feeds[step]]
            m = sum(len(t["x"]) for _, t in added)
            f.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{m}\n"
                    f"ITEM: BOX BOUNDS ff ff pp\n{xlo:.17g} {xhi:.17g}\n{ylo:.17g} {yhi:.17g}\n"
                    f"{-ZHALF:g} {ZHALF:g}\nITEM: ATOMS id type x y vx vy radius\n")
            ids = FEED_ID_BASE + np.arange(1, m + 1)
            y = np.concatenate([t["y"] + b for b, t in added])
            x = np.concatenate([t["x"] for _, t in added])
            r = np.concatenate([0.5 * t["diameter"] for _, t in added])
            table = np.column_stack([ids, np.full(m, TYPE_MOBILE), x, y, np.zeros(m),
                                     np.full(m, -decks.U0), r])
            np.savetxt(f, table, fmt=["%d", "%d", "%.17g", "%.17g", "%.17g", "%.17g", "%.17g"])


def plate_stl(half_width: float, thickness: float, zhalf: float = ZHALF) -> str:
    """ASCII STL of the target outline |x| <= half_width, -thickness <= y <= 0, extruded
    through z in [-zhalf, zhalf]: four faces of two triangles each, normals outward."""
    x0, x1, y0, y1, z0, z1 = -half_width, half_width, -thickness, 0.0, -zhalf, zhalf
    faces = [  # (normal, four corners counter-clockwise seen from outside)
        ((0, 1, 0), [(x0, y1, z0), (x0, y1, z1), (x1, y1, z1), (x1, y1, z0)]),   # top
        ((0, -1, 0), [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)]),  # bottom
        ((-1, 0, 0), [(x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)]),  # left
        ((1, 0, 0), [(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)]),   # right
    ]
    out = ["solid plate"]
    for normal, (a, b, c, d) in faces:
        for tri in ((a, b, c), (a, c, d)):
            out.append(f"  facet normal {normal[0]:g} {normal[1]:g} {normal[2]:g}")
            out.append("    outer loop")
            out += [f"      vertex {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}" for p in tri]
            out.append("    endloop")
            out.append("  endfacet")
    out.append("endsolid plate")
    return "\n".join(out) + "\n"


# -- the deck -----------------------------------------------------------------------------

def liggghts_variables(cfg: config_mod.Config, meta: dict, start: int = 0,
                       restart: str | None = None) -> dict:
    """Everything the LIGGGHTS template needs, for a run from ``start`` (0 or a checkpoint)."""
    if cfg.target.kind not in ("slip", "stick"):
        raise ConfigError(f"target.kind = {cfg.target.kind!r}: unknown to the LIGGGHTS deck")
    lc = liggghts_contact(cfg)
    c = decks.contact(cfg)
    xlo, xhi, ylo, yhi = decks.box(cfg)
    s = meta["steps"]
    sched = schedule(cfg, meta)
    end, log_every = s["end"], s["log_every"]
    dump_every, avg_start = s["dump_every"], s["avg_start"]
    if end % log_every or dump_every % log_every or avg_start % dump_every:
        raise GranjetError(f"run.json steps {s}: end and dump_every must be multiples of "
                           "log_every and avg_start of dump_every")
    # The dump is defined one chunk before the window, so its first frame (at avg_start)
    # is written during a run, before that step's feed, as LAMMPS's `delay` does; frames
    # before avg_start are removed afterwards.
    dump_define = max(start, avg_start - log_every) if avg_start > 0 else start
    sentinel = end + 1
    return dict(
        seed=cfg.seed, kind=cfg.target.kind, config_toml=cfg.to_toml(),
        target_half=0.5 * cfg.target_width, target_thickness=cfg.target.thickness,
        xlo=xlo, xhi=xhi, ylo=ylo, yhi=yhi, zhalf=ZHALF,
        kn_matrix=_matrix(lc.kn, lc.kn), kt_matrix=_matrix(lc.kt, lc.kt),
        gamman_matrix=_matrix(lc.gamman_pair, lc.gamman_wall),
        gammat_matrix=_matrix(lc.gammat_pair, lc.gammat_wall),
        friction_matrix=_matrix(lc.friction, 0.0),
        dt=c.dt, skin=c.skin, grain_density=decks.GRAIN_DENSITY, u0=decks.U0,
        flux_line=meta["flux_line"], log_every=log_every, dump_every=dump_every, end=end,
        feed_steps=[st for st in sorted(sched.feeds)
                    if st >= start and not (st == start and start > 0)] + [sentinel],
        checkpoint_steps=[st for st in sched.checkpoints if st > start] + [sentinel],
        dump_define_step=dump_define, dump_format=DUMP_FORMAT,
        stick_every=decks.stick_every(cfg), stick_include="stick.liggghts",
        plate="plate.stl", feed_dump="feed.dump", start=start, restart=restart,
    )


def liggghts_deck(cfg: config_mod.Config, meta: dict, start: int = 0,
                  restart: str | None = None) -> str:
    """The LIGGGHTS deck of a run directory's config and run.json (pure: text only)."""
    return decks.render("liggghts/jet.liggghts.j2",
                        **liggghts_variables(cfg, meta, start=start, restart=restart))


def liggghts_stick() -> str:
    return decks.render("liggghts/stick.liggghts.j2")


def write_inputs(run_dir: Path, cfg: config_mod.Config, meta: dict, start: int = 0,
                 restart: str | None = None) -> Path:
    """Write the deck, the plate mesh and the feed snapshots; return the deck's path."""
    run_dir = Path(run_dir)
    (run_dir / "plate.stl").write_text(plate_stl(0.5 * cfg.target_width, cfg.target.thickness))
    sched = schedule(cfg, meta)
    tiles = [read_tile(run_dir / t["file"]) for t in meta["tiles"]]
    write_feed_dump(run_dir / "feed.dump", tiles, sched, decks.box(cfg),
                    after=start if start > 0 else -1)
    if cfg.target.kind == "stick":
        (run_dir / "stick.liggghts").write_text(liggghts_stick())
    name = "in.resume.liggghts" if restart else "in.jet.liggghts"
    deck = run_dir / name
    deck.write_text(liggghts_deck(cfg, meta, start=start, restart=restart))
    return deck


# -- dumps --------------------------------------------------------------------------------

_RAW_HEADER = "ITEM: ATOMS " + " ".join(_RAW_COLUMNS)
_HEADER = "ITEM: ATOMS " + " ".join(DUMP_COLUMNS)


def fix_dump_header(path: Path, zero_stuck_spin: bool = False) -> bool:
    """Make a LIGGGHTS dump frame byte-compatible with LAMMPS's, in place.

    LIGGGHTS 3.8's dump_modify has no ``colname``, so the header says ``c_sa[1] c_sa[2]
    c_sa[4]`` where LAMMPS's says ``sxx syy sxy`` (the values are the same: both are
    ``compute stress/atom`` pair parts, -1/2 r_ij (x) F_ij per grain, negative in
    compression); it also writes the box bounds with %g and ends every atom line with a
    space. ``zero_stuck_spin``: write omegaz = 0 for grains stuck to a stick target
    (type 2), which this LIGGGHTS cannot set in the run. Returns whether the file changed.
    """
    with open(path) as f:
        head = [f.readline() for _ in range(9)]
        if not head[8].startswith(_RAW_HEADER):
            return False
        rest = f.read()
    for i in (5, 6, 7):
        lo, hi = head[i].split()[:2]
        head[i] = f"{float(lo):.16e} {float(hi):.16e}\n"
    head[8] = _HEADER + "\n"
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
                 stick: bool = False) -> int:
    """Fix the headers of finished frames and drop frames before the averaging window.

    ``upto``: only frames at steps <= upto (the frame being written is left alone).
    Returns the number of frames kept.
    """
    kept = 0
    for path in sorted((Path(run_dir) / "dumps").glob("dump.*.txt")):
        try:
            step = int(path.name.split(".")[1])
        except ValueError:
            continue
        if upto is not None and step > upto:
            continue
        if step < avg_start:
            path.unlink()
            continue
        fix_dump_header(path, zero_stuck_spin=stick)
        kept += 1
    return kept


def pair_overlap_from_dumps(run_dir: Path) -> dict[int, float]:
    """The largest grain-grain overlap of every dump frame, by step."""
    from ..dumps import list_dumps, read_frame

    out = {}
    for step, path in list_dumps(Path(run_dir) / "dumps"):
        fr = read_frame(path, reader="numpy", step=step)
        out[step] = max_pair_overlap(fr.pos[:, 0], fr.pos[:, 1], fr.radius)
    return out


def fill_pair_overlap(run_dir: Path) -> int:
    """Fill the ledger's pair_overlap column from the dump frames (rows with a frame).

    The deck cannot compute the largest grain-grain overlap cheaply, so the ledger is
    written with NaN there; rows at steps with a dump frame (the averaging window) get the
    value from the frame afterwards. Returns the number of rows filled.
    """
    ledger = Path(run_dir) / "ledger.csv"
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


# -- running ------------------------------------------------------------------------------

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


def _spawn_pty(argv: list[str], cwd: Path, env: dict):
    """Start argv on a new pseudo-terminal; return (process, master fd)."""
    import pty
    import subprocess

    master, slave = pty.openpty()
    try:
        # a wide, raw-ish terminal: no line wrapping games, no echo
        import termios

        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~termios.ECHO
        attrs[1] &= ~termios.ONLCR
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
    except Exception:
        pass
    proc = subprocess.Popen(argv, cwd=cwd, env=env, stdin=slave, stdout=slave, stderr=slave,
                            close_fds=True, start_new_session=True)
    os.close(slave)
    return proc, master


def _read_lines(master: int, proc, on_line, out_file) -> None:
    """Read the pty until LIGGGHTS exits, calling on_line for every complete line."""
    import select

    buf = b""
    while True:
        try:
            ready, _, _ = select.select([master], [], [], 0.5)
        except InterruptedError:
            continue
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the child side closed
                chunk = b""
            if not chunk:
                break
            out_file.write(chunk)
            out_file.flush()
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for raw in lines:
                on_line(raw.decode("utf-8", "replace").rstrip("\r"))
        elif proc.poll() is not None:
            # drain what is left
            try:
                while True:
                    chunk = os.read(master, 65536)
                    if not chunk:
                        break
                    out_file.write(chunk)
                    buf += chunk
            except OSError:
                pass
            break
    if buf:
        for raw in buf.split(b"\n"):
            on_line(raw.decode("utf-8", "replace").rstrip("\r"))


class LiggghtsRun:
    """Runs the jet of one prepared run directory with LIGGGHTS."""

    def __init__(self, run_dir: str | Path, ranks: int = 1, resume: bool = False,
                 progress: bool = True):
        self.run_dir = Path(run_dir).resolve()
        self.cfg = config_mod.load(self.run_dir / "config.toml")
        self.meta = json.loads((self.run_dir / "run.json").read_text())
        if "tiles" not in self.meta:
            raise InputFileError(
                f"run file {self.run_dir / 'run.json'}: prepared by an older granjet (no jet "
                "pieces); start the run over with --overwrite")
        self.ranks = int(ranks)
        self.resume = resume
        self.show_progress = progress
        self.sched = schedule(self.cfg, self.meta)

    # -- state ----------------------------------------------------------------------------
    def _load_state(self) -> dict | None:
        return load_state(self.run_dir, "liggghts") if self.resume else None

    def _fed(self, step: int) -> tuple[int, float, float]:
        """Grains, mass and mass above the flux line of the pieces fed at ``step``."""
        added = self.sched.feeds.get(step, [])
        if not added:
            return 0, 0.0, 0.0
        if not hasattr(self, "_tiles"):
            self._tiles = [read_tile(self.run_dir / t["file"]) for t in self.meta["tiles"]]
        n, mass, above = 0, 0.0, 0.0
        for b, k in added:
            t = self._tiles[k]
            m = decks.GRAIN_DENSITY * np.pi * (0.5 * t["diameter"]) ** 2
            n += len(t["x"])
            mass += float(m.sum())
            above += float(m[t["y"] + b > self.meta["flux_line"]].sum())
        return n, mass, above

    # -- the command line ------------------------------------------------------------------
    def argv(self, deck: Path) -> list[str]:
        exe = liggghts_binary()
        args = [exe, "-in", deck.name, "-log", "log.liggghts", "-screen", "/dev/stdout",
                "-nocite"]
        if self.ranks > 1:
            mpirun = shutil.which("mpirun")
            if mpirun is None:
                raise GranjetError("run.ranks > 1 with LIGGGHTS needs OpenMPI's mpirun "
                                   "(apt-get install -y openmpi-bin)")
            extra = ["--allow-run-as-root"] if os.geteuid() == 0 else []
            return [mpirun, *extra, "--oversubscribe", "-np", str(self.ranks), *args]
        return args

    def run(self) -> dict:
        if self.ranks > 1:
            # Seen with Debian's LIGGGHTS 3.8 + OpenMPI: `read_dump ... add yes` (the feed)
            # segfaults in FixContactHistoryMesh::unpack_exchange when it migrates the new
            # grains to their ranks (the mesh target's contact history). Serial runs are fine.
            raise GranjetError(
                f"run.ranks = {self.ranks} with run.engine = 'liggghts': not supported; "
                "LIGGGHTS 3.8 crashes (segfault in FixContactHistoryMesh::unpack_exchange) "
                "when the feed adds grains under MPI with a mesh target. Run LIGGGHTS with "
                "ranks = 1, or use run.engine = 'lammps' for MPI")
        state = self._load_state()
        ckdir = self.run_dir / "checkpoints"
        ckdir.mkdir(exist_ok=True)
        (self.run_dir / "dumps").mkdir(exist_ok=True)
        s = self.meta["steps"]
        if state is None:
            start, restart = 0, None
            truncate_after(self.run_dir, -1)  # left by a run killed before its 1st checkpoint
            (self.run_dir / "ledger.csv").write_text(",".join(LEDGER_COLUMNS) + "\n")
            state = dict(engine="liggghts", step=0, wall_seconds=0.0, atom_steps=0.0,
                         restart=None)
        else:
            start, restart = state["step"], f"checkpoints/{state['restart']}"
            truncate_after(self.run_dir, start)
            if start >= s["end"]:
                return state  # the run had finished
        deck = write_inputs(self.run_dir, self.cfg, self.meta, start=start, restart=restart)
        argv = self.argv(deck)
        command = " ".join(shlex.quote(a) for a in argv)
        env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                   OMPI_MCA_rmaps_base_oversubscribe="1")
        bar = self._progress(start, s["end"])
        last = dict(step=start, atoms=None, t=time.perf_counter())
        self._out_tail: list[str] = []
        done = {"flag": False}
        ledger_fh = open(self.run_dir / "ledger.csv", "a")

        def on_line(line: str) -> None:
            self._out_tail.append(line)
            del self._out_tail[:-200]
            m = _LEDGER.match(line)
            if m:
                step, atoms = int(float(m.group(1))), int(float(m.group(2)))
                mass, above, nin, wall, stray, f_target, f_feed = (
                    float(m.group(i)) for i in range(3, 10))
                atoms -= int(round(stray))
                now = time.perf_counter()
                n = step - last["step"]
                prev_atoms = last["atoms"] if last["atoms"] is not None else atoms
                dt_wall = now - last["t"]
                state["wall_seconds"] += dt_wall
                state["atom_steps"] += 0.5 * (prev_atoms + atoms) * n
                state["step"] = step
                # the deck prints the row before this step's feed (see the template)
                fed_n, fed_mass, fed_above = self._fed(step)
                atoms, mass, above = atoms + fed_n, mass + fed_mass, above + fed_above
                row = (step, step * self.meta["dt"] / self.meta["time_unit"], atoms, mass, above,
                       self.sched.inserted_mass(step), int(round(nin)), max(0.0, wall),
                       float("nan"), f_target, f_feed, state["wall_seconds"],
                       state["atom_steps"])
                ledger_fh.write(",".join(f"{v:.10g}" if isinstance(v, float) else str(v)
                                         for v in row) + "\n")
                ledger_fh.flush()
                last.update(step=step, atoms=atoms, t=now)
                if bar is not None and n > 0:
                    bar.update(n)
                    bar.set_postfix_str(
                        f"t={step * self.meta['dt'] / self.meta['time_unit']:.2f} D_tar/U0, "
                        f"{atoms} grains, "
                        f"{atoms * n / max(dt_wall, 1e-9) / 1e6:.1f} M atom-steps/s")
                return
            m = _CHECKPOINT.match(line)
            if m:
                step, name = int(m.group(1)), m.group(2)
                old = state.get("restart")
                state.update(restart=name, checkpoint_step=step, step=step)
                write_json_atomic(ckdir / "state.json", state)
                if old and old != name:
                    (ckdir / old).unlink(missing_ok=True)
                finish_dumps(self.run_dir, self.meta["avg_start_step"], upto=step,
                             stick=self.cfg.target.kind == "stick")
                return
            if line.startswith("GRANJET done"):
                done["flag"] = True

        try:
            with open(self.run_dir / "liggghts.out", "ab") as out_file:
                proc, master = _spawn_pty(argv, self.run_dir, env)
                try:
                    _read_lines(master, proc, on_line, out_file)
                    rc = proc.wait()
                except KeyboardInterrupt as exc:
                    os.killpg(proc.pid, signal.SIGINT)
                    try:
                        proc.wait(timeout=10)
                    except Exception:
                        os.killpg(proc.pid, signal.SIGKILL)
                        proc.wait()
                    signum = getattr(exc, "signum", signal.SIGINT)
                    print(f"\ngranjet: stopped by {signal.Signals(signum).name}; resume from "
                          f"the last checkpoint with: granjet run --resume {self.run_dir}",
                          file=sys.stderr)
                    raise Stopped(signum, told=True) from None
                finally:
                    os.close(master)
        finally:
            ledger_fh.close()
            if bar is not None:
                bar.close()
        finish_dumps(self.run_dir, self.meta["avg_start_step"],
                     stick=self.cfg.target.kind == "stick")
        if rc == 0 and done["flag"]:
            fill_pair_overlap(self.run_dir)
        if rc != 0 or not done["flag"]:
            message = last_error("\n".join(self._out_tail)) or self._log_error()
            if message is None:
                message = ("LIGGGHTS stopped without an ERROR line; last output: "
                           + " | ".join(ln for ln in self._out_tail[-3:] if ln.strip()))
            error = EngineError("run", command, message, run_dir=self.run_dir, returncode=rc)
            full = full_disk_error(self.run_dir, error, state if state.get("restart") else None)
            raise full or error
        return state

    def _log_error(self) -> str | None:
        log = self.run_dir / "log.liggghts"
        if log.exists():
            return last_error(log.read_text(errors="replace"))
        return None

    def _progress(self, start: int, end: int):
        if not self.show_progress:
            return None
        from ..progress import bar

        return bar(end, start, f"{self.cfg.target.kind} jet (LIGGGHTS)")


def run_liggghts(run_dir: str | Path, ranks: int = 1, resume: bool = False,
                 progress: bool = True) -> dict:
    """Run a prepared run directory with LIGGGHTS; return the final state.

    Parameters
    ----------
    run_dir : path
        Prepared by :func:`granjet.run.prepare` (config.toml, run.json, tile.data).
    ranks : int
        MPI ranks (OpenMPI's ``mpirun``) or 1 for a serial run.
    resume : bool
        Continue from the last checkpoint (``checkpoints/state.json``).
    progress : bool
        Show a tqdm progress bar on stderr.

    Raises
    ------
    EngineError
        With LIGGGHTS's own last ERROR line, if it fails.
    """
    return LiggghtsRun(run_dir, ranks=ranks, resume=resume, progress=progress).run()


def liggghts_version() -> str:
    """``LIGGGHTS-PUBLIC 3.8.0`` or similar, from ``liggghts -h``."""
    import subprocess

    out = subprocess.run([liggghts_binary(), "-h"], capture_output=True, text=True,
                         timeout=30).stdout
    m = re.search(r"\(Version ([^,)]+)", out)
    return f"LIGGGHTS {m.group(1)}" if m else "LIGGGHTS (unknown version)"


class LiggghtsEngine(Engine):
    """LIGGGHTS 3.8 as a subprocess (:class:`LiggghtsRun`); serial only (see the module
    docstring: its feed crashes under MPI)."""

    name = "liggghts"
    supports_mpi = False

    def version(self) -> str:
        return liggghts_version()

    def run(self, run_dir: str | Path, ranks: int = 1, resume: bool = False) -> None:
        run_liggghts(run_dir, ranks=ranks, resume=resume)
