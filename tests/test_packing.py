"""Tests of the just-jammed disk packing (granjet.packing).

Engine tests carry ``@pytest.mark.lammps`` and skip, saying why, when the lammps module
cannot be loaded. They share one just-jammed W = 12, L = 24 packing (about 300 disks,
about 2 s) and one loose one at 0.80.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from granjet.config.derived import PHI_JAMMED
from granjet.packing import jamming as pk
from granjet.errors import ConfigError, EngineError
from granjet.deck.prepare import prepare

W, L = 12.0, 24.0
PHI = 0.82           # for the diameter tests and a loose packing
PHI_LOOSE = 0.80
A = 0.2
SEED = 12345

# Jamming fraction of the protocol at W = 12, L = 24 (about 300 disks), measured over
# seeds 1..10: mean 0.8390, standard deviation 0.0013 (range 0.8365..0.8410). The band
# is 4 standard deviations: a seed outside it is a 1-in-10^4 event if phi_J is normal,
# so failing means the protocol changed. (At W = 20, L = 160: 0.841 +- 0.001.)
PHI_J_SMALL = 0.8390
PHI_J_STD = 0.0013
PHI_J_BAND = 4 * PHI_J_STD

# |<psi6>| of an amorphous packing is of order 1/sqrt(N) with a sizeable prefactor for a
# small cell: measured with this protocol at W = 12, L = 24 (seeds 1..10) 0.04..0.23,
# at W = 20, L = 160 0.02..0.04; a hexagonal crystal gives > 0.99 through the same
# function, so 0.5 separates the two.
# (No walls now: the rows the old flat walls ordered, which made |psi6| 0.24..0.41 at
# W = L = 12, are gone.)
PSI6_BOUND = 0.5


def _lammps_or_skip():
    try:
        from granjet.runtime.lammps import lammps_module

        lammps_module()
    except Exception as exc:  # GranjetError or a loader error: say why
        pytest.skip(f"lammps Python module cannot be loaded: {exc}")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANJET_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / "packings"


@pytest.fixture(scope="module")
def packing(tmp_path_factory):
    _lammps_or_skip()
    return pk.make_packing(W, L, None, A, SEED, cache_dir=tmp_path_factory.mktemp("packcache"))


@pytest.fixture(scope="module")
def loose(tmp_path_factory):
    _lammps_or_skip()
    return pk.make_packing(W, L, PHI_LOOSE, A, SEED,
                           cache_dir=tmp_path_factory.mktemp("loosecache"))


# -- pure functions -----------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, name", [
    (dict(width=3.0), "width"),
    (dict(length=2.0), "length"),
    (dict(packing_fraction=0.9), "packing_fraction"),
    (dict(packing_fraction=0.4), "packing_fraction"),
    (dict(polydispersity=0.6), "polydispersity"),
    (dict(polydispersity=-0.1), "polydispersity"),
    (dict(seed=0), "seed"),
    (dict(seed=1.5), "seed"),
    (dict(width=float("nan")), "width"),
])
def test_bad_arguments_name_argument_value_and_range(kwargs, name, cache):
    args = dict(width=W, length=L, packing_fraction=None, polydispersity=A, seed=SEED)
    args.update(kwargs)
    with pytest.raises(ConfigError) as err:
        pk.make_packing(**args)
    msg = str(err.value)
    assert msg.startswith(f"{name} = ")
    assert repr(kwargs[name]) in msg
    assert "must be" in msg


@pytest.mark.parametrize("a", [0.05, 0.2, 0.5])
@pytest.mark.parametrize("size", [4.0, 12.0, 60.0])
def test_diameters_fill_area_exactly_and_stay_in_range(a, size):
    d = pk.draw_diameters(size, size, PHI, a, np.random.default_rng(7))
    phi = np.sum(np.pi * d**2 / 4) / size**2
    # The last grain (or few) is sized to close the gap: exact up to float rounding.
    assert abs(phi - PHI) < 1e-12
    assert d.min() >= 1 - a - 1e-12 and d.max() <= 1 + a + 1e-12


def test_diameters_are_roughly_uniform():
    d = pk.draw_diameters(200.0, 200.0, PHI, A, np.random.default_rng(1))
    # ~41 000 draws: the mean and variance of U[0.8, 1.2] (1 and a^2/3) to a few standard
    # errors (sigma/sqrt(N) = 6e-4 for the mean); ten equal bins each hold N/10 +- 4 sqrt.
    assert abs(d.mean() - 1.0) < 3e-3
    assert abs(d.var() - A**2 / 3) < 3e-4
    counts, _ = np.histogram(d, bins=10, range=(1 - A, 1 + A))
    assert np.all(np.abs(counts - d.size / 10) < 4 * math.sqrt(d.size / 10))


def test_monodisperse_rounds_to_nearest_grain():
    d = pk.draw_diameters(12.0, 12.0, PHI, 0.0, np.random.default_rng(1))
    # No diameter can change: phi is off by at most half a grain over W L.
    assert np.all(d == 1.0)
    assert abs(d.size * np.pi / 4 / 144 - PHI) <= 0.5 * np.pi / 4 / 144


def _hex_lattice(nx, ny):
    """Triangular lattice of unit spacing, rows along x, periodic in y (ny even)."""
    h = math.sqrt(3) / 2
    j, i = np.mgrid[0:ny, 0:nx]
    x = i + 0.5 * (j % 2) - (nx - 0.5) / 2
    y = j * h
    return x.ravel().astype(float), y.ravel().astype(float), ny * h


@pytest.mark.parametrize("angle", [0.0, 0.3])
def test_hexagonal_lattice_has_psi6_one(angle):
    x, y, period = _hex_lattice(14, 14)
    # Same function as the packing's; the lattice is periodic in y, open in x.
    assert pk.hexatic_order(x, y, period) > 0.99
    # Rotated open patch: the modulus is orientation independent. Edge disks have a
    # half-shell of bonds that are still multiples of 60 degrees.
    c, s = math.cos(angle), math.sin(angle)
    assert pk.hexatic_order(c * x - s * y, s * x + c * y, None) > 0.99


def test_random_points_have_small_psi6():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, 40, (2, 1600))
    # Uncorrelated orientations: |<psi6>| ~ 0.3/sqrt(N) ~ 0.01.
    assert pk.hexatic_order(x, y, 40.0) < 0.05


def test_max_overlap_sees_pairs_across_both_periodic_boundaries():
    d = np.array([1.0, 1.0])
    # Two disks 0.9 d apart across y = 0 / y = L: overlap 0.1 d, invisible without periodicity.
    x, y = np.array([0.0, 0.0]), np.array([0.45, 9.55])
    assert pk.max_overlap(x, y, d, 10.0, period=10.0) == pytest.approx(0.1)
    assert pk.max_overlap(x, y, d, 10.0, period=None) == 0.0
    # The same across x = -W/2 / x = +W/2 (no walls: x is periodic too).
    x, y = np.array([-4.55, 4.55]), np.array([3.0, 3.0])
    assert pk.max_overlap(x, y, d, 10.0, period=10.0) == pytest.approx(0.1)
    assert pk.max_overlap(x, y, d, None, period=10.0) == 0.0
    # A disk at the edge overlaps nothing on its own.
    assert pk.max_overlap(np.array([4.9]), np.array([1.0]), np.array([1.0]), 10.0, 10.0) == 0.0


def test_contact_statistics_count_rattlers_and_isostatic_excess():
    # Triangular lattice, periodic both ways, squeezed by 1e-3: 6 contacts per disk, no
    # rattlers, excess 3N - 2(N-1) contacts; plus one small disk in no contact: a rattler.
    x, y, period = _hex_lattice(10, 10)
    # the centre of a lattice triangle, 1/sqrt(3) d from its corners
    x = np.append(x, 0.75)
    y = np.append(y, math.sqrt(3) / 6)
    d = np.append(np.full(100, 1.001), 0.1)
    c = pk.contact_statistics(x, y, d, 10.0, period)
    assert c["contacts"] == 300
    assert c["rattler_fraction"] == pytest.approx(1 / 101)
    assert c["contact_number"] == pytest.approx(6.0)
    assert c["excess_contacts"] == 300 - 2 * 99


def test_pieces_cut_by_centre_and_shift():
    rng = np.random.default_rng(2)
    p = pk.Packing(width=10.0, length=30.0, polydispersity=0.0, seed=1,
                   x=rng.uniform(-5, 5, 200),
                   y=np.append(rng.uniform(0, 30, 197), [0.0, 10.0, 29.999]),
                   diameter=np.ones(200))
    parts = pk.pieces(p, 11.0)   # round(30 / 11) = 3 pieces of 10
    assert [q.length for q in parts] == [10.0, 10.0, 10.0]
    assert sum(q.n for q in parts) == p.n
    for k, q in enumerate(parts):
        assert np.all((q.y >= 0) & (q.y < 10.0))
        inside = (p.y >= 10 * k) & (p.y < 10 * (k + 1))
        np.testing.assert_allclose(np.sort(q.y + 10.0 * k), np.sort(p.y[inside]))
    assert len(pk.pieces(p, 100.0)) == 1
    with pytest.raises(ConfigError):
        pk.pieces(p, 0.0)


def test_deck_renders_with_strict_undefined():
    p = pk._protocol(A)
    text = pk.render_deck(xlo=-6, xhi=6, n=150, polydispersity=A, seed=SEED,
                          version=pk.ALGORITHM_VERSION, start_data="start.data",
                          **pk._deck_params(p))
    assert "boundary        p p p" in text
    assert "min_style       fire" in text
    assert "{{" not in text
    import jinja2

    with pytest.raises(jinja2.UndefinedError):
        pk.render_deck(xlo=-6)


# -- LAMMPS -------------------------------------------------------------------------------

@pytest.mark.lammps
def test_jammed_packing_geometry_and_fraction(packing):
    p = packing
    assert p.width == W
    # The period is where it jammed: N was chosen for PHI_JAMMED, so L_J / L is
    # PHI_JAMMED / phi_J, within a few standard deviations of phi_J.
    assert p.length == pytest.approx(L * PHI_JAMMED / p.packing_fraction, rel=1e-12)
    assert abs(p.length / L - 1) < 0.02
    assert abs(p.packing_fraction - PHI_J_SMALL) < PHI_J_BAND
    assert np.all((p.x >= -W / 2) & (p.x < W / 2))
    assert np.all((p.y >= 0) & (p.y < p.length))
    assert p.diameter.min() >= 1 - A - 1e-12 and p.diameter.max() <= 1 + A + 1e-12


@pytest.mark.lammps
def test_jammed_packing_is_overlap_free_isostatic_and_amorphous(packing):
    s = packing.stats()
    assert {"n", "packing_fraction", "max_overlap", "hexatic_order", "width", "length",
            "seed", "jammed", "rattler_fraction", "contact_number", "protocol"} <= set(s)
    assert s["jammed"] is True
    assert s["max_overlap"] <= pk.PROTOCOL_MAX_OVERLAP
    assert 0 < s["protocol"]["pressure"] <= 2.5 * pk.PRESSURE_TARGET
    # Isostatic: frictionless jammed disks have z = 4 contacts per non-rattler at the
    # jamming point (4 (N'-1)/N' exactly; Delta z ~ sqrt(p) above it, ~1e-3 here).
    assert abs(s["contact_number"] - 4.0) < 0.03
    assert s["rattler_fraction"] < 0.12
    assert s["hexatic_order"] < PSI6_BOUND


@pytest.mark.lammps
def test_jammed_packing_is_at_the_jamming_point(packing):
    # Decompressed by 1e-3 it unjams: relaxed, it is force- and overlap-free. Compressed
    # by 1e-3 it holds a finite pressure, ~ B dphi = 0.4 * 0.84e-3 kn. A loose packing
    # would pass the first and fail the second; an over-compressed one the reverse.
    looser, r = pk.relax(packing, packing.length * (1 + 1e-3))
    assert r["pressure"] < 1e-9 and looser.max_overlap() < 1e-8
    denser, r = pk.relax(packing, packing.length * (1 - 1e-3))
    assert r["pressure"] > 3e-5
    assert denser.max_overlap() > 10 * packing.max_overlap()


@pytest.mark.lammps
def test_loose_packing_has_exact_fraction_and_relaxes_force_free(loose):
    p = loose
    assert p.length == L
    # Exact by construction (see draw_diameters); 1e-9 covers rounding of ~300 areas.
    assert abs(p.packing_fraction - PHI_LOOSE) < 1e-9
    s = p.stats()
    assert s["jammed"] is False
    assert s["protocol"]["pressure"] < 1e-9
    assert s["max_overlap"] < 1e-8
    assert s["hexatic_order"] < PSI6_BOUND
    pk.check_not_jammed(s["max_overlap"], PHI_LOOSE)


@pytest.mark.lammps
def test_fraction_above_jamming_is_refused_with_the_measured_one(cache):
    _lammps_or_skip()
    with pytest.raises(ConfigError, match=r"^jet.packing_fraction = 0.87: the packing jams "
                                          r"before it reaches this fraction, at 0\.8[34]\d\d"):
        pk.make_packing(W, L, 0.87, A, SEED)
    assert not list(cache.glob("*.npz"))


@pytest.mark.lammps
def test_pieces_stack_seamlessly(packing):
    p = packing
    parts = pk.pieces(p, 8.0)
    n = len(parts)
    assert n == 3
    lp = p.length / n
    xs, ys, ds = [], [], []
    for j in range(2 * n):
        q = parts[j % n]
        xs.append(q.x)
        ys.append(q.y + j * lp)
        ds.append(q.diameter)
    x, y, d = np.concatenate(xs), np.concatenate(ys), np.concatenate(ds)
    # The stack is periodic in x only: its seams, and the one between the two copies,
    # are interior lines; the disks are the packing's, so the overlaps are its own.
    assert pk.max_overlap(x, y, d, p.width, period=None) == pytest.approx(
        p.max_overlap(), rel=1e-6, abs=1e-12)
    # and the double stack is itself periodic with period 2 L
    assert pk.max_overlap(x, y, d, p.width, period=2 * p.length) == pytest.approx(
        p.max_overlap(), rel=1e-6, abs=1e-12)
    # while shifting a piece by a hair more than Lp leaves a gap: the test can fail.
    bad = np.concatenate([parts[0].y, parts[1].y + lp - 0.05])
    dd = np.concatenate([parts[0].diameter, parts[1].diameter])
    xx = np.concatenate([parts[0].x, parts[1].x])
    assert pk.max_overlap(xx, bad, dd, p.width, None) > 10 * p.max_overlap()


@pytest.mark.lammps
def test_cache_returns_identical_arrays_without_lammps(cache, monkeypatch):
    _lammps_or_skip()
    first = pk.make_packing(W, L, None, A, 7)
    files = list(cache.glob("*.npz"))
    assert len(files) == 1

    def no_lammps(*args, **kwargs):
        raise AssertionError("LAMMPS ran although the packing is cached")

    monkeypatch.setattr(pk, "_setup", no_lammps)
    # The failed run below keeps its run directory: put it under pytest's tmp dir.
    monkeypatch.setattr(tempfile, "tempdir", str(cache.parent))
    second = pk.make_packing(W, L, None, A, 7)
    for name in ("x", "y", "diameter"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    assert second.length == first.length and second.protocol == first.protocol

    # A corrupt cache file is regenerated with a warning (here: LAMMPS is forbidden, so
    # regeneration shows up as that error, after the warning).
    files[0].write_bytes(b"not an npz file")
    with pytest.warns(UserWarning, match="unreadable"):
        with pytest.raises(AssertionError, match="LAMMPS ran"):
            pk.make_packing(W, L, None, A, 7)


@pytest.mark.lammps
def test_corrupt_cache_is_regenerated(cache):
    _lammps_or_skip()
    first = pk.make_packing(W, L, None, A, 9)
    (path,) = cache.glob("*.npz")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.warns(UserWarning, match="regenerating"):
        again = pk.make_packing(W, L, None, A, 9)
    # LAMMPS in serial is deterministic: the same seed gives the same packing.
    np.testing.assert_allclose(again.x, first.x, atol=1e-12)
    assert again.length == first.length
    assert pk.make_packing(W, L, None, A, 9).n == first.n


@pytest.mark.lammps
def test_lammps_error_becomes_engine_error(tmp_path, monkeypatch):
    _lammps_or_skip()
    good = pk.render_deck

    def broken(**params):
        return good(**params).replace("pair_style      gran/hooke", "pair_style      no/such/style")

    monkeypatch.setattr(pk, "render_deck", broken)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with pytest.raises(EngineError) as err:
        pk.make_packing(W, L, None, A, 3, cache_dir=tmp_path)
    e = err.value
    assert e.stage == "packing"
    assert "packing.lmp" in e.command
    assert e.run_dir is not None and (Path(e.run_dir) / "packing.lmp").exists()
    shutil.rmtree(e.run_dir)


@pytest.mark.lammps
def test_data_file_round_trips_through_read_data(packing, tmp_path):
    from granjet.runtime.lammps import open_lammps

    path = tmp_path / "jet.data"
    pk.write_lammps_data(packing, path, density=1.0)
    assert not list(tmp_path.glob("*.tmp"))
    lmp = open_lammps()
    try:
        lmp.commands_string(
            "units lj\ndimension 2\natom_style sphere\nboundary p p p\n"
            "atom_modify map array\n"
            f"read_data {path}\nset group all density/disc 1.0\n")
        assert lmp.get_natoms() == packing.n
        nlocal = lmp.extract_global("nlocal")
        ids = np.array(lmp.numpy.extract_atom("id"))[:nlocal]
        order = np.argsort(ids)
        pos = np.array(lmp.numpy.extract_atom("x"))[:nlocal][order]
        rad = np.array(lmp.numpy.extract_atom("radius"))[:nlocal][order]
        mass = np.array(lmp.numpy.extract_atom("rmass"))[:nlocal][order]
        box = lmp.extract_box()
    finally:
        lmp.close()
    # %.17g round-trips doubles exactly.
    np.testing.assert_array_equal(pos[:, 0], packing.x)
    np.testing.assert_array_equal(pos[:, 1], packing.y)
    np.testing.assert_array_equal(2 * rad, packing.diameter)
    np.testing.assert_allclose(mass, np.pi * packing.diameter**2 / 4, rtol=1e-12)
    assert box[0][:2] == [-W / 2, 0.0] and box[1][:2] == [W / 2, packing.length]


@pytest.mark.lammps
def test_packing_for_config_uses_jet_settings(cache):
    _lammps_or_skip()
    from granjet.config import Config

    cfg = Config().replace(**{"jet.width": 12.0, "jet.tile_length": 12.0, "seed": 5})
    p = pk.packing_for(cfg)
    asked = getattr(cfg, "jet_repeat_length", cfg.tile_length)
    assert (p.width, p.seed, p.polydispersity) == (12.0, 5, 0.2)
    assert p.protocol["requested_length"] == asked
    if cfg.jet.packing_fraction == 0.0:   # just jammed: the period is where it jammed
        assert p.protocol["jammed"] and abs(p.length / asked - 1) < 0.03
    else:
        assert p.length == asked
        assert abs(p.packing_fraction - cfg.jet.packing_fraction) < 1e-9
    assert len(list(cache.glob("*.npz"))) == 1


def test_a_jammed_tile_is_refused_naming_the_packing_fraction(tmp_path, monkeypatch):
    """A tile that cannot relax (here: two disks 0.01 d into each other) stops the run
    before anything is written; the message names jet.packing_fraction."""
    from granjet import config

    jammed = pk.Packing(width=10.0, length=10.0, polydispersity=0.0, seed=1,
                        x=np.array([0.0, 0.99]), y=np.array([5.0, 5.0]),
                        diameter=np.array([1.0, 1.0]))
    assert jammed.max_overlap() == pytest.approx(0.01)
    monkeypatch.setattr(pk, "make_packing", lambda *a, **k: jammed)
    cfg = config.load().replace(**{"jet.packing_fraction": 0.82})
    with pytest.raises(ConfigError, match=r"jet.packing_fraction = 0.82: the packing tile "
                                          r"jams at this fraction \(largest overlap 1.0e-02 d"):
        prepare(cfg, tmp_path / "run")
    assert list(tmp_path.iterdir()) == []  # no run directory, no half-prepared one
    pk.check_not_jammed(pk.RUN_MAX_OVERLAP, 0.82)  # at the bound: fine


# -- every seed converges ------------------------------------------------------

#: Seeds at W = 12 whose packings converge. Measured (one core, the other
#: busy), W = 12, L = 24: 0.6-7.6 s each, 17 s for all ten (seeds 2 and 10 take one
#: restart); at the small config's length L = 36, seeds 1-12: 1.0-6.5 s (seeds 2 and 6
#: take one restart).
CONVERGING_SEEDS = tuple(range(1, 11))


@pytest.mark.lammps
def test_ten_seeds_at_w12_converge_into_the_band(tmp_path):
    _lammps_or_skip()
    for seed in CONVERGING_SEEDS:
        p = pk.make_packing(W, L, None, A, seed, cache_dir=tmp_path)
        s = p.stats()
        assert s["jammed"], seed
        assert 0.2 * pk.PRESSURE_TARGET < s["protocol"]["pressure"] <= 2.5 * pk.PRESSURE_TARGET
        assert s["max_overlap"] <= pk.PROTOCOL_MAX_OVERLAP
        assert abs(p.packing_fraction - PHI_J_SMALL) < PHI_J_BAND, seed


@pytest.mark.lammps
@pytest.mark.long
def test_seed_12345_of_the_default_jet_converges(tmp_path):
    # The default jet's width and tile length (W = 20, L = 160, 3386 disks) with seed
    # 12345. Measured (one core, the other busy): 814 s and 789 s, 22 relaxations, 2.1e6 FIRE
    # steps. The first approach closes its bracket above the band (every decompression
    # of p/kn 2.2e-6 rearranges to ~3e-8, six relaxations of 1.4e5-2e5 FIRE steps, 460 s)
    # and the one restart converges at p/kn 1.08e-6: slow, not a loop. Too long for the
    # suite (marker `long`, deselected by default): `pytest -m long` runs it.
    _lammps_or_skip()
    p = pk.make_packing(20.0, 160.0, None, A, 12345, cache_dir=tmp_path)
    s = p.stats()
    assert s["jammed"]
    assert 0.2 * pk.PRESSURE_TARGET < s["protocol"]["pressure"] <= 2.5 * pk.PRESSURE_TARGET
    assert s["max_overlap"] <= pk.PROTOCOL_MAX_OVERLAP
    assert s["protocol"]["restarts"] == 1
    # phi_J at W = 20, L = 160 is 0.841 +- 0.001 (module docstring): 4 sd
    assert abs(p.packing_fraction - 0.841) < 0.004
    assert abs(s["contact_number"] - 4.0) < 0.03


def _disks(cache_dir, progress=None):
    return pk.make_packing(W, L, None, A, SEED, cache_dir=cache_dir, progress=progress)


def _spheres(cache_dir, progress=None):
    from granjet.packing.spheres import make_sphere_packing

    return make_sphere_packing(5.0, 10.0, A, SEED, cache_dir=cache_dir, progress=progress)


@pytest.mark.lammps
@pytest.mark.parametrize("make,how", [(_disks, "after_save"), (_spheres, "after_save"),
                                      (_disks, "sigterm")],  # (one code for both)
                         ids=["disks", "spheres", "disks-sigterm"])
def test_a_killed_packing_resumes_to_the_same_bits(tmp_path, monkeypatch, make, how):
    """Killed half-way, the next call resumes from ``<key>.partial.npz`` and makes the
    packing never interrupted, bit for bit; the checkpoint goes once the packing is
    cached. ``after_save``: an interrupt right after a relaxation whose checkpoint was
    saved (every relaxation saves here). ``sigterm``: the ``granjet`` command's SIGTERM
    (a time limit's warning) in the middle of a relaxation, no periodic save yet (the
    default 5 min): the stop saves the relaxation before it at once, says so, and the
    relaxation under way is redone."""
    _lammps_or_skip()
    from granjet import log
    from granjet.cli.main import _stop_on_sigterm
    from granjet.errors import Stopped
    from granjet.packing import jamming

    reference = make(tmp_path / "reference")
    half = reference.protocol["relaxations"] // 2
    assert half >= 3  # an approach with several relaxations to replay
    live, command = jamming._Jammer.relax, jamming._Jammer.command

    def killed_after_half(self, *args, **kwargs):
        r = live(self, *args, **kwargs)
        if self.relaxations == half:
            raise KeyboardInterrupt  # as a kill would, after the save
        return r

    def sigterm_in_relaxation_half_plus_1(self, cmd):
        command(self, cmd)
        if cmd.startswith("minimize") and self.relaxations == half:
            os.kill(os.getpid(), signal.SIGTERM)  # seen at once, as LAMMPS returns

    said = []
    scratch = tmp_path / "tmp"  # the packings' LAMMPS directories (tempfile's)
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    if how == "after_save":
        monkeypatch.setattr(jamming, "CHECKPOINT_SECONDS", 0.0)  # save after every one
        monkeypatch.setattr(jamming._Jammer, "relax", killed_after_half)
    else:
        monkeypatch.setattr(jamming._Jammer, "command", sigterm_in_relaxation_half_plus_1)
        monkeypatch.setattr(log, "info", said.append)
        previous = signal.signal(signal.SIGTERM, _stop_on_sigterm)  # as the CLI does
    try:
        with pytest.raises(KeyboardInterrupt) as stop:
            make(tmp_path / "killed")
    finally:
        if how == "sigterm":
            signal.signal(signal.SIGTERM, previous)
    monkeypatch.setattr(jamming._Jammer, "relax", live)
    monkeypatch.setattr(jamming._Jammer, "command", command)
    partial = list((tmp_path / "killed").glob("*.partial.npz"))
    assert len(partial) == 1 and not list((tmp_path / "killed").glob("*[0-9a-f].npz"))
    with np.load(partial[0]) as f:
        cpu_killed = float(f["cpu_seconds"])
    if how == "sigterm":
        assert isinstance(stop.value, Stopped) and stop.value.signum == signal.SIGTERM
        assert stop.value.told  # one line said it, none more from the CLI
        assert said == [f"packing: stopped by SIGTERM, saved after relaxation {half} in "
                        f"{partial[0]}; the same command resumes it from there"], said
        assert not list(scratch.iterdir())  # a stop leaves no LAMMPS directory behind
    said = []
    cpu0 = time.process_time()
    resumed = make(tmp_path / "killed", progress=said.append)
    cpu_resumed = time.process_time() - cpu0
    assert any(f"resumed from {partial[0]} after {half} relaxations" in m for m in said), said
    for name in ("x", "y", "z", "diameter"):
        if hasattr(reference, name):
            assert np.array_equal(getattr(resumed, name), getattr(reference, name)), name
    assert resumed.length == reference.length
    drop = {"wall_time"}
    assert ({k: v for k, v in resumed.protocol.items() if k not in drop}
            == {k: v for k, v in reference.protocol.items() if k not in drop})
    assert not partial[0].exists()
    # its CPU time (granjet plan's calibration) is the killed part's plus the resumed
    # call's (less that call's own set-up before the packing starts: 1 % slack, and 0.05 s
    # for the clock's granularity), and about the uninterrupted packing's (the same
    # work; a factor 2 either way is CPU time's noise on a shared machine)
    cpu = [_cpu_time(next(d.glob("*[0-9a-f].npz"))) for d in (tmp_path / "reference",
                                                               tmp_path / "killed")]
    assert cpu_killed > 0 and 0.5 < cpu[1] / cpu[0] < 2, (cpu_killed, cpu)
    assert cpu_killed + 0.99 * cpu_resumed - 0.05 < cpu[1] <= cpu_killed + cpu_resumed, (
        cpu_killed, cpu_resumed, cpu)


def _cpu_time(path) -> float:
    with np.load(path) as f:
        return float(f["cpu_time"]) if "cpu_time" in f.files else \
            json.loads(str(f["meta"]))["cpu_time"]


def test_the_relaxation_cap_grows_with_the_packing_only_past_the_packings_made_before():
    # every packing made before the cap grew had at most FIRE_CAP_GRAINS grains: their
    # cap, and so their bits, are unchanged; d80's 54 035 disks get about twice as many
    # FIRE steps (jamming.MAX_FIRE_ITERATIONS' comment)
    from granjet.packing.jamming import fire_cap

    assert fire_cap(3400) == fire_cap(26500) == 200000
    assert fire_cap(54035) == pytest.approx(200000 * 54035 / 26500, abs=1)
    assert pk._protocol(0.2, 54035)["max_iterations"] == fire_cap(54035)
