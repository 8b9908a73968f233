"""The just-jammed packing of polydisperse disks the jet is made of.

A packing is a cell ``x in [-W/2, W/2)``, ``y in [0, L)`` that is periodic in both x and
y: there are no walls. W is the jet width: the jet strip is the whole cell in x, so when
the jet is cut out by centres its mean packing fraction is exactly the cell's, and its
free surfaces are rough at the grain scale. Copies stacked along y (the jet's axis) tile
seamlessly. Diameters are uniform in ``[1-a, 1+a]`` d; lengths are in mean grain
diameters d.

LAMMPS makes it, driven command by command from Python (:class:`_Jammer`; the setup
deck is ``inputs/lammps/packing.lmp.j2``). Contacts are frictionless linear springs and
every relaxation is a FIRE energy minimisation, so a relaxed state is mechanically
balanced and at rest:

1. a dilute random start (area fraction 0.5) is relaxed, and compressed affinely along y
   in one step to 0.80 (a fast quench, which keeps the packing amorphous) and relaxed;
2. it is compressed along y (x stays at W) in steps of 0.01, each relaxed, until a
   relaxed state keeps a finite pressure, force-balanced to 1e-3 of its contact forces,
   with most disks in its contact network: it jammed (a state that only relaxes slowly
   near jamming is taken one step further, where it is stiffer and relaxes fast);
3. the jamming point is then approached from the jammed side by decompression steps
   along y: near jamming the pressure of harmonic disks grows linearly with the area
   fraction, ``p = B (phi - phi_J)``, so each step aims (secant on the last two jammed
   states) at five times less pressure. A step that unjams is undone (the last jammed
   state is restored) and the bracket halved, as in a bisection (O'Hern et al., PRE 68,
   011306, 2003). It stops at a relaxed jammed state with ``p`` between 0.2 and 2.5
   :data:`PRESSURE_TARGET` kn, whose largest overlap is at most :data:`PROTOCOL_MAX_OVERLAP`
   d (measured: 2e-6 to 5e-6 d). A jammed state every decompression of which unjams (a
   marginal one, seen at W = 12) restarts stage 3 one compression step denser.
   Near jamming the pressure does not fall continuously on decompression: a state that
   rearranges lands far below the band (W = 20, L = 160, seed 12345: from p/kn 2.2e-6
   every decompression by 1e-6 to 4e-6 in phi gave 2.3e-8 to 3.5e-8), so the bracket can
   close with no state in it. Measured: 5 of 23 seeds at W = 12 (L = 24, 36) restart
   once; seed 12345 at W = 20 restarts once and converges after 814 s on one core
   (22 relaxations, 2.1e6 FIRE steps; 1.4e5-2e5 per relaxation near phi_J at 3386
   disks), against 40-50 s for the default seed 12347. Compressing a rearranged state
   back up does not shortcut it: it stayed at p/kn ~2e-8 over 1.7e-5 in phi (12 steps).

Because only y is compressed, the jammed period L is data-dependent: the number of disks
is chosen from :data:`granjet.config.derived.PHI_JAMMED` so that L is close to the length
asked for, and :attr:`Packing.length` is the period actually reached. A packing fraction below
jamming can be asked for instead (a loose packing, exact length): stage 2 stops at it
and relaxes to a force-free state. Results are cached as ``.npz`` files keyed by the
parameters and :data:`ALGORITHM_VERSION`.
"""

from __future__ import annotations

import hashlib
import json
import math
import signal
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from granjet import log
from granjet.files import atomic_file, write_text_atomic
from granjet.config.shipped import template_source
from granjet.errors import ConfigError, EngineError, Stopped
import jinja2
from granjet.runtime.lammps import open_lammps
from granjet.config.derived import PHI_JAMMED
from granjet.config.plan import cache_dir as granjet_cache

#: Bump whenever the generation protocol or its parameters change: it is part of the
#: cache key, so old cached packings are not reused.
ALGORITHM_VERSION = "lammps-fire-jam-1"

TEMPLATE = "lammps/packing.lmp.j2"

#: A packing being made saves its progress at most this often (wall seconds; after a
#: relaxation): killed, it loses at most this much and the next call resumes it, to the
#: same bits (:class:`_Checkpoint`).
CHECKPOINT_SECONDS = 300.0


#: Pressure, in units of kn (2D: force per length over kn), the approach to jamming aims
#: at. The largest overlap of a jammed state is a few times p/kn in d.
PRESSURE_TARGET = 5e-7

#: Largest overlap, in d, of an accepted jammed state (measured geometrically).
PROTOCOL_MAX_OVERLAP = 1e-5

_LIMITS = {
    "width": (4.0, None),
    "length": (4.0, None),
    # The upper bound is only a sanity check: a fraction at or above the measured
    # jamming fraction (about 0.84) is refused after the protocol finds that it jams.
    "packing_fraction": (0.5, 0.88),
    "polydispersity": (0.0, 0.5),
    "seed": (1, 2**31 - 1),
}


# -- the packing ------------------------------------------------------------------------

@dataclass(frozen=True)
class Packing:
    """Disks in a cell periodic in x (period ``width``) and y (period ``length``).

    Attributes
    ----------
    width, length : float
        Cell size W and L, in d.
    polydispersity : float
        a: diameters are uniform in ``[1-a, 1+a]`` d.
    seed : int
        The seed the packing was made from.
    x, y : ndarray, shape (N,)
        Disk centres in d, ``x in [-W/2, W/2)``, ``y in [0, L)``.
    diameter : ndarray, shape (N,)
        Disk diameters in d.
    protocol : dict
        How it was made (JSON-able; empty for a packing built by hand): ``jammed``,
        ``pressure`` (final pressure / kn), ``fmax`` (largest residual force component /
        kn), ``compression_steps``, ``relaxations``, ``fire_iterations``,
        ``requested_length``, ...
    """

    width: float
    length: float
    polydispersity: float
    seed: int
    x: np.ndarray
    y: np.ndarray
    diameter: np.ndarray
    protocol: dict = field(default_factory=dict, compare=False)

    @property
    def n(self) -> int:
        """Number of disks."""
        return int(self.x.size)

    @property
    def packing_fraction(self) -> float:
        """Area fraction ``sum(pi d^2/4) / (W L)``."""
        return float(np.sum(np.pi * self.diameter**2 / 4.0) / (self.width * self.length))

    def max_overlap(self) -> float:
        """Largest pair overlap in d, with periodic images in x and y.

        Returns
        -------
        float
            ``max((d_i+d_j)/2 - r_ij, 0)`` in d.
        """
        return max_overlap(self.x, self.y, self.diameter, self.width, period=self.length)

    def hexatic_order(self) -> float:
        """Global hexatic order ``|<psi6>|`` over Delaunay bonds (periodic in x and y).

        ``psi6_j = (1/n_j) sum_k exp(6 i theta_jk)`` over the Delaunay neighbours k of disk
        j (bonds up to 1.4 mean diameters, see :func:`hexatic_order`); the result is the
        modulus of its mean over all disks: about 1 for a hexagonal crystal of any
        orientation, of order ``1/sqrt(N)`` for an amorphous packing.
        """
        return hexatic_order(self.x, self.y, self.length, self.diameter, width=self.width)

    def contacts(self) -> dict:
        """Contact network statistics, see :func:`contact_statistics`."""
        return contact_statistics(self.x, self.y, self.diameter, self.width, self.length)

    def stats(self) -> dict:
        """Summary numbers (JSON-able).

        Keys: n, packing_fraction, max_overlap, hexatic_order, width, length, seed;
        jammed (made by the jamming protocol and found jammed); rattler_fraction and
        contact_number (mean contacts per non-rattler; 4 is isostatic for frictionless
        disks, see :func:`contact_statistics`); protocol (see :class:`Packing`).
        """
        c = self.contacts()
        return dict(
            n=self.n,
            packing_fraction=self.packing_fraction,
            max_overlap=self.max_overlap(),
            hexatic_order=self.hexatic_order(),
            width=float(self.width),
            length=float(self.length),
            seed=int(self.seed),
            jammed=bool(self.protocol.get("jammed", False)),
            rattler_fraction=c["rattler_fraction"],
            contact_number=c["contact_number"],
            protocol=dict(self.protocol),
        )


