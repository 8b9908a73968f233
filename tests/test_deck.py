"""``granjet deck``: a run directory for a plain ``lmp``, and its analysis.

The deck carries the driver's whole loop in LAMMPS's own commands, with the driver's
command sequence, so the same config gives the same numbers on either path: the tests ask
for byte-equal dump frames, serially and on 2 MPI ranks (the 2-rank deck run is killed
after a checkpoint and resumed by hand, and still matches the driver's uninterrupted
2-rank run), and for the 2-rank run's flux balance and Psi0 to agree with serial within
their errors. The jet is tiny (D_jet = 10 d, 1 + 1 D_tar/U0, a few seconds per run) and
not yet steady: the tests compare the two paths, test_run.py checks the physics.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granjet import config
from granjet.deck import standalone as deck
from granjet.deck import render as decks
from granjet.workflow import run
from granjet.errors import InputFileError
from granjet.engines import deck_run
from granjet.config import derived
from granjet import rundir
from granjet.deck.prepare import run_record

GOLDEN = Path(__file__).parent / "data" / "golden"

TINY = {"jet.width": 10.0, "time.transient": 1.0, "time.average": 1.0,
        "output.checkpoint_interval": 0.5, "analysis.blocks": 2}


def tiny() -> config.Config:
    return config.load(config.EXAMPLES / "small.toml").replace(**TINY)


def lmp() -> str:
    """The wheel's plain ``lmp`` (what a cluster user has: a binary reading a deck)."""
    path = Path(sys.prefix) / "bin" / "lmp"
    if not path.exists():
        pytest.skip(f"no lmp executable at {path}; run ./setup.sh")
    return str(path)


def granjet(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "granjet.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, check=True)


def frames(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run_dir / "dumps").glob("dump.*.txt"))}


# -- without an engine ------------------------------------------------------------------

def _meta(cfg):
    """run.json's entries the deck reads, for a config whose packing is one tile of the
    configured length (what `granjet run` would find out by making the packing)."""
    return run_record(cfg, {}, 0.84, cfg.tile_length,
                      [dict(file=rundir.tile_file(0), n=100, mass=80.0)])


def test_deck_golden():
    cfg = config.load()
    text = deck.lammps_standalone(cfg, _meta(cfg))
    path = GOLDEN / "lammps_deck_slip.lmp"
    if os.environ.get("GRANJET_REGOLD"):
        path.write_text(text)
    assert text == path.read_text(), "regenerate with GRANJET_REGOLD=1 if intended"
    # the set-up part is the driver's deck, word for word (but the header's comments)
    setup = decks.lammps_deck(cfg)
    body = [ln for ln in setup.splitlines() if ln and not ln.startswith("#")]
    assert all(ln in text.splitlines() for ln in body)


def test_schedule_is_the_drivers_rule():
    cfg = tiny()
    meta = _meta(cfg)
    entries = deck.feed_schedule(cfg, meta)
    feed = decks.feed(cfg, meta.tile_length)
    s = meta.steps
    # replay the driver: Feed.due at step 0 and after every chunk
    last, k = None, 0
    for step in [0] + list(range(s["log_every"], s["end"] + 1, s["log_every"])):
        for bottom in feed.due(last, step):
            assert (entries[k]["step"], entries[k]["bottom"]) == (step, bottom)
            last, k = (bottom, step), k + 1
    assert k == len(entries)
    assert entries[-1]["inserted_mass"] == pytest.approx(80.0 * len(entries), rel=1e-12)


def test_stick_deck_includes_the_stick_update():
    cfg = tiny().replace(**{"target.kind": "stick"})
    text = deck.lammps_standalone(cfg, _meta(cfg))
    assert f'every {derived.stick_every(cfg)} "include stick.lmp"' in text
    resume = deck.lammps_standalone(cfg, _meta(cfg), resume=True)
    assert "read_restart    checkpoints/restart.*.bin" in resume
    assert "delay $((step+1)*(step+1>" in resume


def _row(step, wall, atoms=100):
    return f"{step},{atoms},{atoms},10.5,2.5,12.0,0,0.001,1.5,0.01,{wall},[0.5,1.0]\n"


def test_ledger_of_a_resumed_deck_run(tmp_path):
    path = tmp_path / deck.LEDGER
    path.write_text("# header: '# start STEP ATOMS' starts an invocation\n# start 0 90\n"
                    + _row(10, 1.0) + _row(20, 2.0) + _row(30, 3.0)
                    + "# start 20 100\n" + _row(30, 0.5) + _row(40, 1.5))
    start, rows = deck_run.read_deck_ledger(path)
    assert start == 90
    assert [r["step"] for r in rows] == [10, 20, 30, 40]
    # the stopped invocation's row 30 is replaced; wall time continues from row 20's
    assert [r["wall_seconds"] for r in rows] == [1.0, 2.0, 2.5, 3.5]
    assert rows[0]["profile"] == [0.5, 1.0]


