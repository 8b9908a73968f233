"""The just-jammed packing of polydisperse spheres a round jet (``jet.geometry =
"axisymmetric"``) is made of, cut into a cylinder.

The cell is ``x, z in [-W/2, W/2)``, ``y in [0, L)``, periodic in all three directions
(y is the jet's axis, as in the planar jet). The protocol is the disks' one
(:mod:`granjet.packing.jamming`: FIRE relaxations of frictionless Hooke contacts, an
affine compression along y only until the packing jams, then the approach to the jamming
point from the jammed side by secant steps and bisection), run by the same code on
spheres: only the start, the packing fraction (volume over ``W^2 L``), the quench
fraction and the contact counts (rattlers have fewer than 4 contacts, isostatic is
``z = 6``) differ. Diameters are uniform in ``[1-a, 1+a]`` d.

The round jet is then the spheres whose centres lie within ``W/2`` of the axis
(:func:`cylinder`): cut by centres, so its mean packing fraction is the cell's and its
surface is rough at the grain scale, and it is still periodic along y, so its pieces
(:func:`granjet.packing.jamming.pieces`) tile seamlessly. Results are cached like the
disks' (their key says spheres, and :data:`ALGORITHM_VERSION`), jammed, and read
force-free (:func:`force_free`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from granjet.config import derived
from granjet.errors import ConfigError, EngineError
from granjet.files import atomic_file
from granjet.packing import jamming as disks
from granjet.packing.jamming import Packing, contacts, largest_overlap

#: part of the cache key of sphere packings (bump when their protocol changes). 2: the
#: pressure the approach stops at is :data:`PRESSURE_TARGET_3D`, not the disks' one.
ALGORITHM_VERSION = "lammps-fire-jam3d-2"

#: the volume fraction of a just-jammed packing of these spheres (diameters uniform in
#: [0.8, 1.2] d; random close packing of nearly monodisperse spheres is 0.64; measured
#: 0.636 at W = 6 d, L = 12 d, seed 3): it sets the number of spheres so that the period
#: comes out close to the length asked for, and the cost plan counts grains with it
PHI_JAMMED_3D = derived.PHI_JAMMED_3D

#: the pressure (over kn) the spheres' approach to jamming aims at: it stops at the first
#: jammed state below 2.5 times this, 1e-4. The disks' target (5e-7, jamming.PRESSURE_TARGET)
#: was out of reach for the D_jet = 20 d cell (28 202 spheres): near phi 0.64805 its
#: states held p/kn 1e-5 to 4e-5 (the jammed branch's p = B (phi - phi_J), B ~ 0.4) but
#: did not balance their forces to 1e-3 of the aimed pressure within the FIRE cap (212 845
#: steps, 18 min each), so they counted as unjamming and the bisection closed in on a
#: bracket of jammed states (three of the four relaxations after 0.648101 capped; 1.8 CPU
#: h, no packing). Stopping at p/kn <= 1e-4 leaves the cell ~3e-4 above phi_J (p / B)
#: with overlaps of a few 1e-4 d; its pre-stress is then taken out (:func:`force_free`).
PRESSURE_TARGET_3D = 4e-5

#: the largest overlap, in d, of an accepted jammed state: a mean contact force is
#: ~0.8 p d^2 (p = z phi <f> / (pi d^2), z = 6, phi = 0.64), its overlap <f>/kn, and the
#: largest of them ~10 times the mean, so ~8e-4 d at the accepted 1e-4 kn
PROTOCOL_MAX_OVERLAP = 2e-3


@dataclass(frozen=True)
class SpherePacking(Packing):
    """Spheres: :class:`~granjet.packing.jamming.Packing` with a z. ``cylinder``: the
    packing is the cylinder ``x^2 + z^2 < (W/2)^2`` of a cell (its fraction is then
    over the cylinder's volume) rather than the whole ``W x W`` cell."""

    z: np.ndarray = field(default=None, compare=False)
    cylinder: bool = False

    @property
    def volume(self) -> float:
        """Volume the spheres fill: the cell's, or the cylinder's."""
        cross = math.pi * self.width**2 / 4.0 if self.cylinder else self.width**2
        return cross * self.length

    @property
    def packing_fraction(self) -> float:
        """Volume fraction ``sum(pi d^3/6) / volume``."""
        return float(np.sum(np.pi * self.diameter**3 / 6.0) / self.volume)

    def positions(self) -> np.ndarray:
        return np.column_stack([self.x, self.y, self.z])

    def periods(self):
        """(x, y, z) periods; None along x and z for a cylinder (an open surface)."""
        w = None if self.cylinder else self.width
        return (w, self.length, w)

    def max_overlap(self) -> float:
        return largest_overlap(self.positions(), self.diameter, self.periods())

    def hexatic_order(self) -> float:  # a 2D order parameter: not defined for spheres
        return float("nan")

    def contacts(self) -> dict:
        # a force-free packing's (:func:`force_free`) contacts are those of the jammed state
        # it was deflated from: the pairs within its deflation of touching
        return contacts(self.positions(), self.diameter, self.periods(),
                        min_overlap=-self.protocol.get("deflated_by", 0.0))

    def stats(self) -> dict:
        c = self.contacts()
        return dict(n=self.n, packing_fraction=self.packing_fraction,
                    max_overlap=self.max_overlap(), width=float(self.width),
                    length=float(self.length), seed=int(self.seed), geometry="spheres",
                    cylinder=bool(self.cylinder),
                    jammed=bool(self.protocol.get("jammed", False)),
                    rattler_fraction=c["rattler_fraction"],
                    contact_number=c["contact_number"], protocol=dict(self.protocol))


def draw_diameters_3d(volume, packing_fraction, polydispersity, rng) -> np.ndarray:
    """Diameters uniform in ``[1-a, 1+a]`` d until their volume is ``phi V`` (to within
    one sphere: the last one drawn is resized to close the gap, within the range)."""
    a = polydispersity
    target = packing_fraction * volume
    mean_volume = np.pi / 6.0 * (1.0 + a * a)  # <d^3> = 1 + a^2 for d uniform in 1 +- a
    block = rng.uniform(1.0 - a, 1.0 + a, size=int(target / mean_volume) + 64)
    cum = np.cumsum(np.pi * block**3 / 6.0)
    k = int(np.searchsorted(cum, target))
    d = block[:k + 1].copy()
    gap = target - (cum[k - 1] if k else 0.0)
    d[-1] = float(np.clip((6.0 * gap / np.pi) ** (1.0 / 3.0), 1.0 - a, 1.0 + a))
    return d


def _protocol_3d(polydispersity, grains: int = 0) -> dict:
    """The disks' protocol parameters with the spheres' masses and start."""
    p = disks._protocol(polydispersity, grains)
    a = polydispersity
    m_min = np.pi * (1.0 - a) ** 3 / 6.0
    t_contact = math.pi / math.sqrt(p["kn"] / (0.5 * m_min))
    # random close packing is 0.64, not 0.84: start dilute at 0.3 and quench to 0.58
    p.update(dt=t_contact / 16.0, start_fraction=0.3, quench_fraction=0.58,
             pressure_target=PRESSURE_TARGET_3D)
    return p


def _start_data(path: Path, pos, d, width, height) -> None:
    lines = ["granjet sphere packing start (dilute, random)", "", f"{d.size} atoms",
             "1 atom types", "", f"{-width / 2:.17g} {width / 2:.17g} xlo xhi",
             f"0 {height:.17g} ylo yhi", f"{-width / 2:.17g} {width / 2:.17g} zlo zhi", "",
             "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {d[i]:.17g} 1 {pos[i, 0]:.17g} {pos[i, 1]:.17g} {pos[i, 2]:.17g}"
              for i in range(d.size)]
    path.write_text("\n".join(lines) + "\n")


def _generate(width, length, polydispersity, seed, progress,
              checkpoint: disks._Checkpoint | None = None) -> SpherePacking:
    rng = np.random.default_rng(seed)
    d = draw_diameters_3d(width * width * length, PHI_JAMMED_3D, polydispersity, rng)
    p = _protocol_3d(polydispersity, d.size)
    height = length * PHI_JAMMED_3D / p["start_fraction"]
    pos = np.column_stack([rng.uniform(-width / 2, width / 2, d.size),
                           rng.uniform(0.0, height, d.size),
                           rng.uniform(-width / 2, width / 2, d.size)])
    run_dir, _ = disks._run_dir(None)

    def say(msg):
        if progress:
            progress(f"packing: {msg}")

    saved = checkpoint.load() if checkpoint is not None else None
    data = run_dir / ("start.data" if saved is None else "checkpoint.data")
    if saved is None:
        say(f"{d.size} spheres in {width:g} x {length:g} x {width:g} d, running LAMMPS")
        _start_data(data, pos, d, width, height)
    else:
        disks._write_saved(data, saved, width, dims=3)
    deck = disks.render_deck(xlo=-width / 2, xhi=width / 2, n=d.size,
                             polydispersity=polydispersity, seed=seed,
                             version=ALGORITHM_VERSION, dimension=3,
                             start_data=str(data), **disks._deck_params(p))
    (run_dir / "packing.lmp").write_text(deck)
    volume = float(np.sum(np.pi * d**3 / 6.0))
    jam = disks._Jammer(run_dir / "packing.lmp", run_dir, width, volume, p["kn"], dims=3)
    if saved is not None:
        disks._resume_lammps(jam, saved)
        say(f"{d.size} spheres in {width:g} x {length:g} x {width:g} d, resumed from "
            f"{checkpoint.path} after {int(np.sum(saved['kinds'] == 'relax'))} relaxations")
    jam.checkpoint = checkpoint
    try:
        final, jammed, info = disks._run_protocol(jam, p, None, say)
        ly, xyz = jam.state()
        diam = jam.diameters()
        info.update(relaxations=jam.relaxations, fire_iterations=jam.iterations)
    finally:
        jam.close()
    disks._remove(run_dir)
    periods = (width, ly, width)
    wrapped = np.column_stack([
        np.mod(xyz[:, 0] + width / 2, width) - width / 2, np.mod(xyz[:, 1], ly),
        np.mod(xyz[:, 2] + width / 2, width) - width / 2])
    worst = largest_overlap(wrapped, diam, periods)
    if worst > PROTOCOL_MAX_OVERLAP:
        raise EngineError(stage="packing", command="approach to jamming",
                          message=f"the jammed sphere packing keeps an overlap of "
                                  f"{worst:.1e} d (more than {PROTOCOL_MAX_OVERLAP:g} d)",
                          run_dir=None)
    protocol = dict(jammed=bool(jammed), pressure=final.pressure, fmax=final.fmax,
                    requested_length=float(length), requested_packing_fraction=None, **info)
    return SpherePacking(width=float(width), length=float(ly),
                         polydispersity=float(polydispersity), seed=int(seed),
                         x=wrapped[:, 0], y=wrapped[:, 1], z=wrapped[:, 2], diameter=diam,
                         protocol=protocol)


def _cache_path(root: Path, width, length, polydispersity, seed) -> Path:
    params = dict(width=width, length=length, polydispersity=polydispersity, seed=seed,
                  geometry="spheres", version=ALGORITHM_VERSION)
    digest = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]
    return root / (f"spheres_W{width:g}_L{length:g}_phiJ_a{polydispersity:g}_s{seed}_"
                   f"{digest}.npz")


