"""Broken files give one clear error naming the file; failed writes keep the old file.

No simulation: the run directories are the synthetic ones of test_analysis.py, and the
broken files are cut, garbled or hand-made from good ones.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from granjet.analysis.pipeline import analyze, load_analysis, load_run_info, update_summary
from granjet.analysis.report import report
from granjet.files import write_json_atomic
from granjet.fields.dumps import dump_path, read_frame
from granjet.errors import InputFileError, OutputError
from granjet.fields.h5io import read_fields, write_fields
from granjet.rundir.summary import simulation_summary
from granjet import rundir
from test_analysis import EVERY, START, make_run

ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
DISK_FULL = "the disk is full (No space left on device); the previous version of the file, " \
            "if any, is kept"


def _granjet(*argv, cwd):
    return subprocess.run([sys.executable, "-m", "granjet.cli", *map(str, argv)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def _one_line_error(proc, message):
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.splitlines()) == 1
    assert proc.stderr.startswith(f"granjet: error: {message}")


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """A synthetic run, analysed, with one figure: the good files the tests break."""
    run_dir = make_run(tmp_path_factory.mktemp("good") / "run", frames=8)
    analyze(run_dir, figures=False)
    report(run_dir, only=["temperature"])
    return run_dir


def _bare_run(tmp_path, source):
    """A run directory with source's config.toml and run.json only (enough for report)."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    for name in ("config.toml", "run.json"):
        shutil.copy(source / name, run_dir / name)
    return run_dir


# -- fields.h5 ----------------------------------------------------------------------------

