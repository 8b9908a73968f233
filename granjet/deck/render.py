"""Input decks, rendered from the templates in ``inputs/`` (Jinja2, StrictUndefined).

Rendering is a pure function of the config (and, for the feed, of where the next tile of
packing goes): no engine is touched here. This module also holds the feed geometry
both engines share; the contact law and the time step are :mod:`granjet.config.contact`'s,
the box, step counts and margins :mod:`granjet.config.derived`'s.

Units: LAMMPS ``lj`` with the mean grain diameter d = 1, the jet speed U0 = 1 and the
grain material's areal density 1, so a disk of radius r has mass pi r^2 and the time unit
is d/U0.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import jinja2

from granjet.version import __version__
from granjet.config import Config
from granjet.errors import ConfigError
from granjet.config.contact import GRAIN_DENSITY, U0, contact
from granjet.config import derived
from granjet.config.derived import box, flux_line, near_margin, rigid_line, steps, stick_every
from granjet.config.shipped import template_source
from granjet.fields.dumps import FORMATS


@lru_cache(maxsize=None)
def _environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FunctionLoader(template_source),  # granjet.inputs, via importlib.resources
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render(template: str, **variables) -> str:
    """Render ``inputs/<template>`` with ``variables``; a missing variable is an error."""
    return _environment().get_template(template).render(version=__version__, **variables)


@dataclass(frozen=True)
class Feed:
    """Where the tiles of packing go so the jet enters steadily at U0.

    The jet is a stack of pieces of length L moving rigidly at -U0 above the impact
    region: the pieces are consecutive cuts of one packing that is periodic along the jet
    (:func:`granjet.packing.pieces`), fed in order and then again from the first, so the
    joints are seamless. Piece k's bottom edge starts at ``y0_k`` and moves down at U0,
    so its position at any step follows from the step count alone; every rank of an MPI
    run, and a resumed run, therefore agrees on it without asking the engine. A new piece
    is put on top of the last one as soon as it fits under the box top.
    """

    tile_length: float
    box_top: float
    first_bottom: float
    dt: float

    def top(self, start_bottom: float, start_step: int, step: int) -> float:
        """Top edge at ``step`` of a tile whose bottom was at ``start_bottom`` at ``start_step``."""
        return start_bottom + self.tile_length - U0 * self.dt * (step - start_step)

    def due(self, last: tuple[float, int] | None, step: int) -> list[float]:
        """Bottom edges of the tiles to add at ``step``, lowest first.

        ``last`` is the last tile added, as (its bottom edge, the step it was added at),
        or None before the first tile, which goes at ``first_bottom``.
        """
        bottoms = []
        while True:
            bottom = self.first_bottom if last is None else self.top(*last, step)
            if not self.fits(bottom):
                return bottoms
            bottoms.append(bottom)
            last = (bottom, step)

    def fits(self, bottom: float) -> bool:
        """Whether a tile with this bottom edge fits in the box (grains poke out by < 0.6 d)."""
        return bottom + self.tile_length + 0.6 <= self.box_top


def feed(cfg: Config, tile_length: float | None = None) -> Feed:
    """The feed of a config; ``tile_length`` is the pieces' actual length (run.json's
    ``tile_length``: a jammed packing's period, and so its pieces, are only known once it
    is made), by default the configured one."""
    return Feed(tile_length=tile_length or cfg.tile_length, box_top=box(cfg)[3],
                first_bottom=cfg.domain.gap, dt=contact(cfg).dt)


def tile_file(k: int) -> str:
    """Name, in the run directory, of the data file of the jet's piece k."""
    return f"tile.{int(k)}.data"


#: steps between the neighbour lists' displacement checks (see jet.lmp.j2)
NEIGH_EVERY = 5

#: LAMMPS commands that renew the chunk's groups, run before every chunk: the rigid part
#: of the feed (:func:`rigid_line`), the grains near the target (:func:`near_margin`)
#: and the rest
RENEW_GROUPS = ("group rigid clear", "group rigid region rigidzone",
                "group near clear", "group near region nearzone",
                "group far clear", "group far subtract all near")


#: what a run on more than one rank does at the end of every chunk, after its feed and
#: stray removal and before any checkpoint: a full set-up, no step. LAMMPS's write_restart
#: first moves the grains that left their rank's domain to their new owner (an exchange,
#: and new ghosts), and then the contact-history fix copies the histories into the file
#: from the neighbour list of the last build (FixNeighHistory::write_restart calls
#: pre_exchange), whose indices no longer name the same grains once the exchange moved
#: one: histories go to the wrong pairs, in the file and in the running LAMMPS alike. On 2
#: ranks that happened at most checkpoints, so a run stopped off the checkpoint cadence (a
#: SIGTERM: one checkpoint more) and resumed differed from the unstopped one (2026-12-17,
#: docs/run-directory.md). After the set-up the list is new, the exchange moves nothing
#: and the ghosts come back in the same order. It runs on every chunk, not only before a
#: checkpoint, because a set-up is not a no-op: its force evaluation rescales the history
#: of a sliding contact to the Coulomb limit again (LAMMPS's linear_history does that even
#: when it does not update histories), which moves it by round-off; a stop must not add
#: one. A serial run skips it (its write_restart moves no grain but those lost through the
#: box), so serial runs are what they were, bit for bit.
RESTART_SETUP = "run 0 pre yes post no"