def make_sphere_packing(width, length, polydispersity=0.2, seed=12345, *, cache_dir=None,
                        progress: Callable[[str], None] | None = None) -> SpherePacking:
    """A just-jammed packing of spheres in a ``W x L x W`` periodic cell (y the long
    axis), made by LAMMPS (:func:`granjet.packing.jamming` protocol) or cached.

    The number of spheres is chosen so the period would be ``length`` at
    :data:`PHI_JAMMED_3D`; :attr:`Packing.length` is the period reached."""
    width, length, _, polydispersity, seed = disks._checked(width, length, None,
                                                             polydispersity, seed)
    root = Path(cache_dir) if cache_dir is not None else disks.cache_root()
    path = _cache_path(root, width, length, polydispersity, seed)
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as f:
                packing = SpherePacking(
                    width=float(f["width"]), length=float(f["length"]),
                    polydispersity=float(f["polydispersity"]), seed=int(f["seed"]),
                    x=np.array(f["x"]), y=np.array(f["y"]), z=np.array(f["z"]),
                    diameter=np.array(f["diameter"]),
                    protocol=json.loads(str(f["protocol"])))
        except Exception as exc:  # any unreadable file is regenerated, never fatal
            warnings.warn(f"cached packing {path} is unreadable ({exc}); regenerating",
                          stacklevel=2)
        else:
            if progress:
                progress(f"packing: {packing.n} spheres from cache {path}")
            return force_free(packing)
    t0 = time.perf_counter()
    checkpoint = disks._Checkpoint(path.with_name(path.stem + ".partial.npz"), path.stem)
    packing = _generate(width, length, polydispersity, seed, progress, checkpoint=checkpoint)
    packing.protocol["wall_time"] = round(time.perf_counter() - t0, 3)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, x=packing.x, y=packing.y, z=packing.z, diameter=packing.diameter,
                 width=packing.width, length=packing.length,
                 polydispersity=packing.polydispersity, seed=packing.seed,
                 protocol=json.dumps(packing.protocol),
                 cpu_time=np.float64(checkpoint.cpu_seconds()))
    checkpoint.remove()
    if progress:
        s = packing.stats()
        progress(f"packing: {packing.n} spheres, jammed at phi {s['packing_fraction']:.4f}, "
                 f"L {packing.length:.2f} d, max overlap {s['max_overlap']:.1e} d, z "
                 f"{s['contact_number']:.3f}, {packing.protocol['wall_time']:.1f} s")
    return force_free(packing)


