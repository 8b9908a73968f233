"""What a run will cost before it starts: grains in the box, steps, atom-steps, time.

The estimate is geometric. In the steady state the box holds the jet column above the
target (D_jet wide, from the target to the top of the feed, at the packing's area
fraction) and the ejecta, whose area grows with the jet width squared and with the
domain's extent beside and below the target. :data:`EJECTA_AREA` was measured on the
default geometry: the steady grain count exceeds the column's by 3.15 D_jet^2 grains at
D_jet = 20 d and 3.0 D_jet^2 at 40 d (3390 and 13320 grains in the box), i.e. 1.25 D_jet^2
per D_jet of domain side plus depth. Atom-steps are counted with the steady grain count
over the whole run (the start-up holds fewer grains), so they are an upper estimate by
about 5 % for the default.
"""

from __future__ import annotations

import math

from . import config as config_mod

#: ejecta grains per D_jet^2 per D_jet of (domain.side + domain.below), measured (above)
EJECTA_AREA = 1.25
#: a just-jammed packing of these disks (measured, packing.py)
PHI_JAMMED = 0.842
#: atom-steps/s of one serial LAMMPS run of the default deck when two runs share this
#: 2-core machine (measured 3.4-7.3 M; the middle of it)
THROUGHPUT = 5.5e6


def estimate(cfg: config_mod.Config, throughput: float = THROUGHPUT) -> dict:
    """Grains, steps, atom-steps and the predicted engine seconds of ``cfg``."""
    from .decks import contact

    a = cfg.jet.polydispersity
    mean_area = math.pi / 4 * (1 + a * a / 3)  # <d^2> of diameters uniform in [1-a, 1+a]
    phi = cfg.jet.packing_fraction or PHI_JAMMED
    d_jet = cfg.jet.width
    column = d_jet * (cfg.domain.upstream * d_jet + cfg.tile_length + cfg.domain.gap)
    grains = phi * column / mean_area + EJECTA_AREA * d_jet ** 2 * (
        cfg.domain.side + cfg.domain.below)
    dt = contact(cfg).dt
    steps = math.ceil((cfg.time.transient + cfg.time.average) * cfg.time_unit / dt)
    atom_steps = grains * steps
    return {"grains": round(grains), "steps": steps, "atom_steps": atom_steps,
            "throughput": throughput, "predicted_seconds": atom_steps / throughput}
