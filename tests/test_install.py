"""A plain install simulates: the wheel built from this checkout, installed with pip into a
fresh virtual environment, runs a shipped example by name from a directory outside the
checkout.

The venv is a real one (``python -m venv``, its own pip, every dependency installed from
the wheel's metadata by pip, no access to this checkout's environment), so a template or
example missing from the wheel, or an undeclared dependency, fails here. pip reuses its
download cache (``./setup.sh`` fills it), so the install costs mostly unpacking: about a
minute, plus the small jet (about a minute on one core).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

pytestmark = [pytest.mark.install, pytest.mark.slow]


def _clean_env(**extra) -> dict:
    # nothing of this checkout's environment may leak into the installed granjet
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(extra)
    return env


def _check(cmd, **kwargs) -> subprocess.CompletedProcess:
    out = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    assert out.returncode == 0, (f"{' '.join(map(str, cmd))} failed ({out.returncode}):\n"
                                 f"{out.stdout[-3000:]}\n{out.stderr[-3000:]}")
    return out


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    _check([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out),
            str(REPO)], env=_clean_env())
    (path,) = out.glob("granjet-*.whl")
    return path


def test_wheel_ships_templates_examples_and_licence(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for template in sorted((REPO / "inputs").rglob("*.j2")) + sorted(
            (REPO / "inputs").rglob("*.toml")):
        assert f"granjet/inputs/{template.relative_to(REPO / 'inputs')}" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    meta = zipfile.ZipFile(wheel).read(
        next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert "License-Expression: MIT" in meta
    assert "Requires-Python: >=3.11" in meta
    assert "Requires-Dist: contourpy" in meta


def test_wheel_in_a_fresh_venv_runs_the_small_jet_from_elsewhere(wheel, tmp_path):
    venv = tmp_path / "venv"
    _check([sys.executable, "-m", "venv", str(venv)], env=_clean_env())
    py, granjet = venv / "bin" / "python", venv / "bin" / "granjet"
    _check([py, "-m", "pip", "install", "-q", "--disable-pip-version-check", str(wheel)],
           env=_clean_env())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # a packing cache of its own, so the installed packing template renders too
    env = _clean_env(GRANJET_CACHE=str(tmp_path / "cache"))

    where = _check([py, "-c", "import granjet, granjet.config as c; c.load(); "
                    "print(granjet.__file__); print(c.INPUTS)"], cwd=elsewhere, env=env)
    module, inputs = where.stdout.split()
    assert Path(module).is_relative_to(venv) and Path(inputs).is_relative_to(venv)

    listed = _check([granjet, "examples"], cwd=elsewhere, env=env).stdout
    assert "small" in listed and "default" in listed

    _check([granjet, "run", "small"], cwd=elsewhere, env=env)
    run_dir = elsewhere / "runs" / "small"
    summary = json.loads((run_dir / "summary.json").read_text())
    assert 0.9 < summary["simulation"]["flux_balance"] < 1.1
    assert summary["analysis"]["frames_used"] > 0
    assert (run_dir / "fields.h5").stat().st_size > 10_000
    assert summary["versions"]["granjet_commit"] == "unknown"  # not this checkout's

    api = _check([py, "-c", "import granjet; r = granjet.open_run('runs/small'); "
                  "print(r.status, r.fields()['speed'].shape == (len(r.fields().y), "
                  "len(r.fields().x)))"], cwd=elsewhere, env=env)
    assert api.stdout.split() == ["analysed", "True"]


def test_an_editable_install_maps_inputs_too(tmp_path):
    # setup.sh's install: `pip install -e .`; granjet.inputs must resolve to inputs/ here.
    # The dependencies come from this interpreter's site-packages through a .pth line
    # (a .pth inside a directory added that way is not run, so this environment's own
    # granjet install does not come along)
    import site

    venv = tmp_path / "venv"
    _check([sys.executable, "-m", "venv", str(venv)], env=_clean_env())
    py = venv / "bin" / "python"
    _check([py, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
            "-e", str(REPO)], env=_clean_env())
    purelib = _check([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     env=_clean_env()).stdout.strip()
    Path(purelib, "zz_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    out = _check([py, "-c", "import importlib.resources as r, granjet, granjet.config as c; "
                  "print(granjet.__file__); print(r.files('granjet.inputs')); "
                  "print(c.load('small').jet.width)"], cwd=tmp_path, env=_clean_env())
    module, inputs, width = out.stdout.split()
    assert Path(module) == REPO / "granjet" / "__init__.py"
    assert Path(inputs) == REPO / "inputs" and width == "12.0"
