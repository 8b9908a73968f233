"""What the deck skips for speed, without changing the flow: the same tiny jet, run as
the deck runs it and with the shortcut undone, must move the same, bit for bit.

* Contacts left out. Above the flux line the jet is held rigid (its forces zeroed), so
  the forces between two of its grains are never used; the deck leaves those pairs out of
  the neighbour lists (``neigh_modify exclude group rigid rigid``, the group renewed before
  every chunk, see ``granjet.config.derived.rigid_line``; the group's torques are zeroed too, so it
  does not turn). The target's contacts are computed only for the grains that can reach
  it within the chunk (group ``near``, ``granjet.config.derived.near_margin``); the others are
  checked every sample, and a grain that reaches the target from outside ``near`` stops
  the run. Undone: ``neigh_modify exclude none`` and every grain in ``near`` (none in
  ``far``) after ``decks.RENEW_GROUPS``.
* Set-ups left out. A stick target's update runs between segments of a few steps (``run
  N pre no post no every M "include stick.lmp"``, ``decks.chunk_command``). With ``pre
  no`` LAMMPS sets up only the chunk's first segment; with ``pre yes`` it would set up
  every segment again (forces computed afresh from the full-step velocities, every few
  steps). The slip jet's chunks, cut into such segments with a command that changes
  nothing between them, must be the uncut run.
"""

from __future__ import annotations

import numpy as np
import pytest

from granjet import config
from granjet.deck import render as decks
from granjet.workflow import run
from granjet.fields.dumps import list_dumps, read_frame
from granjet.errors import EngineError
from granjet.config import derived

pytestmark = [pytest.mark.lammps]


def _tiny(kind: str = "slip") -> config.Config:
    # the small jet, short: the column reaches the target (gap 1 d) at once, so the run has
    # impacts, a rigid column and grains crossing the flux line in every chunk
    return config.load(config.EXAMPLES / "small.toml").replace(**{
        "time.transient": 0.6, "time.average": 0.4, "output.dump_interval": 0.1,
        "output.checkpoint_interval": 1.0, "analysis.blocks": 2, "target.kind": kind})


def _segmented(cfg: config.Config, n: int, stick_chunk=decks.chunk_command) -> str:
    """A chunk cut into a stick chunk's segments, with a command that does nothing between
    them (``stick_chunk``: the deck's own, whatever the variant patches in)."""
    return stick_chunk(cfg.replace(**{"target.kind": "stick"}), n).replace(
        '"include stick.lmp"', '"variable nothing equal 0"')


#: how each variant of the tiny jet differs from the deck's own run ("deck")
VARIANTS = {
    "deck": {},
    "computed": {"RENEW_GROUPS": decks.RENEW_GROUPS + (
        "neigh_modify exclude none", "group near union all", "group far clear")},
    "segmented": {"chunk_command": _segmented},
}


@pytest.fixture(scope="module")
def jets(tmp_path_factory, lammps_available):
    """``jets(kind, variant)``: the run directory of the tiny jet, each run once."""
    out, made = tmp_path_factory.mktemp("jets"), {}

    def jet(kind: str, variant: str = "deck"):
        if (kind, variant) not in made:
            with pytest.MonkeyPatch.context() as mp:
                for name, value in VARIANTS[variant].items():
                    mp.setattr(decks, name, value)
                made[kind, variant] = run.run(_tiny(kind), out=out / f"{kind}-{variant}",
                                              analyze=False)
        return made[kind, variant]

    return jet


@pytest.fixture(scope="module", params=["slip", "stick"])
def with_and_without(request, jets):
    return jets(request.param), jets(request.param, "computed")


def _frame_pairs(a_dir, b_dir):
    """The two runs' frames, step by step (the same steps and grains in both)."""
    frames = list_dumps(a_dir / "dumps")
    assert len(frames) >= 3
    assert [s for s, _ in frames] == [s for s, _ in list_dumps(b_dir / "dumps")]
    for _, path in frames:
        a = read_frame(path, reader="numpy")
        b = read_frame(b_dir / "dumps" / path.name, reader="numpy")
        np.testing.assert_array_equal(a.ids, b.ids)
        yield a, b


