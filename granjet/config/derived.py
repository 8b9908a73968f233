"""What a config implies: the simulation box, the step counts and cadences, the feed's
lines, the margins, computed in one place.

These are pure functions of a :class:`~granjet.config.Config` (and of the time step its
contact law gives). :func:`granjet.deck.prepare.prepare` evaluates them once and writes them
into the run record (``run.json``, :class:`granjet.rundir.RunRecord`), which every later
stage reads; the decks are rendered from the same functions, so a deck and its record
cannot disagree.
"""

from __future__ import annotations

from granjet.config.contact import U0, contact
from granjet.config.settings import Config


#: the packing fraction of a just-jammed packing of these disks (diameters uniform in
#: [0.8, 1.2] d): the packing protocol chooses its number of disks with it, so that the
#: packing's period comes out close to the length asked for, and the cost plan counts
#: grains with it (measured for a = 0.2: 0.8413 +- 0.0003 at W = 20, L = 160, seeds 1..5;
#: 0.839 +- 0.0013 at W = 12, L = 24; 0.842 on the default jet's)
PHI_JAMMED = 0.84


#: the volume fraction of a just-jammed packing of these spheres (the round jet,
#: jet.geometry = "axisymmetric"; granjet.packing.spheres measures it: 0.636 at W = 6 d)
PHI_JAMMED_3D = 0.64


def disk_annuli(cfg: Config) -> list[float]:
    """Radial edges (d) of the annuli a round jet's disk target is binned in for its
    pressure profile: equal widths of about analysis.bin_size from r = 0 to D_tar/2."""
    half = 0.5 * cfg.target_width
    n = max(1, int(round(half / cfg.analysis.bin_size)))
    return [half * k / n for k in range(n + 1)]


def flux_line(cfg: Config) -> float:
    """Height (d) of the flux line, the rigid feed's lower edge: the initial gap between
    the jet front and the target plus ``domain.upstream`` jet widths."""
    return cfg.domain.gap + cfg.domain.upstream * cfg.jet.width


def box(cfg: Config) -> tuple[float, float, float, float]:
    """The simulation box, with room for one more piece above the configured column (and
    5 % to spare: a jammed packing's pieces come out a little longer or shorter than
    configured)."""
    xlo, xhi, ylo, yhi = cfg.box
    return (xlo, xhi, ylo, yhi + 1.05 * cfg.tile_length + 1.0)


def steps(cfg: Config) -> dict[str, int]:
    """Step counts of the run: its end, the start of the averaging window, the cadences."""
    dt = contact(cfg).dt
    unit = cfg.time_unit

    def multiple(duration, of, least=1):
        """The nearest multiple of ``of`` steps to ``duration``, at least ``least`` of them.

        Nearest, not floor: 0.1 D_tar/U0 may come to 4051.4 steps when 0.05 comes to
        2025.7, and a floor would then dump twice as often as asked.
        """
        return max(least, int(round(duration * unit / dt / of))) * of

    sample = sample_every(cfg)
    if multiple(cfg.output.log_interval, 1) < sample:
        sample = 1  # chunks shorter than the sampling interval: sample every step
    log_every = multiple(cfg.output.log_interval, sample)
    dump_every = multiple(cfg.output.dump_interval, log_every)
    avg_start = multiple(cfg.time.transient, dump_every, least=0)
    end = avg_start + multiple(cfg.time.average, dump_every)
    checkpoint_every = multiple(cfg.output.checkpoint_interval, log_every)
    return dict(end=end, avg_start=avg_start, dump_every=dump_every, log_every=log_every,
                checkpoint_every=checkpoint_every, sample_every=sample)


def rigid_line(flux_line: float, dt: float, log_every: int) -> float:
    """Lowest height of the grains whose contacts with each other are left out for a chunk.

    The column above the flux line moves rigidly at -U0 (its forces are zeroed), so the
    forces between two of its grains are never used. A grain above this line at the start
    of a chunk is still above the flux line at its end: the chunk's travel, U0 dt
    log_every, plus half a grain to spare against round-off.
    """
    return round(flux_line + U0 * dt * log_every + 0.5, 6)


#: the fastest a grain is assumed to move, in U0, when choosing which grains the target's
#: contacts are computed for (:func:`near_margin`). The jet arrives at U0 and a perfect
#: fluid leaves at U0; the fastest grains measured (docs/performance.md) were splashes
#: of the first impact: 3.0 U0 in the default jet, 2.4 U0 onto a stick target, 3.9 U0 with
#: elastic frictionless grains (e = 1, mu = 0). The margin's cost hardly depends on its
#: width, so the bound is set well above those. The deck checks it every sample; a grain
#: that breaks it stops the run with an error.
SPEED_BOUND = 10.0


def near_margin(dt: float, log_every: int, polydispersity: float) -> float:
    """How far from the target a grain may be at a chunk's start and still touch it then.

    The target's contacts are computed only for the grains this close to it at the start
    of a chunk (the group ``near``, renewed before every chunk): the largest radius, plus
    a chunk's travel at :data:`SPEED_BOUND`. A grain farther away cannot reach the target
    within the chunk unless it moves faster than the bound, which the deck checks.
    """
    return round(0.5 * (1 + polydispersity) + SPEED_BOUND * U0 * dt * log_every, 6)


def sample_every(cfg: Config) -> int:
    """Steps between the samples of the ledger's forces and the target's strips.

    Five a collision: a contact's force lasts at least ``steps_per_collision`` steps (the
    lightest pair; a grain on the target, twice the effective mass, lasts sqrt(2) longer),
    so the samples, at a phase that has nothing to do with any contact's, average to the
    every-step mean. Sampling every step cost 20 % of a step (the per-grain strip binning
    and the reductions). :func:`steps` makes chunks a whole number of samples long.
    """
    return max(1, int(cfg.grains.steps_per_collision // 5))


def stick_every(cfg: Config) -> int:
    """Steps between stick-target updates: a few per collision, so no touch is missed."""
    return max(1, int(cfg.grains.steps_per_collision // 3))
