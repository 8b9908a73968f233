"""The LIGGGHTS jet's inputs: the contact law matched to LAMMPS's, the step schedule
(feed and checkpoint steps, decided up front from the step count), the files the deck
reads (``feed.dump``, ``plate.stl``, ``stick.liggghts``) and the rendered deck.

Pure functions of the config and the run record apart from :func:`write_inputs`, which
writes them into a run directory. The differences from the LAMMPS engine are listed in
:mod:`granjet.engines.liggghts`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granjet import config as config_mod
from granjet.config.contact import GRAIN_DENSITY, U0, contact
from granjet.config.derived import box, stick_every
from granjet.deck import render as decks
from granjet.rundir import RunRecord
from granjet.errors import ConfigError, GranjetError, InputFileError
from granjet.files import atomic_file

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
#: the round jet's (jet.geometry = "axisymmetric") dump columns, as the LAMMPS 3D deck
#: names them, and what LIGGGHTS writes: the disk's force on the grain is its wall fix's
#: stored force (``store_force yes``); LIGGGHTS 3.8 keeps no per-grain contact point, so
#: wcx wcy wcz are added to the finished frames from the disk's geometry
#: (:func:`granjet.engines.liggghts.output.disk_contact_points`)
DUMP_COLUMNS_3D = ("id", "type", "radius", "mass", "x", "y", "z", "vx", "vy", "vz",
                   "sxx", "syy", "szz", "sxy", "sxz", "syz", "wfx", "wfy", "wfz",
                   "wcx", "wcy", "wcz")
_RAW_COLUMNS_3D = (DUMP_COLUMNS_3D[:10] + tuple(f"c_sa[{k}]" for k in range(1, 7))
                   + tuple(f"f_force_target[{k}]" for k in range(1, 4)))
DUMP_FORMAT_3D = "%d %d" + " %.9g" * (len(_RAW_COLUMNS_3D) - 2)
#: sides of the polygon the disk target's mesh is made of (its vertices on the circle:
#: the mesh's area is 1 - sin(2 pi/n)/(2 pi/n) = 0.07 % short of the disk's at n = 96)
DISK_SEGMENTS = 96
#: ids of the grains in feed.dump: above any id the run hands out, so read_dump adds them
#: (a matching id would be taken as an existing grain) and numbers them consecutively
FEED_ID_BASE = 1_000_000_000


# -- the contact law ----------------------------------------------------------------------

@dataclass(frozen=True)
class LiggghtsContact:
    """hooke/stiffness parameters matched to :func:`granjet.config.contact.contact`.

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
    c = contact(cfg)
    a = cfg.jet.polydispersity
    if cfg.axisymmetric:  # spheres: diameters uniform in [1-a, 1+a], <d^3> = 1 + a^2
        m_mean = GRAIN_DENSITY * math.pi / 6.0 * (1.0 + a * a)
    else:  # disks: <r^2> = (1 + a^2/3) / 4
        m_mean = GRAIN_DENSITY * math.pi * 0.25 * (1.0 + a * a / 3.0)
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
    c = contact(cfg)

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


def schedule(cfg: config_mod.Config, meta: RunRecord) -> Schedule:
    s = meta.steps
    feed = decks.feed(cfg, meta.tile_length)
    n_pieces = len(meta.tiles)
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
                    tile_masses=tuple(t["mass"] for t in meta.tiles))


# -- files the deck reads -----------------------------------------------------------------

