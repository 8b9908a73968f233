"""Dump reading: round trips, both readers agree, broken files raise InputFileError."""

import numpy as np
import pytest

from granjet.fields.dumps import DumpSeries, dump_path, read_frame, write_dump
from granjet.errors import InputFileError

BOX = (-30.0, 30.0, -25.0, 60.0)


def _frame_arrays(n=50, seed=1):
    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.4, 0.6, n)
    return dict(
        ids=rng.permutation(np.arange(1, n + 1)),  # unsorted on purpose: readers sort by id
        types=rng.integers(1, 3, n), radius=radius, mass=np.pi * radius ** 2,
        pos=np.column_stack([rng.uniform(-29, 29, n), rng.uniform(-24, 59, n)]),
        vel=rng.normal(size=(n, 2)), omega=rng.normal(size=n),
        virial=rng.normal(size=(n, 3)))


@pytest.mark.parametrize("reader", ["mdanalysis", "numpy"])
def test_round_trip(tmp_path, reader):
    a = _frame_arrays()
    path = write_dump(dump_path(tmp_path, 1200), 1200, BOX, **a)
    f = read_frame(path, dt=0.002, reader=reader)
    order = np.argsort(a["ids"])
    assert f.step == 1200 and f.time == pytest.approx(2.4)
    assert f.box == BOX
    assert np.array_equal(f.ids, a["ids"][order])
    assert np.array_equal(f.types, a["types"][order])
    # write_dump keeps 10 significant digits: relative round-off 5e-11.
    for got, want in [(f.radius, a["radius"]), (f.mass, a["mass"]), (f.pos, a["pos"]),
                      (f.vel, a["vel"]), (f.omega, a["omega"]), (f.virial, a["virial"])]:
        np.testing.assert_allclose(got, want[order], rtol=1e-9, atol=1e-12)


def test_readers_agree(tmp_path):
    path = write_dump(tmp_path / "dump.5.txt", 5, BOX, **_frame_arrays(200, seed=3))
    a, b = read_frame(path, reader="mdanalysis"), read_frame(path, reader="numpy")
    for name in ("ids", "types", "radius", "mass", "pos", "vel", "omega", "virial"):
        # Both parse the same decimal text into float64: identical.
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def _broken(tmp_path, how):
    path = write_dump(tmp_path / "dump.300.txt", 300, BOX, **_frame_arrays(20))
    lines = path.read_text().splitlines(keepends=True)
    if how == "truncated":
        path.write_text("".join(lines[:-5]))
    elif how == "cut_line":
        path.write_text("".join(lines[:-1]) + lines[-1][:8])
    elif how == "malformed":
        lines[12] = lines[12].replace(lines[12].split()[4], "abc", 1)
        path.write_text("".join(lines))
    elif how == "empty":
        path.write_text("")
    elif how == "nan":
        lines[12] = lines[12].replace(lines[12].split()[6], "nan", 1)
        path.write_text("".join(lines))
    elif how == "missing_column":
        path.write_text("".join(lines).replace(" sxy\n", "\n"))
    return path


@pytest.mark.parametrize("reader", ["mdanalysis", "numpy"])
@pytest.mark.parametrize("how", ["truncated", "cut_line", "malformed", "empty", "nan",
                                 "missing_column"])
def test_broken_dump_names_file_and_step(tmp_path, reader, how):
    path = _broken(tmp_path, how)
    with pytest.raises(InputFileError) as err:
        read_frame(path, reader=reader)
    assert str(path) in str(err.value) and "step 300" in str(err.value)


def test_missing_and_mislabelled(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        read_frame(tmp_path / "dump.7.txt")
    path = write_dump(tmp_path / "dump.8.txt", 9, BOX, **_frame_arrays(5))
    with pytest.raises(InputFileError, match="header says step 9"):
        read_frame(path)


def test_series_window_and_skipping(tmp_path):
    for step in (0, 100, 200, 300):
        write_dump(dump_path(tmp_path, step), step, BOX, **_frame_arrays(10, seed=step))
    _broken(tmp_path, "truncated")  # replaces step 300 with a broken file
    series = DumpSeries(tmp_path, dt=0.01, first_step=100)
    assert series.steps == [100, 200, 300]
    with pytest.raises(InputFileError, match="dump.300.txt"):
        list(series)
    series = DumpSeries(tmp_path, dt=0.01, first_step=100, skip_broken=True)
    assert [f.step for f in series] == [100, 200]
    assert list(series.dropped) == [300]
    with pytest.raises(InputFileError) as err:
        DumpSeries(tmp_path, first_step=400, last_step=500)
    assert str(tmp_path) in str(err.value) and "400 <= step <= 500" in str(err.value)
