"""Rendered decks: golden files, and the numbers derived from the config."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from granjet import config
from granjet.deck import render as decks
from granjet.config.contact import contact
from granjet.config import derived

GOLDEN = Path(__file__).parent / "data" / "golden"


def _check_golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("GRANJET_REGOLD"):
        path.write_text(text)
    assert path.exists(), f"{path} missing: regenerate with GRANJET_REGOLD=1 pytest {__file__}"
    assert text == path.read_text(), \
        f"{name} changed: if intended, regenerate with GRANJET_REGOLD=1"


@pytest.mark.parametrize("kind", ["slip", "stick"])
def test_lammps_deck_golden(kind):
    cfg = config.load().replace(**{"target.kind": kind})
    _check_golden(f"lammps_jet_{kind}.lmp", decks.lammps_deck(cfg))


def test_lammps_feed_and_stick_golden():
    _check_golden("lammps_feed.lmp", decks.lammps_feed("tile.data", 12.5))
    _check_golden("lammps_stick.lmp", decks.lammps_stick())


def test_missing_template_variable_is_an_error():
    import jinja2

    with pytest.raises(jinja2.UndefinedError):
        decks.render("lammps/feed.lmp.j2", tile_data="t.data")


def test_rigidity_sets_stiffness_and_time_step():
    cfg = config.load()
    c = contact(cfg)
    m_max = math.pi * 0.6**2
    # a head-on undamped wall collision of the heaviest grain at U0 reaches exactly the bound
    assert math.isclose(math.sqrt(m_max / c.kn), cfg.grains.max_overlap, rel_tol=1e-12)
    stiffer = contact(cfg.replace(**{"grains.max_overlap": cfg.grains.max_overlap / 2}))
    assert math.isclose(stiffer.kn, 4 * c.kn, rel_tol=1e-12)
    assert math.isclose(stiffer.dt, c.dt / 2, rel_tol=1e-12)  # dt ~ 1/sqrt(kn)


def test_step_counts_align():
    s = derived.steps(config.load())
    assert s["avg_start"] % s["dump_every"] == 0 and s["end"] % s["dump_every"] == 0
    assert s["dump_every"] % s["log_every"] == 0 and s["checkpoint_every"] % s["log_every"] == 0
    assert s["end"] > s["avg_start"] > 0


def test_feed_tiles_stack_seamlessly():
    f = decks.feed(config.load())
    # a tile put at its predecessor's top, n steps later, is still flush with it
    top = f.top(start_bottom=3.0, start_step=100, step=100 + 5000)
    assert math.isclose(top, 3.0 + f.tile_length - 5000 * f.dt, rel_tol=1e-14)
    assert f.fits(f.box_top - f.tile_length - 0.6) and not f.fits(f.box_top - f.tile_length)


def test_feed_due_fills_the_column_then_waits():
    f = decks.feed(config.load())
    first = f.due(None, 0)
    assert first[0] == f.first_bottom
    assert all(b2 - b1 == f.tile_length for b1, b2 in zip(first, first[1:]))
    assert f.due((first[-1], 0), 0) == []  # the column is full
    # once the last tile's top has come down to box_top - L - 0.6 d, exactly one more is due
    drop = (first[-1] + f.tile_length) - (f.box_top - f.tile_length - 0.6)
    assert drop > 0
    later = int(drop / f.dt) + 2
    assert f.due((first[-1], 0), later - 4) == []
    assert len(f.due((first[-1], 0), later)) == 1


def test_ledger_numbers_from_arrays():
    from granjet.engines.lammps_driver import ledger_numbers

    x = np.array([0.0, 0.0, 3.0, 9.0, 0.5])
    y = np.array([0.4, 20.0, -1.0, -1.0, 0.45])
    r = np.full(5, 0.5)
    m = np.pi * r**2
    g = ledger_numbers(x, y, r, m, flux_line=10.0, target_half=5.0, target_thickness=4.0)
    assert g["mass"] == pytest.approx(m.sum())
    assert g["mass_above"] == pytest.approx(m[1])
    assert g["in_target"] == 1  # only the grain at (3, -1); (9, -1) is beside the target
    assert g["wall_overlap"] == pytest.approx(0.1)  # 0.5 - 0.4
    assert g["pair_overlap"] == pytest.approx(1.0 - np.hypot(0.5, 0.05))


@pytest.mark.parametrize("name", ["default", "small", "stick", "paper"])
def test_cadences_are_the_configured_ones(name):
    """Every interval is the nearest whole multiple of the cadence it is built on: dumps
    and checkpoints of the ledger chunk, the transient and the window of the dump
    interval. (The small jet's 0.1 D_tar/U0 dumps once came out every 0.05, because the
    step counts were floored.) Slack: half the base cadence, plus 1e-3 for the rounding
    of the chunk itself to whole steps."""
    cfg = config.load(config.EXAMPLES / f"{name}.toml")
    s = derived.steps(cfg)
    unit = cfg.time_unit / contact(cfg).dt  # steps per D_tar/U0
    chunk, dump = s["log_every"] / unit, s["dump_every"] / unit
    assert s["dump_every"] % s["log_every"] == 0 and s["checkpoint_every"] % s["log_every"] == 0
    assert s["avg_start"] % s["dump_every"] == 0 and s["end"] % s["dump_every"] == 0
    for got, want, base in ((dump, cfg.output.dump_interval, chunk),
                            (s["checkpoint_every"] / unit, cfg.output.checkpoint_interval, chunk),
                            (s["avg_start"] / unit, cfg.time.transient, dump),
                            ((s["end"] - s["avg_start"]) / unit, cfg.time.average, dump)):
        assert abs(got - want) <= 0.5 * base + 1e-3, (got, want)
