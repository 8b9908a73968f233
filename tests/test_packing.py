"""Tests of the dense force-free disk packing (granjet.packing).

Engine tests carry ``@pytest.mark.lammps`` and skip, saying why, when the lammps module
cannot be loaded. They share one W = L = 12 packing (about 150 disks, under a second).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from granjet import packing as pk
from granjet.errors import ConfigError, EngineError

W = L = 12.0
PHI = 0.82
A = 0.2
SEED = 12345

# Largest overlap the protocol reaches robustly, in d. The deck relaxes until its own
# bound on the overlap (from the largest per-disk contact virial) is below
# OVERLAP_TOLERANCE = 2e-4 d; measured maxima are 1e-7..1e-5 d. 1e-3 d (the brief's aim)
# leaves margin for a tile that relaxes more slowly.
OVERLAP_BOUND = 1e-3

# |<psi6>| of a small amorphous tile is not ~1/sqrt(N): the flat walls order the one or
# two disk layers next to them into rows along y, and these rows add coherently. Measured
# with this protocol (seeds 1..10): W = L = 12 gives 0.24..0.41 (wall layers are ~1/4 of
# the ~150 disks), W = L = 20 gives 0.15 (seed 12345), W = L = 40 gives 0.01..0.11, and
# the wall share falls as 1/W. A hexagonal crystal gives > 0.99 through the same
# function, so 0.5 separates the two at this size.
PSI6_BOUND = 0.5


def _lammps_or_skip():
    try:
        from granjet.engines.lammps_lib import lammps_module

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
    return pk.make_packing(W, L, PHI, A, SEED,
                           cache_dir=tmp_path_factory.mktemp("packcache"))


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
    args = dict(width=W, length=L, packing_fraction=PHI, polydispersity=A, seed=SEED)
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


def test_max_overlap_sees_pairs_across_periodic_boundary_and_walls():
    d = np.array([1.0, 1.0])
    # Two disks 0.9 d apart across y = 0 / y = L: overlap 0.1 d, invisible without periodicity.
    x, y = np.array([0.0, 0.0]), np.array([0.45, 9.55])
    assert pk.max_overlap(x, y, d, 10.0, period=10.0) == pytest.approx(0.1)
    assert pk.max_overlap(x, y, d, 10.0, period=None) == 0.0
    # A disk whose centre is 0.45 d from the wall at x = +5.
    assert pk.max_overlap(np.array([4.55]), np.array([1.0]), np.array([1.0]), 10.0,
                          period=10.0) == pytest.approx(0.05)


def test_deck_renders_with_strict_undefined():
    p = pk._protocol(W, L, PHI, A, 150)
    text = pk.render_deck(xlo=-6, xhi=6, length=L, n=150, packing_fraction=PHI,
                          polydispersity=A, seed=SEED, version=pk.ALGORITHM_VERSION,
                          start_data="start.data", lammps_seed=pk.lammps_seed(SEED), **p)
    assert "fix             squeeze all deform 1 y final 0.0 12.0 remap x" in text
    assert "{{" not in text
    import jinja2

    with pytest.raises(jinja2.UndefinedError):
        pk.render_deck(xlo=-6)


# -- LAMMPS -------------------------------------------------------------------------------

@pytest.mark.lammps
def test_packing_fraction_and_diameters(packing):
    # Exact by construction (see draw_diameters); 1e-9 covers rounding of ~150 areas.
    assert abs(packing.packing_fraction - PHI) < 1e-9
    assert packing.n == pytest.approx(PHI * W * L / (math.pi / 4 * (1 + A**2 / 3)), rel=0.1)
    assert packing.diameter.min() >= 1 - A - 1e-12
    assert packing.diameter.max() <= 1 + A + 1e-12
    # 150 draws from U[0.8, 1.2]: mean 1 +- 0.0094 (one standard error), 4 sigma here.
    assert abs(packing.diameter.mean() - 1.0) < 0.04
    assert np.all(np.abs(packing.x) <= W / 2)
    assert np.all((packing.y >= 0) & (packing.y < L))


@pytest.mark.lammps
def test_packing_is_force_free_and_amorphous(packing):
    s = packing.stats()
    assert set(s) == {"n", "packing_fraction", "max_overlap", "hexatic_order", "width",
                      "length", "seed"}
    assert s["max_overlap"] < OVERLAP_BOUND
    assert s["hexatic_order"] < PSI6_BOUND


@pytest.mark.lammps
def test_stacked_copies_tile_seamlessly(packing):
    p = packing
    x = np.concatenate([p.x, p.x])
    y = np.concatenate([p.y, p.y + p.length])
    d = np.concatenate([p.diameter, p.diameter])
    # Open (non-periodic) check of the two-copy stack: the seam at y = L is tested as an
    # ordinary interior line.
    assert pk.max_overlap(x, y, d, p.width, period=None) < OVERLAP_BOUND
    # and the two-copy stack is itself a periodic tile
    assert pk.max_overlap(x, y, d, p.width, period=2 * p.length) < OVERLAP_BOUND


@pytest.mark.lammps
def test_cache_returns_identical_arrays_without_lammps(cache, monkeypatch):
    _lammps_or_skip()
    first = pk.make_packing(W, L, PHI, A, 7)
    files = list(cache.glob("*.npz"))
    assert len(files) == 1

    def no_lammps(*args, **kwargs):
        raise AssertionError("LAMMPS ran although the packing is cached")

    monkeypatch.setattr(pk, "_run_lammps", no_lammps)
    # The failed run below keeps its run directory: put it under pytest's tmp dir.
    monkeypatch.setattr(tempfile, "tempdir", str(cache.parent))
    second = pk.make_packing(W, L, PHI, A, 7)
    for name in ("x", "y", "diameter"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))

    # A corrupt cache file is regenerated with a warning (here: LAMMPS is forbidden, so
    # regeneration shows up as that error, after the warning).
    files[0].write_bytes(b"not an npz file")
    with pytest.warns(UserWarning, match="unreadable"):
        with pytest.raises(AssertionError, match="LAMMPS ran"):
            pk.make_packing(W, L, PHI, A, 7)


@pytest.mark.lammps
def test_corrupt_cache_is_regenerated(cache):
    _lammps_or_skip()
    first = pk.make_packing(W, L, PHI, A, 9)
    (path,) = cache.glob("*.npz")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.warns(UserWarning, match="regenerating"):
        again = pk.make_packing(W, L, PHI, A, 9)
    # LAMMPS in serial is deterministic: the same seed gives the same packing.
    np.testing.assert_allclose(again.x, first.x, atol=1e-12)
    assert pk.make_packing(W, L, PHI, A, 9).n == first.n


@pytest.mark.lammps
def test_lammps_error_becomes_engine_error(tmp_path, monkeypatch):
    _lammps_or_skip()
    good = pk.render_deck

    def broken(**params):
        return good(**params).replace("pair_style      gran/hooke", "pair_style      no/such/style")

    monkeypatch.setattr(pk, "render_deck", broken)
    with pytest.raises(EngineError) as err:
        pk.make_packing(W, L, PHI, A, 3, cache_dir=tmp_path)
    e = err.value
    assert e.stage == "packing"
    assert "packing.lmp" in e.command
    assert e.run_dir is not None and (Path(e.run_dir) / "packing.lmp").exists()
    shutil.rmtree(e.run_dir)


@pytest.mark.lammps
def test_data_file_round_trips_through_read_data(packing, tmp_path):
    from granjet.engines.lammps_lib import open_lammps

    path = tmp_path / "jet.data"
    pk.write_lammps_data(packing, path, density=1.0)
    assert not list(tmp_path.glob("*.tmp"))
    lmp = open_lammps()
    try:
        lmp.commands_string(
            "units lj\ndimension 2\natom_style sphere\nboundary f p p\n"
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
    assert box[0][:2] == [-W / 2, 0.0] and box[1][:2] == [W / 2, L]


@pytest.mark.lammps
def test_packing_for_config_uses_jet_settings(cache):
    _lammps_or_skip()
    from granjet.config import Config

    cfg = Config().replace(**{"jet.width": 12.0, "jet.tile_length": 12.0, "seed": 5})
    p = pk.packing_for(cfg)
    assert (p.width, p.length, p.seed, p.polydispersity) == (12.0, 12.0, 5, 0.2)
    assert abs(p.packing_fraction - cfg.jet.packing_fraction) < 1e-9
    assert len(list(cache.glob("*.npz"))) == 1


def test_a_jammed_tile_is_refused_naming_the_packing_fraction(tmp_path, monkeypatch):
    """A tile that cannot relax (here: two disks 0.01 d into each other) stops the run
    before anything is written; the message names jet.packing_fraction."""
    from granjet import config, run

    jammed = pk.Packing(width=10.0, length=10.0, polydispersity=0.0, seed=1,
                        x=np.array([0.0, 0.99]), y=np.array([5.0, 5.0]),
                        diameter=np.array([1.0, 1.0]))
    assert jammed.max_overlap() == pytest.approx(0.01)
    monkeypatch.setattr(pk, "make_packing", lambda *a, **k: jammed)
    with pytest.raises(ConfigError, match=r"jet.packing_fraction = 0.82: the packing tile "
                                          r"jams at this fraction \(largest overlap 1.0e-02 d"):
        run.prepare(config.load(), tmp_path / "run")
    assert list(tmp_path.iterdir()) == []  # no run directory, no half-prepared one
    pk.check_not_jammed(pk.JAMMED_OVERLAP, 0.82)  # at the bound: fine