def pairs(pos, cutoff, periods):
    """Pairs of centres closer than ``cutoff``, with minimum-image separations, in any
    number of dimensions.

    ``pos`` has shape (N, dim); ``periods`` one period per axis, None for an open axis.
    cKDTree's ``boxsize`` is periodic in every direction; an open direction gets a box
    three times the extent of the points, so wrapped distances there exceed any cutoff
    used here.

    Returns
    -------
    i, j : ndarray of int
    sep : ndarray, shape (M, dim)
        ``pos_i - pos_j``, reduced to the nearest image.
    """
    pos = np.asarray(pos, float)
    pts, box = [], []
    for c, per in zip(pos.T, periods):
        if per is None:
            span = float(c.max() - c.min()) + 2.0 * cutoff + 1.0
            pts.append(c - c.min() + span)
            box.append(3.0 * span)
        else:
            u = np.mod(c, per)
            # cKDTree requires coordinates strictly below boxsize.
            pts.append(np.where(u >= per, 0.0, u))
            box.append(float(per))
    tree = cKDTree(np.column_stack(pts), boxsize=np.array(box))
    found = tree.query_pairs(float(cutoff), output_type="ndarray")
    if len(found) == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros((0, pos.shape[1]))
    i, j = found[:, 0], found[:, 1]
    sep = pos[i] - pos[j]
    for k, per in enumerate(periods):
        if per is not None:
            sep[:, k] -= per * np.round(sep[:, k] / per)
    return i, j, sep


def _pairs(x, y, cutoff, width=None, period=None):
    """Pairs of disks' centres closer than ``cutoff`` (:func:`pairs` in 2D).

    ``width``/``period``: periods in x/y, None for an open direction.

    Returns
    -------
    i, j, dx, dy : ndarray
        ``dx = x_i - x_j`` (and dy), reduced to the nearest image.
    """
    i, j, sep = pairs(np.column_stack([np.asarray(x, float), np.asarray(y, float)]),
                      cutoff, (width, period))
    return i, j, sep[:, 0], sep[:, 1]


def max_overlap(x, y, diameter, width=None, period=None) -> float:
    """Largest overlap of disks with each other.

    Parameters
    ----------
    x, y, diameter : array_like, shape (N,)
        Centres and diameters, in d.
    width : float or None
        Period along x, in d; None for no periodicity.
    period : float or None
        Period along y, in d; None for no periodicity.

    Returns
    -------
    float
        The largest overlap ``(d_i+d_j)/2 - r_ij`` in d (0 if nothing overlaps).
    """
    return largest_overlap(np.column_stack([np.asarray(x, float), np.asarray(y, float)]),
                           diameter, (width, period))


def _distances(sep) -> np.ndarray:
    # np.hypot in 2D: the disks' packings were made with it, bit for bit
    return np.hypot(sep[:, 0], sep[:, 1]) if sep.shape[1] == 2 else np.linalg.norm(sep, axis=1)


def largest_overlap(pos, diameter, periods) -> float:
    """Largest overlap ``(d_i+d_j)/2 - r_ij`` of disks or spheres (``pos`` of shape (N, 2)
    or (N, 3), ``periods`` as for :func:`pairs`), in d (0 if nothing overlaps)."""
    d = np.asarray(diameter, float)
    if d.size < 2:
        return 0.0
    i, j, sep = pairs(pos, float(d.max()), periods)
    if i.size == 0:
        return 0.0
    gap = _distances(sep) - 0.5 * (d[i] + d[j])
    return max(float(-gap.min()), 0.0)


def contact_statistics(x, y, diameter, width, period, min_overlap=0.0) -> dict:
    """Contacts (pairs that overlap), rattlers and the mean contact number.

    Rattlers are disks with fewer than 3 contacts (d + 1 in 2D: they cannot be held by
    frictionless forces), removed repeatedly since removing one can make another. A
    frictionless jammed packing is isostatic at the jamming point: the non-rattlers have
    on average ``z = 4`` contacts (``2 d``; exactly ``4 (N' - 1)/N'`` at the minimum, one
    per degree of freedom with periodic boundaries), a little more above it.

    Parameters
    ----------
    x, y, diameter : array_like, shape (N,)
        Centres and diameters, in d.
    width, period : float
        Periods along x and y, in d.
    min_overlap : float
        Pairs count as contacts when they overlap by more than this, in d.

    Returns
    -------
    dict
        ``contacts`` (all overlapping pairs), ``rattler_fraction``, ``contact_number``
        (mean contacts per non-rattler, 0 if every disk rattles), ``excess_contacts``
        (contacts among non-rattlers minus the isostatic ``2 (N' - 1)``).
    """
    return contacts(np.column_stack([np.asarray(x, float), np.asarray(y, float)]), diameter,
                    (width, period), min_overlap)


def contacts(pos, diameter, periods, min_overlap=0.0) -> dict:
    """:func:`contact_statistics` in any dimension D (``pos`` of shape (N, D)): rattlers
    have fewer than D + 1 contacts, the isostatic count is ``D (N' - 1)``."""
    d = np.asarray(diameter, float)
    n, dim = d.size, np.shape(pos)[1]
    i, j, sep = pairs(pos, float(d.max()), periods)
    touch = _distances(sep) < 0.5 * (d[i] + d[j]) - min_overlap
    i, j = i[touch], j[touch]
    alive = np.ones(n, bool)
    while True:
        keep = alive[i] & alive[j]
        z = np.bincount(i[keep], minlength=n) + np.bincount(j[keep], minlength=n)
        drop = alive & (z < dim + 1)
        if not drop.any():
            break
        alive &= ~drop
    n_alive = int(alive.sum())
    n_contacts = int(keep.sum())
    return dict(
        contacts=int(i.size),
        rattler_fraction=float(1.0 - n_alive / n) if n else 0.0,
        contact_number=float(2.0 * n_contacts / n_alive) if n_alive else 0.0,
        excess_contacts=int(n_contacts - dim * (n_alive - 1)) if n_alive else 0,
    )


def _images(x, y, d, width, period, margin):
    """The points plus their periodic images within ``margin`` of the cell's edges.

    Returns the extended arrays; the first N entries are the originals.
    """
    px, py, pd = [np.asarray(x, float)], [np.asarray(y, float)], [np.asarray(d, float)]
    x0, y0 = px[0], py[0]
    xs = [0.0] if width is None else [0.0, -width, width]
    ys = [0.0] if period is None else [0.0, -period, period]
    if width is not None:
        lo_x, hi_x = x0.min(), x0.max()
    if period is not None:
        lo_y, hi_y = y0.min(), y0.max()
    for sx in xs:
        for sy in ys:
            if sx == 0.0 and sy == 0.0:
                continue
            near = np.ones(x0.size, bool)
            if sx:  # an image shifted by +W must land within margin of the low edge...
                near &= (x0 + sx < hi_x + margin) & (x0 + sx > lo_x - margin)
            if sy:
                near &= (y0 + sy < hi_y + margin) & (y0 + sy > lo_y - margin)
            px.append(x0[near] + sx)
            py.append(y0[near] + sy)
            pd.append(pd[0][near])
    return np.concatenate(px), np.concatenate(py), np.concatenate(pd)


