"""Messages that say what is true and what to do (issue 13, part 6), and numbers printed
with the digits their errors support."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from granjet import config
from conftest import write_record
from granjet.analysis.pipeline import analyze
from granjet.cli.commands import print_numbers
from granjet.analysis.numbers import format_error
from granjet.cli.main import build_parser

from test_analysis import make_run

SMALL = config.EXAMPLES / "small.toml"


def granjet(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "granjet.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def _one_line_error(out: subprocess.CompletedProcess) -> str:
    assert out.returncode != 0 and "Traceback" not in out.stderr, out.stderr
    assert out.stderr.count("\n") == 1, out.stderr
    return out.stderr.strip()


@pytest.mark.parametrize("spelling", ["analyze", "analyse"])
def test_analyze_of_a_config_file_says_it_wants_a_run_directory(tmp_path, spelling):
    cfg = tmp_path / "mine.toml"
    cfg.write_text(SMALL.read_text())
    text = _one_line_error(granjet(spelling, cfg))
    assert text == (f"granjet: error: {cfg}: a config file, not a run directory; simulate it "
                    f"first with `granjet run {cfg}` (which analyses it too, in runs/mine "
                    "unless --out says otherwise), then `granjet analyze RUN_DIR`")


def _finished(run_dir: Path, analysed: bool) -> Path:
    run_dir.mkdir()
    (run_dir / "config.toml").write_text(config.load(SMALL).to_toml())
    write_record(run_dir, status="complete")
    (run_dir / "summary.json").write_text(json.dumps(
        {"simulation": {}, **({"analysis": {}} if analysed else {})}))
    return run_dir


@pytest.mark.parametrize("analysed", [True, False])
def test_running_a_finished_run_again_says_it_is_complete(tmp_path, analysed):
    run_dir = _finished(tmp_path / "done", analysed)
    text = _one_line_error(granjet("run", "small", "--out", run_dir))
    assert "--resume" not in text
    if analysed:
        assert text == (
            f"granjet: error: --out {run_dir}: already holds a complete, analysed run (its "
            f"numbers are in {run_dir / 'summary.json'}); analyse it again with `granjet "
            f"analyze {run_dir}`, or simulate it again with --overwrite, or pick another --out")
    else:
        assert text == (
            f"granjet: error: --out {run_dir}: already holds a complete run, not yet "
            f"analysed; analyse it with `granjet analyze {run_dir}`, or simulate it again "
            "with --overwrite, or pick another --out")


def test_running_a_stopped_run_again_says_resume(tmp_path):
    run_dir = _finished(tmp_path / "stopped", analysed=False)
    write_record(run_dir, status="running")
    text = _one_line_error(granjet("run", "small", "--out", run_dir))
    assert f"has not finished; continue it with `granjet run --resume {run_dir}`" in text


def test_analyze_before_the_window_says_resume_it_first(tmp_path):
    run_dir = make_run(tmp_path / "early", frames=1)
    info = json.loads((run_dir / "run.json").read_text())
    info["status"] = "running"  # stopped (Ctrl-C, SIGKILL) in its transient
    (run_dir / "run.json").write_text(json.dumps(info))
    for step, path in sorted((int(p.name.split(".")[1]), p)
                             for p in (run_dir / "dumps").iterdir()):
        if step >= info["avg_start_step"]:
            path.unlink()
    (run_dir / "checkpoints").mkdir()
    (run_dir / "checkpoints" / "state.json").write_text(json.dumps({"step": 15000,
                                                                     "restart": "x"}))
    text = _one_line_error(granjet("analyze", run_dir))
    # dt 0.002, time unit D_tar/U0 = 10 d/U0: step 15000 is t = 3, the window starts at 4
    assert text == (
        f"granjet: error: run directory {run_dir}: the run stopped at t = 3 D_tar/U0 (its "
        "last checkpoint) before its averaging window, which starts at t = 4 D_tar/U0; "
        "there are no frames to analyse yet: resume it first with `granjet run --resume "
        f"{run_dir}` (which analyses it when it is done)")


def _all_help(parser) -> str:
    texts = [parser.format_help()]
    for action in parser._actions:
        if getattr(action, "choices", None) and isinstance(action.choices, dict):
            texts += [p.format_help() for p in action.choices.values()]
    return "\n".join(texts)


def test_help_has_no_raw_markup():
    text = _all_help(build_parser())
    assert "run" in text and "analyze" in text
    for markup in ("``", ":func:", ":class:", ":mod:", ":data:", ":meth:"):
        assert markup not in text, markup


@pytest.mark.parametrize("value, err, text", [
    (0.0131, 0.000316, "0.01310 +- 0.00032"),   # the example
    (49.16, 0.077, "49.160 +- 0.077"),
    (0.5335, 0.0035, "0.5335 +- 0.0035"),
    (0.0996, 0.0996, "0.10 +- 0.10"),           # the error rounds up to a new digit
    (12.3, 45.6, "12 +- 46"),
    (-0.00087, 0.0071, "-0.0009 +- 0.0071"),
    (3.4e-6, 1.23e-7, "(3.40 +- 0.12)e-06"),    # far from 1: one shared power of ten
    (1234567.0, 2345.0, "(1.2346 +- 0.0023)e+06"),
    (0.7133, float("nan"), "0.713 +- n/a"),
    (0.7133, None, "0.713 +- n/a"),
])
def test_numbers_print_the_digits_their_errors_support(value, err, text):
    assert format_error(value, err) == text


@pytest.fixture(scope="module")
def analysed_elsewhere(tmp_path_factory):
    """The synthetic run of test_analysis, analysed from its parent by a relative path."""
    import os

    parent = tmp_path_factory.mktemp("elsewhere")
    make_run(parent / "tiny")
    cwd = os.getcwd()
    os.chdir(parent)
    try:
        a = analyze("tiny", figures=False)
    finally:
        os.chdir(cwd)
    return parent / "tiny", a


def test_printed_numbers_have_two_digits_of_error(analysed_elsewhere, capsys):
    _, a = analysed_elsewhere
    print_numbers(a)
    out = capsys.readouterr().out
    pairs = re.findall(r"\(?(-?[\d.]+) \+- ([\d.]+)\)?", out)
    assert len(pairs) >= 8, out  # Psi0, T_G, divergence, vorticity, Euler rms, ...
    for value, err in pairs:
        assert len(err.replace(".", "").lstrip("0")) == 2, (err, out)  # two digits
        decimals = len(err.partition(".")[2])
        assert len(value.partition(".")[2]) == decimals, (value, err, out)  # same place


def test_summary_paths_do_not_depend_on_the_working_directory(analysed_elsewhere):
    run_dir, a = analysed_elsewhere
    summary = json.loads((run_dir / "summary.json").read_text())["analysis"]
    assert summary["fields_file"] == str(run_dir.resolve() / "fields.h5")
    assert Path(summary["fields_file"]).is_absolute()


def test_fields_file_says_its_length_unit(analysed_elsewhere):
    run_dir, _ = analysed_elsewhere
    with h5py.File(run_dir / "fields.h5") as f:
        assert f.attrs["length_unit"].startswith("d (mean grain diameter)")
        assert f.attrs["jet_width"] == 10.0
        assert "D_jet" in f.attrs["figure_length_unit"]
        assert "grain diameters d" in f["x"].attrs["long_name"]
        assert f["x"].attrs["units"] == "d"
