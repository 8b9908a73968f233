"""The Python API (granjet.Config, simulate, open_run, Run, Fields) and the README's
Python session, run as written."""

from __future__ import annotations

import json
import logging
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import granjet
from granjet import ConfigError, InputFileError
from granjet.analysis.pipeline import analyze

from test_analysis import D_JET, make_run

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """test_analysis's synthetic run (the Euler field sampled by grains), analysed."""
    run_dir = make_run(tmp_path_factory.mktemp("api") / "tiny")
    analyze(run_dir, figures=False)
    return run_dir


@pytest.fixture(scope="session")
def xarray_available():
    try:
        import xarray  # noqa: F401
    except ImportError:
        pytest.skip("xarray is not installed (optional; ./setup.sh installs it with .[test])")


def test_the_api_is_what_granjet_exports():
    assert set(granjet.__all__) >= {"Config", "simulate", "open_run", "Run", "Fields",
                                    "examples", "__version__"}
    for name in granjet.__all__:
        assert hasattr(granjet, name), name


def test_importing_granjet_loads_no_engine_plotting_or_reader():
    out = subprocess.run([sys.executable, "-c", "import sys, granjet; print(sorted(m for m in "
                          "sys.modules if m.split('.')[0] in ('matplotlib', 'lammps', "
                          "'MDAnalysis', 'h5py')))"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_config_loads_examples_overrides_and_validates():
    cfg = granjet.Config.load("small")
    assert cfg == granjet.Config.load(granjet.config.EXAMPLES / "small.toml")
    wide = cfg.replace(**{"jet.width": 14})
    assert wide.jet.width == 14.0 and cfg.jet.width == 12.0  # a copy: configs are frozen
    with pytest.raises(ConfigError, match=r"^jet.width = 1: must be in \[4, 2000\]$"):
        cfg.replace(**{"jet.width": 1})
    with pytest.raises(ConfigError, match=r"^jett.width: unknown setting \(jett is not a "):
        cfg.replace(**{"jett.width": 14})
    with pytest.raises(ConfigError, match=r"^jet.widht: unknown setting; allowed in \[jet\]"):
        cfg.replace(**{"jet.widht": 14})
    assert granjet.Config().validate() == granjet.Config()
    with pytest.raises(ConfigError, match=r"^seed = 0: must be in"):
        granjet.Config(seed=0).validate()
    assert "small" in granjet.examples()


def test_open_run_gives_config_summary_status_frames(analysed):
    run = granjet.open_run(analysed)
    assert run.path == analysed.resolve()
    assert run.config.jet.width == D_JET
    assert run.status == "analysed"
    assert run.summary["analysis"]["frames_used"] == 20
    frames = list(run.frames())
    assert len(frames) == 20 and all(f.step >= run.info["avg_start_step"] for f in frames)
    assert len(list(run.frames(window=False))) == 22  # and the two transient frames
    assert frames[0].pos.shape == (frames[0].n_atoms, 2)
    assert "analysed" in repr(run)


def test_status_follows_the_run(analysed, tmp_path):
    import shutil

    from granjet.rundir.lock import RunLock

    copy = Path(shutil.copytree(analysed, tmp_path / "copy"))
    info = json.loads((copy / "run.json").read_text())
    for status, summary, expected in (("complete", {}, "complete"),
                                      ("running", {}, "stopped"),
                                      ("prepared", {}, "prepared")):
        (copy / "run.json").write_text(json.dumps({**info, "status": status}))
        (copy / "summary.json").write_text(json.dumps(summary))
        assert granjet.open_run(copy).status == expected, status
    (copy / "run.json").write_text(json.dumps({**info, "status": "running"}))
    with RunLock(copy, "test"):
        assert granjet.open_run(copy).status == "running"


def test_open_run_of_something_else_says_what(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        granjet.open_run(tmp_path / "nothing")
    with pytest.raises(InputFileError, match=r"not a granjet run directory \(no run.json\)"):
        granjet.open_run(tmp_path)


def test_fields_have_units_and_both_length_units(analysed):
    f = granjet.open_run(analysed).fields()
    assert f.units["speed"] == "U0" and f.units["temperature"] == "rho_jet U0^2"
    assert "granular temperature" in f.long_names["temperature"]
    assert f.jet_width == D_JET
    np.testing.assert_allclose(f.x_jet, f.x / D_JET)
    np.testing.assert_allclose(f.y_jet, f.y / D_JET)
    assert f["speed"].shape == (len(f.y), len(f.x))
    assert "speed" in f and "nosuch" not in f
    with pytest.raises(KeyError, match="no such field; fields.h5 holds"):
        f["nosuch"]
    # the synthetic run is the Euler field: |u| ~ U0 far up the jet, on the axis
    top = f["speed"][np.argmin(abs(f.y - 0.9 * f.y.max())), 0]
    assert top == pytest.approx(1.0, abs=0.05)


def test_fields_to_xarray(analysed, xarray_available):
    f = granjet.open_run(analysed).fields()
    ds = f.to_xarray()
    assert ds["speed"].dims == ("y", "x") and ds["speed"].attrs["units"] == "U0"
    np.testing.assert_array_equal(ds["x"].values, f.x)
    np.testing.assert_allclose(ds["x_jet"].values, f.x / D_JET)
    assert ds["x"].attrs["units"] == "d" and ds["x_jet"].attrs["units"] == "D_jet"
    assert ds.attrs["length_unit"].startswith("d ")
    np.testing.assert_array_equal(ds["temperature"].values, f["temperature"])


def test_to_xarray_without_xarray_says_how_to_get_it(analysed, monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)  # as if not installed
    with pytest.raises(ImportError, match=r"needs xarray.*pip install xarray"):
        granjet.open_run(analysed).fields().to_xarray()


def _readme_session() -> str:
    text = (REPO / "README.md").read_text()
    section = text[text.index("### Python"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_session_mentions_every_api_name():
    code = _readme_session()
    for name in ("granjet.Config.load", ".replace(", "granjet.simulate", "granjet.open_run",
                 ".status", ".summary", ".frames()", ".fields()", ".to_xarray()"):
        assert name in code, name


@pytest.mark.lammps
@pytest.mark.slow
def test_readme_python_session_runs_as_written(tmp_path, lammps_available, xarray_available):
    out = subprocess.run([sys.executable, "-c", _readme_session()], cwd=tmp_path,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert "'small'" in lines[0] and lines[1] == "analysed"
    psi0, err, euler = map(float, lines[2].split())
    assert 35 < psi0 < 70 and err > 0 and euler == pytest.approx(54.24, abs=0.01)
    assert "granjet" in out.stderr  # the logging.basicConfig line shows granjet's messages
    run_dir = tmp_path / "runs" / "quick"
    assert (run_dir / "fields.h5").exists() and (run_dir / "summary.json").exists()


def test_library_logs_and_prints_nothing(analysed, caplog, capsys, tmp_path):
    import shutil

    copy = shutil.copytree(analysed, tmp_path / "copy")
    with caplog.at_level(logging.INFO, logger="granjet"):
        granjet.open_run(copy).analyze(figures=False)
    out, err = capsys.readouterr()
    assert out == ""