#: ranks from which the box is cut by recursive bisection of the load (`balance rcb`);
#: below it, the cut at the jet's axis (``processors 2 * 1``, jet.lmp.j2), which balances 2
#: ranks exactly by the jet's symmetry
RCB_RANKS = 3
#: the decompositions a run can ask for (the environment variable
#: :data:`DECOMPOSITION_VARIABLE`), besides ``auto``: by the rank count, as above
DECOMPOSITIONS = ("auto", "axis", "rcb")
DECOMPOSITION_VARIABLE = "GRANJET_DECOMPOSITION"
#: what a grain of the rigid feed costs a step against a free grain's, the weight the
#: bisection gives it: the feed's mutual contacts are not computed, so it costs the
#: per-grain work (integration, fixes, binning: alpha) without the contacts (beta a pair,
#: about 2.9 pairs a free grain). Measured on the default and d56 jets' developed states,
#: serial (LAMMPS's timer: Modify + Neigh + Other against Pair; 2026-12-17, a shared
#: machine), alpha/beta = 1.3-1.7: alpha / (alpha + 2.9 beta) = 0.31-0.37
#: (bench/bench_mpi.py --imbalance). With it the ranks' work (alpha grains + beta pairs)
#: is within 2-8 % of the mean at 4-16 ranks, against 17-25 % with every grain weighted 1
RIGID_WEIGHT = 0.35


def decomposition(ranks: int, asked: str | None = None) -> str:
    """How a run on ``ranks`` ranks cuts the box: ``serial`` (1 rank), ``axis`` (the cut
    at x = 0 for an even count, LAMMPS's even slabs in y beyond 2) or ``rcb`` (recursive
    bisection of the load, renewed every chunk). ``asked``: ``auto`` or None (``axis`` for
    2 ranks, ``rcb`` for 3 or more), ``axis`` or ``rcb``."""
    if asked not in (None, "", *DECOMPOSITIONS):
        raise ConfigError(f"{DECOMPOSITION_VARIABLE} = {asked!r}: must be one of "
                          f"{', '.join(DECOMPOSITIONS)} (or unset: auto)")
    if ranks <= 1:
        return "serial"
    if asked in ("axis", "rcb"):
        return asked
    return "rcb" if ranks >= RCB_RANKS else "axis"


def mpi_setup(cfg: Config, method: str) -> tuple[str, ...]:
    """LAMMPS commands after the set-up deck for a run cut by ``method``
    (:func:`decomposition`; none but for ``rcb``: the deck is the same for every rank
    count). ``outside`` is every grain outside the box, as LAMMPS's ``boundary f`` decides
    it (lo <= x < hi inside)."""
    if method != "rcb":
        return ()
    return ("comm_style tiled",
            'variable outside atom "(x < xlo) || (x >= xhi) || (y < ylo) || (y >= yhi)"')


def mpi_chunk(method: str) -> tuple[str, ...]:
    """LAMMPS commands before every chunk, after :data:`RENEW_GROUPS`, for a run cut by
    ``method``: for ``rcb``, the cuts renewed to balance the ranks' load.

    The grains that left the box since the last neighbour-list build are deleted first.
    ``balance`` hands every rank's grains to their new owners after an exchange that drops
    the grains outside a fixed boundary, and then finds fewer grains than LAMMPS counted
    and stops ("Lost atoms via balance"); the chunk's set-up would drop them anyway,
    before any force on them is computed. The cuts are a function of the grains'
    positions and groups only (weights by the group ``rigid``, no timings), so a run
    repeated on the same number of ranks repeats bit for bit.
    """
    if method != "rcb":
        return ()
    return ("delete_atoms variable outside compress no",
            f"balance 1.0 rcb weight group 1 rigid {RIGID_WEIGHT}")


#: the LAMMPS dump style of each output.dump_format (custom/gz: the wheel's COMPRESS
#: package, zlib in the process; binary: plain custom, to a *.bin file)
DUMP_STYLES = {"text": "custom", "gzip": "custom/gz", "binary": "custom"}


def _grown(cfg: Config, by: float) -> str:
    """The target's block grown by ``by`` on every side, as a LAMMPS region's x and y bounds."""
    half, thick = 0.5 * cfg.target_width, cfg.target.thickness
    return " ".join(f"{v:.6f}" for v in (-half - by, half + by, -thick - by, by))


