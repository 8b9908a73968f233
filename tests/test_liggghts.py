"""LIGGGHTS as the second engine: rendered decks (golden files), the contact-law match,
and a real small run checked through physical invariants.

Tests that run the binary carry ``@pytest.mark.liggghts`` and the ``liggghts_bin``
fixture, which skips with the reason when /usr/bin/liggghts is missing (CI installs it,
so nothing is skipped there). Refresh the golden files with
``GRANJET_REGOLD=1 .venv/bin/pytest tests/test_liggghts.py``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from granjet import config as config_mod
from granjet.engines import liggghts as lg
from granjet.errors import EngineError
from granjet.config.contact import contact
from granjet.config import derived
from granjet import rundir
from granjet.deck.prepare import run_record
from conftest import agree

GOLDEN = Path(__file__).parent / "data" / "golden"

#: a fixed config for the golden decks (the small example, spelled out so that edits to
#: inputs/examples do not move the golden files)
SMALL = dict(seed=7, jet=dict(width=12.0), time=dict(transient=6.0, average=3.0),
             output=dict(dump_interval=0.1))


def small_config(**changes) -> config_mod.Config:
    cfg = config_mod.from_dict(json.loads(json.dumps(SMALL)))
    return cfg.replace(**changes) if changes else cfg


def fake_meta(cfg: config_mod.Config, tile_mass: float = 118.08, pieces: int = 3):
    """The run record prepare would write, for pieces of the configured length, without
    making a packing."""
    tiles = [dict(file=rundir.tile_file(k), n=150, mass=tile_mass) for k in range(pieces)]
    return run_record(cfg, {}, 0.84, pieces * cfg.tile_length, tiles)


def check_golden(name: str, text: str) -> None:
    """Compare with tests/data/golden/<name> (granjet's version string masked)."""
    from granjet import __version__

    text = text.replace(f"granjet {__version__}", "granjet <version>")
    path = GOLDEN / name
    if os.environ.get("GRANJET_REGOLD"):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    assert path.exists(), f"golden file {path} missing; run with GRANJET_REGOLD=1"
    assert text == path.read_text(), \
        f"rendered text differs from {path}; if intended, refresh with GRANJET_REGOLD=1"


@pytest.fixture(scope="session")
def liggghts_bin():
    path = shutil.which("liggghts") or ("/usr/bin/liggghts" if os.path.exists("/usr/bin/liggghts")
                                        else None)
    if path is None:
        pytest.skip("LIGGGHTS binary missing (/usr/bin/liggghts): apt-get install -y liggghts")
    return path


# -- rendering (no binary needed) ---------------------------------------------------------

def test_golden_slip_deck():
    cfg = small_config()
    check_golden("liggghts_small_slip.liggghts", lg.liggghts_deck(cfg, fake_meta(cfg)))


def test_golden_stick_deck():
    cfg = small_config(**{"target.kind": "stick"})
    check_golden("liggghts_small_stick.liggghts", lg.liggghts_deck(cfg, fake_meta(cfg)))
    check_golden("liggghts_stick_include.liggghts", lg.liggghts_stick())


def test_golden_plate():
    check_golden("liggghts_plate.stl", lg.plate_stl(6.0, 4.0))


def test_resume_deck_reads_the_restart_and_skips_the_past():
    cfg = small_config()
    meta = fake_meta(cfg)
    start = lg.schedule(cfg, meta).checkpoints[0]
    deck = lg.liggghts_deck(cfg, meta, start=start, restart="checkpoints/restart.1.bin")
    assert "read_restart    checkpoints/restart.1.bin" in deck
    assert "create_box" not in deck
    feeds = next(ln for ln in deck.splitlines() if ln.startswith("variable        feedstep"))
    assert all(int(v) > start for v in feeds.split()[3:])


def test_contact_matches_lammps_at_the_reference_mass():
    cfg = small_config()
    c, lc = contact(cfg), lg.liggghts_contact(cfg)
    ln_e = math.log(c.restitution)
    for gamman, m_eff in ((lc.gamman_pair, 0.5 * lc.mass_mean), (lc.gamman_wall, lc.mass_mean)):
        # LAMMPS coeff_restitution damping: 2 beta sqrt(m_eff kn)
        lammps = -2.0 * ln_e * math.sqrt(m_eff * c.kn) / math.sqrt(math.pi**2 + ln_e**2)
        assert m_eff * gamman == pytest.approx(lammps, rel=1e-12)
    assert lc.gammat_pair == pytest.approx(c.xgammat * lc.gamman_pair)
    lo, hi = lg.restitution_spread(cfg)["pair"]
    # polydispersity 0.2: pair masses differ by 2.25x, so e spreads by a few percent
    assert lo < c.restitution < hi and hi - lo < 0.06


def test_schedule_feeds_a_steady_jet():
    cfg = small_config()
    meta = fake_meta(cfg)
    sched = lg.schedule(cfg, meta)
    s = meta.steps
    total = sum(len(b) for b in sched.feeds.values()) * cfg.tile_length
    # the column fed must cover the initial column plus U0 * run time, to within a tile
    column = derived.box(cfg)[3] - cfg.domain.gap
    assert total == pytest.approx(column + s["end"] * meta.dt, abs=2 * cfg.tile_length)
    assert sched.checkpoints[-1] == s["end"]
    assert all(st % s["log_every"] == 0 for st in sched.feeds)
    # the pieces of the periodic packing are fed in turn, 0, 1, 2, 0, ...
    order = [k for st in sorted(sched.feeds) for _, k in sched.feeds[st]]
    assert order == [i % len(meta.tiles) for i in range(len(order))]


def test_fix_dump_header(tmp_path):
    raw = ("ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS ff ff pp\n-21 21\n"
           "-15 44\n-10 10\nITEM: ATOMS " + " ".join(lg._RAW_COLUMNS) + " \n"
           "1 1 0.5 0.785398 1 2 0 -1 0 -0.5 -0.25 0.1 \n")
    path = tmp_path / "dump.10.txt"
    path.write_text(raw)
    assert lg.fix_dump_header(path)
    text = path.read_text()
    assert "ITEM: ATOMS id type radius mass x y vx vy omegaz sxx syy sxy\n" in text
    assert " \n" not in text and "-2.1000000000000000e+01 2.1000000000000000e+01\n" in text
    assert not lg.fix_dump_header(path)  # idempotent


def test_last_error_picks_liggghts_message():
    out = "Setting up run\nERROR: first (a.cpp:1)\nstuff\nERROR: Illegal fix (b.cpp:2)\n"
    assert lg.last_error(out) == "ERROR: Illegal fix (b.cpp:2)"
    assert lg.last_error("all fine\n") is None


# -- the binary ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_run(tmp_path_factory, liggghts_bin):
    """A real small jet (D_jet = 12 d, 6 + 3 D_tar/U0): about 40 s of LIGGGHTS."""
    from granjet.deck.prepare import prepare

    run_dir = tmp_path_factory.mktemp("lg") / "small"
    prepare(small_config(**{"run.engine": "liggghts"}), run_dir)
    lg.run_liggghts(run_dir, progress=False)
    return run_dir


@pytest.mark.liggghts
def test_small_run_ledger_and_flux(small_run):
    from granjet.rundir import read_ledger
    from granjet.rundir.summary import simulation_summary

    led = read_ledger(small_run)
    meta = json.loads((small_run / "run.json").read_text())
    assert led["step"][-1] == meta["end_step"]
    # no grain ever gets inside the target (the mesh holds them off)
    assert led["in_target"].max() == 0
    # overlaps stay within the rigidity bound (max_overlap = 0.005 d; the head-on bound
    # is for the heaviest grain at U0, so the wall overlap must stay below it)
    window = led["step"] >= meta["avg_start_step"]
    assert led["wall_overlap"][window].max() < 0.005
    # the start-up impact of the jammed column goes ~20 % beyond (seen 6.1e-3 d)
    assert led["wall_overlap"].max() < 1.5 * 0.005
    # pair overlaps: filled from the dump frames (in the window), NaN on other rows
    window = led["step"] >= meta["avg_start_step"]
    framed = window & (led["step"] % meta["dump_every"] == 0)
    assert framed.sum() == (meta["end_step"] - meta["avg_start_step"]) // meta["dump_every"] + 1
    assert np.all(np.isfinite(led["pair_overlap"][framed]))
    assert np.all(np.isnan(led["pair_overlap"][~framed]))
    assert led["pair_overlap"][framed].max() < 0.005
    summary = simulation_summary(small_run)
    # Steady state: mass out = mass in. Both are straight-line fits over a window of
    # 3 D_tar/U0 in which the outflow still fluctuates with the splash of discrete
    # grains (LAMMPS gives 1.006 on this jet); 5% covers it.
    assert summary["flux_balance"] == pytest.approx(1.0, abs=0.05)
    assert summary["flux_in"] == pytest.approx(1.0, abs=0.05)


@pytest.mark.liggghts
def test_small_run_dumps_and_physics(small_run):
    from granjet.fields.dumps import list_dumps, read_frame

    meta = json.loads((small_run / "run.json").read_text())
    frames = list_dumps(small_run / "dumps")
    s = meta["steps"]
    assert [st for st, _ in frames] == list(range(s["avg_start"], s["end"] + 1, s["dump_every"]))
    half = 0.5 * meta["target_width"]
    sideways, trace = 0, 0.0
    for _step, path in frames[::5]:
        fr = read_frame(path, dt=meta["dt"])  # MDAnalysis's DumpReader
        alt = read_frame(path, dt=meta["dt"], reader="numpy")
        np.testing.assert_allclose(fr.pos, alt.pos, rtol=0, atol=1e-6)
        np.testing.assert_allclose(fr.mass, np.pi * fr.radius**2, rtol=1e-6)  # areal density 1
        x, y = fr.pos.T
        # no grain centre inside the target block
        assert not np.any((np.abs(x) < half) & (y < 0) & (y > -meta["target_thickness"]))
        # grains leave sideways: beyond the target edge they move outwards
        out = np.abs(x) > half + 2.0
        sideways += out.sum()
        assert np.mean(np.sign(x[out]) * fr.vel[out, 0] > 0) > 0.9
        # the feed above the flux line moves rigidly at -U0
        feed = y > meta["flux_line"] + 1.0
        np.testing.assert_allclose(fr.vel[feed, 1], -1.0, atol=1e-9)
        # contact stresses near the stagnation point: compressive (trace < 0) on average;
        # contacts are short collisions, so a single frame may hold none there
        stag = (np.abs(x) < half / 2) & (y > 0) & (y < 3)
        trace += fr.virial[stag, :2].sum()
    assert sideways > 100
    assert trace < 0


@pytest.mark.liggghts
def test_engine_error_carries_liggghts_message(tmp_path, liggghts_bin, monkeypatch):
    from granjet.deck.prepare import prepare

    run_dir = tmp_path / "broken"
    prepare(small_config(**{"run.engine": "liggghts"}), run_dir)
    original = lg.write_inputs

    def broken(*args, **kwargs):
        deck = original(*args, **kwargs)
        deck.write_text(deck.read_text().replace(
            "pair_style      gran model hooke/stiffness", "pair_style      gran model hookey"))
        return deck

    monkeypatch.setattr(lg.runner, "write_inputs", broken)  # the name the runner calls
    with pytest.raises(EngineError) as info:
        lg.run_liggghts(run_dir, progress=False)
    err = info.value
    assert err.engine_message.startswith("ERROR")
    assert "hookey" in err.engine_message or "model" in err.engine_message.lower()
    assert err.returncode not in (0, None)
    assert err.run_dir == str(run_dir.resolve())
    assert "liggghts" in err.command


def test_mpi_is_refused_with_the_reason(tmp_path):
    from granjet.errors import GranjetError

    run_dir = tmp_path / "r"
    run_dir.mkdir()
    cfg = small_config(**{"run.engine": "liggghts"})
    (run_dir / "config.toml").write_text(cfg.to_toml())
    (run_dir / "run.json").write_text(json.dumps(fake_meta(cfg).to_dict()))
    with pytest.raises(GranjetError, match="FixContactHistoryMesh"):
        lg.run_liggghts(run_dir, ranks=2, progress=False)


@pytest.mark.liggghts
def test_resume_after_a_kill_is_exact(small_run, tmp_path, monkeypatch):
    """Kill LIGGGHTS a chunk after its last checkpoint in the averaging window, resume:
    the ledger equals the uninterrupted run's (the restart carries positions, velocities
    and contact history), and so does every dump frame, byte for byte, the one at the
    checkpoint's step too: LIGGGHTS writes that frame again at the resumed run's set-up,
    after the step's feed (it had 135015 bytes where the original has 120184), and the
    runner puts the original back (LiggghtsRun._keep_frame)."""
    check_kill_and_resume(small_run, small_config(), tmp_path, monkeypatch)


def check_kill_and_resume(reference: Path, cfg, tmp_path, monkeypatch) -> None:
    """Rerun the LIGGGHTS run directory ``reference`` (of ``cfg``) from its inputs, kill it
    a chunk after its last checkpoint in the averaging window, resume it, and check that
    its ledger and every dump frame equal the uninterrupted run's."""
    import signal

    from granjet.rundir import read_ledger

    run_dir = tmp_path / "res"
    shutil.copytree(reference, run_dir, ignore=shutil.ignore_patterns(
        "dumps", "checkpoints", "ledger.csv", "*.liggghts", "log.liggghts", "liggghts.out"))
    meta = rundir.read_run(run_dir)
    sched = lg.schedule(cfg, meta)
    steps = meta.steps
    at_frames = [c for c in sched.checkpoints if steps["avg_start"] <= c < steps["end"]
                 and c % steps["dump_every"] == 0]
    assert at_frames, sched.checkpoints  # the case this test is about
    kill_after = at_frames[-1] + sched.log_every
    original = lg._read_lines

    def killer(master, proc, on_line, out):
        def wrapped(line):
            on_line(line)
            if line.startswith("GRANJET ledger") and int(line.split()[2]) >= kill_after:
                os.killpg(proc.pid, signal.SIGKILL)
        original(master, proc, wrapped, out)

    monkeypatch.setattr(lg.runner, "_read_lines", killer)
    with pytest.raises(EngineError):
        lg.run_liggghts(run_dir, progress=False)
    monkeypatch.setattr(lg.runner, "_read_lines", original)
    state = json.loads((run_dir / "checkpoints" / "state.json").read_text())
    assert state["step"] == at_frames[-1]
    lg.run_liggghts(run_dir, resume=True, progress=False)
    assert not list((run_dir / "checkpoints").glob("frame.*"))
    ref, led = read_ledger(reference), read_ledger(run_dir)
    np.testing.assert_array_equal(led["step"], ref["step"])
    for key in ("atoms", "mass", "mass_above", "inserted_mass", "in_target"):
        np.testing.assert_array_equal(led[key], ref[key], err_msg=key)
    names = sorted(p.name for p in (run_dir / "dumps").iterdir())
    assert names == sorted(p.name for p in (reference / "dumps").iterdir())
    assert [n for n in names if (run_dir / "dumps" / n).read_bytes()
            != (reference / "dumps" / n).read_bytes()] == []


# -- the round jet (jet.geometry = "axisymmetric") ----------------------------------------

def round_config(**changes) -> config_mod.Config:
    """small3d (inputs/examples/small3d.toml) with text dumps, the only kind LIGGGHTS writes."""
    cfg = config_mod.load("small3d").replace(**{"output.dump_format": "text"})
    return cfg.replace(**changes) if changes else cfg


def _stl_triangles(text: str) -> np.ndarray:
    v = [[float(x) for x in ln.split()[1:]] for ln in text.splitlines()
         if ln.strip().startswith("vertex")]
    return np.array(v).reshape(-1, 3, 3)


def test_disk_mesh_is_the_closed_disk_target():
    radius, thick = 3.0, 3.0
    tri = _stl_triangles(lg.disk_stl(radius, thick))
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(normal, axis=1)
    centre = tri.mean(axis=1)
    top, bottom = np.abs(centre[:, 1]) < 1e-9, np.abs(centre[:, 1] + thick) < 1e-9
    side = ~top & ~bottom
    n = lg.DISK_SEGMENTS
    polygon = 0.5 * n * radius**2 * math.sin(2 * math.pi / n)
    # each face tiles the polygon exactly (no gap, no overlap: the areas add up to round-off)
    assert area[top].sum() == pytest.approx(polygon, rel=1e-9)
    assert area[bottom].sum() == pytest.approx(polygon, rel=1e-9)
    assert area[side].sum() == pytest.approx(n * 2 * radius * math.sin(math.pi / n) * thick,
                                             rel=1e-9)
    # the polygon is the disk to 0.07 % of its area (its vertices are on the circle)
    assert polygon == pytest.approx(math.pi * radius**2, rel=1e-3)
    # normals point out of the solid: +y on top, -y below, away from the axis on the side
    assert np.all(normal[top, 1] > 0) and np.all(normal[bottom, 1] < 0)
    assert np.all(np.einsum("ij,ij->i", normal[side][:, [0, 2]], centre[side][:, [0, 2]]) > 0)
    # every vertex is on or inside the cylinder; no sliver triangles on the faces
    r = np.hypot(tri[..., 0], tri[..., 2])
    assert r.max() == pytest.approx(radius, rel=1e-9)  # the file has 12 digits
    assert area[top].min() > 0.2 * area[top].mean()


def test_round_deck_is_three_dimensional_and_the_planar_deck_untouched():
    cfg = round_config(**{"run.engine": "liggghts"})
    meta = fake_meta(cfg, tile_mass=280.0)
    deck = lg.liggghts_deck(cfg, meta)
    assert "dimension       3" in deck and "boundary        f f f" in deck
    assert "enforce2d" not in deck and "disk.stl" in deck
    xlo, xhi, ylo, yhi = derived.box(cfg)
    # z spans x, as in the LAMMPS 3D deck
    assert f"region          box block {xlo} {xhi} {ylo} {yhi} {xlo} {xhi} units box" in deck
    assert "x y z vx vy vz radius add yes" in deck
    assert "c_sa[1] c_sa[2] c_sa[3] c_sa[4] c_sa[5] c_sa[6] f_force_target[1]" in deck
    assert "meshes tgt store_force yes" in deck
    assert "sqrt(x*x+z*z) < 3.0" in deck  # over the disk: within its radius of the axis
    # a stick disk: grains overlapping it (within its radius + theirs of the axis) stop,
    # and what holds them is taken off the disk's load
    stick = lg.liggghts_deck(cfg.replace(**{"target.kind": "stick"}), meta)
    assert "(sqrt(x*x+z*z) < 3.0 + c_rad) && (y - c_rad < 0.0)" in stick
    assert 'variable        ontarget equal "-f_tgt[2] - f_hold[2]"' in stick
    assert f'every {derived.stick_every(cfg)} "include stick.liggghts"' in stick
    # the planar deck of the same jet is the golden one (test_golden_slip_deck): the round
    # jet's template is a separate file
    assert "dimension       2" in lg.liggghts_deck(small_config(), fake_meta(small_config()))


def test_round_contact_matches_lammps_at_the_reference_mass_of_spheres():
    cfg = round_config()
    c, lc = contact(cfg), lg.liggghts_contact(cfg)
    # the mean sphere of diameters uniform in [0.8, 1.2]: pi/6 <d^3>, <d^3> = 1 + a^2
    d = np.linspace(0.8, 1.2, 200001)
    assert lc.mass_mean == pytest.approx(np.mean(math.pi / 6 * d**3), rel=1e-6)
    ln_e = math.log(c.restitution)
    for gamman, m_eff in ((lc.gamman_pair, 0.5 * lc.mass_mean), (lc.gamman_wall, lc.mass_mean)):
        lammps = -2.0 * ln_e * math.sqrt(m_eff * c.kn) / math.sqrt(math.pi**2 + ln_e**2)
        assert m_eff * gamman == pytest.approx(lammps, rel=1e-12)
    assert lc.kt == pytest.approx(2.0 / 7.0 * lc.kn)  # the spheres' law, as in LAMMPS
    lo, hi = lg.restitution_spread(cfg)["pair"]
    # sphere masses spread 3.4x (1.2^3/0.8^3), so e spreads more than the disks' 2.25x
    assert lo < c.restitution < hi and hi - lo < 0.1


def test_disk_contact_points_are_where_lammps_puts_them():
    from granjet.engines.liggghts.output import disk_contact_points

    # above the face, beside the rim, below the bottom, off the corner, and not touching;
    # LAMMPS's wall/gran/region writes the wall surface's point nearest the centre
    pos = np.array([[1.0, 0.45, -0.5], [3.4, -1.0, 0.0], [0.0, -3.5, 2.0],
                    [2.5, 0.3, 2.5], [1.0, 5.0, 1.0]])
    force = np.array([[0, 9.0, 0], [1.0, 0, 0], [0, -1.0, 0], [0.1, 0.1, 0.1], [0, 0, 0]])
    got = disk_contact_points(pos, force, 3.0, 3.0)
    corner = 3.0 / math.hypot(2.5, 2.5) * 2.5
    np.testing.assert_allclose(got, [[1.0, 0.0, -0.5], [3.0, -1.0, 0.0], [0.0, -3.0, 2.0],
                                     [corner, 0.0, corner], [0, 0, 0]], rtol=0, atol=1e-15)


def test_round_feed_snapshots_carry_z_and_the_jet_moves_down(tmp_path):
    cfg = round_config()
    meta = fake_meta(cfg, pieces=2)
    sched = lg.schedule(cfg, meta)
    rng = np.random.default_rng(1)
    tiles = [dict(x=rng.uniform(-3, 3, 5), y=rng.uniform(0, 12, 5), z=rng.uniform(-3, 3, 5),
                  diameter=rng.uniform(0.8, 1.2, 5)) for _ in range(2)]
    path = tmp_path / "feed.dump"
    lg.write_feed_dump(path, tiles, sched, derived.box(cfg), spheres=True)
    lines = path.read_text().splitlines()
    assert lines[4] == "ITEM: BOX BOUNDS ff ff ff"
    assert lines[8] == "ITEM: ATOMS id type x y z vx vy vz radius"
    first = np.array([[float(v) for v in ln.split()] for ln in lines[9:9 + 5]])
    b, k = sched.feeds[0][0]
    np.testing.assert_allclose(first[:, 2:5], np.column_stack(
        [tiles[k]["x"], tiles[k]["y"] + b, tiles[k]["z"]]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(first[:, 5:8], [[0.0, -1.0, 0.0]] * 5)
    np.testing.assert_allclose(first[:, 8], 0.5 * tiles[k]["diameter"], rtol=1e-15)


def _round_runs(tmp_path_factory, name: str, analyze: tuple[str, ...], **changes) -> dict:
    """small3d (text dumps, ``changes``) on both engines, the same seed and packing:
    {engine: (run directory, summary)}, the engines in ``analyze`` analysed (no figures)."""
    from granjet.analysis.pipeline import analyze as analyse
    from granjet.workflow import run

    base = tmp_path_factory.mktemp(name)
    out = {}
    for engine in ("lammps", "liggghts"):
        run_dir = run.run(round_config(**changes), out=base / engine, engine=engine,
                          analyze=False)
        if engine in analyze:
            analyse(run_dir, figures=False)
        out[engine] = run_dir, json.loads((run_dir / "summary.json").read_text())
    return out


#: the short cross-check's window: small3d's first 1 D_tar/U0 (0.5 + 0.5), a checkpoint
#: in the window (for the resume test)
ROUND_SHORT = {"time.transient": 0.5, "time.average": 0.5, "output.checkpoint_interval": 0.5}


@pytest.fixture(scope="module")
def round_short(tmp_path_factory, liggghts_bin, lammps_available):
    """small3d's first 1 D_tar/U0 on LAMMPS and LIGGGHTS, LIGGGHTS's run analysed: with
    the three tests that use it 31 s on this 2-core machine beside its two long runs, 160
    s when four other runs share it (about 30 CPU s; 2026-12-18)."""
    return _round_runs(tmp_path_factory, "round-short", ("liggghts",), **ROUND_SHORT)


@pytest.mark.slow
@pytest.mark.liggghts
@pytest.mark.lammps
def test_round_jet_on_liggghts_gives_the_lammps_run_directory(round_short):
    """The same jet in the same place, the same dump contract, and `granjet analyze`
    reads LIGGGHTS's run directory unchanged."""
    from granjet.fields.dumps import list_dumps, read_columns
    from granjet.rundir import read_ledger

    (lmp, _), (lig, summary) = round_short["lammps"], round_short["liggghts"]
    meta = json.loads((lig / "run.json").read_text())
    a, b = read_ledger(lmp), read_ledger(lig)
    # one feed schedule: the same rows, the same pieces inserted at the same steps
    np.testing.assert_array_equal(a["step"], b["step"])
    np.testing.assert_array_equal(a["inserted_mass"], b["inserted_mass"])
    assert b["in_target"].max() == 0  # the mesh disk holds every grain off
    frames_a, frames_b = list_dumps(lmp / "dumps"), list_dumps(lig / "dumps")
    assert [s for s, _ in frames_a] == [s for s, _ in frames_b]
    first_a, first_b = read_columns(frames_a[0][1]), read_columns(frames_b[0][1])
    # LAMMPS's columns, the disk's contacts (wfx ... wcz) too
    assert set(first_b) == set(first_a)
    # (no frame of this window catches a grain on the disk, on either engine: its contact
    # columns are checked on the long run, test_round_jet_frames_hold_the_same_disk_contacts)
    for _, path in frames_b:
        d = read_columns(path)
        np.testing.assert_allclose(d["mass"], 4 / 3 * np.pi * d["radius"]**3, rtol=1e-6)
        r = np.hypot(d["x"], d["z"])
        assert not np.any((r < 3.0) & (d["y"] < 0) & (d["y"] > -3.0))  # none in the disk
        feed = d["y"] > meta["flux_line"] + 1.0  # the rigid feed moves at exactly -U0
        np.testing.assert_allclose(d["vy"][feed], -1.0, atol=1e-9)
        np.testing.assert_array_equal(d["vx"][feed], 0.0)
        np.testing.assert_array_equal(d["vz"][feed], 0.0)
    an = summary["analysis"]
    assert an["geometry"] == "axisymmetric" and an["frames_used"] == len(frames_b)
    assert (lig / "fields.h5").exists() and math.isfinite(an["psi0_deg"])
    # the pair overlaps, filled from the frames, within the rigidity bound (0.005 d)
    assert 0 < np.nanmax(b["pair_overlap"]) < 0.005


@pytest.mark.liggghts
@pytest.mark.lammps
def test_round_jet_start_up_impact_is_the_same_on_both_engines(round_short):
    """The jammed column's first impact on the disk (the first 0.25 D_tar/U0) carries the
    same impulse on both engines, and so does the whole first D_tar/U0."""
    from granjet.rundir import read_ledger

    a, b = read_ledger(round_short["lammps"][0]), read_ledger(round_short["liggghts"][0])
    t = a["time"]
    first = t <= 0.25
    # measured 0.9976: the column's momentum is what both engines stop; the contact laws
    # differ in the damping of pairs off the reference mass (restitution 0.86-0.93 for
    # LIGGGHTS, 0.9 for LAMMPS) and in LIGGGHTS's Coulomb limit, worth ~1 %: allow 3 %
    ratio = b["target_force"][first].mean() / a["target_force"][first].mean()
    assert ratio == pytest.approx(1.0, abs=0.03)
    # the first D_tar/U0: the rebound and the sheet's start differ grain by grain; each
    # engine's chunk means scatter by ~10 % after the impact (small3d, 1 + 0.5 D_tar/U0
    # measured 0.98 over 1.5 D_tar/U0 and 1.08 over 0.25-1): allow 10 %
    ratio = b["target_force"].mean() / a["target_force"].mean()
    assert ratio == pytest.approx(1.0, abs=0.10)
    # the rigid feed, 3 D_jet up, carries < 1 % of the disk's load on both
    assert abs(b["feed_force"].mean()) < 0.01 * b["target_force"].mean()
    assert abs(a["feed_force"].mean()) < 0.01 * a["target_force"].mean()


@pytest.mark.liggghts
def test_round_jet_resume_after_a_kill_is_exact(round_short, tmp_path, monkeypatch):
    """As the planar test_resume_after_a_kill_is_exact, for the round jet's deck: about
    15 s of LIGGGHTS more."""
    check_kill_and_resume(round_short["liggghts"][0], round_config(**ROUND_SHORT), tmp_path,
                          monkeypatch)


@pytest.fixture(scope="module")
def round_full(tmp_path_factory, liggghts_bin, lammps_available):
    """small3d (5 + 3 D_tar/U0) on both engines, analysed: 65 CPU s in the engines (20
    LAMMPS, 45 LIGGGHTS); 150 s of wall time on this 2-core machine beside its two long
    runs, 15 min when four other runs share it (2026-12-18)."""
    return _round_runs(tmp_path_factory, "round-full", ("lammps", "liggghts"))


@pytest.mark.long
@pytest.mark.liggghts
@pytest.mark.lammps
def test_round_jet_frames_hold_the_same_disk_contacts(round_full):
    """LIGGGHTS's frames carry the disk's contacts as LAMMPS's do: the force on the grain
    (its wall fix's stored force) and the contact point (from the disk's geometry), each
    point on the disk's surface within the grain's radius of its centre."""
    from granjet.fields.dumps import list_dumps, read_columns

    load = {}
    for engine, (run_dir, _) in round_full.items():
        touching = load[engine] = 0
        for _, path in list_dumps(run_dir / "dumps"):
            d = read_columns(path)
            f = np.column_stack([d["wfx"], d["wfy"], d["wfz"]])
            c = np.column_stack([d["wcx"], d["wcy"], d["wcz"]])
            on = np.any(f != 0, axis=1) & (d["type"] == 1)
            gap = np.linalg.norm(np.column_stack([d["x"], d["y"], d["z"]])[on] - c[on], axis=1)
            assert np.all(gap <= d["radius"][on] + 1e-6), path
            r, y = np.hypot(c[on, 0], c[on, 2]), c[on, 1]
            # on the disk's surface: its top face, its rim or its bottom
            assert np.all((r <= 3.0 + 1e-6) & (y <= 1e-6) & (y >= -3.0 - 1e-6)), path
            touching += int(on.sum())
            load[engine] += float(f[on, 1].sum())
        assert touching > 0, engine
    # the frames' disk load (a few grains a frame) agree to their Poisson scatter: ~20 %
    # for tens of contacts; allow a factor 2 (a unit or sign slip would be far outside)
    assert 0.5 < load["liggghts"] / load["lammps"] < 2.0, load


#: the engine tolerance of the steady cross-check, beyond 3 combined block errors: what
#: the two contact laws may change (LIGGGHTS's restitution spreads 0.86-0.93 about
#: LAMMPS's 0.9 with the pair masses, its Coulomb limit ignores the damping, its disk is
#: a 96-gon). Measured on small3d (2026-12-18, LIGGGHTS vs LAMMPS), by the momentum-flux
#: Psi0 (the runs re-analysed after it was merged): Psi0 50.05 +- 2.42 vs 49.21 +- 0.63
#: deg, exit speed 0.751 +- 0.016 vs 0.728 +- 0.005, closure 0.022 +- 0.080 vs -0.037 +-
#: 0.036; by the cone rule then: 42.64 +- 0.51 vs 43.35 +- 0.37 deg, 0.749 +- 0.004 vs
#: 0.737 +- 0.002, 0.18 +- 0.09 vs 0.09 +- 0.04; disk force 0.526 +- 0.040 vs 0.512 +-
#: 0.019, feed load fraction 0.0033 +- 0.0007 vs 0.0033, T_G warm 0.0279 +- 0.0017 vs
#: 0.0290 +- 0.0017. Every pair is within 3 combined errors without the slack.
ROUND_SLACK = dict(psi0_deg=2.0, exit_speed=0.02, target_force=0.03, feed_load_fraction=0.005,
                   momentum_closure=0.05, temperature_warm=0.005)


@pytest.mark.long
@pytest.mark.liggghts
@pytest.mark.lammps
@pytest.mark.parametrize("key", sorted(ROUND_SLACK))
def test_round_jet_steady_numbers_agree_on_both_engines(round_full, key):
    a, b = round_full["lammps"][1]["analysis"], round_full["liggghts"][1]["analysis"]
    err = "psi0_err_deg" if key == "psi0_deg" else None
    assert agree(a, b, key, err, slack=ROUND_SLACK[key]), (key, a[key], b[key])
