"""Dump formats (output.dump_format): text, gzip, binary.

Without an engine: every reader gives the frame the text dump holds, broken binary and
gzip files raise InputFileError naming the file, the step and what is wrong, the config
rejects a bad format (and any but text on LIGGGHTS), the decks write the format, and a
resumed run forgets the frames of any format after its checkpoint. With LAMMPS: the tiny
jet of test_deck.py run three times, once per format (a few seconds each): the gzip
frames are the text frames gzipped, byte for byte; the binary frames are the text
frames to the text's 9 digits; and the analysis of the binary run is the text run's.
"""

from __future__ import annotations

import gzip
import json

import h5py
import numpy as np
import pytest

from granjet import config
from granjet.deck import standalone as deck
from granjet.deck import render as decks
from granjet.workflow import run
from granjet.analysis.pipeline import analyze
from granjet.fields.dumps import FORMATS, DumpSeries, dump_path, list_dumps, read_frame, write_dump
from granjet.engines.checkpoint import truncate_after
from granjet.errors import ConfigError, InputFileError
from granjet.config import derived
from test_deck import tiny, _meta

BOX = (-30.0, 30.0, -25.0, 60.0)
NAMES = ("ids", "types", "radius", "mass", "pos", "vel", "omega", "virial", "wall_force")


def _arrays(n=60, seed=5):
    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.4, 0.6, n)
    pos = np.column_stack([rng.uniform(-29, 29, n), rng.uniform(-24, 59, n)])
    touch = rng.random(n) < 0.2
    return dict(ids=rng.permutation(np.arange(1, n + 1)), types=rng.integers(1, 3, n),
                radius=radius, mass=np.pi * radius ** 2, pos=pos, vel=rng.normal(size=(n, 2)),
                omega=rng.normal(size=n), virial=rng.normal(size=(n, 3)),
                wall_force=np.where(touch[:, None], rng.normal(size=(n, 2)), 0.0),
                wall_point=np.where(touch[:, None], pos - [0.0, 0.5], 0.0))


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """One frame written in each format: format -> path."""
    root = tmp_path_factory.mktemp("formats")
    return {fmt: write_dump(dump_path(root, 400, fmt), 400, BOX, **_arrays()) for fmt in FORMATS}


@pytest.mark.parametrize("fmt, reader", [("text", "numpy"), ("gzip", "mdanalysis"),
                                         ("gzip", "numpy"), ("binary", "numpy"),
                                         ("binary", "auto")])
def test_every_reader_gives_the_text_frame(frames, fmt, reader):
    want = read_frame(frames["text"], dt=0.002, reader="mdanalysis")
    got = read_frame(frames[fmt], dt=0.002, reader=reader)
    assert (got.step, got.time, got.box, got.has_wall) == (want.step, want.time, want.box,
                                                           True)
    for name in NAMES:
        if fmt == "binary":
            # binary keeps every bit of the double, the text 10 significant digits (5e-11
            # relative); the virial's wall term -(x - x_c) F takes the difference of two
            # positions of up to 60 d rounded so: ~6e-9 absolute in the branch, F ~ 1
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-9,
                                       atol=1e-8 if name == "virial" else 1e-12,
                                       err_msg=name)
        else:
            # both parse the same decimal text into float64 (correctly rounded): identical
            assert np.array_equal(getattr(got, name), getattr(want, name)), name


def test_binary_is_the_arrays_exactly(frames):
    a = _arrays()
    f = read_frame(frames["binary"])
    order = np.argsort(a["ids"])
    for name in ("radius", "mass", "pos", "vel", "omega", "wall_force"):
        assert np.array_equal(getattr(f, name), a[name][order]), name


def test_mdanalysis_cannot_read_binary_and_says_so(frames):
    with pytest.raises(InputFileError, match="a LAMMPS binary dump, which MDAnalysis cannot "
                                             "read; read it with granjet's numpy reader"):
        read_frame(frames["binary"], reader="mdanalysis")