def hexatic_order(x, y, period=None, diameter=None, cutoff=1.4, width=None) -> float:
    """Global hexatic order ``|<psi6>|`` from Delaunay bonds between near neighbours.

    Delaunay bonds longer than ``cutoff`` times the mean diameter of their two disks are
    dropped: they are the long, skinny triangles along open edges, whose angles are not
    neighbour directions. 1.4 sits at the first minimum of the pair correlation of dense
    disks.

    Parameters
    ----------
    x, y : array_like, shape (N,)
        Centres, in d.
    period : float or None
        Period along y, in d (bonds across the periodic boundary are included); None for
        an open direction.
    diameter : array_like, shape (N,), optional
        Diameters in d; default 1 (the lattice spacing for a crystal of unit spacing).
    cutoff : float
        Longest bond kept, in units of the pair's mean diameter.
    width : float or None
        Period along x, in d; None (the default) for an open direction.

    Returns
    -------
    float
        ``|mean_j psi6_j|`` in [0, 1].
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = x.size
    d = np.ones(n) if diameter is None else np.asarray(diameter, float)
    if n < 3:
        return 0.0
    # Periodic images near the edges give every disk its full neighbourhood.
    px, py, pd = _images(x, y, d, width, period, margin=3.0 * float(d.max()))
    tri = Delaunay(np.column_stack([px, py]))
    s = tri.simplices
    edges = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]])
    edges = np.concatenate([edges, edges[:, ::-1]])
    # Keep directed bonds that start at an original disk; their ends may be images.
    edges = edges[edges[:, 0] < n]
    edges = np.unique(edges, axis=0)
    i, k = edges[:, 0], edges[:, 1]
    near = np.hypot(px[k] - px[i], py[k] - py[i]) < cutoff * 0.5 * (pd[i] + pd[k])
    i, k = i[near], k[near]
    theta = np.arctan2(py[k] - py[i], px[k] - px[i])
    bond = np.exp(6j * theta)
    total = np.bincount(i, weights=bond.real, minlength=n) + 1j * np.bincount(
        i, weights=bond.imag, minlength=n)
    count = np.bincount(i, minlength=n)
    psi6 = np.where(count > 0, total / np.maximum(count, 1), 0.0)
    return float(np.abs(psi6.mean()))


# -- validation and diameters -----------------------------------------------------------

def _checked(width, length, packing_fraction, polydispersity, seed) -> tuple:
    """:func:`make_packing`'s arguments checked (ConfigError naming a bad one), as floats
    and the seed as an int: what the cache key is made of."""
    return (_check("width", width), _check("length", length),
            None if packing_fraction is None else _check("packing_fraction", packing_fraction),
            _check("polydispersity", polydispersity), _check("seed", seed, integer=True))


def _check(name, value, integer=False):
    lo, hi = _LIMITS[name]
    allowed = f"[{lo:g}, {hi:g}]" if hi is not None else f">= {lo:g}"
    if integer:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"{name} = {value!r}: must be an integer in {allowed}")
        value = int(value)
    else:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ConfigError(f"{name} = {value!r}: must be a number in {allowed}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name} = {value!r}: must be finite and in {allowed}")
    if value < lo or (hi is not None and value > hi):
        raise ConfigError(f"{name} = {value!r}: must be in {allowed}")
    return value


def draw_diameters(width, length, packing_fraction, polydispersity, rng) -> np.ndarray:
    """Diameters uniform in ``[1-a, 1+a]`` whose total area is ``phi W L``.

    Diameters are drawn until the area still missing is less than one largest grain. If
    that gap is at least one smallest grain, one more grain closes it exactly. Otherwise
    the gap is added to the last drawn grain that stays within ``1+a`` when enlarged (a
    change of one diameter in N, invisible in the distribution). Either way the area
    fraction is exact to rounding. Only for ``a = 0``, where no diameter can change, is
    the count rounded to the nearest whole grain: phi is then off by at most half a
    grain's area over ``W L``.

    Parameters
    ----------
    width, length : float
        Tile size, in d.
    packing_fraction : float
        Target area fraction phi.
    polydispersity : float
        a.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (N,)
        Diameters in d.
    """
    a = polydispersity
    target = packing_fraction * width * length
    area_lo = np.pi * (1.0 - a) ** 2 / 4.0
    area_hi = np.pi * (1.0 + a) ** 2 / 4.0
    mean_area = np.pi * (1.0 + a * a / 3.0) / 4.0
    if a == 0.0:
        return np.ones(max(1, int(round(target / area_lo))))
    chunks, total = [], 0.0
    # Draw in blocks so the stream of random numbers does not depend on N.
    while True:
        block = rng.uniform(1.0 - a, 1.0 + a, size=max(64, int(target / mean_area) + 64))
        cum = total + np.cumsum(np.pi * block**2 / 4.0)
        # First grain after which less than one largest grain is missing.
        stop = np.nonzero(target - cum < area_hi)[0]
        if stop.size == 0:
            chunks.append(block)
            total = float(cum[-1])
            continue
        k = int(stop[0])
        chunks.append(block[: k + 1])
        total = float(cum[k])
        break
    d = np.concatenate(chunks)
    gap = target - total
    if gap >= area_lo:
        return np.append(d, min(math.sqrt(4.0 * gap / np.pi), 1.0 + a))
    # Spread the gap over the last grains, each enlarged at most to 1+a: usually the last
    # grain alone takes it; only for tiny a does it need a few.
    area = np.pi * d**2 / 4.0
    for j in range(d.size - 1, -1, -1):
        take = min(gap, area_hi - area[j])
        area[j] += take
        gap -= take
        if gap <= 0.0:
            break
    return np.minimum(np.sqrt(4.0 * area / np.pi), 1.0 + a)


# -- caching ------------------------------------------------------------------------------

def cache_root() -> Path:
    """Where packings are cached: ``$GRANJET_CACHE/packings`` or ``~/.cache/granjet/packings``."""
    return granjet_cache() / "packings"


def _cache_key(width, length, packing_fraction, polydispersity, seed) -> str:
    phi = "jammed" if packing_fraction is None else packing_fraction
    params = dict(width=width, length=length, packing_fraction=phi,
                  polydispersity=polydispersity, seed=seed, version=ALGORITHM_VERSION)
    digest = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]
    tag = "J" if packing_fraction is None else f"{packing_fraction:g}"
    return f"packing_W{width:g}_L{length:g}_phi{tag}_a{polydispersity:g}_s{seed}_{digest}"


def _save(packing: Packing, path: Path, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, x=packing.x, y=packing.y, diameter=packing.diameter,
                 width=packing.width, length=packing.length,
                 polydispersity=packing.polydispersity, seed=packing.seed,
                 protocol=json.dumps(packing.protocol), meta=json.dumps(meta))


def _load(path: Path, width, length, polydispersity, seed) -> Packing:
    with np.load(path, allow_pickle=False) as f:
        protocol = json.loads(str(f["protocol"]))
        p = Packing(width=float(f["width"]), length=float(f["length"]),
                    polydispersity=float(f["polydispersity"]), seed=int(f["seed"]),
                    x=np.array(f["x"], float), y=np.array(f["y"], float),
                    diameter=np.array(f["diameter"], float), protocol=protocol)
        meta = json.loads(str(f["meta"]))
    # A jammed packing's own length is data-dependent: the key holds the one asked for.
    if meta.get("version") != ALGORITHM_VERSION or (
            p.width, protocol.get("requested_length"), p.polydispersity,
            p.seed) != (width, length, polydispersity, seed):
        raise ValueError("parameters in the file do not match its name")
    if not (p.x.shape == p.y.shape == p.diameter.shape) or p.n == 0:
        raise ValueError("arrays of inconsistent shape")
    return p


# -- generation ---------------------------------------------------------------------------

#: FIRE steps a relaxation may take (:func:`_protocol`'s ``max_iterations``): this many up
#: to :data:`FIRE_CAP_GRAINS` grains, then in proportion to the grain count. A relaxation
#: still unbalanced at the cap counts as unjamming; but the slowest modes' relaxation
#: time grows with the system: at 3400 disks a relaxation near phi_J took 1.4e5-2e5 FIRE
#: steps, and at 54 035 (d80) two states that kept p/kn 1.3e-5 and 3.6e-5, i.e. jammed,
#: reached the cap unbalanced, were taken for unjamming, and the approach bisected
#: toward a bracket it could not close. Every packing made before the cap grew had at
#: most FIRE_CAP_GRAINS grains (d56's 26 500), so every one of them is unchanged.
MAX_FIRE_ITERATIONS, FIRE_CAP_GRAINS = 200000, 26500


def fire_cap(grains: int) -> int:
    """The FIRE steps a relaxation of ``grains`` grains may take (:data:`MAX_FIRE_ITERATIONS`)."""
    return int(MAX_FIRE_ITERATIONS * max(1.0, grains / FIRE_CAP_GRAINS))


def _protocol(polydispersity, grains: int = 0):
    """Protocol parameters, in LJ units with d = 1, kn = 1 and disk density 1, for a
    packing of ``grains`` grains (it sets :func:`fire_cap`).

    With kn = 1, pressures and forces are in units of kn (and kn d). Stiffness only sets
    the time scale of a minimisation, not where it ends, so it is not a physical choice.
    """
    a = polydispersity
    kn = 1.0
    m_min = np.pi * (1.0 - a) ** 2 / 4.0
    t_contact = math.pi / math.sqrt(kn / (0.5 * m_min))   # lightest pair, reduced mass m/2
    return dict(
        kn=kn,
        # FIRE's step starts at dt and grows to tmax * dt, 1/6 of the contact time of the
        # lightest pair: larger maximum steps (tmax 10, LAMMPS's default) made FIRE
        # overshoot and restart so often that it converged 5 to 10 times slower.
        dt=t_contact / 16.0,
        tmax=2.5,
        skin=0.3,
        thermo_every=100000,
        start_fraction=0.5,
        quench_fraction=0.80,
        compress_step=0.01,
        # Coarse relaxations (stage 1 and 2): only "jammed or not" is asked. A state is
        # jammed if it keeps p > jam_pressure after relaxing to a largest residual force of
        # coarse_ftol (kn d); an unjammed state leaves ~coarse_ftol.
        coarse_ftol=1e-6,
        jam_pressure=1e-5,
        # A coarse relaxation still unconverged after this many steps is taken one
        # compression step further.
        coarse_iterations=20000,
        # A jammed state is relaxed once its largest residual force is below ftol_approach
        # times its pressure (stage 2) or the pressure aimed at (stage 3): a contact force
        # is about p d, so this is force balance relative to the forces there are. At
        # 1e-2 states still unjamming slowly passed for jammed (see _approach_jamming).
        ftol_approach=1e-3,
        # Each step aims at a pressure this many times lower than the last jammed state:
        # the linear extrapolation of p(phi) is good to ~10 % of the pressure.
        pressure_factor=5.0,
        pressure_target=PRESSURE_TARGET,
        max_iterations=fire_cap(grains),
        max_relaxations=60,
        # Relative width in phi of a bracket (densest unjammed, least dense jammed) at
        # which the approach stops even if the pressure is still above the target.
        bracket=1e-7,
        max_restarts=3,
        # Initial guess of B = dp/dphi in kn (measured 0.38..0.46 near jamming).
        bulk_guess=0.4,
        # Loose packings relax to this residual force (kn d): overlaps of that order.
        loose_ftol=1e-10,
        # ... and count as force-free below this pressure (/kn); above it they jammed.
        loose_pressure=1e-9,
    )


def render_deck(**params) -> str:
    """Render the packing setup deck from its template (a pure function of its parameters)."""
    env = jinja2.Environment(loader=jinja2.FunctionLoader(template_source),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.get_template(TEMPLATE).render(**params)


def _write_start(path, x, y, d, width, height):
    """Start configuration as a LAMMPS data file (atom_style sphere)."""
    lines = ["granjet packing start (dilute, random)", "", f"{d.size} atoms", "1 atom types", "",
             f"{-width / 2:.17g} {width / 2:.17g} xlo xhi",
             f"0 {height:.17g} ylo yhi", "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {d[i]:.17g} 1 {x[i]:.17g} {y[i]:.17g} 0" for i in range(d.size)]
    Path(path).write_text("\n".join(lines) + "\n")


@dataclass
class _Relaxed:
    """Outcome of one relaxation: fraction, pressure / kn, largest force / kn, FIRE steps."""

    phi: float
    pressure: float
    fmax: float
    iterations: int
    converged: bool


class _Jammer:
    """One serial LAMMPS instance holding the disks, relaxed at periods Python chooses.

    A LAMMPS error (a bare ``Exception``, since the wheel has exceptions enabled) becomes
    an :class:`EngineError` naming the command and keeping the run directory.
    """

    def __init__(self, deck_path: Path, run_dir: Path, width: float, area: float, kn: float,
                 dims: int = 2):
        # dims 3: spheres in a W x L x W cell (granjet.packing.spheres), ``area`` their volume
        self.run_dir, self.width, self.area, self.kn = run_dir, width, area, kn
        self.dims = dims
        self.iterations = 0
        self.relaxations = 0
        #: every relaxation's outcome and every state read, in order (:class:`_Checkpoint`)
        self.journal: list[tuple[str, object]] = []
        #: a resumed packing's journal, replayed without LAMMPS until it runs out
        self.replay: list[tuple[str, object]] = []
        self.checkpoint: _Checkpoint | None = None
        try:
            self.lmp = open_lammps(("-log", str(run_dir / "log.lammps"), "-screen", "none",
                                    "-nocite"))
        except Exception as exc:
            raise EngineError(stage="packing", command="open LAMMPS", message=str(exc),
                              run_dir=run_dir) from exc
        self._do(f"lmp.file({deck_path})", lambda: self.lmp.file(str(deck_path)))

    def _do(self, what, call):
        try:
            return call()
        except Exception as exc:
            raise EngineError(stage="packing", command=what, message=str(exc),
                              run_dir=self.run_dir) from exc

    def command(self, cmd: str):
        self._do(cmd, lambda: self.lmp.command(cmd))

    def close(self):
        self.lmp.close()

    def period(self) -> float:
        box = self.lmp.extract_box()
        return float(box[1][1] - box[0][1])

    def phi(self) -> float:
        if self.dims == 3:
            return self.area / (self.width * self.width * self.period())
        return self.area / (self.width * self.period())

    def relax(self, phi: float | None, ftol: float, maxiter: int, rel: float = 0.0,
              floor: float = 0.0, chunk: int = 2000) -> _Relaxed:
        """Affinely rescale y to area fraction ``phi`` (None: keep) and minimise.

        FIRE stops when the largest force component is below ``ftol`` (in kn d) or, with
        ``rel`` > 0, below ``rel`` times the pressure (a contact force is about p d, so
        this asks for force balance relative to the forces there are), checked every
        ``chunk`` steps; or once the pressure has fallen below ``floor`` (an unjamming
        state: relaxing it to the end is slow near jamming and tells nothing more); or
        after ``maxiter`` steps.
        """
        if self.replay:
            kind, r = self.replay.pop(0)
            assert kind == "relax", kind
            self.iterations += r.iterations
            self.relaxations += 1
            self.journal.append(("relax", r))
            return r
        if phi is not None:
            ly = self.area / (self.width * phi)
            if self.dims == 3:
                ly = ly / self.width
            self.command(f"change_box all y final 0.0 {float(ly)!r} remap units box")
        steps = 0
        while True:
            step0 = int(self.lmp.extract_global("ntimestep"))
            n = min(maxiter - steps, chunk) if rel > 0.0 or floor > 0.0 else maxiter - steps
            self.command(f"minimize 0.0 {ftol * self.kn!r} {int(n)} {2 * int(n)}")
            steps += int(self.lmp.extract_global("ntimestep")) - step0
            fmax = float(self.lmp.extract_variable("fmax_kn"))
            pressure = float(self.lmp.extract_variable("p_kn"))
            converged = fmax < max(ftol, rel * pressure)
            if converged or steps >= maxiter or pressure < floor:
                break
        self.iterations += steps
        self.relaxations += 1
        r = _Relaxed(phi=self.phi(), pressure=pressure, fmax=fmax, iterations=steps,
                     converged=converged)
        self.journal.append(("relax", r))
        if self.checkpoint is not None:
            self.checkpoint.after_relaxation(self)
        return r

    def state(self):
        """(period, positions by atom id): enough to restore the disks exactly."""
        if self.replay:
            kind, st = self.replay.pop(0)
            assert kind == "state", kind
        else:
            st = self._read_state()
        self.journal.append(("state", st))
        return st

    def _read_state(self):
        nlocal = int(self.lmp.extract_global("nlocal"))
        ids = np.array(self.lmp.numpy.extract_atom("id"), dtype=np.int64).ravel()[:nlocal]
        pos = np.array(self.lmp.numpy.extract_atom("x"), dtype=float)[:nlocal, :self.dims]
        order = np.argsort(ids)
        return self.period(), pos[order].copy()

    def restore(self, state):
        """Put the disks back where :meth:`state` found them (LAMMPS may have resorted
        them in memory since, so positions are matched by atom id)."""
        if self.replay:  # LAMMPS already holds the checkpoint's state, which came later
            return
        ly, pos = state
        self.command(f"change_box all y final 0.0 {float(ly)!r} units box")
        nlocal = int(self.lmp.extract_global("nlocal"))
        ids = np.array(self.lmp.numpy.extract_atom("id"), dtype=np.int64).ravel()[:nlocal]
        x = self.lmp.numpy.extract_atom("x")
        x[:nlocal, :self.dims] = pos[ids - 1]

    def contacts(self, min_overlap=0.0) -> dict:
        """:func:`contact_statistics` of the current state."""
        if self.replay:
            kind, c = self.replay.pop(0)
            assert kind == "contacts", kind
        else:
            ly, pos = self._read_state()
            c = contacts(pos, self.diameters(), (self.width, ly, self.width)[:self.dims],
                         min_overlap)
        self.journal.append(("contacts", c))
        return c

    def jammed(self, r: _Relaxed, pressure: float) -> bool:
        """Whether relaxed state ``r`` is jammed: it converged keeping more than
        ``pressure``, and the disks that carry it are most of them. (A relaxed state with
        a pressure can be a rigid cluster in an otherwise loose packing: at W = 12 one
        held p/kn = 1e-5 and then unjammed when decompressed by 2e-5.) Contacts are
        counted from an overlap of 5 % of the mean one (about p/kn d): the residual
        overlaps of a state still relaxing are smaller."""
        if not (r.converged and r.pressure > pressure):
            return False
        c = self.contacts(min_overlap=0.05 * r.pressure / self.kn)
        return c["rattler_fraction"] < 0.5

    def diameters(self):
        nlocal = int(self.lmp.extract_global("nlocal"))
        ids = np.array(self.lmp.numpy.extract_atom("id"), dtype=np.int64).ravel()[:nlocal]
        rad = np.array(self.lmp.numpy.extract_atom("radius"), dtype=float).ravel()[:nlocal]
        return 2.0 * rad[np.argsort(ids)]


class _Checkpoint:
    """A packing's progress on disk, ``<cache key>.partial.npz`` beside the cached ones.

    Saved after a relaxation (at most every :data:`CHECKPOINT_SECONDS`, and on a stop,
    :func:`_run_protocol`, the newest relaxation's at once): the journal of
    the protocol so far (each relaxation's outcome and each state it read) and LAMMPS's
    atoms as they are in its memory (ids, positions, radii in memory order, the step and
    the period). It only reads LAMMPS, so the packing does not depend on when it saved.
    Resumed (:meth:`resume`), LAMMPS starts from those atoms in that order, at that step,
    and the protocol replays its journal without LAMMPS up to the saved relaxation: what
    follows is the computation never interrupted, bit for bit (the minimiser keeps no
    state between relaxations, and the atoms' order sets the order of the force sums).
    """

    def __init__(self, path: Path, key: str):
        self.path, self.key = Path(path), key
        self.saved = time.monotonic()
        self._cpu0, self._cpu_before = time.process_time(), 0.0
        #: the newest relaxation's atoms and journal length, if not saved yet
        self._newest: tuple[dict, int] | None = None
        #: relaxations in the file (0: none)
        self.relaxations_saved = 0

    def cpu_seconds(self) -> float:
        """CPU seconds spent on this packing, in this process and in those it resumes
        (nan if a checkpoint it resumed did not record them)."""
        return self._cpu_before + time.process_time() - self._cpu0

    def after_relaxation(self, jam: "_Jammer") -> None:
        """Keep LAMMPS's atoms as this relaxation left them (copies, cheap beside a
        relaxation), for a stop to save (:meth:`save`), and save them at most every
        :data:`CHECKPOINT_SECONDS`."""
        lmp = jam.lmp
        nlocal = int(lmp.extract_global("nlocal"))
        atoms = {
            "ids": np.array(lmp.numpy.extract_atom("id"), dtype=np.int64).ravel()[:nlocal],
            "x": np.array(lmp.numpy.extract_atom("x"), dtype=float)[:nlocal].copy(),
            "radius": np.array(lmp.numpy.extract_atom("radius"), dtype=float).ravel()[:nlocal],
            "step": np.int64(lmp.extract_global("ntimestep")),
            "period": np.float64(jam.period()), "cpu_seconds": np.float64(self.cpu_seconds())}
        self._newest = atoms, len(jam.journal)
        if time.monotonic() - self.saved >= CHECKPOINT_SECONDS:
            self.save(jam)

    def save(self, jam: "_Jammer") -> None:
        """Write the newest relaxation's state (:meth:`after_relaxation`) with the journal
        up to it, unless it is written already."""
        if self._newest is None:
            return
        atoms, n = self._newest
        journal = jam.journal[:n]  # append-only: what the protocol had done at that state
        arrays = {
            **atoms, "kinds": np.array([k for k, _ in journal]),
            "relaxed": np.array([[r.phi, r.pressure, r.fmax, r.iterations, r.converged]
                                 for k, r in journal if k == "relax"], dtype=float),
            "contacts": np.array(json.dumps([c for k, c in journal if k == "contacts"])),
            "key": np.array(self.key)}
        states = [st for k, st in journal if k == "state"]
        for i, (ly, pos) in enumerate(states):
            arrays[f"state{i}_ly"], arrays[f"state{i}_pos"] = np.float64(ly), pos
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(self.path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        self.saved = time.monotonic()
        self.relaxations_saved = sum(k == "relax" for k, _ in journal)
        self._newest = None

    def load(self) -> dict | None:
        """The saved progress, or None (none, or not this packing's, or unreadable)."""
        if not self.path.exists():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as f:
                data = {k: f[k] for k in f.files}
            if str(data["key"]) != self.key:
                return None
        except Exception:  # a half-written or foreign file: start afresh
            return None
        relaxed, counted = iter(data["relaxed"]), iter(json.loads(str(data["contacts"])))
        journal, n_state = [], 0
        for kind in data["kinds"]:
            if kind == "relax":
                phi, pressure, fmax, iterations, converged = next(relaxed)
                journal.append(("relax", _Relaxed(float(phi), float(pressure), float(fmax),
                                                  int(iterations), bool(converged))))
            elif kind == "contacts":
                journal.append(("contacts", next(counted)))
            else:
                journal.append(("state", (float(data[f"state{n_state}_ly"]),
                                          np.array(data[f"state{n_state}_pos"]))))
                n_state += 1
        data["journal"] = journal
        self.relaxations_saved = sum(k == "relax" for k, _ in journal)
        self._cpu_before = float(data.get("cpu_seconds", math.nan))
        return data

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def _resume_lammps(jam: _Jammer, saved: dict) -> None:
    """Put LAMMPS where the checkpoint left it: the atoms (read from a data file written
    in the saved memory order) at their exact positions, and the step."""
    ids = np.array(jam.lmp.numpy.extract_atom("id"), dtype=np.int64).ravel()
    nlocal = int(jam.lmp.extract_global("nlocal"))
    if not np.array_equal(ids[:nlocal], saved["ids"]):
        raise EngineError(stage="packing", command="resume from checkpoint",
                          message="the atoms did not come back in their saved order",
                          run_dir=jam.run_dir)
    x = jam.lmp.numpy.extract_atom("x")
    x[:nlocal] = saved["x"]  # read_data wrapped the atoms outside the box: not this run
    jam.command(f"reset_timestep {int(saved['step'])}")
    jam.replay = list(saved["journal"])


def _write_saved(path, saved: dict, width: float, dims: int) -> None:
    """The checkpoint's atoms as a LAMMPS data file, in their saved memory order."""
    ly = float(saved["period"])
    zlo, zhi = (-width / 2, width / 2) if dims == 3 else (-0.5, 0.5)
    lines = ["granjet packing checkpoint", "", f"{saved['ids'].size} atoms", "1 atom types",
             "", f"{-width / 2:.17g} {width / 2:.17g} xlo xhi", f"0 {ly:.17g} ylo yhi",
             f"{zlo:.17g} {zhi:.17g} zlo zhi", "", "Atoms # sphere", ""]
    pos = np.zeros((saved["ids"].size, 3))
    pos[:, :saved["x"].shape[1]] = saved["x"]
    lines += [f"{i} 1 {2 * r:.17g} 1 {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}"
              for i, r, p in zip(saved["ids"], saved["radius"], pos)]
    Path(path).write_text("\n".join(lines) + "\n")


def _setup(x, y, d, width, height, polydispersity, seed, run_dir, p, data=None):
    """The LAMMPS instance, from the random start (or from ``data``, a checkpoint's)."""
    if data is None:
        data = run_dir / "start.data"
        _write_start(data, x, y, d, width, height)
    deck = render_deck(xlo=-width / 2, xhi=width / 2, n=d.size,
                       polydispersity=polydispersity, seed=seed, version=ALGORITHM_VERSION,
                       start_data=str(data), **_deck_params(p))
    deck_path = run_dir / "packing.lmp"
    deck_path.write_text(deck)
    area = float(np.sum(np.pi * d**2 / 4.0))
    return _Jammer(deck_path, run_dir, width, area, p["kn"])


def _deck_params(p):
    return {k: p[k] for k in ("kn", "dt", "tmax", "skin", "thermo_every")}


def _approach_jamming(jam: _Jammer, hi: _Relaxed, p, lo_phi, say):
    """Stage 3: from the relaxed jammed state ``hi``, decompress to just above jamming.

    ``lo_phi`` is the densest fraction known to be unjammed (or None). Returns the
    final relaxed state; LAMMPS holds its positions.
    """
    target = p["pressure_target"]
    p_accept = 2.5 * target
    bulk = p["bulk_guess"]
    hi_state = jam.state()
    current_is_hi = True
    for _ in range(p["max_relaxations"]):
        if hi.pressure <= p_accept:
            break
        aim = max(hi.pressure / p["pressure_factor"], target)
        phi = hi.phi - (hi.pressure - aim) / bulk
        if lo_phi is not None:
            # Known to unjam below lo_phi: never aim below the middle of the bracket,
            # so each unjamming step at least halves it (bisection).
            phi = max(phi, 0.5 * (lo_phi + hi.phi))
        if not current_is_hi:
            jam.restore(hi_state)
        if lo_phi is not None and hi.phi - lo_phi < p["bracket"] * hi.phi:
            break
        # Every step must reach the minimum of its contact network, far from the target
        # too: relaxed to 1e-2 (not 1e-3) of the aimed pressure, the excess contacts
        # turned negative (an unstable state) at p/kn = 5e-5 and the approach then lost
        # jamming; at 1e-3 they went 89, 39, 14, 0 as p fell to 1e-6 (N = 3400). An
        # unjamming state is recognised early by its pressure falling below 2 % of the
        # aim.
        r = jam.relax(phi, p["ftol_approach"] * aim, p["max_iterations"],
                      floor=0.02 * aim)
        say(f"phi {r.phi:.6f}: p/kn {r.pressure:.2e} after {r.iterations} FIRE steps")
        if r.converged and 0.1 * target < r.pressure <= 0.2 * aim:
            # Overshot: maybe jammed at a lower pressure than aimed at, maybe unjamming
            # with forces below ftol. Relaxing finer tells which.
            aim = r.pressure
            r = jam.relax(None, p["ftol_approach"] * aim, p["max_iterations"],
                          floor=0.02 * aim)
            say(f"phi {r.phi:.6f}: p/kn {r.pressure:.2e} after {r.iterations} more FIRE steps")
        if jam.jammed(r, 0.2 * aim):
            if hi.pressure > r.pressure and hi.phi > r.phi:
                bulk = (hi.pressure - r.pressure) / (hi.phi - r.phi)
            hi = r
            hi_state = jam.state()
            current_is_hi = True
        else:
            # Unjammed (or too close to it to converge): undo the step and aim higher.
            lo_phi = max(lo_phi or 0.0, r.phi)
            current_is_hi = False
    else:
        raise EngineError(stage="packing", command="approach to jamming",
                          message=f"no jammed state with p/kn <= {p_accept:g} after "
                                  f"{p['max_relaxations']} relaxations",
                          run_dir=jam.run_dir)
    if not current_is_hi:
        jam.restore(hi_state)
    return hi, lo_phi


def _run_protocol(jam: _Jammer, p, packing_fraction, say):
    """Stages 1 to 3 (see the module docstring); returns (state, jammed, info).

    Stopped (Ctrl-C, or SIGTERM: a scheduler's warning before its time limit, which the
    ``granjet`` command turns into :class:`Stopped`), it saves the state of the newest
    relaxation at once, so only the relaxation under way is lost (a state in the middle
    of one would not resume to the same bits), says so in one line (the log) and raises
    :class:`Stopped`. The signal is seen when LAMMPS returns: after at most one chunk
    (2000 FIRE steps) of a chunked relaxation; an unchunked one (the first, at most
    20 000 steps, and a loose packing's) ends first.
    """
    try:
        return _stages(jam, p, packing_fraction, say)
    except KeyboardInterrupt as stop:
        signum = getattr(stop, "signum", signal.SIGINT)
        checkpoint = jam.checkpoint
        if checkpoint is not None:
            checkpoint.save(jam)  # the newest relaxation's state, unless saved already
        if checkpoint is not None and checkpoint.relaxations_saved:
            said = (f"saved after relaxation {checkpoint.relaxations_saved} in "
                    f"{checkpoint.path}; the same command resumes it from there")
        else:
            said = "before its first relaxation ended: nothing saved"
        log.info(f"packing: stopped by {signal.Signals(signum).name}, {said}")
        raise Stopped(signum, told=True) from None


def _stages(jam: _Jammer, p, packing_fraction, say):
    info = dict(compression_steps=0)
    jam.relax(None, p["coarse_ftol"], p["coarse_iterations"])
    goal = packing_fraction if packing_fraction is not None else 1.0
    phi = min(p["quench_fraction"], goal)
    lo_phi = None
    while True:
        r = jam.relax(phi, p["coarse_ftol"], p["coarse_iterations"], rel=p["ftol_approach"])
        if phi > p["quench_fraction"]:
            info["compression_steps"] += 1
            say(f"compressed to phi {r.phi:.4f}: p/kn {r.pressure:.2e} after "
                f"{r.iterations} FIRE steps")
        jammed = jam.jammed(r, p["jam_pressure"])
        if jammed:
            break
        if r.pressure <= p["jam_pressure"] or r.converged:
            lo_phi = r.phi
        if phi >= goal:
            break
        # Unjammed, or jammed so barely that it relaxes slowly (critical slowing down
        # near phi_J; that took 60 000 FIRE steps at N = 3400): one step more. A state
        # further above jamming is stiffer and relaxes fast.
        phi = min(phi + p["compress_step"], goal)
    if packing_fraction is not None and not jammed:
        # A loose packing at the fraction asked for: relax it to force-free.
        r = jam.relax(None, p["loose_ftol"], p["max_iterations"])
        if r.pressure <= p["loose_pressure"]:
            return r, False, info
        if not r.converged:
            r = jam.relax(None, p["coarse_ftol"], p["max_iterations"],
                          rel=p["ftol_approach"])
    info["restarts"] = 0
    while True:
        final, lo_phi = _approach_jamming(jam, r, p, lo_phi, say)
        if final.pressure <= 2.5 * p["pressure_target"]:
            return final, True, info
        # Every decompression of this jammed state unjammed it, down to a step of
        # `bracket`: it was a marginal state that relaxed slowly, not a stable one.
        # Start again one compression step denser.
        if info["restarts"] == p["max_restarts"]:
            raise EngineError(stage="packing", command="approach to jamming",
                              message=f"no stable jammed state near phi {final.phi:.6f} "
                                      f"after {info['restarts']} restarts",
                              run_dir=jam.run_dir)
        info["restarts"] += 1
        r = jam.relax(final.phi + p["compress_step"], p["coarse_ftol"], p["max_iterations"],
                      rel=p["ftol_approach"])
        info["compression_steps"] += 1
        lo_phi = None
        say(f"restart at phi {r.phi:.4f}: p/kn {r.pressure:.2e}")


def _run_dir(run_dir):
    keep = run_dir is not None
    run_dir = Path(run_dir) if keep else Path(tempfile.mkdtemp(prefix="granjet-packing-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_dir, keep


def _remove(run_dir):
    # Kept only on failure (an EngineError leaves it in place).
    for f in run_dir.iterdir():
        f.unlink()
    run_dir.rmdir()


def _wrapped(width, ly, pos):
    """Centres reduced into ``x in [-W/2, W/2)``, ``y in [0, ly)``."""
    x = np.mod(pos[:, 0] + width / 2.0, width)
    x = np.where(x >= width, 0.0, x) - width / 2.0
    y = np.mod(pos[:, 1], ly)
    y = np.where(y >= ly, 0.0, y)
    return x, y


def _generate(width, length, packing_fraction, polydispersity, seed, progress, run_dir=None,
              checkpoint: _Checkpoint | None = None):
    rng = np.random.default_rng(seed)
    phi_n = PHI_JAMMED if packing_fraction is None else packing_fraction
    d = draw_diameters(width, length, phi_n, polydispersity, rng)
    p = _protocol(polydispersity, d.size)
    # The start is the same disks in a taller box, at a low enough fraction that the
    # minimisation untangles the random overlaps at once.
    height = length * phi_n / p["start_fraction"]
    x0 = rng.uniform(-width / 2, width / 2, size=d.size)
    y0 = rng.uniform(0.0, height, size=d.size)
    run_dir, keep = _run_dir(run_dir)

    def say(msg):
        if progress:
            progress(f"packing: {msg}")

    saved = checkpoint.load() if checkpoint is not None else None
    if saved is None:
        say(f"{d.size} disks in {width:g} x {length:g} d, running LAMMPS")
        jam = _setup(x0, y0, d, width, height, polydispersity, seed, run_dir, p)
    else:
        data = run_dir / "checkpoint.data"
        _write_saved(data, saved, width, dims=2)
        jam = _setup(x0, y0, d, width, height, polydispersity, seed, run_dir, p, data=data)
        _resume_lammps(jam, saved)
        say(f"{d.size} disks in {width:g} x {length:g} d, resumed from {checkpoint.path} "
            f"after {int(np.sum(saved['kinds'] == 'relax'))} relaxations")
    jam.checkpoint = checkpoint
    try:
        try:
            final, jammed, info = _run_protocol(jam, p, packing_fraction, say)
            ly, pos = jam.state()
            diam = jam.diameters()
            info.update(relaxations=jam.relaxations, fire_iterations=jam.iterations)
        finally:
            jam.close()
    except Stopped:
        if not keep:  # what a resume needs is in the checkpoint, not in run_dir
            _remove(run_dir)
        raise
    if not keep:
        _remove(run_dir)
    x, y = _wrapped(width, ly, pos)
    if jammed:
        worst = max_overlap(x, y, diam, width, ly)
        if worst > PROTOCOL_MAX_OVERLAP:
            raise EngineError(stage="packing", command="approach to jamming",
                              message=f"the jammed state keeps an overlap of {worst:.1e} d "
                                      f"(more than {PROTOCOL_MAX_OVERLAP:g} d) at p/kn "
                                      f"{final.pressure:.1e}", run_dir=None)
    protocol = dict(jammed=bool(jammed), pressure=final.pressure, fmax=final.fmax,
                    requested_length=float(length),
                    requested_packing_fraction=packing_fraction, **info)
    # A loose packing keeps the length asked for (ly is it, to rounding); a jammed one
    # has the period where it jammed.
    return Packing(width=float(width), length=float(ly) if jammed else float(length),
                   polydispersity=float(polydispersity),
                   seed=int(seed), x=x, y=y, diameter=diam, protocol=protocol)


def make_packing(width, length, packing_fraction=None, polydispersity=0.2, seed=12345, *,
                 cache_dir=None, progress: Callable[[str], None] | None = None) -> Packing:
    """A just-jammed (or a looser, force-free) packing of disks, made by LAMMPS or cached.

    Parameters
    ----------
    width : float
        Cell width W (the jet width, periodic), in d; >= 4.
    length : float
        Period along the jet asked for, in d; >= 4. A jammed packing's period is where it
        jams, data-dependent: its number of disks is chosen so that the period would be
        ``length`` at :data:`granjet.config.derived.PHI_JAMMED`, and :attr:`Packing.length`
        is the period reached (within about 1 % of ``length`` at the default sizes). A loose packing
        has exactly this length.
    packing_fraction : float or None
        None (the default): just jammed. A float in [0.5, 0.88]: compress to exactly
        that fraction and relax to force-free; it must be below the jamming fraction.
    polydispersity : float
        a: diameters uniform in ``[1-a, 1+a]`` d, a in [0, 0.5].
    seed : int
        Seed (>= 1) of numpy's ``default_rng`` for diameters and start positions.
    cache_dir : path-like, optional
        Directory of cached packings; default :func:`cache_root`.
    progress : callable, optional
        Called with short status strings.

    Returns
    -------
    Packing

    Raises
    ------
    ConfigError
        An argument is out of range, or ``packing_fraction`` is at or above the jamming
        fraction (the message names jet.packing_fraction and the fraction measured).
    EngineError
        LAMMPS failed, or the approach to jamming did not converge; its run directory
        is kept.
    """
    width, length, packing_fraction, polydispersity, seed = _checked(
        width, length, packing_fraction, polydispersity, seed)
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    path = root / (_cache_key(width, length, packing_fraction, polydispersity, seed) + ".npz")
    if path.exists():
        try:
            packing = _load(path, width, length, polydispersity, seed)
        except Exception as exc:  # any unreadable file is regenerated, never fatal
            warnings.warn(f"cached packing {path} is unreadable ({exc}); regenerating",
                          stacklevel=2)
        else:
            if progress:
                progress(f"packing: {packing.n} disks from cache {path}")
            return packing

    t0 = time.perf_counter()
    checkpoint = _Checkpoint(path.with_name(path.stem + ".partial.npz"), path.stem)
    packing = _generate(width, length, packing_fraction, polydispersity, seed, progress,
                        checkpoint=checkpoint)
    elapsed = time.perf_counter() - t0
    if packing_fraction is not None and packing.protocol["jammed"]:
        raise ConfigError(
            f"jet.packing_fraction = {packing_fraction:g}: the packing jams before it "
            f"reaches this fraction, at {packing.packing_fraction:.4f} (W = {width:g} d, "
            f"seed {seed}); a denser jet would start pre-stressed and burst. Use 0 for the "
            f"just-jammed packing, or a fraction below {packing.packing_fraction:.3f}")
    packing.protocol["wall_time"] = round(elapsed, 3)
    stats = packing.stats()
    meta = dict(version=ALGORITHM_VERSION, target_packing_fraction=packing_fraction,
                wall_time=elapsed, cpu_time=checkpoint.cpu_seconds(), **stats)
    _save(packing, path, meta)
    checkpoint.remove()
    if progress:
        progress(f"packing: {packing.n} disks, {'jammed at ' if stats['jammed'] else ''}phi "
                 f"{stats['packing_fraction']:.4f}, L {packing.length:.2f} d, max overlap "
                 f"{stats['max_overlap']:.1e} d, z {stats['contact_number']:.3f}, |psi6| "
                 f"{stats['hexatic_order']:.3f}, {elapsed:.1f} s")
    return packing


def relax(packing: Packing, length=None, ftol=1e-10) -> tuple[Packing, dict]:
    """Relax a packing (optionally rescaled affinely to period ``length``) by FIRE.

    The check that a packing is at its jamming point: rescaled slightly looser it
    relaxes to zero pressure, slightly denser it keeps a finite one.

    Parameters
    ----------
    packing : Packing
    length : float, optional
        New period along y, in d (x and W unchanged); default the packing's own.
    ftol : float
        Largest residual force component, in kn d, FIRE stops at.

    Returns
    -------
    Packing, dict
        The relaxed packing, and ``pressure`` (/kn), ``fmax`` (/kn), ``iterations``.
    """
    p = _protocol(packing.polydispersity, packing.n)
    run_dir, _ = _run_dir(None)
    ly = packing.length if length is None else float(length)
    jam = _setup(packing.x, packing.y * ly / packing.length, packing.diameter,
                 packing.width, ly, packing.polydispersity, packing.seed, run_dir, p)
    try:
        r = jam.relax(None, ftol, p["max_iterations"])
        ly, pos = jam.state()
    finally:
        jam.close()
    _remove(run_dir)
    x, y = _wrapped(packing.width, ly, pos)
    out = Packing(width=packing.width, length=ly, polydispersity=packing.polydispersity,
                  seed=packing.seed, x=x, y=y, diameter=packing.diameter.copy())
    return out, dict(pressure=r.pressure, fmax=r.fmax, iterations=r.iterations)


def pieces(packing: Packing, piece_length_nominal: float) -> list[Packing]:
    """Cut a packing along y into ``n = max(1, round(L / nominal))`` equal pieces.

    Piece k holds the disks whose centres lie in ``[k Lp, (k+1) Lp)``, ``Lp = L / n``,
    shifted down by ``k Lp`` so its y is in ``[0, Lp)``. Pieces stacked in the order
    0..n-1, 0..n-1, ... with their bottoms exactly Lp apart reproduce the periodic
    packing without a seam. A piece alone is not periodic in y (its ``length`` is Lp;
    its own max_overlap treats it as periodic, which it is not).

    Parameters
    ----------
    packing : Packing
    piece_length_nominal : float
        The length a piece should roughly have, in d (> 0).

    Returns
    -------
    list of Packing
    """
    if not piece_length_nominal > 0:
        raise ConfigError(f"piece length = {piece_length_nominal!r}: must be > 0")
    n = max(1, int(round(packing.length / piece_length_nominal)))
    lp = packing.length / n
    k = np.floor(packing.y / lp).astype(int)
    y = packing.y - k * lp
    # Rounding can put a centre a hair outside its piece: move it to the neighbour.
    low, high = y < 0.0, y >= lp
    k, y = np.where(low, k - 1, k), np.where(low, y + lp, y)
    k, y = np.where(high, k + 1, k), np.where(high, y - lp, y)
    k = np.clip(k, 0, n - 1)
    y = np.clip(y, 0.0, np.nextafter(lp, 0.0))
    out = []
    for j in range(n):
        sel = k == j
        # a packing of spheres (granjet.packing.spheres) keeps its class and its z
        extra = {} if getattr(packing, "z", None) is None else dict(
            z=packing.z[sel].copy(), cylinder=packing.cylinder)
        out.append(type(packing)(width=packing.width, length=lp,
                                 polydispersity=packing.polydispersity,
                                 seed=packing.seed, x=packing.x[sel].copy(), y=y[sel].copy(),
                                 diameter=packing.diameter[sel].copy(),
                                 protocol=dict(piece=j, pieces=n, parent_length=packing.length),
                                 **extra))
    return out


# Largest overlap, in d, of a tile fit to feed a jet: a tile that cannot relax below it is
# jammed (pre-stressed), and a jet of it bursts once released below the flux line. At
# 1e-3 d a contact stores (1e-3 / 5e-3)^2 = 4 % of what an impact at U0 stores at the
# default grains.max_overlap = 5e-3 d. A just-jammed packing is far below: its largest
# overlap is at most PROTOCOL_MAX_OVERLAP = 1e-5 d.
RUN_MAX_OVERLAP = 1e-3


def check_not_jammed(max_overlap: float, packing_fraction: float) -> None:
    """Raise ConfigError naming jet.packing_fraction if the tile made for it is jammed."""
    if max_overlap > RUN_MAX_OVERLAP:
        raise ConfigError(
            f"jet.packing_fraction = {packing_fraction:g}: the packing tile jams at "
            f"this fraction (largest overlap {max_overlap:.1e} d after relaxing, more "
            f"than {RUN_MAX_OVERLAP:g} d), so the jet would start pre-stressed and burst; "
            "use 0 for the just-jammed packing, or a lower jet.packing_fraction")


def packing_for(cfg, progress: Callable[[str], None] | None = None) -> Packing:
    """The packing a :class:`granjet.config.Config` asks for.

    Uses jet.width, the period asked for (``cfg.jet_repeat_length`` where the config has
    it, else ``cfg.tile_length``), jet.packing_fraction (0: just jammed),
    jet.polydispersity and seed.
    """
    return make_packing(*_request(cfg), progress=progress)


def _request(cfg) -> tuple:
    """(width, length, packing_fraction or None, polydispersity, seed): the packing of
    ``cfg``, as :func:`make_packing` takes it."""
    phi = cfg.jet.packing_fraction
    length = getattr(cfg, "jet_repeat_length", cfg.tile_length)
    return (cfg.jet.width, length, None if phi == 0.0 else phi, cfg.jet.polydispersity,
            cfg.seed)


def is_cached(cfg) -> bool:
    """Whether the packing :func:`packing_for` gives ``cfg`` is in the cache already (for a
    round jet, the sphere packing of :func:`granjet.packing.spheres.sphere_packing_for`)."""
    if getattr(cfg, "axisymmetric", False):
        from granjet.packing import spheres

        width, length, _, a, seed = _checked(*_request(cfg))
        return spheres._cache_path(cache_root(), width, length, a, seed).exists()
    key = _cache_key(*_checked(*_request(cfg)))
    return (cache_root() / (key + ".npz")).exists()


def write_lammps_data(packing: Packing, path, density=1.0) -> None:
    """Write a packing as a LAMMPS data file for ``atom_style sphere``, atomically.

    Lines are ``atom-ID atom-type diameter density x y z`` with type 1 and z = 0; the box is
    ``x in [-W/2, W/2]``, ``y in [0, L]``, ``z in [-0.5, 0.5]``. The density column is a 3D
    density to LAMMPS: in 2D follow ``read_data`` with ``set ... density/disc``.

    Parameters
    ----------
    packing : Packing
    path : path-like
        Destination; written to a temporary file in the same directory, then renamed.
    density : float
        Mass density, in mass per d^2 (2D) once ``density/disc`` is applied.
    """
    path = Path(path)
    p = packing
    z = getattr(p, "z", None)  # spheres (granjet.packing.spheres): z in [-W/2, W/2]
    zbox = "-0.5 0.5" if z is None else f"{-p.width / 2:.17g} {p.width / 2:.17g}"
    lines = [f"granjet packing W={p.width:g} L={p.length:g} a={p.polydispersity:g} "
             f"seed={p.seed} phi={p.packing_fraction:.6f}", "",
             f"{p.n} atoms", "1 atom types", "",
             f"{-p.width / 2:.17g} {p.width / 2:.17g} xlo xhi",
             f"0 {p.length:.17g} ylo yhi", f"{zbox} zlo zhi", "", "Atoms # sphere", ""]
    if z is None:
        lines += [f"{i + 1} 1 {p.diameter[i]:.17g} {density:.17g} {p.x[i]:.17g} "
                  f"{p.y[i]:.17g} 0" for i in range(p.n)]
    else:
        lines += [f"{i + 1} 1 {p.diameter[i]:.17g} {density:.17g} {p.x[i]:.17g} "
                  f"{p.y[i]:.17g} {z[i]:.17g}" for i in range(p.n)]
    write_text_atomic(path, "\n".join(lines) + "\n")