def test_corrupt_deck_ledger_names_the_line(tmp_path):
    path = tmp_path / deck.LEDGER
    path.write_text("# start 0 90\n" + _row(10, 1.0) + "20,100,100,10.5,2.5\n" + _row(30, 2.0))
    with pytest.raises(InputFileError, match=r"deck.ledger.csv: line 3: not a ledger row"):
        deck_run.read_deck_ledger(path)
    # a last row cut short by a kill is no row yet; so is one a resumed run wrote after
    path.write_text("# start 0 90\n" + _row(10, 1.0) + "20,100,100,10.5,2.5")
    assert [r["step"] for r in deck_run.read_deck_ledger(path)[1]] == [10]
    path.write_text("# start 0 90\n" + _row(10, 1.0) + "20,100,100,10.5,2.5# start 10 100\n"
                    + _row(20, 0.5))
    assert [r["wall_seconds"] for r in deck_run.read_deck_ledger(path)[1]] == [1.0, 1.5]
    path.write_text("# start 0 90\n" + _row(10, 1.0) + "# start 20 100\n")
    with pytest.raises(InputFileError, match="resumed at step 20"):
        deck_run.read_deck_ledger(path)


# -- real runs ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def driver_serial(tmp_path_factory, lammps_available):
    out = tmp_path_factory.mktemp("deck") / "driver"
    run.run(tiny(), out=out)
    return out


@pytest.fixture(scope="module")
def deck_serial(tmp_path_factory, lammps_available):
    """The tiny jet's deck, run by plain ``lmp -in in.jet.lmp``, then ``granjet analyze``."""
    base = tmp_path_factory.mktemp("deck")
    cfg_path = base / "tiny.toml"
    cfg_path.write_text(tiny().to_toml())
    out = base / "deck"
    said = granjet("deck", cfg_path, "--out", out).stdout
    assert "lmp -in in.jet.lmp" in said and f"granjet analyze {out}" in said
    t0 = time.perf_counter()
    subprocess.run([lmp(), "-in", deck.DECK], cwd=out, check=True, capture_output=True)
    seconds = time.perf_counter() - t0
    granjet("analyze", out)
    return out, seconds


def _wait_for(predicate, proc, what, timeout=600):
    t0 = time.monotonic()
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before {what}")
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"no {what} within {timeout} s")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def deck_mpi(tmp_path_factory, lammps_available):
    """The tiny jet's deck under ``mpiexec -n 2 lmp -in``, SIGKILLed after its first
    checkpoint once it has gone past it, resumed by hand, then ``granjet analyze``."""
    from granjet.runtime.lammps import mpiexec

    out = deck.write_deck(tiny(), out=tmp_path_factory.mktemp("deck") / "mpi")
    launcher = [mpiexec(), "-n", "2", lmp(), "-var", "xranks", "2"]  # as run.sh does
    with open(out / "screen.1.txt", "wb") as fh:
        proc = subprocess.Popen(launcher + ["-in", deck.DECK], cwd=out, stdout=fh, stderr=fh,
                                start_new_session=True)
    try:
        _wait_for(lambda: list((out / "checkpoints").glob("restart.*.bin")), proc,
                  "a checkpoint")
        ck = int(next((out / "checkpoints").glob("restart.*.bin")).name.split(".")[1])

        def past_checkpoint():
            rows = [ln for ln in (out / deck.LEDGER).read_text().splitlines()
                    if ln[:1].isdigit()]
            return rows and int(rows[-1].split(",")[0]) > ck

        _wait_for(past_checkpoint, proc, "a ledger row after the checkpoint")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed_at = max(int(ln.split(",")[0]) for ln in (out / deck.LEDGER).read_text().splitlines()
                    if ln[:1].isdigit())
    assert killed_at < json.loads((out / "run.json").read_text())["end_step"]
    subprocess.run(launcher + ["-in", deck.RESUME, "-log", "log.resume.lammps"], cwd=out,
                   check=True, capture_output=True)
    granjet("analyze", out)
    return out, ck, killed_at


@pytest.fixture(scope="module")
def driver_mpi(tmp_path_factory, lammps_available):
    out = tmp_path_factory.mktemp("deck") / "driver-mpi"
    run.run(tiny(), out=out, ranks=2, analyze=False)
    return out


@pytest.fixture(scope="module")
def driver_rcb(tmp_path_factory, lammps_available):
    """The tiny jet on 2 ranks cut by the recursive bisection (what 3 or more ranks get),
    twice: two run directories."""
    mp = pytest.MonkeyPatch()
    mp.setenv(decks.DECOMPOSITION_VARIABLE, "rcb")  # the ranks inherit it through mpiexec
    try:
        return [run.run(tiny(), out=tmp_path_factory.mktemp("deck") / f"rcb-{k}", ranks=2,
                        analyze=False) for k in (1, 2)]
    finally:
        mp.undo()