def lammps_variables(cfg: Config) -> dict:
    """Everything the LAMMPS templates need, computed once from the config."""
    c = contact(cfg)
    xlo, xhi, ylo, yhi = box(cfg)
    s = steps(cfg)
    line = flux_line(cfg)
    reach = 0.5 * (1 + cfg.jet.polydispersity)  # the largest radius
    margin = near_margin(c.dt, s["log_every"], cfg.jet.polydispersity)
    return dict(
        seed=cfg.seed, kind=cfg.target.kind, jet_width=cfg.jet.width,
        target_half=0.5 * cfg.target_width, target_thickness=cfg.target.thickness,
        xlo=xlo, xhi=xhi, ylo=ylo, yhi=yhi,
        kn=c.kn, kt=c.kt, restitution=c.restitution, friction=c.friction,
        xgammat=c.xgammat, dt=c.dt, skin=c.skin, grain_density=GRAIN_DENSITY, u0=U0,
        dump_every=s["dump_every"], avg_start=s["avg_start"], log_every=s["log_every"],
        sample_every=s["sample_every"], samples=s["log_every"] // s["sample_every"],
        strip_width=cfg.analysis.bin_size, dump_format=cfg.output.dump_format,
        dump_style=DUMP_STYLES[cfg.output.dump_format],
        dump_suffix=FORMATS[cfg.output.dump_format],
        flux_line=line, rigid_line=rigid_line(line, c.dt, s["log_every"]),
        near_margin=margin, near_zone=_grown(cfg, margin), speed_bound=derived.SPEED_BOUND,
        contact_reach=reach, contact_zone=_grown(cfg, reach),
        neigh_every=NEIGH_EVERY,
        fields=cfg.output.fields,
        config_toml=cfg.to_toml(),
    )


def _grown_3d(cfg: Config, by: float) -> str:
    """The round target's bounding box grown by ``by``, as a LAMMPS block's x, y, z bounds."""
    half, thick = 0.5 * cfg.target_width + by, cfg.target.thickness
    return " ".join(f"{v:.6f}" for v in (-half, half, -thick - by, by, -half, half))


def lammps_variables_3d(cfg: Config) -> dict:
    """:func:`lammps_variables` for a round jet (``inputs/lammps/jet3d.lmp.j2``): the
    near-target and contact zones are the disk's bounding box grown (a superset of the
    grown disk, so no contact is missed), and the pressure profile is in annuli."""
    out = lammps_variables(cfg)
    c = contact(cfg)
    s = steps(cfg)
    margin = near_margin(c.dt, s["log_every"], cfg.jet.polydispersity)
    out.update(near_zone=_grown_3d(cfg, margin),
               contact_zone=_grown_3d(cfg, out["contact_reach"]),
               strips=len(derived.disk_annuli(cfg)) - 1)
    return out


def lammps_deck(cfg: Config, restart: str | None = None, restart_step: int = 0) -> str:
    """The LAMMPS set-up deck: box (or restart), contact law, target, fixes, dumps.

    A deck that resumes from ``restart`` (written at ``restart_step``) dumps only after
    that step: the frame at the checkpoint step is on disk already, and LAMMPS would
    otherwise write it again at the set-up, from forces summed in another order.
    """
    if cfg.axisymmetric:
        variables = lammps_variables_3d(cfg)
    else:
        variables = lammps_variables(cfg)
    if restart:
        variables["dump_after"] = max(variables["avg_start"], restart_step + 1)
    template = "lammps/jet3d.lmp.j2" if cfg.axisymmetric else "lammps/jet.lmp.j2"
    return render(template, restart=restart, **variables)


def chunk_command(cfg: Config, steps: int) -> str:
    """The LAMMPS command that runs one chunk of ``steps`` steps (driver and deck alike).

    A chunk starts with a full set-up (``pre yes``: atoms sorted, neighbour lists built,
    forces computed afresh), so a run resumed at a chunk's start is the run never stopped.
    A stick target's update (:func:`lammps_stick`) runs between segments of
    :func:`stick_every` steps (``run every``); ``pre no`` makes those segments one
    continuous integration: LAMMPS sets up a run's first segment whatever ``pre`` says,
    and with ``pre yes`` it would set up every segment again (a force evaluation and all
    the fixes' set-ups every few steps, which halved a stick run's speed).
    """
    if cfg.target.kind == "stick":
        return f'run {steps} pre no post no every {stick_every(cfg)} "include stick.lmp"'
    return f"run {steps} pre yes post no"


def lammps_stick() -> str:
    """LAMMPS commands that stop, for good, the grains touching a stick target."""
    return render("lammps/stick.lmp.j2")


def lammps_feed(tile_data: str, bottom: float, spheres: bool = False) -> str:
    """LAMMPS commands that add one tile of packing with its bottom edge at ``bottom``
    (of spheres, the material's density a volume one, for a round jet)."""
    return render("lammps/feed.lmp.j2", tile_data=tile_data, bottom=bottom,
                  grain_density=GRAIN_DENSITY, u0=U0, spheres=spheres)
