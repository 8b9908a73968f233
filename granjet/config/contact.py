"""The contact law and time step granjet derives from the config, and the units.

Both engines and the config's own consistency checks need these numbers, so they live
here, apart from the deck rendering of :mod:`granjet.deck.render` (which imports the config):
this module imports no other granjet module, and the config can import it at the top.

Units: LAMMPS ``lj`` with the mean grain diameter d = 1, the jet speed U0 = 1 and the
grain material's areal density 1, so a disk of radius r has mass pi r^2 and the time unit
is d/U0. An axisymmetric jet (``jet.geometry = "axisymmetric"``) is of spheres of the
material's volume density 1: a sphere of radius r has mass 4/3 pi r^3.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

#: mass per area of the grain material (a disk of radius r weighs pi r^2 of it)
GRAIN_DENSITY = 1.0
#: the jet speed; the jet moves in -y
U0 = 1.0


@dataclass(frozen=True)
class Contact:
    """The contact law and time step granjet derives from the config.

    The normal stiffness is set by the rigidity: a head-on collision of the heaviest
    grain with the target at U0 (no damping, the worst case) reaches an overlap
    ``delta = U0 sqrt(m_max / kn)``, so ``kn = m_max U0^2 / max_overlap^2``. The time
    step resolves the shortest binary collision (two of the lightest grains,
    ``t_c = pi sqrt(m_eff / kn)``) with ``steps_per_collision`` steps.
    """

    kn: float
    kt: float
    restitution: float
    friction: float
    xgammat: float
    dt: float
    collision_time: float
    skin: float
    mass_min: float
    mass_max: float

    def to_dict(self) -> dict:
        return asdict(self)


def contact(cfg) -> Contact:
    """The contact law of ``cfg`` (a :class:`granjet.config.Config`; not imported here, so
    that the config can import this module)."""
    a = cfg.jet.polydispersity
    r_min, r_max = 0.5 * (1.0 - a), 0.5 * (1.0 + a)
    spheres = getattr(cfg.jet, "geometry", "planar") == "axisymmetric"
    m_min, m_max = grain_mass(r_min, spheres), grain_mass(r_max, spheres)
    kn = m_max * U0**2 / cfg.grains.max_overlap**2
    t_c = math.pi * math.sqrt(0.5 * m_min / kn)
    return Contact(
        kn=kn,
        # kt/kn = 1/3 gives the tangential and normal contact oscillations of a disk
        # (I = m r^2/2, so the tangential effective mass is m/3) the same frequency; for
        # spheres (I = 2/5 m r^2, tangential effective mass 2/7 m) the same rule is 2/7
        kt=kn * 2.0 / 7.0 if spheres else kn / 3.0,
        restitution=cfg.grains.restitution,
        friction=cfg.grains.friction,
        xgammat=0.5,
        dt=t_c / cfg.grains.steps_per_collision,
        collision_time=t_c,
        skin=0.3,
        mass_min=m_min,
        mass_max=m_max,
    )


def grain_mass(radius: float, sphere: bool = False) -> float:
    """Mass of a grain of ``radius`` (d): a disk of the areal density, or a sphere of the
    volume density, both :data:`GRAIN_DENSITY`."""
    if sphere:
        return GRAIN_DENSITY * 4.0 / 3.0 * math.pi * radius**3
    return GRAIN_DENSITY * math.pi * radius**2