def _break(path, how):
    data = path.read_bytes()
    if how == "cut_header":
        path.write_bytes(data[:30])
    elif how == "cut_atoms":
        path.write_bytes(data[:-100])
    elif how == "extra_bytes":
        path.write_bytes(data + b"\0" * 16)
    elif how == "garbage":
        path.write_bytes(np.random.default_rng(1).bytes(4096))
    elif how == "old_format":  # revision 1: no magic string, the step comes first
        path.write_bytes(np.int64(400).tobytes() + data[30:])
    elif how == "nan":
        values = np.frombuffer(data, np.float64, offset=len(data) - 8 * 60 * 16).copy()
        values[16 * 3 + 4] = np.nan  # atom 3's x
        path.write_bytes(data[:len(data) - values.nbytes] + values.tobytes())
    elif how == "gz_cut":
        path.write_bytes(data[:len(data) // 2])
    elif how == "gz_not_gzip":
        path.write_bytes(b"ITEM: TIMESTEP\n400\n")
    return path


@pytest.mark.parametrize("fmt, how, message", [
    ("binary", "cut_header", "truncated or malformed (the file ends inside the header (step, "
                             "atoms) after 30 bytes)"),
    ("binary", "cut_atoms", "truncated or malformed (the file ends inside the atoms: "),
    ("binary", "extra_bytes", "truncated or malformed (16 bytes after the frame's atoms (one "
                              "frame per file))"),
    ("binary", "garbage", "truncated or malformed ("),
    ("binary", "old_format", "truncated or malformed (a binary dump without column names "
                             "(LAMMPS's format before revision 2"),
    ("binary", "nan", "non-finite values in column(s) x"),
    ("gzip", "gz_cut", "truncated (the gzip stream ends early)"),
    ("gzip", "gz_not_gzip", "not gzipped (a .gz dump must be)"),
])
@pytest.mark.parametrize("reader", ["auto", "numpy"])  # auto: MDAnalysis for gzip
def test_broken_file_names_file_step_and_reason(frames, tmp_path, fmt, how, message, reader):
    path = tmp_path / frames[fmt].name
    path.write_bytes(frames[fmt].read_bytes())
    _break(path, how)
    with pytest.raises(InputFileError) as err:
        read_frame(path, reader=reader)
    assert str(err.value).startswith(f"dump file {path} (frame at step 400): {message}")


def test_one_step_in_two_formats_is_an_error(frames, tmp_path):
    for fmt in ("text", "binary"):
        (tmp_path / frames[fmt].name).write_bytes(frames[fmt].read_bytes())
    with pytest.raises(InputFileError, match="the frame at step 400 is there twice, as "
                                             "dump.400.bin and dump.400.txt; keep one"):
        list_dumps(tmp_path)


def test_truncation_after_a_checkpoint_forgets_every_format(tmp_path, frames):
    (tmp_path / "dumps").mkdir()
    for step, fmt in ((100, "binary"), (200, "gzip"), (300, "binary"), (400, "text")):
        dump_path(tmp_path / "dumps", step, fmt).write_bytes(b"x")
    (tmp_path / "dumps" / "dump.notes.bin").write_bytes(b"x")  # not a frame: kept
    truncate_after(tmp_path, 200)
    assert sorted(p.name for p in (tmp_path / "dumps").iterdir()) == [
        "dump.100.bin", "dump.200.txt.gz", "dump.notes.bin"]


@pytest.mark.parametrize("changes, message", [
    ({"output.dump_format": "zip"},
     "output.dump_format = 'zip': must be one of 'text', 'gzip', 'binary'"),
    ({"output.dump_format": 2}, "output.dump_format = 2: must be a string"),
    ({"run.engine": "liggghts", "output.dump_format": "binary"},
     "output.dump_format = 'binary': must be 'text' with run.engine = 'liggghts' (LIGGGHTS "
     "3.8 from Debian has no gzip support, and its binary dump has no column names)"),
])
def test_config_rejects_a_bad_format(changes, message):
    with pytest.raises(ConfigError) as err:
        config.load().replace(**changes)
    assert str(err.value).startswith(message)


@pytest.mark.parametrize("fmt, line", [
    ("gzip", "dump            frames all custom/gz {every} dumps/dump.*.txt.gz id type"),
    ("binary", "dump            frames all custom {every} dumps/dump.*.bin id type"),
])
def test_decks_write_the_format(fmt, line):
    cfg = tiny().replace(**{"output.dump_format": fmt})
    every = derived.steps(cfg)["dump_every"]
    for text in (decks.lammps_deck(cfg), deck.lammps_standalone(cfg, _meta(cfg))):
        dump = [ln for ln in text.splitlines() if ln.startswith("dump ")]
        assert len(dump) == 1 and dump[0].startswith(line.format(every=every))
        modify = [ln for ln in text.splitlines() if ln.startswith("dump_modify")][0]
        # LAMMPS takes no text format for a binary dump
        assert modify.endswith(" format float %.9g") == (fmt == "gzip")


# -- real runs ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def runs(tmp_path_factory, lammps_available):
    """The tiny jet of test_deck.py, shorter still (0.5 + 0.3 D_tar/U0, 4 frames), in each
    format, simulated (serial); the text and binary runs analysed."""
    root = tmp_path_factory.mktemp("format-runs")
    out = {}
    for fmt in FORMATS:
        cfg = tiny().replace(**{"output.dump_format": fmt, "time.transient": 0.5,
                                "time.average": 0.3})
        out[fmt] = run.run(cfg, out=root / fmt, analyze=False)
        if fmt != "gzip":
            analyze(out[fmt], figures=False)
    return out


def test_gzip_frames_are_the_text_frames_gzipped(runs):
    text, gz = list_dumps(runs["text"] / "dumps"), list_dumps(runs["gzip"] / "dumps")
    assert [s for s, _ in gz] == [s for s, _ in text] and len(text) >= 2
    assert all(p.name.endswith(".txt.gz") for _, p in gz)
    for (_, t), (_, g) in zip(text, gz):
        assert gzip.decompress(g.read_bytes()) == t.read_bytes(), g


def test_binary_frames_are_the_text_frames(runs):
    text = DumpSeries(runs["text"] / "dumps", reader="numpy")
    binary = DumpSeries(runs["binary"] / "dumps")
    assert binary.steps == text.steps
    assert all(p.suffix == ".bin" for _, p in binary.files)
    for a, b in zip(text, binary):
        assert np.array_equal(a.ids, b.ids) and np.array_equal(a.types, b.types)
        for name in ("radius", "mass", "pos", "vel", "omega", "virial", "wall_force"):
            # the text dump's "format float %.9g": relative rounding <= 5e-9 (the virial's
            # wall term, a product of two rounded values, twice that), plus absolute
            # round-off near zero
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-8,
                                       atol=1e-12, err_msg=f"step {a.step}: {name}")


def test_binary_run_analyses_to_the_text_runs_fields(runs):
    with h5py.File(runs["text"] / "fields.h5") as ft, h5py.File(runs["binary"] / "fields.h5") \
            as fb:
        names = [k for k in ft if isinstance(ft[k], h5py.Dataset) and ft[k].ndim == 2]
        assert "temperature" in names and sorted(names) == sorted(
            k for k in fb if isinstance(fb[k], h5py.Dataset) and fb[k].ndim == 2)
        for k in names:
            a, b = ft[k][()], fb[k][()]
            assert np.array_equal(np.isfinite(a), np.isfinite(b)), k
            ok = np.isfinite(a)
            # frames agree to the text's 9 digits (5e-9 relative); the fields are sums of
            # them, and differences of sums (kinetic stress: sum m v v - p p / M): measured
            # 5e-9 of each field's largest value at worst (kinetic_xy), 1e-7 allows 20x.
            # (A grain within ~1e-7 d of a bin edge would change bins between the two and
            # break this; the run is deterministic and none does.)
            scale = np.abs(a[ok]).max() if ok.any() else 1.0
            np.testing.assert_allclose(b[ok], a[ok], rtol=0, atol=1e-7 * scale, err_msg=k)
    st = json.loads((runs["text"] / "summary.json").read_text())["analysis"]
    sb = json.loads((runs["binary"] / "summary.json").read_text())["analysis"]
    assert (st["reader"], st["dump_format"]) == ("mdanalysis", "text")
    assert (sb["reader"], sb["dump_format"]) == ("numpy", "binary")
    assert sb["frames_used"] == st["frames_used"]
    assert sb["psi0_deg"] == pytest.approx(st["psi0_deg"], abs=1e-6)
