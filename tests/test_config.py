"""The config: defaults, examples, and clear errors naming the setting."""

from __future__ import annotations

import subprocess
import sys

import pytest

from granjet import config
from granjet.errors import ConfigError, InputFileError


def test_default_and_examples_load():
    cfg = config.load()
    assert cfg.jet.width == 20.0 and cfg.target.kind == "slip"
    for path in sorted(config.EXAMPLES.glob("*.toml")):
        config.load(path)  # every shipped example is valid


def test_round_trip_through_toml(tmp_path):
    cfg = config.load().replace(**{"target.kind": "stick", "jet.width": 16.0})
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml())
    assert config.load(path) == cfg


@pytest.mark.parametrize("data, message", [
    ({"target": {"width_ratio": -1.0}}, "target.width_ratio = -1.0: must be in [0.05, 20]"),
    ({"target": {"kind": "sticky"}}, "target.kind = 'sticky': must be one of 'slip', 'stick'"),
    ({"jet": {"widht": 20}}, "jet.widht: unknown setting"),
    ({"colour": "red"}, "colour: unknown setting"),
    ({"jet": {"width": "wide"}}, "jet.width = 'wide': must be a number"),
    ({"jet": {"width": True}}, "jet.width = True: must be a number"),
    ({"time": {"average": float("nan")}}, "time.average = nan: must be finite"),
    ({"time": {"average": float("inf")}}, "time.average = inf: must be finite"),
    ({"time": {"average": 0.0}}, "time.average = 0.0: must be in (0, 100000]"),
    ({"grains": {"restitution": 1.5}}, "grains.restitution = 1.5: must be in [0.05, 1]"),
    ({"run": {"ranks": 0}}, "run.ranks = 0: must be in [1, 4096]"),
    ({"run": {"ranks": 1.5}}, "run.ranks = 1.5: must be an integer"),
    ({"seed": -3}, "seed = -3: must be in [1, 2.14748e+09]"),
    ({"jet": 3}, "jet = 3: must be a table [jet]"),
    ({"analysis": {"fold": "yes"}}, "analysis.fold = 'yes': must be true or false"),
    ({"output": {"dump_interval": 20.0}}, "output.dump_interval = 20: must not exceed time.average"),
    ({"analysis": {"bin_size": 15.0}}, "analysis.bin_size = 15: must be at most half the jet width"),
    ({"jet": {"tile_length": 5.0}}, "jet.tile_length = 5: the packing tile must be at least 10 d"),
])
def test_bad_values_name_the_setting(data, message):
    with pytest.raises(ConfigError) as err:
        config.from_dict(data)
    assert message in str(err.value)


def test_file_errors(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        config.load(tmp_path / "missing.toml")
    with pytest.raises(InputFileError, match="is a directory"):
        config.load(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text("[jet\nwidth = 3")
    with pytest.raises(InputFileError, match="not valid TOML"):
        config.load(bad)


@pytest.mark.parametrize("argv, needle", [
    (["run", "missing.toml"], "config file missing.toml: not found"),
    (["run", "--np", "0"], "--np = 0: must be an integer >= 1"),
    (["run", "--engine", "gromacs"], "invalid choice: 'gromacs'"),
    (["config", "BADTOML"], "not valid TOML"),
    (["run", "--resume", "/nonexistent/run"], "not a granjet run directory"),
])
def test_cli_bad_input_is_one_line_and_non_zero(tmp_path, argv, needle):
    if argv[-1] == "BADTOML":
        bad = tmp_path / "b.toml"
        bad.write_text("x = [")
        argv = argv[:-1] + [str(bad)]
    proc = subprocess.run([sys.executable, "-m", "granjet.cli", *argv], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "runs").exists()  # nothing half-written
