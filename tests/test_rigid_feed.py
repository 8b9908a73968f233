"""The rigid feed's contacts are left out of the force computation without changing the flow.

Above the flux line the jet is held rigid (its forces zeroed), so the forces between two
of its grains are never used; the deck leaves those pairs out of the neighbour lists
(``neigh_modify exclude group rigid rigid``, the group renewed before every chunk, see
``granjet.decks.rigid_line``; the group's torques are zeroed too, so it does not turn).
The same tiny jet is run with and without the exclusion (``neigh_modify exclude none``
added to ``decks.RENEW_RIGID``); every grain's position and velocity in every dump frame
must be the same, bit for bit, and so must the ledger's forces up to the order of the
feed's sums.
"""

from __future__ import annotations

import numpy as np
import pytest

from granjet import config, decks, run
from granjet.dumps import list_dumps, read_frame

pytestmark = [pytest.mark.lammps]


def _tiny() -> config.Config:
    # the small jet, short: the column reaches the target (gap 1 d) at once, so the run has
    # impacts, a rigid column and grains crossing the flux line in every chunk
    return config.load(config.EXAMPLES / "small.toml").replace(**{
        "time.transient": 0.6, "time.average": 0.4, "output.dump_interval": 0.1,
        "output.checkpoint_interval": 1.0, "analysis.blocks": 2})


@pytest.fixture(scope="module")
def with_and_without(tmp_path_factory, lammps_available):
    out = tmp_path_factory.mktemp("rigid")
    excluded = run.run(_tiny(), out=out / "excluded", analyze=False)
    mp = pytest.MonkeyPatch()
    mp.setattr(decks, "RENEW_RIGID", decks.RENEW_RIGID + ("neigh_modify exclude none",))
    try:
        computed = run.run(_tiny(), out=out / "computed", analyze=False)
    finally:
        mp.undo()
    return excluded, computed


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


def test_grains_move_the_same_with_and_without_the_rigid_pairs(with_and_without):
    excluded, computed = with_and_without
    frames = list_dumps(excluded / "dumps")
    assert len(frames) >= 3 and [s for s, _ in frames] == [s for s, _ in
                                                           list_dumps(computed / "dumps")]
    flux_line = decks.lammps_variables(_tiny())["flux_line"]
    crossing = 0
    for _, path in frames:
        a = read_frame(path, reader="numpy")
        b = read_frame(computed / "dumps" / path.name, reader="numpy")
        np.testing.assert_array_equal(a.ids, b.ids)
        # bit for bit: the pairs left out only ever pushed grains whose force is zeroed
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.vel, b.vel)
        below = a.pos[:, 1] < flux_line
        # the contact stress of the free grains is the same too; the rigid column's differs
        # (its internal contacts are not computed), and no analysis uses it
        np.testing.assert_array_equal(a.virial[below], b.virial[below])
        crossing += int(np.count_nonzero(np.abs(a.pos[:, 1] - flux_line) < 2.0))
    assert crossing > 0  # grains were near the flux line, where the exclusion ends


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
    scale = np.abs(b["target_force"]).max()
    np.testing.assert_allclose(a["feed_force"], b["feed_force"], rtol=0, atol=1e-9 * scale)
