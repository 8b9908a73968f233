"""The strong-scaling model (granjet.config.scaling) and `granjet plan --np`, on synthetic
inputs whose answers are worked out by hand. No engine: well under a second."""

from __future__ import annotations

import math

import pytest

from granjet import config
from granjet.config import plan, scaling
from granjet.config.scaling import Scaling

PERFECT = Scaling(imbalance_per_doubling=0.0, ghost_coeff=0.0, ghost_cost=0.0, latency=0.0)


@pytest.mark.parametrize("ranks", [1, 2, 3, 16, 256])
def test_without_imbalance_ghosts_or_latency_the_scaling_is_perfect(ranks):
    assert PERFECT.speedup(1e5, ranks) == pytest.approx(ranks, rel=1e-12)
    assert PERFECT.efficiency(1e5, ranks) == pytest.approx(1.0, rel=1e-12)


def test_each_term_by_hand():
    # latency alone: 1000 grains on 4 ranks cost 250 + 10 x log2(4) = 270 grain-steps
    assert Scaling(0.0, 0.0, 0.0, 10.0).speedup(1000, 4) == pytest.approx(1000 / 270)
    # imbalance alone: at 8 ranks I = 1 + 0.1 log2(8 / 2) = 1.2
    assert Scaling(0.1, 0.0, 0.0, 0.0).speedup(1000, 8) == pytest.approx(8 / 1.2)
    # ghosts alone: 10 000 grains on 4 ranks, 5 sqrt(2500) = 250 ghosts at 2 grain-steps
    model = Scaling(0.0, 5.0, 2.0, 0.0)
    assert model.ghosts(10_000, 4) == pytest.approx(250.0)
    assert model.speedup(10_000, 4) == pytest.approx(10_000 / 3000)
    # 2 ranks are balanced by the axis cut; one rank has no ghosts and no latency
    assert Scaling(0.5, 5.0, 2.0, 10.0).imbalance(2) == 1.0
    assert Scaling(0.5, 5.0, 2.0, 10.0).speedup(1234, 1) == 1.0


def test_the_suggested_rank_count():
    # latency alone, 1000 grains, L = 10: efficiency 1000 / (1000 + 10 N log2 N) >= 0.5
    # while N log2 N <= 100, i.e. up to N = 16 (64) and not at 32 (160)
    model = Scaling(0.0, 0.0, 0.0, 10.0)
    assert model.efficiency(1000, 16) >= 0.5 > model.efficiency(1000, 32)
    assert model.best_ranks(1000, 256) == 16
    assert model.best_ranks(1000, 16) == 16  # efficient enough: itself
    assert model.best_ranks(1000, 20) == 20
    assert model.best_ranks(1000, 1) == 1


def test_the_fits_recover_known_constants():
    # 2-rank step times made from gamma = 1.5, L = 80 (in serial grain-steps) on two
    # states; a serial grain-step of 1e-7 s
    unit = 1e-7
    rows = [(n, g, n * unit, (n / 2 + 1.5 * g + 80) * unit) for n, g in ((3600, 190),
                                                                         (25_000, 490))]
    gamma, latency = scaling.fit_costs(rows)
    assert gamma == pytest.approx(1.5, rel=1e-9) and latency == pytest.approx(80, rel=1e-9)
    with pytest.raises(ValueError):
        scaling.fit_costs(rows[:1])
    assert scaling.fit_imbalance([4, 8, 16], [1 + 0.04 * k for k in (1, 2, 3)]) == \
        pytest.approx(0.04)
    assert scaling.fit_ghosts([100, 400, 900], [50, 100, 150]) == pytest.approx(5.0)


def test_plan_divides_by_the_models_speedup_not_by_the_ranks():
    cfg = config.load("paper")
    serial = plan.estimate(cfg, 1e7)
    est = plan.estimate(cfg, 1e7, 256)
    s = scaling.MODEL.speedup(est["atom_steps"] / est["steps"], 256)  # the unrounded grains
    assert est["perfect_seconds"] == pytest.approx(serial["predicted_seconds"] / 256)
    assert est["predicted_seconds"] == pytest.approx(serial["predicted_seconds"] / s)
    assert est["predicted_seconds"] > est["perfect_seconds"]
    assert est["efficiency"] == pytest.approx(est["speedup"] / 256)
    assert math.isfinite(est["suggested_seconds"]) and 1 <= est["suggested_ranks"] <= 256
