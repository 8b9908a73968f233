"""How a run's time shrinks with the number of MPI ranks: a strong-scaling model.

A step of the jet on N ranks costs (seconds, per step)

    t(N) = t1 / N * I(N) + gamma * g(N) + L * ceil(log2 N)        (t(1) = t1)

* ``t1 = n / R``: the serial step, n grains at R atom-steps per second of a core
  (:func:`granjet.config.plan.throughput`, measured on the machine that runs);
* ``I(N)``: the load imbalance, the slowest rank's work over the mean rank's, as the
  recursive bisection leaves it (``granjet.deck.render.mpi_chunk``: grains weighted, the
  rigid feed's at ``RIGID_WEIGHT``). Measured at 2-16 ranks on the default and d56 jets'
  developed states (``bench/bench_mpi.py --imbalance``, work = alpha grains + beta
  pairs a rank, LAMMPS's own per-rank neighbour lists), it grows by
  :data:`IMBALANCE_PER_DOUBLING` with each doubling past 2 ranks;
* ``g(N) = GHOST_COEFF * sqrt(n / N)``: the ghost grains of the busiest rank (a compact
  sub-domain of n/N grains is surrounded by a band one cut-off wide; measured, the same
  runs), each costing ``gamma`` a step (its exchange, and its contacts computed on both
  sides of the cut: ``newton off``);
* ``L``: the latency of a step's messages and reductions, per doubling of the ranks.

``gamma`` comes from this 2-core machine's 2-rank run against a 1-rank run of the same
developed state on idle cores (:data:`GHOST_SECONDS`), ``L`` is an estimate
(:data:`LATENCY_SECONDS`); both are in serial grain-steps, so that they follow the
machine's speed. ``bench/bench_mpi.py --calibrate`` measures both (:func:`fit_costs`)
given two idle cores. The model knows nothing of a cluster's interconnect; it is the
2-core machine's picture carried over, and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: load imbalance I(N) = 1 + IMBALANCE_PER_DOUBLING * log2(N / 2) for N >= 2 (measured
#: 2026-12-17, the fit over 4, 8 and 16 ranks: 0.027 on the default jet, 1.04-1.08; 0.012
#: on d56, 1.02-1.03; the larger is taken; at 2 ranks the cut at the axis balances
#: exactly)
IMBALANCE_PER_DOUBLING = 0.027
#: ghost grains of the busiest rank per sqrt(grains a rank) (measured, the fit over 4, 8
#: and 16 ranks: 5.88 on the default jet, 5.48 on d56)
GHOST_COEFF = 5.7
#: a step's latency per doubling of the ranks, in serial grain-steps: 3 us (a shared-memory
#: exchange and the step's reductions) at 17 M atom-steps/s a core. Assumed, not measured:
#: the 2-rank runs of 2026-12-17 (bench_mpi.py --calibrate) shared the cores with other
#: jobs, which made 2 ranks slower than 1 (0.71-0.73 on the default, 1.26-1.42 on d56)
LATENCY_SECONDS = 50.0
#: a ghost grain's cost a step, in serial grain-steps, from the one 2-rank measurement on
#: two idle cores: the developed D_jet = 40 d state (13 960 grains, about 350 ghosts at the
#: axis cut), serial 9.4-9.8 s, 2 ranks 4.7-5.5 s (2026-12-15, docs/performance.md), a
#: speed-up of 1.88: 2 ranks cost n/2 + 346 grain-steps = 350 gamma + L
GHOST_SECONDS = (13_960 * (1 / 1.88 - 0.5) - LATENCY_SECONDS) / 350
#: below this parallel efficiency a rank count is said to waste the allocation
EFFICIENCY_FLOOR = 0.5


@dataclass(frozen=True)
class Scaling:
    """The model's parameters (defaults: this machine's calibration)."""

    imbalance_per_doubling: float = IMBALANCE_PER_DOUBLING
    ghost_coeff: float = GHOST_COEFF
    #: a ghost grain's cost a step, in serial grain-steps
    ghost_cost: float = GHOST_SECONDS
    #: a step's latency per doubling of the ranks, in serial grain-steps
    latency: float = LATENCY_SECONDS

    def imbalance(self, ranks: int) -> float:
        """I(N): the slowest rank's work over the mean's."""
        if ranks <= 2:
            return 1.0
        return 1.0 + self.imbalance_per_doubling * math.log2(ranks / 2)

    def ghosts(self, grains: float, ranks: int) -> float:
        """Ghost grains of the busiest rank."""
        if ranks <= 1:
            return 0.0
        return self.ghost_coeff * math.sqrt(grains / ranks)

    def step_cost(self, grains: float, ranks: int) -> float:
        """A step's time on ``ranks`` ranks, in serial grain-steps (the serial step costs
        ``grains``)."""
        if ranks <= 1:
            return float(grains)
        return (grains / ranks * self.imbalance(ranks)
                + self.ghost_cost * self.ghosts(grains, ranks)
                + self.latency * math.ceil(math.log2(ranks)))

    def speedup(self, grains: float, ranks: int) -> float:
        """Serial time over the time on ``ranks`` ranks."""
        return grains / self.step_cost(grains, ranks)

    def efficiency(self, grains: float, ranks: int) -> float:
        """Speed-up over ranks."""
        return self.speedup(grains, ranks) / ranks

    def best_ranks(self, grains: float, ranks: int,
                   floor: float = EFFICIENCY_FLOOR) -> int:
        """The rank count to ask for instead of ``ranks``: ``ranks`` itself when its
        efficiency is at least ``floor``; else the fastest power of two below it whose
        efficiency is (1 if none is)."""
        if ranks <= 1 or self.efficiency(grains, ranks) >= floor:
            return max(ranks, 1)
        best, n = 1, 2
        while n < ranks:
            if (self.efficiency(grains, n) >= floor
                    and self.step_cost(grains, n) < self.step_cost(grains, best)):
                best = n
            n *= 2
        return best


def fit_imbalance(ranks, imbalances) -> float:
    """The slope s of I(N) = 1 + s log2(N / 2) through measured imbalances (least squares
    through I(2) = 1)."""
    x = [math.log2(n / 2) for n in ranks]
    y = [i - 1.0 for i in imbalances]
    return sum(a * b for a, b in zip(x, y)) / sum(a * a for a in x)


def fit_ghosts(grains_per_rank, ghosts) -> float:
    """The coefficient k of g = k sqrt(n / N) through measured ghost counts (least
    squares)."""
    x = [math.sqrt(n) for n in grains_per_rank]
    return sum(a * b for a, b in zip(x, ghosts)) / sum(a * a for a in x)


def fit_costs(rows) -> tuple[float, float]:
    """(ghost cost gamma, latency L) from 2-rank runs against 1-rank runs of the same
    states: each row ``(grains, ghosts of the busier rank, serial step seconds, 2-rank
    step seconds)``. In serial grain-steps, 2 ranks cost n/2 + gamma g + L (I(2) = 1:
    the cut at the axis), solved by least squares over the rows (two at least, with
    different ghost counts)."""
    eqs = []
    for grains, ghosts, t1, t2 in rows:
        excess = t2 / (t1 / grains) - grains / 2.0
        eqs.append((float(ghosts), excess))
    n = len(eqs)
    sx = sum(g for g, _ in eqs)
    sy = sum(e for _, e in eqs)
    sxx = sum(g * g for g, _ in eqs)
    sxy = sum(g * e for g, e in eqs)
    det = n * sxx - sx * sx
    if n < 2 or det == 0:
        raise ValueError("fit_costs needs two states with different ghost counts")
    gamma = (n * sxy - sx * sy) / det
    return gamma, (sy - gamma * sx) / n


#: the model as calibrated on this machine
MODEL = Scaling()