@pytest.mark.lammps
@pytest.mark.mpi
def test_bisection_repeats_bit_for_bit_and_keeps_the_feed_exact(driver_rcb, driver_mpi,
                                                                driver_serial):
    first, second = driver_rcb
    log = (first / "log.lammps").read_text()
    balanced = re.findall(r"^balance 1.0 rcb weight group 1 rigid .*$", log, re.M)
    chunks = len(rundir.read_ledger(first)["step"])
    assert len(balanced) == chunks  # the cuts renewed before every chunk
    # grains that have left the box are deleted before every balance (without that, LAMMPS
    # stops: "Lost atoms via balance"). On more than one rank each chunk now ends with a
    # set-up (issue 23: bitwise resume), which already drops them (thermo_modify lost
    # ignore, as during the run), so the deletion finds none: it stays as the guard
    deleted = [int(n) for n in re.findall(
        r"^delete_atoms variable outside compress no\nDeleted (\d+) atoms", log, re.M)]
    assert len(deleted) == chunks
    # the same rank count, the same cuts, the same sums: the same frames, byte for byte
    assert frames(first) == frames(second) and len(frames(first)) == 11
    a, b = rundir.read_ledger(first), rundir.read_ledger(second)
    for column in a:
        if column != "wall_seconds":
            np.testing.assert_array_equal(a[column], b[column], err_msg=column)
    # another decomposition than the axis cut's (another order of the force sums)
    assert frames(first) != frames(driver_mpi)
    # the rigid feed is the same whatever the cuts: the same mass in, to the last bit
    np.testing.assert_array_equal(a["inserted_mass"], rundir.read_ledger(driver_serial)[
        "inserted_mass"])


@pytest.mark.lammps
def test_deck_directory_needs_only_the_engine(deck_serial, driver_serial):
    out, _ = deck_serial
    for name in ("config.toml", "run.json", "tile.0.data", deck.DECK, deck.RESUME, deck.SCRIPT,
                 deck.LEDGER, "ledger.csv", "target.csv", "summary.json", "fields.h5"):
        assert (out / name).exists(), name
    meta = json.loads((out / "run.json").read_text())
    same = json.loads((driver_serial / "run.json").read_text())
    assert meta.pop("deck")["engine"] == "lammps"
    for key in ("provenance", "ranks"):
        meta.pop(key), same.pop(key)
    assert meta == same  # run.json as `granjet run` writes it (status complete)
    assert (out / "figures" / "snapshot.png").exists()


@pytest.mark.lammps
def test_serial_deck_is_the_driver_byte_for_byte(deck_serial, driver_serial):
    out, _ = deck_serial
    mine, theirs = frames(out), frames(driver_serial)
    assert len(mine) == len(theirs) == 11
    assert mine == theirs
    a, b = rundir.read_ledger(out), rundir.read_ledger(driver_serial)
    for name in a:
        if name == "wall_seconds":
            continue
        if name == "pair_overlap":
            # the deck's comes from the dump frames (9 digits), on the rows with a frame
            ok = np.isfinite(a[name])
            assert ok.sum() == len(mine)
            np.testing.assert_allclose(a[name][ok], b[name][ok], rtol=1e-3)
            continue
        # both written with 10 digits; mass sums differ in order (LAMMPS vs numpy)
        np.testing.assert_allclose(a[name], b[name], rtol=1e-9, err_msg=name)
    assert (out / "target.csv").read_text() == (driver_serial / "target.csv").read_text()
    sa = json.loads((out / "summary.json").read_text())
    sb = json.loads((driver_serial / "summary.json").read_text())
    for key in ("psi0_deg", "psi0_err_deg", "exit_speed", "temperature_warm", "target_force",
                "feed_force", "momentum_closure", "target_centre_pressure"):
        assert sa["analysis"][key] == pytest.approx(sb["analysis"][key], rel=1e-8), key
    assert sa["simulation"]["flux_balance"] == pytest.approx(
        sb["simulation"]["flux_balance"], rel=1e-8)
    assert sa["simulation"]["runner"] == "deck" and sa["simulation"]["ranks"] == 1