def test_the_rigid_column_has_no_contacts_computed(with_and_without):
    # grains above the rigid line at a dump were above it at their chunk's start: every
    # pair among them was left out, so their contact stress is exactly zero; with the
    # pairs computed, the jammed column's contacts (overlaps up to 1e-5 d) give some
    excluded, computed = with_and_without
    line = decks.lammps_variables(_tiny())["rigid_line"] + 1.5  # all neighbours rigid too
    _, path = list_dumps(excluded / "dumps")[-1]
    a = read_frame(path, reader="numpy")
    b = read_frame(computed / "dumps" / path.name, reader="numpy")
    high = a.pos[:, 1] > line
    assert np.count_nonzero(high) > 50
    assert not np.any(a.virial[high])
    assert np.count_nonzero(np.any(b.virial[high] != 0, axis=1)) > 10


def test_grains_move_the_same_with_and_without_the_contacts_left_out(with_and_without):
    excluded, computed = with_and_without
    flux_line = decks.lammps_variables(_tiny())["flux_line"]
    crossing = touching = 0
    for a, b in _frame_pairs(excluded, computed):
        # bit for bit: the pairs left out only ever pushed grains whose force is zeroed
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.vel, b.vel)
        # the target's force on each grain: computed for `near` only in one, for all in
        # the other; every grain touching it was in `near`
        np.testing.assert_array_equal(a.wall_force, b.wall_force)
        touching += int(np.count_nonzero(np.any(a.wall_force != 0, axis=1)))
        below = a.pos[:, 1] < flux_line
        # the contact stress of the free grains is the same too; the rigid column's differs
        # (its internal contacts are not computed), and no analysis uses it
        np.testing.assert_array_equal(a.virial[below], b.virial[below])
        crossing += int(np.count_nonzero(np.abs(a.pos[:, 1] - flux_line) < 2.0))
    assert crossing > 0  # grains were near the flux line, where the exclusion ends
    assert touching > 0  # and on the target (a few at a frame in this tiny jet; the
    # ledger's target force, a sum over every fifth step, is compared below)


def test_ledgers_agree(with_and_without):
    excluded, computed = with_and_without
    a = np.genfromtxt(excluded / "ledger.csv", delimiter=",", names=True)
    b = np.genfromtxt(computed / "ledger.csv", delimiter=",", names=True)
    for col in ("atoms", "mass", "mass_above", "in_target", "pair_overlap"):
        np.testing.assert_array_equal(a[col], b[col])
    # the target force is a sum over the same grains in the same order: equal bit for bit;
    # the feed's force sums the column's grains, whose internal pair forces (equal and
    # opposite, so they cancel in the sum) are missing from one: equal to round-off of the
    # column's largest contact force, 1e-9 of the target force here
    np.testing.assert_array_equal(a["target_force"], b["target_force"])
    assert np.count_nonzero(a["target_force"]) == len(a)  # the jet was on the target
    scale = np.abs(b["target_force"]).max()
    np.testing.assert_allclose(a["feed_force"], b["feed_force"], rtol=0, atol=1e-9 * scale)


def test_a_grain_faster_than_the_bound_stops_the_run(tmp_path, monkeypatch, lammps_available):
    # with no speed allowed, `near` is only the grains touching the target at a chunk's
    # start; the jet's next grains reach it from outside within the first chunks, and
    # the check must stop the run with a message saying so
    monkeypatch.setattr(derived, "SPEED_BOUND", 0.0)
    with pytest.raises(EngineError, match=r"came within reach of the target from farther "
                                          r"than 0\.6 d, faster than granjet\.config\.derived\."
                                          r"SPEED_BOUND = 0 U0"):
        run.run(_tiny(), out=tmp_path / "run", analyze=False)


def test_segments_of_a_chunk_are_one_continuous_run(jets):
    # the segments are a stick chunk's (pre no), several to a chunk
    segmented = _segmented(_tiny(), 2025)
    every = derived.stick_every(_tiny("stick"))
    assert segmented == f'run 2025 pre no post no every {every} "variable nothing equal 0"'
    assert 1 < every < derived.steps(_tiny())["log_every"]
    whole, cut = jets("slip"), jets("slip", "segmented")
    for a, b in _frame_pairs(whole, cut):
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.vel, b.vel)
        np.testing.assert_array_equal(a.virial, b.virial)
    la = np.genfromtxt(whole / "ledger.csv", delimiter=",", names=True)
    lb = np.genfromtxt(cut / "ledger.csv", delimiter=",", names=True)
    for col in ("atoms", "mass", "target_force", "feed_force"):
        np.testing.assert_array_equal(la[col], lb[col])