def read_tile(path: str | Path) -> dict[str, np.ndarray]:
    """The packing tile of a run directory (``tile.data``, atom_style sphere lines).

    Returns ``diameter``, ``x``, ``y``, ``z`` arrays in d, ordered by atom id.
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
    return dict(diameter=table[order, 2], x=table[order, 4], y=table[order, 5],
                z=table[order, 6])


def write_feed_dump(path: Path, tiles: list[dict], sched: Schedule, box,
                    after: int = -1, spheres: bool = False) -> None:
    """One dump snapshot per feed step later than ``after``, grains shifted into place
    (``spheres``: a round jet's, with z, in a box whose z spans its x)."""
    xlo, xhi, ylo, yhi = box
    if spheres:
        zbox, columns = f"ff ff ff\n{xlo:.17g} {xhi:.17g}\n{ylo:.17g} {yhi:.17g}\n" \
            f"{xlo:.17g} {xhi:.17g}", "id type x y z vx vy vz radius"
    else:
        zbox, columns = f"ff ff pp\n{xlo:.17g} {xhi:.17g}\n{ylo:.17g} {yhi:.17g}\n" \
            f"{-ZHALF:g} {ZHALF:g}", "id type x y vx vy radius"
    with atomic_file(path) as tmp, open(tmp, "w") as f:
        for step in sorted(sched.feeds):
            if step <= after:
                continue
            added = [(b, tiles[k]) for b, k in sched.feeds[step]]
            m = sum(len(t["x"]) for _, t in added)
            f.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{m}\n"
                    f"ITEM: BOX BOUNDS {zbox}\nITEM: ATOMS {columns}\n")
            ids = FEED_ID_BASE + np.arange(1, m + 1)
            x, y, d = (np.concatenate([t[key] + b if key == "y" else t[key]
                                       for b, t in added])
                       for key in ("x", "y", "diameter"))
            zero, down = np.zeros(m), np.full(m, -U0)
            if spheres:
                z = np.concatenate([t["z"] for _, t in added])
                cols = [ids, np.full(m, TYPE_MOBILE), x, y, z, zero, down, zero, 0.5 * d]
            else:
                cols = [ids, np.full(m, TYPE_MOBILE), x, y, zero, down, 0.5 * d]
            np.savetxt(f, np.column_stack(cols), fmt=["%d", "%d"] + ["%.17g"] * (len(cols) - 2))


def _stl(name: str, triangles) -> str:
    """ASCII STL of ``triangles`` (three corners each, counter-clockwise seen from outside)."""
    out = [f"solid {name}"]
    for tri in triangles:
        a, b, c = (np.asarray(p, float) for p in tri)
        n = np.cross(b - a, c - a)
        n = n / np.linalg.norm(n)
        out.append(f"  facet normal {n[0]:.12g} {n[1]:.12g} {n[2]:.12g}")
        out.append("    outer loop")
        out += [f"      vertex {p[0]:.12g} {p[1]:.12g} {p[2]:.12g}" for p in (a, b, c)]
        out.append("    endloop")
        out.append("  endfacet")
    out.append(f"endsolid {name}")
    return "\n".join(out) + "\n"


def disk_stl(radius: float, thickness: float, segments: int = DISK_SEGMENTS) -> str:
    """ASCII STL of the round jet's disk target: the closed cylinder x^2 + z^2 <= radius^2,
    -thickness <= y <= 0 (the LAMMPS deck's region), as a prism on a regular polygon of
    ``segments`` sides with its vertices on the circle. Each face (top, bottom) is cut into
    rings of near-equilateral triangles, not a fan of slivers from the centre: LIGGGHTS's
    mesh neighbour lists bin triangles by their bounding boxes, and slivers meeting at one
    point crowd one bin."""
    th = 2.0 * np.pi * np.arange(segments) / segments
    rings = max(1, int(round(radius / (2.0 * np.pi * radius / segments) / 2.0)))
    tris = []

    def face(y, up):
        # concentric polygons of radius radius*k/rings with max(6, segments*k/rings) sides,
        # joined ring to ring; the innermost ring is a fan around the centre
        prev = [(0.0, y, 0.0)]
        for k in range(1, rings + 1):
            n = segments if k == rings else max(6, int(round(segments * k / rings)))
            a = 2.0 * np.pi * np.arange(n) / n
            cur = [(radius * k / rings * np.cos(t), y, radius * k / rings * np.sin(t))
                   for t in a]
            # merge the two rings by angle: a strip of triangles between them
            i = j = 0
            pa = np.concatenate([2 * np.pi * np.arange(len(prev)) / len(prev), [2 * np.pi]])
            ca = np.concatenate([a, [2 * np.pi]])
            while i < len(prev) or j < n:
                if len(prev) == 1:
                    tri = (prev[0], cur[j % n], cur[(j + 1) % n])
                    j += 1
                elif j < n and (i >= len(prev) or ca[j + 1] <= pa[i + 1]):
                    tri = (prev[i % len(prev)], cur[j % n], cur[(j + 1) % n])
                    j += 1
                else:
                    tri = (prev[i % len(prev)], cur[j % n], prev[(i + 1) % len(prev)])
                    i += 1
                # corners counter-clockwise seen from +y (increasing angle about y is
                # clockwise seen from +y with z = r sin(t)): flip for the top face
                tris.append(tri[::-1] if up else tri)
                if len(prev) == 1 and j >= n:
                    break
            prev = cur

    face(0.0, up=True)
    face(-thickness, up=False)
    for k in range(segments):  # the side: one quad of two triangles per polygon side
        t0, t1 = th[k], th[(k + 1) % segments]
        p = [(radius * np.cos(t), y, radius * np.sin(t)) for t, y in
             ((t0, -thickness), (t1, -thickness), (t1, 0.0), (t0, 0.0))]
        tris += [(p[0], p[3], p[2]), (p[0], p[2], p[1])]
    return _stl("disk", tris)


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