def force_free(packing: SpherePacking) -> SpherePacking:
    """The jammed cell with every diameter reduced by its largest overlap: no two spheres
    overlap, so the jet starts free of the jammed state's pre-stress. (It matters: the
    jet's contacts are soft, built for overlaps of grains.max_overlap at the impact, and
    a cell at the approach's p/kn of up to 1e-4 (:data:`PRESSURE_TARGET_3D`) carried a
    pre-stress that loaded small3d's rigid feed with 4.1 % of the disk's force, against
    0.3 % from a cell at 1e-6.) Each pair's overlap falls by exactly the reduction, a few
    1e-4 d: the diameters stay in [0.8, 1.2] d to that, the packing fraction falls by
    about 3 times it (relative), and the pairs that touched are those within the
    reduction of touching (:meth:`SpherePacking.contacts`). The cache keeps the jammed
    cell; this is applied when it is read."""
    worst = packing.max_overlap()
    if worst <= 0.0:  # (a force-free packing among them)
        return packing
    shrink = worst + 1e-12  # the rounding of (d_i + d_j) / 2 - r is ~1e-16 d
    return dataclasses.replace(packing, diameter=packing.diameter - shrink,
                               protocol=dict(packing.protocol, deflated_by=shrink,
                                             jammed_max_overlap=worst))