def _break_fields(path, good, how):
    if how == "truncated":
        data = good.read_bytes()
        path.write_bytes(data[:len(data) // 2])
    elif how == "garbage":
        path.write_bytes(np.random.default_rng(1).bytes(4096))
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "not_granjet":
        with h5py.File(path, "w") as f:
            f["temperature"] = np.zeros((3, 4))
    elif how == "no_x":
        with h5py.File(path, "w") as f:
            f.attrs["granjet_fields_format"] = 1
            f["y"] = np.arange(3.0)
            f["speed"] = np.zeros((3, 4))


FIELDS_CASES = [
    ("truncated", "cannot be read: truncated, corrupt or not HDF5 (Unable to synchronously "
                  "open file (truncated file: eof = "),
    ("garbage", "cannot be read: truncated, corrupt or not HDF5 (Unable to synchronously open "
                "file (file signature not found))"),
    ("empty", "cannot be read: truncated, corrupt or not HDF5 (Unable to synchronously open "
              "file (file signature not found))"),
    ("not_granjet", "not a granjet fields.h5 (no granjet_fields_format attribute)"),
    ("no_x", "no dataset x; truncated or not written by granjet"),
]


@pytest.mark.parametrize("how, message", FIELDS_CASES)
def test_broken_fields_file_is_named(analysed, tmp_path, how, message):
    path = tmp_path / "fields.h5"
    _break_fields(path, analysed / "fields.h5", how)
    with pytest.raises(InputFileError) as err:
        read_fields(path)
    assert str(err.value).startswith(f"fields file {path}: {message}")


@pytest.mark.parametrize("how, message", FIELDS_CASES)
def test_report_of_a_broken_fields_file(analysed, tmp_path, how, message):
    run_dir = _bare_run(tmp_path, analysed)
    _break_fields(run_dir / "fields.h5", analysed / "fields.h5", how)
    proc = _granjet("report", run_dir, cwd=tmp_path)
    _one_line_error(proc, f"fields file {run_dir / 'fields.h5'}: {message}")
    assert proc.stdout == ""
    assert not (run_dir / "figures").exists()


# -- run.json, summary.json, ledger.csv ----------------------------------------------------

def _break_json(path, how):
    text = path.read_text()
    if how == "truncated":
        path.write_text(text[:len(text) // 2])
    elif how == "garbage":
        path.write_bytes(b"\x89\xff\xfe" + np.random.default_rng(2).bytes(200))
    elif how == "array":
        path.write_text("[1, 2, 3]\n")
    elif how == "directory":
        path.unlink()
        path.mkdir()


JSON_CASES = [
    ("truncated", "not valid JSON, truncated or corrupt ("),  # then json's reason
    ("garbage", "not valid JSON, truncated or corrupt ('utf-8' codec can't decode byte 0x89"),
    ("array", "must hold a JSON object"),
    ("directory", "cannot be read (Is a directory)"),
]


@pytest.mark.parametrize("how, message", JSON_CASES)
def test_broken_run_json_is_named(analysed, tmp_path, how, message):
    run_dir = _bare_run(tmp_path, analysed)
    path = run_dir / "run.json"
    _break_json(path, how)
    with pytest.raises(InputFileError) as err:
        load_run_info(run_dir)
    assert str(err.value).startswith(f"run file {path}: {message}")


def test_run_json_without_a_key(analysed, tmp_path):
    run_dir = _bare_run(tmp_path, analysed)
    info = json.loads((run_dir / "run.json").read_text())
    del info["dt"], info["box"]
    (run_dir / "run.json").write_text(json.dumps(info))
    with pytest.raises(InputFileError) as err:
        load_run_info(run_dir)
    assert str(err.value) == f"run file {run_dir / 'run.json'}: missing key(s) dt, box"


@pytest.mark.parametrize("command", ["analyze", "report"])
def test_cli_with_a_truncated_run_json(analysed, tmp_path, command):
    run_dir = _bare_run(tmp_path, analysed)
    _break_json(run_dir / "run.json", "truncated")
    proc = _granjet(command, run_dir, cwd=tmp_path)
    _one_line_error(proc, f"run file {run_dir / 'run.json'}: not valid JSON, truncated or "
                          "corrupt (Unterminated string starting at")
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.toml", "run.json"]


@pytest.mark.parametrize("how, message", JSON_CASES)
def test_broken_summary_json_is_named_and_kept(analysed, tmp_path, how, message):
    run_dir = _bare_run(tmp_path, analysed)
    path = run_dir / "summary.json"
    shutil.copy(analysed / "summary.json", path)
    _break_json(path, how)
    before = sorted(os.listdir(run_dir))
    for call in (lambda: update_summary(path, {"psi0_deg": 1.0}),
                 lambda: load_analysis(run_dir)):
        with pytest.raises(InputFileError) as err:
            call()
        assert str(err.value).startswith(f"summary file {path}: {message}")
    assert sorted(os.listdir(run_dir)) == before
    if how == "array":
        assert path.read_text() == "[1, 2, 3]\n"  # not replaced


def test_simulation_summary_with_a_truncated_run_json(analysed, tmp_path):
    # granjet/run.py reads run.json through granjet.files.read_json
    run_dir = _bare_run(tmp_path, analysed)
    _break_json(run_dir / "run.json", "truncated")
    with pytest.raises(InputFileError) as err:
        simulation_summary(run_dir)
    assert str(err.value).startswith(f"run file {run_dir / 'run.json'}: not valid JSON, "
                                     "truncated or corrupt (Unterminated string starting at")


def _ledger(path, how):
    from granjet.rundir import LEDGER_COLUMNS

    header = ",".join(LEDGER_COLUMNS)
    row = ",".join(str(float(k)) for k in range(len(LEDGER_COLUMNS)))
    text = {"truncated": f"{header}\n{row}\n{row[:9]}",
            "header_only": f"{header}\n",
            "other_csv": "a,b\n1,2\n",
            "zero_bytes": "",
            "junk_value": f"{header}\n{row}\n{row.replace('3.0', 'abc')}\n"}.get(how)
    if how == "garbage":
        path.write_bytes(b"\x89\xff" + np.random.default_rng(3).bytes(300))
    else:
        path.write_text(text)


@pytest.mark.filterwarnings("ignore::UserWarning")  # genfromtxt: "Empty input file"
@pytest.mark.parametrize("how, message", [
    ("truncated", "unreadable (Some errors were detected"),
    ("garbage", "unreadable ('utf-8' codec can't decode byte 0x89"),
    ("header_only", "empty or not a granjet ledger"),
    ("other_csv", "empty or not a granjet ledger"),
])
def test_broken_ledger_is_named(tmp_path, how, message):
    _ledger(tmp_path / "ledger.csv", how)
    with pytest.raises(InputFileError) as err:
        rundir.read_ledger(tmp_path)
    assert str(err.value).startswith(f"ledger {tmp_path / 'ledger.csv'}: {message}")


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("how", ["zero_bytes", "junk_value", "truncated"])
def test_broken_ledger_is_named_on_one_line(tmp_path, how):
    _ledger(tmp_path / "ledger.csv", how)
    with pytest.raises(InputFileError) as err:
        rundir.read_ledger(tmp_path)
    assert str(err.value).startswith(f"ledger {tmp_path / 'ledger.csv'}: ")
    assert "\n" not in str(err.value)


# -- dumps ----------------------------------------------------------------------------------

def _break_dump(path, how):
    lines = path.read_text().splitlines(keepends=True)
    if how == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[:len(data) // 2])
    elif how == "missing_atom":
        del lines[20]
        path.write_text("".join(lines))
    elif how == "junk":
        lines[20] = "garbage ### !!\n"
        path.write_text("".join(lines))
    elif how == "zero_bytes":
        path.write_bytes(b"")


DUMP_CASES = {  # how -> what the error says, by reader
    "truncated": {"mdanalysis": "truncated (fewer lines than the header's atom count)",
                  "numpy": "truncated or malformed (atom lines: the number of columns changed "
                           "from 12 to"},
    "missing_atom": {"mdanalysis": "truncated (fewer lines than the header's atom count)",
                     "numpy": "truncated or malformed (expected"},
    "junk": {"mdanalysis": "truncated or malformed (invalid literal for int() with base 10: "
                           "'garbage')",
             "numpy": "truncated or malformed (atom lines: the number of columns changed "
                      "from 12 to 1 at row 12)"},  # '#' starts a comment
    "zero_bytes": {"mdanalysis": "empty (0 bytes)", "numpy": "empty (0 bytes)"},
}
BROKEN_STEPS = {START + EVERY: "truncated", START + 3 * EVERY: "missing_atom",
                START + 5 * EVERY: "junk", START + 7 * EVERY: "zero_bytes"}


@pytest.fixture(scope="module")
def broken_run(tmp_path_factory):
    """Ten frames in the window, four of them broken in four ways."""
    run_dir = make_run(tmp_path_factory.mktemp("broken") / "run", frames=10)
    for step, how in BROKEN_STEPS.items():
        _break_dump(dump_path(run_dir / "dumps", step), how)
    return run_dir


@pytest.mark.parametrize("reader", ["mdanalysis", "numpy"])
@pytest.mark.parametrize("step, how", sorted(BROKEN_STEPS.items()))
def test_broken_dump_names_file_and_step(broken_run, reader, step, how):
    path = dump_path(broken_run / "dumps", step)
    with pytest.raises(InputFileError) as err:
        read_frame(path, reader=reader)
    assert str(err.value).startswith(
        f"dump file {path} (frame at step {step}): {DUMP_CASES[how][reader]}")


def test_analyze_stops_at_the_first_broken_frame(broken_run, tmp_path):
    run_dir = shutil.copytree(broken_run, tmp_path / "run")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    summary = (run_dir / "summary.json").read_bytes()
    proc = _granjet("analyze", run_dir, cwd=cwd)
    step = START + EVERY
    _one_line_error(proc, f"dump file {dump_path(run_dir / 'dumps', step)} (frame at step "
                          f"{step}): truncated (fewer lines than the header's atom count)")
    assert not (run_dir / "fields.h5").exists()
    assert (run_dir / "summary.json").read_bytes() == summary
    assert list(cwd.iterdir()) == []


def test_analyze_complete_frames_says_what_it_dropped(broken_run, tmp_path):
    proc = _granjet("analyze", broken_run, "--complete-frames", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "frames used          : 6 of 10 in the window (dropped 4)\n" in proc.stdout
    steps = ", ".join(str(s) for s in sorted(BROKEN_STEPS))
    assert f"dropped              : 4 broken frame(s): steps {steps}\n" in proc.stdout
    s = json.loads((broken_run / "summary.json").read_text())["analysis"]
    assert s["frames_dropped"] == 4 and s["dropped_steps"] == sorted(BROKEN_STEPS)


def test_all_frames_broken(tmp_path):
    run_dir = make_run(tmp_path / "run", frames=3)
    for k in range(3):
        dump_path(run_dir / "dumps", START + k * EVERY).write_bytes(b"")
    with pytest.raises(InputFileError) as err:
        analyze(run_dir, complete_frames=True, figures=False)
    first = dump_path(run_dir / "dumps", START)
    assert str(err.value) == (
        f"dump directory {run_dir / 'dumps'}: all 3 frames in the window are broken; the "
        f"first, at step {START}: dump file {first} (frame at step {START}): empty (0 bytes)")


# -- failed writes keep the old file --------------------------------------------------------

def _fail_after(monkeypatch, owner, name, calls, action=None):
    """Make owner.name raise ENOSPC from its (calls + 1)-th call on; action runs first."""
    real = getattr(owner, name)
    count = [0]

    def patched(*args, **kwargs):
        count[0] += 1
        if count[0] > calls:
            if action:
                action(*args, **kwargs)
            raise ENOSPC
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, patched)


@pytest.mark.parametrize("calls", [0, 1, 4])
def test_fields_write_failing_half_way_keeps_the_old_file(tmp_path, monkeypatch, calls):
    path = tmp_path / "fields.h5"
    x, y = np.arange(4.0), np.arange(3.0)
    write_fields(path, x, y, {"speed": np.ones((3, 4))}, attrs={"seed": 1})
    old = path.read_bytes()
    _fail_after(monkeypatch, h5py.Group, "create_dataset", calls)
    with pytest.raises(OutputError) as err:
        write_fields(path, x, y, {f"f{k}": np.zeros((3, 4)) for k in range(5)},
                     attrs={"seed": 2})
    assert str(err.value) == f"cannot write {path}: {DISK_FULL}"
    assert path.read_bytes() == old
    assert os.listdir(tmp_path) == ["fields.h5"]


def test_analyze_failing_on_fields_h5_keeps_fields_and_summary(analysed, monkeypatch):
    old = {name: (analysed / name).read_bytes() for name in ("fields.h5", "summary.json")}
    listing = sorted(os.listdir(analysed))
    _fail_after(monkeypatch, h5py.Group, "create_dataset", 10)
    with pytest.raises(OutputError) as err:
        analyze(analysed, figures=False)
    assert str(err.value) == f"cannot write {analysed / 'fields.h5'}: {DISK_FULL}"
    assert {name: (analysed / name).read_bytes() for name in old} == old
    assert sorted(os.listdir(analysed)) == listing


def _write_half(path, text, *args, **kwargs):
    with open(path, "w") as f:
        f.write(text[:len(text) // 2])


@pytest.mark.parametrize("how", ["write_json_atomic", "update_summary"])
def test_summary_write_failing_half_way_keeps_the_old_file(analysed, tmp_path, monkeypatch,
                                                            how):
    import pathlib

    path = tmp_path / "summary.json"
    shutil.copy(analysed / "summary.json", path)
    old = path.read_bytes()
    _fail_after(monkeypatch, pathlib.Path, "write_text", 0, action=_write_half)
    with pytest.raises(OutputError) as err:
        if how == "write_json_atomic":
            write_json_atomic(path, {"analysis": {"psi0_deg": 1.0}})
        else:
            update_summary(path, {"psi0_deg": 1.0})
    assert str(err.value) == f"cannot write {path}: {DISK_FULL}"
    assert path.read_bytes() == old
    assert os.listdir(tmp_path) == ["summary.json"]


def test_figure_write_failing_half_way_keeps_the_old_figure(analysed, monkeypatch):
    from matplotlib.figure import Figure

    figures = analysed / "figures"
    old = (figures / "temperature.png").read_bytes()
    listing = sorted(os.listdir(figures))

    def half_png(fig, fname, *args, **kwargs):
        with open(fname, "wb") as f:
            f.write(old[:len(old) // 2])

    _fail_after(monkeypatch, Figure, "savefig", 0, action=half_png)
    with pytest.raises(OutputError) as err:
        report(analysed, only=["temperature"])
    assert str(err.value) == f"cannot write {figures / 'temperature.png'}: {DISK_FULL}"
    assert (figures / "temperature.png").read_bytes() == old
    assert sorted(os.listdir(figures)) == listing