def liggghts_variables(cfg: config_mod.Config, meta: RunRecord, start: int = 0,
                       restart: str | None = None) -> dict:
    """Everything the LIGGGHTS template needs, for a run from ``start`` (0 or a checkpoint)."""
    if cfg.target.kind not in ("slip", "stick"):
        raise ConfigError(f"target.kind = {cfg.target.kind!r}: unknown to the LIGGGHTS deck")
    lc = liggghts_contact(cfg)
    c = contact(cfg)
    xlo, xhi, ylo, yhi = box(cfg)
    s = meta.steps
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
    out = dict(
        seed=cfg.seed, kind=cfg.target.kind, config_toml=cfg.to_toml(),
        target_half=0.5 * cfg.target_width, target_thickness=cfg.target.thickness,
        xlo=xlo, xhi=xhi, ylo=ylo, yhi=yhi, zhalf=ZHALF,
        kn_matrix=_matrix(lc.kn, lc.kn), kt_matrix=_matrix(lc.kt, lc.kt),
        gamman_matrix=_matrix(lc.gamman_pair, lc.gamman_wall),
        gammat_matrix=_matrix(lc.gammat_pair, lc.gammat_wall),
        friction_matrix=_matrix(lc.friction, 0.0),
        dt=c.dt, skin=c.skin, grain_density=GRAIN_DENSITY, u0=U0,
        flux_line=meta.flux_line, log_every=log_every, dump_every=dump_every, end=end,
        feed_steps=[st for st in sorted(sched.feeds)
                    if st >= start and not (st == start and start > 0)] + [sentinel],
        checkpoint_steps=[st for st in sched.checkpoints if st > start] + [sentinel],
        dump_define_step=dump_define, dump_format=DUMP_FORMAT,
        stick_every=stick_every(cfg), stick_include="stick.liggghts",
        plate="plate.stl", feed_dump="feed.dump", start=start, restart=restart,
    )
    if cfg.axisymmetric:  # a cube-ish box (z spans x, as in the LAMMPS 3D deck), a disk
        out.update(zlo=xlo, zhi=xhi, dump_format=DUMP_FORMAT_3D, plate="disk.stl",
                   disk_segments=DISK_SEGMENTS)
    return out


def liggghts_deck(cfg: config_mod.Config, meta: RunRecord, start: int = 0,
                  restart: str | None = None) -> str:
    """The LIGGGHTS deck of a run directory's config and run.json (pure: text only)."""
    template = "liggghts/jet3d.liggghts.j2" if cfg.axisymmetric else "liggghts/jet.liggghts.j2"
    return decks.render(template, **liggghts_variables(cfg, meta, start=start, restart=restart))


def liggghts_stick() -> str:
    return decks.render("liggghts/stick.liggghts.j2")


def write_inputs(run_dir: Path, cfg: config_mod.Config, meta: RunRecord, start: int = 0,
                 restart: str | None = None) -> Path:
    """Write the deck, the plate mesh and the feed snapshots; return the deck's path."""
    run_dir = Path(run_dir)
    if cfg.axisymmetric:
        (run_dir / "disk.stl").write_text(disk_stl(0.5 * cfg.target_width,
                                                   cfg.target.thickness))
    else:
        (run_dir / "plate.stl").write_text(plate_stl(0.5 * cfg.target_width,
                                                     cfg.target.thickness))
    sched = schedule(cfg, meta)
    tiles = [read_tile(run_dir / t["file"]) for t in meta.tiles]
    write_feed_dump(run_dir / "feed.dump", tiles, sched, box(cfg),
                    after=start if start > 0 else -1, spheres=cfg.axisymmetric)
    if cfg.target.kind == "stick":
        (run_dir / "stick.liggghts").write_text(liggghts_stick())
    name = "in.resume.liggghts" if restart else "in.jet.liggghts"
    deck = run_dir / name
    deck.write_text(liggghts_deck(cfg, meta, start=start, restart=restart))
    return deck