def cylinder(packing: SpherePacking) -> SpherePacking:
    """The spheres of a cell whose centres lie within ``W/2`` of its axis (x = z = 0):
    the round jet, periodic along y, its surface rough at the grain scale."""
    if packing.cylinder:
        return packing
    keep = packing.x**2 + packing.z**2 < (0.5 * packing.width) ** 2
    return SpherePacking(width=packing.width, length=packing.length,
                         polydispersity=packing.polydispersity, seed=packing.seed,
                         x=packing.x[keep].copy(), y=packing.y[keep].copy(),
                         z=packing.z[keep].copy(), diameter=packing.diameter[keep].copy(),
                         protocol=dict(packing.protocol, cell_spheres=packing.n,
                                       cell_packing_fraction=packing.packing_fraction),
                         cylinder=True)


def sphere_packing_for(cfg, progress: Callable[[str], None] | None = None) -> SpherePacking:
    """The round jet a config asks for: a jammed cell of jet.width across and
    ``cfg.jet_repeat_length`` long, cut to the cylinder of diameter jet.width."""
    if cfg.jet.packing_fraction != 0.0:
        raise ConfigError(f"jet.packing_fraction = {cfg.jet.packing_fraction:g}: must be 0 "
                          "(just jammed) for a round jet")
    cell = make_sphere_packing(cfg.jet.width, cfg.jet_repeat_length, cfg.jet.polydispersity,
                               cfg.seed, progress=progress)
    return cylinder(cell)
