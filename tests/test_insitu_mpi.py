"""In-situ coarse-graining on 2 MPI ranks: the sums every rank bins of its own grains,
added on rank 0, are the sums the post-hoc analysis takes from the same run's dumps
(the fields' sums, the fields, the sheets' flux, Psi0 and the exit speed), through a
SIGTERM inside the averaging window and a resume.

One run: ``granjet run --np 2`` of a jet tinier than test_insitu's (D_jet = 8 d, 0.4 +
0.4 D_tar/U0, 5 frames; a softer, coarser contact, max_overlap 0.02 and 10 steps per
collision, 11x fewer steps than the default contact's: 2176; the box's sides and bottom
0.75 D_jet from the target, so that the sheets cross the control box's sides, 7-11
grains per sheet and frame, so early), stopped by SIGTERM past its first checkpoint
inside the window and resumed. Its dumps are written by the same ranks at the same
steps as its in-situ frames, so a frame summed twice or lost at the stop, a rank's sums
missing from the reduction or from the checkpointed sums, a grain counted on two ranks
(a ghost) or a contact's stress counted twice across the ranks' boundary would each
show as a difference from the dumps' analysis. That the resumed run is the uninterrupted
run bit for bit is test_launcher's (its dumps) and the `long` test below's (the sums, of
an uninterrupted run without dumps).

Time: 59 s (the stopped and resumed run 47 s of it) on this machine with both cores
held by two long jobs (2026-12-18): 2 ranks there run about 90 steps/s, 65x slower than
one rank of the same jet (0.27 s of LAMMPS loop on 1 rank, 17 s on 2: each rank waits
for the other's messages on shared cores); the `long` test adds a 2-rank run, 28 s.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from granjet import config
from granjet.config import derived
from granjet.fields import insitu
from granjet.workflow import run
from test_insitu import SMALL, assert_same_sums, check_fields, check_fluxes, check_sums
from test_launcher import HUNG

pytestmark = [pytest.mark.lammps, pytest.mark.mpi]

TINY = {"jet.width": 8.0, "jet.tile_length": 10.0, "time.transient": 0.4,
        "time.average": 0.4, "output.checkpoint_interval": 0.2,
        "grains.max_overlap": 0.02, "grains.steps_per_collision": 10.0,
        "domain.side": 0.75, "domain.below": 0.75,
        "output.fields": "both", "run.ranks": 2}
FRAMES = 5


@pytest.fixture(scope="module")
def tiny_toml(tmp_path_factory):
    path = tmp_path_factory.mktemp("insitu-mpi") / "tiny.toml"
    path.write_text(config.load(SMALL).replace(**TINY).to_toml())
    return path


@pytest.fixture(scope="module")
def stopped(tiny_toml, tmp_path_factory, lammps_available):
    """The tiny jet, ``granjet run --np 2``, stopped by SIGTERM (a scheduler's time
    limit) once it has checkpointed frames of the window, then resumed to its end:
    (run directory, its in-situ sums as stopped, the first invocation's output)."""
    base = tmp_path_factory.mktemp("insitu-mpi")
    out, log = base / "np2", base / "first.log"
    first = derived.steps(config.load(tiny_toml))["avg_start"]  # the window's first frame

    def in_window():  # a checkpoint's sums that hold frames of the window
        return [p for p in (out / "checkpoints").glob("insitu.*.h5")
                if int(p.name.split(".")[1]) >= first]

    with open(log, "w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "granjet.cli", "run", str(tiny_toml),
                                 "--np", "2", "--out", str(out), "--no-analyze"],
                                stdout=fh, stderr=fh)
    try:
        t0 = time.monotonic()
        while not (out / "checkpoints").is_dir() or not in_window():
            assert proc.poll() is None, \
                f"ended before a checkpoint in the window: {log.read_text()}"
            assert time.monotonic() - t0 < HUNG, "no checkpoint: hung?"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)  # granjet passes it to mpiexec, it to the ranks
        assert proc.wait(timeout=HUNG) == 128 + signal.SIGTERM, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
    partial = insitu.InSituSums.load(out / "insitu.h5")
    run.run(resume=out, analyze=False)
    return out, partial, log.read_text()


def test_stop_inside_the_window_checkpoints_the_frames_so_far(stopped):
    out, partial, first = stopped
    assert first.count("stopped by SIGTERM") == 1 and "Traceback" not in first, first
    done = insitu.InSituSums.load(out / "insitu.h5")
    assert 0 < partial.n_frames < done.n_frames == FRAMES  # stopped inside the window
    assert done.steps[:partial.n_frames] == partial.steps
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "complete" and meta["ranks"] == 2
    # only the last checkpoint's sums remain
    assert sorted(p.name for p in (out / "checkpoints").glob("insitu.*.h5")) == \
        [f"insitu.{done.step}.h5"]
    print(f"stopped at step {partial.step} with {partial.n_frames} of {FRAMES} frames")


def test_insitu_sums_on_two_ranks_equal_the_posthoc_sums(stopped):
    check_sums(stopped[0], frames=FRAMES)


def test_insitu_fields_on_two_ranks_equal_the_posthoc_fields(stopped):
    check_fields(stopped[0], min_valid=30)


def test_insitu_flux_psi0_on_two_ranks_equal_the_posthoc_ones(stopped):
    check_fluxes(stopped[0], frames=FRAMES)


@pytest.mark.long
def test_stopped_two_rank_run_has_the_uninterrupted_insitu_only_sums(tiny_toml, stopped,
                                                                   tmp_path):
    """The stopped and resumed run's sums are those of the same jet run on 2 ranks
    without a stop and without dumps (output.fields = "insitu"), bit for bit: a 2-rank
    resume replays the same steps bitwise (test_launcher: its dumps are byte-equal), a
    dump changes nothing simulated, each rank sums its own grains in id order, and the
    reduction adds the same two partial sums; an undumped run's stresses are computed at
    the frame steps (the deck's fix insitu), on every rank. Measured 2026-12-18: equal."""
    cfg = config.load(tiny_toml).replace(**{"output.fields": "insitu"})
    plain = run.run(cfg, out=tmp_path / "np2", analyze=False)
    assert not (plain / "dumps").exists()
    ref = insitu.InSituSums.load(plain / "insitu.h5")
    ours = insitu.InSituSums.load(stopped[0] / "insitu.h5")
    assert_same_sums(ours, ref)
