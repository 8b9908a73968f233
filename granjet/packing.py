"""The dense, force-free packing of polydisperse disks the jet is made of.

A packing is a rectangular tile ``x in [-W/2, W/2]``, ``y in [0, L)`` between two flat
walls at ``x = +-W/2`` (the jet's free surfaces), periodic along ``y`` (the jet's axis), so
copies stacked along ``y`` tile seamlessly. Diameters are uniform in ``[1-a, 1+a]`` d;
lengths are in mean grain diameters d.

It is made by LAMMPS from the deck template ``inputs/lammps/packing.lmp.j2``: a dilute
random start in a taller periodic box, a damped affine compression along ``y`` to the
final length, and damped relaxation until the contact forces (and so the overlaps)
vanish. Below jamming (2D random close packing of these disks is about 0.84) a relaxed
state is overlap-free. Results are cached as ``.npz`` files keyed by the parameters and
:data:`ALGORITHM_VERSION`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from .files import atomic_file, write_text_atomic
from .config import INPUTS
from .errors import ConfigError, EngineError

#: Bump whenever the generation protocol or its parameters change: it is part of the
#: cache key, so old cached packings are not reused.
ALGORITHM_VERSION = "lammps-deform-relax-1"

TEMPLATE = "lammps/packing.lmp.j2"

#: Overlap (in d) the in-deck relaxation aims for; the measured maximum is reported.
OVERLAP_TOLERANCE = 2e-4

_LIMITS = {
    "width": (4.0, None),
    "length": (4.0, None),
    "packing_fraction": (0.5, 0.845),
    "polydispersity": (0.0, 0.5),
    "seed": (1, 2**31 - 1),
}


# -- the packing ------------------------------------------------------------------------

@dataclass(frozen=True)
class Packing:
    """Disks in a tile between walls at ``x = +-width/2``, periodic in ``y`` with period ``length``.

    Attributes
    ----------
    width, length : float
        Tile size W and L, in d.
    polydispersity : float
        a: diameters are uniform in ``[1-a, 1+a]`` d.
    seed : int
        The seed the packing was made from.
    x, y : ndarray, shape (N,)
        Disk centres in d, ``x in [-W/2, W/2]``, ``y in [0, L)``.
    diameter : ndarray, shape (N,)
        Disk diameters in d.
    """

    width: float
    length: float
    polydispersity: float
    seed: int
    x: np.ndarray
    y: np.ndarray
    diameter: np.ndarray

    @property
    def n(self) -> int:
        """Number of disks."""
        return int(self.x.size)

    @property
    def packing_fraction(self) -> float:
        """Area fraction ``sum(pi d^2/4) / (W L)``."""
        return float(np.sum(np.pi * self.diameter**2 / 4.0) / (self.width * self.length))

    def max_overlap(self) -> float:
        """Largest overlap in d, over disk pairs (periodic in y) and disks against the walls.

        Returns
        -------
        float
            ``max((d_i+d_j)/2 - r_ij, d_i/2 - distance to wall, 0)`` in d.
        """
        return max_overlap(self.x, self.y, self.diameter, self.width, period=self.length)

    def hexatic_order(self) -> float:
        """Global hexatic order ``|<psi6>|`` over Delaunay bonds (periodic in y).

        ``psi6_j = (1/n_j) sum_k exp(6 i theta_jk)`` over the Delaunay neighbours k of disk
        j (bonds up to 1.4 mean diameters, see :func:`hexatic_order`); the result is the modulus of its mean over all disks: about 1 for a hexagonal
        crystal of any orientation, of order ``1/sqrt(N)`` for an amorphous packing.
        """
        return hexatic_order(self.x, self.y, self.length, self.diameter)

    def stats(self) -> dict:
        """Summary numbers: n, packing_fraction, max_overlap, hexatic_order, width, length, seed."""
        return dict(
            n=self.n,
            packing_fraction=self.packing_fraction,
            max_overlap=self.max_overlap(),
            hexatic_order=self.hexatic_order(),
            width=float(self.width),
            length=float(self.length),
            seed=int(self.seed),
        )


def max_overlap(x, y, diameter, width, period=None) -> float:
    """Largest overlap of disks with each other and with walls at ``x = +-width/2``.

    Parameters
    ----------
    x, y, diameter : array_like, shape (N,)
        Centres and diameters, in d.
    width : float
        Distance between the walls, in d.
    period : float or None
        Period along y, in d; None for no periodicity.

    Returns
    -------
    float
        The largest overlap in d (0 if nothing overlaps).
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    d = np.asarray(diameter, float)
    if x.size == 0:
        return 0.0
    worst = float(np.max(d / 2.0 - (width / 2.0 - np.abs(x))))
    pts, box = _tree_points(x, y, width, period)
    tree = cKDTree(pts, boxsize=box)
    pairs = tree.query_pairs(float(d.max()), output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        dx = x[i] - x[j]
        dy = y[i] - y[j]
        if period is not None:
            dy -= period * np.round(dy / period)
        gap = np.hypot(dx, dy) - 0.5 * (d[i] + d[j])
        worst = max(worst, float(-gap.min()))
    return max(worst, 0.0)


def _tree_points(x, y, width, period):
    """Points and box for a cKDTree that is periodic in y only.

    cKDTree's ``boxsize`` is periodic in every direction; making the x period three times
    the width keeps wrapped x distances larger than any cutoff used here.
    """
    if period is None:
        return np.column_stack([x, y]), None
    pts = np.column_stack([x + 1.5 * width, np.mod(y, period)])
    # cKDTree requires coordinates strictly below boxsize.
    pts[:, 1] = np.where(pts[:, 1] >= period, 0.0, pts[:, 1])
    return pts, np.array([3.0 * width, period])


def hexatic_order(x, y, period=None, diameter=None, cutoff=1.4) -> float:
    """Global hexatic order ``|<psi6>|`` from Delaunay bonds between near neighbours.

    Delaunay bonds longer than ``cutoff`` times the mean diameter of their two disks are
    dropped: they are the long, skinny triangles along the open x edges (walls), whose
    angles are not neighbour directions. 1.4 sits at the first minimum of the pair
    correlation of dense disks.

    Parameters
    ----------
    x, y : array_like, shape (N,)
        Centres, in d.
    period : float or None
        Period along y, in d (bonds across the periodic boundary are included); None for
        an open set of points.
    diameter : array_like, shape (N,), optional
        Diameters in d; default 1 (the lattice spacing for a crystal of unit spacing).
    cutoff : float
        Longest bond kept, in units of the pair's mean diameter.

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
    if period is not None:
        # Periodic images one period up and down give every disk its full neighbourhood.
        px = np.concatenate([x, x, x])
        py = np.concatenate([y, y - period, y + period])
        pd = np.concatenate([d, d, d])
    else:
        px, py, pd = x, y, d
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
    base = os.environ.get("GRANJET_CACHE")
    if base:
        return Path(base) / "packings"
    return Path.home() / ".cache" / "granjet" / "packings"


def _cache_key(width, length, packing_fraction, polydispersity, seed) -> str:
    params = dict(width=width, length=length, packing_fraction=packing_fraction,
                  polydispersity=polydispersity, seed=seed, version=ALGORITHM_VERSION)
    digest = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]
    return (f"packing_W{width:g}_L{length:g}_phi{packing_fraction:g}_a{polydispersity:g}"
            f"_s{seed}_{digest}")


def _save(packing: Packing, path: Path, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, x=packing.x, y=packing.y, diameter=packing.diameter,
                 width=packing.width, length=packing.length,
                 polydispersity=packing.polydispersity, seed=packing.seed,
                 meta=json.dumps(meta))


def _load(path: Path, width, length, polydispersity, seed) -> Packing:
    with np.load(path, allow_pickle=False) as f:
        p = Packing(width=float(f["width"]), length=float(f["length"]),
                    polydispersity=float(f["polydispersity"]), seed=int(f["seed"]),
                    x=np.array(f["x"], float), y=np.array(f["y"], float),
                    diameter=np.array(f["diameter"], float))
        meta = json.loads(str(f["meta"]))
    if meta.get("version") != ALGORITHM_VERSION or (p.width, p.length, p.polydispersity,
                                                    p.seed) != (width, length, polydispersity, seed):
        raise ValueError("parameters in the file do not match its name")
    if not (p.x.shape == p.y.shape == p.diameter.shape) or p.n == 0:
        raise ValueError("arrays of inconsistent shape")
    return p


# -- generation ---------------------------------------------------------------------------

def _protocol(width, length, packing_fraction, polydispersity, n):
    """Integration and protocol parameters, in LJ units with d = 1 and disk density 1.

    Time steps are 1/25 of the contact time of the two lightest disks. Compression and
    relaxation are long enough for a density disturbance to cross the tile, so they grow
    with its size.
    """
    a = polydispersity
    kn = 1000.0
    m_min = np.pi * (1.0 - a) ** 2 / 4.0
    omega = math.sqrt(kn / (0.5 * m_min))       # lightest pair, reduced mass m/2
    t_contact = math.pi / omega
    dt = t_contact / 25.0
    size = max(width, length)
    steps_compress = int(20000 + 200 * size)
    return dict(
        kn=kn,
        # gran/hooke's gamma_n multiplies the reduced mass: omega is strong but under-critical
        # damping, so collisions lose most of their energy in one contact time.
        gamma_n=omega,
        # A drag time of a few contact times removes collective motion without making the
        # soft modes crawl.
        gamma_drag=0.5 * m_min / (4.0 * t_contact),
        dt=dt,
        skin=0.3,
        steps_start=4000,
        steps_compress=steps_compress,
        steps_cycle=2000,
        max_cycles=int(50 + 2 * size),
        thermo_every=1000,
        tol=OVERLAP_TOLERANCE,
        dmin=1.0 - a,
        start_fraction=0.5,
        # Thermal agitation of the start, small against the contact energy kn d^2.
        t_start=0.01,
        t_hot=0.2,
        t_damp=1.0,
        steps_anneal=10000,
    )


def lammps_seed(seed: int) -> int:
    """The LAMMPS random seed derived from the packing seed (positive, below 2^30)."""
    return 10007 + (int(seed) * 7919) % 1_000_000_007 % (2**30 - 10007)


def render_deck(**params) -> str:
    """Render the packing deck from its template (a pure function of its parameters)."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(INPUTS)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.get_template(TEMPLATE).render(**params)


def _write_start(path, x, y, d, width, height):
    """Start configuration as a LAMMPS data file (atom_style sphere)."""
    lines = ["granjet packing start (dilute, random)", "", f"{d.size} atoms", "1 atom types", "",
             f"{-width / 2:.17g} {width / 2:.17g} xlo xhi",
             f"0 {height:.17g} ylo yhi", "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {d[i]:.17g} 1 {x[i]:.17g} {y[i]:.17g} 0" for i in range(d.size)]
    Path(path).write_text("\n".join(lines) + "\n")


def _run_lammps(deck_path: Path, run_dir: Path):
    """Run the rendered deck in one serial LAMMPS instance; return (x, y, diameter) by atom id.

    A LAMMPS error (a bare ``Exception``, since the wheel has exceptions enabled) becomes
    an :class:`EngineError` naming the deck and keeping the run directory.
    """
    from .engines.lammps_lib import open_lammps

    try:
        lmp = open_lammps(("-log", str(run_dir / "log.lammps"), "-screen", "none",
                           "-nocite"))
    except Exception as exc:
        raise EngineError(stage="packing", command="open LAMMPS", message=str(exc),
                          run_dir=run_dir) from exc
    try:
        try:
            lmp.file(str(deck_path))
        except Exception as exc:
            raise EngineError(stage="packing", command=f"lmp.file({deck_path})",
                              message=str(exc), run_dir=run_dir) from exc
        # The arrays extend over ghost atoms: keep the owned ones.
        nlocal = int(lmp.extract_global("nlocal"))
        ids = np.array(lmp.numpy.extract_atom("id"), dtype=np.int64).ravel()[:nlocal]
        pos = np.array(lmp.numpy.extract_atom("x"), dtype=float)[:nlocal]
        rad = np.array(lmp.numpy.extract_atom("radius"), dtype=float).ravel()[:nlocal]
        order = np.argsort(ids)
        return pos[order, 0], pos[order, 1], 2.0 * rad[order]
    finally:
        lmp.close()


def _generate(width, length, packing_fraction, polydispersity, seed, progress, run_dir=None):
    rng = np.random.default_rng(seed)
    d = draw_diameters(width, length, packing_fraction, polydispersity, rng)
    p = _protocol(width, length, packing_fraction, polydispersity, d.size)
    # The start is the same disks in a taller box, at a low enough fraction that the
    # damped dynamics untangles the random overlaps before compression.
    height = length * packing_fraction / p["start_fraction"]
    r = d / 2.0
    x0 = rng.uniform(-width / 2 + r, width / 2 - r)
    y0 = rng.uniform(0.0, height, size=d.size)
    keep = run_dir is not None
    run_dir = Path(run_dir) if keep else Path(tempfile.mkdtemp(prefix="granjet-packing-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    _write_start(run_dir / "start.data", x0, y0, d, width, height)
    deck = render_deck(
        xlo=-width / 2, xhi=width / 2, length=length, n=d.size,
        packing_fraction=packing_fraction, polydispersity=polydispersity, seed=seed,
        version=ALGORITHM_VERSION, start_data=str(run_dir / "start.data"),
        lammps_seed=lammps_seed(seed), **p)
    deck_path = run_dir / "packing.lmp"
    deck_path.write_text(deck)
    if progress:
        progress(f"packing: {d.size} disks in {width:g} x {length:g} d, running LAMMPS")
    x, y, diam = _run_lammps(deck_path, run_dir)
    if not keep:
        # Kept only on failure (EngineError above leaves it in place).
        for f in run_dir.iterdir():
            f.unlink()
        run_dir.rmdir()
    y = np.mod(y, length)
    y = np.where(y >= length, 0.0, y)
    return Packing(width=float(width), length=float(length),
                   polydispersity=float(polydispersity), seed=int(seed),
                   x=x, y=y, diameter=diam)


def make_packing(width, length, packing_fraction=0.82, polydispersity=0.2, seed=12345, *,
                 cache_dir=None, progress: Callable[[str], None] | None = None) -> Packing:
    """A dense, force-free packing of polydisperse disks, made by LAMMPS or read from cache.

    Parameters
    ----------
    width : float
        Tile width W (the jet width), in d; >= 4.
    length : float
        Tile length L along the jet (periodic), in d; >= 4.
    packing_fraction : float
        Area fraction phi, in [0.5, 0.845].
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
        An argument is out of range.
    EngineError
        LAMMPS failed; its run directory is kept.
    """
    width = _check("width", width)
    length = _check("length", length)
    packing_fraction = _check("packing_fraction", packing_fraction)
    polydispersity = _check("polydispersity", polydispersity)
    seed = _check("seed", seed, integer=True)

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
    packing = _generate(width, length, packing_fraction, polydispersity, seed, progress)
    elapsed = time.perf_counter() - t0
    stats = packing.stats()
    meta = dict(version=ALGORITHM_VERSION, target_packing_fraction=packing_fraction,
                wall_time=elapsed, **stats)
    _save(packing, path, meta)
    if progress:
        progress(f"packing: {packing.n} disks, phi {stats['packing_fraction']:.4f}, "
                 f"max overlap {stats['max_overlap']:.1e} d, |psi6| "
                 f"{stats['hexatic_order']:.3f}, {elapsed:.1f} s")
    return packing


# Largest overlap, in d, of a tile fit to feed a jet: a tile that cannot relax below it is
# jammed (pre-stressed), and a jet of it bursts once released below the flux line. At
# 1e-3 d a contact stores (1e-3 / 5e-3)^2 = 4 % of what an impact at U0 stores at the
# default grains.max_overlap = 5e-3 d.
JAMMED_OVERLAP = 1e-3


def check_not_jammed(max_overlap: float, packing_fraction: float) -> None:
    """Raise ConfigError naming jet.packing_fraction if the tile made for it is jammed."""
    if max_overlap > JAMMED_OVERLAP:
        raise ConfigError(
            f"jet.packing_fraction = {packing_fraction:g}: the packing tile jams at "
            f"this fraction (largest overlap {max_overlap:.1e} d after relaxing, more "
            f"than {JAMMED_OVERLAP:g} d), so the jet would start pre-stressed and burst; "
            "lower jet.packing_fraction (0.82 relaxes to 1e-6 d at the default width)")


def packing_for(cfg) -> Packing:
    """The packing a :class:`granjet.config.Config` asks for (jet width, tile length, seed)."""
    return make_packing(cfg.jet.width, cfg.tile_length, cfg.jet.packing_fraction,
                        cfg.jet.polydispersity, cfg.seed)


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
    lines = [f"granjet packing W={p.width:g} L={p.length:g} a={p.polydispersity:g} "
             f"seed={p.seed} phi={p.packing_fraction:.6f}", "",
             f"{p.n} atoms", "1 atom types", "",
             f"{-p.width / 2:.17g} {p.width / 2:.17g} xlo xhi",
             f"0 {p.length:.17g} ylo yhi", "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {p.diameter[i]:.17g} {density:.17g} {p.x[i]:.17g} {p.y[i]:.17g} 0"
              for i in range(p.n)]
    write_text_atomic(path, "\n".join(lines) + "\n")
