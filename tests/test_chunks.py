"""A chunk run in segments, as a stick target's is, is one continuous integration.

A stick target's update runs between segments of a few steps (``run N pre no post no
every M "include stick.lmp"``, ``decks.chunk_command``). With ``pre no`` LAMMPS sets up
only the chunk's first segment; with ``pre yes`` it would set up every segment again
(forces computed afresh from the full-step velocities, every few steps), which is slower
and not the plain velocity-Verlet run. Here the tiny slip jet is run as granjet runs it,
and again with every chunk cut into segments of the stick update's length with a command
that changes nothing between them: every dump frame and the ledger must be the same, bit
for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from granjet import config, decks, run
from granjet.dumps import list_dumps, read_frame

pytestmark = [pytest.mark.lammps]


def _tiny() -> config.Config:
    return config.load(config.EXAMPLES / "small.toml").replace(**{
        "time.transient": 0.6, "time.average": 0.4, "output.dump_interval": 0.1,
        "output.checkpoint_interval": 1.0, "analysis.blocks": 2})


def test_segments_of_a_chunk_are_one_continuous_run(tmp_path, monkeypatch, lammps_available):
    cfg = _tiny()
    whole = run.run(cfg, out=tmp_path / "whole", analyze=False)
    every = decks.stick_every(cfg.replace(**{"target.kind": "stick"}))
    segmented = decks.chunk_command(cfg.replace(**{"target.kind": "stick"}), 100).replace(
        "run 100 ", "run {n} ").replace('"include stick.lmp"', '"variable nothing equal 0"')
    assert segmented.startswith("run {n} pre no post no every ")  # what a stick chunk is
    monkeypatch.setattr(decks, "chunk_command", lambda c, n: segmented.format(n=n))
    cut = run.run(cfg, out=tmp_path / "cut", analyze=False)
    frames = list_dumps(whole / "dumps")
    assert len(frames) >= 3 and every > 1
    for _, path in frames:
        a = read_frame(path, reader="numpy")
        b = read_frame(cut / "dumps" / path.name, reader="numpy")
        np.testing.assert_array_equal(a.ids, b.ids)
        np.testing.assert_array_equal(a.pos, b.pos)
        np.testing.assert_array_equal(a.vel, b.vel)
        np.testing.assert_array_equal(a.virial, b.virial)
    la = np.genfromtxt(whole / "ledger.csv", delimiter=",", names=True)
    lb = np.genfromtxt(cut / "ledger.csv", delimiter=",", names=True)
    for col in ("atoms", "mass", "target_force", "feed_force"):
        np.testing.assert_array_equal(la[col], lb[col])