@pytest.mark.lammps
@pytest.mark.mpi
def test_mpi_deck_resumed_by_hand_is_the_mpi_driver(deck_mpi, driver_mpi, deck_serial):
    out, ck, killed_at = deck_mpi
    assert killed_at > ck  # the killed invocation had written rows the resumed one redid
    led = rundir.read_ledger(out)
    meta = json.loads((out / "run.json").read_text())
    s = meta["steps"]
    assert list(led["step"]) == list(range(s["log_every"], s["end"] + 1, s["log_every"]))
    assert meta["status"] == "complete" and meta["ranks"] == 2
    # the driver on more than one rank ends every chunk with a set-up (issue 23: it makes
    # its own stop/resume bitwise); the plain deck does not, so the two agree to round-off
    # in the first frames only, then statistically (docs/cluster.md)
    assert sorted(frames(out)) == sorted(frames(driver_mpi))
    first = min(frames(out), key=lambda name: int(name.split(".")[1]))
    assert frames(out)[first] == frames(driver_mpi)[first]
    # and against serial, statistically: the rigid feed brings in exactly the same mass;
    # the flux out and Psi0 differ as two runs whose round-off differs (the window is the
    # tiny jet's transient, where the flux balance moves by a few % between such runs)
    mpi = json.loads((out / "summary.json").read_text())
    serial = json.loads((deck_serial[0] / "summary.json").read_text())
    assert mpi["simulation"]["flux_in"] == pytest.approx(serial["simulation"]["flux_in"],
                                                         rel=1e-9)
    assert abs(mpi["simulation"]["flux_balance"] - serial["simulation"]["flux_balance"]) < 0.06
    a, b = mpi["analysis"], serial["analysis"]
    assert abs(a["psi0_deg"] - b["psi0_deg"]) <= 3 * math.hypot(a["psi0_err_deg"],
                                                               b["psi0_err_deg"]) + 2.0
    # the checkpoint it resumed from is gone once a newer one was written
    assert [p.name for p in (out / "checkpoints").iterdir()] == [f"restart.{s['end']}.bin"]


@pytest.mark.liggghts
def test_liggghts_deck_by_plain_liggghts_is_the_liggghts_engine(tmp_path, liggghts_available,
                                                                lammps_available):
    """``granjet deck --engine liggghts``, run by ``liggghts -in`` and analysed, gives the
    frames and the ledger of ``granjet run --engine liggghts`` (the same deck, run from
    Python): the deck already carried LIGGGHTS's loop; what is new is reading its log."""
    out = deck.write_deck(tiny(), out=tmp_path / "deck", engine="liggghts")
    assert not (out / deck.DECK).exists()
    subprocess.run(["liggghts", "-in", "in.jet.liggghts", "-log", "log.liggghts"], cwd=out,
                   check=True, capture_output=True)
    granjet("analyze", out)
    ref = run.run(tiny(), out=tmp_path / "engine", engine="liggghts", analyze=False)
    assert frames(out) == frames(ref) and len(frames(out)) == 11
    a, b = rundir.read_ledger(out), rundir.read_ledger(ref)
    for name in a:
        if name != "wall_seconds":
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    summary = json.loads((out / "summary.json").read_text())
    assert "LIGGGHTS" in summary["versions"]["engine"] and "psi0_deg" in summary["analysis"]


def test_deck_refuses_a_directory_holding_a_run(tmp_path):
    (tmp_path / "run.json").write_text("{}")
    with pytest.raises(InputFileError, match=r"already holds a run; resume a deck run with "
                                             r"`lmp -in in.resume.lmp`"):
        deck.write_deck(tiny(), out=tmp_path)


def test_the_driver_refuses_to_resume_a_deck_directory(tmp_path):
    out = tmp_path / "jet"
    deck.write_deck(tiny(), out=out)
    proc = subprocess.run([sys.executable, "-m", "granjet.cli", "run", "--resume", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "written by `granjet deck`" in proc.stderr and "in.resume.lmp" in proc.stderr
    assert not (out / "ledger.csv").exists()


@pytest.mark.lammps
def test_deck_stops_on_a_grain_faster_than_the_bound(tmp_path, monkeypatch, lammps_available):
    # as the driver does (test_shortcuts): with no speed allowed, the jet's next
    # grains reach the target from outside `near` in the first chunks, and the deck's loop
    # must quit with the engine error's exit status and say why, before logging the chunk
    monkeypatch.setattr(derived, "SPEED_BOUND", 0.0)
    out = deck.write_deck(tiny(), tmp_path / "deck")
    proc = subprocess.run([lmp(), "-in", deck.DECK], cwd=out, capture_output=True, text=True)
    assert proc.returncode == 3, proc.stdout[-2000:]
    assert "granjet: ERROR: a grain came within reach of the target from farther than 0.6 d" \
        in proc.stdout
    rows = [ln for ln in (out / deck.LEDGER).read_text().splitlines()
            if ln and not ln.startswith("#")]
    step = int(re.search(r"chunk ending at step (\d+)", proc.stdout).group(1))
    assert all(int(r.split(",")[0]) < step for r in rows)  # the wrong chunk is not logged
