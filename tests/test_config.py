"""The config: defaults, examples, and clear errors naming the setting."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import tomli_w

from granjet import cli
from granjet import config
from granjet.deck.prepare import run_record
from granjet.errors import ConfigError, InputFileError
from granjet.config.contact import contact
from granjet.config import derived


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


INF, NAN = float("inf"), float("nan")

BAD_VALUES = [
    # wrong types
    ({"jet": {"width": "wide"}}, "jet.width = 'wide': must be a number; must be in [4, 2000]"),
    ({"jet": {"width": True}}, "jet.width = True: must be a number"),
    ({"jet": {"width": [20.0]}}, "jet.width = [20.0]: must be a number"),
    ({"jet": {"width": {}}}, "jet.width = {}: must be a number"),
    ({"target": {"kind": 3}}, "target.kind = 3: must be a string; must be one of 'slip', 'stick'"),
    ({"seed": "12345"}, "seed = '12345': must be an integer; must be in [1, 2.14748e+09]"),
    ({"run": {"ranks": 1.5}}, "run.ranks = 1.5: must be an integer; must be in [1, 4096]"),
    ({"analysis": {"fold": "yes"}}, "analysis.fold = 'yes': must be true or false"),
    ({"jet": 3}, "jet = 3: must be a table [jet]"),
    ({"jet": [{"width": 20.0}]}, "jet = [{'width': 20.0}]: must be a table [jet]"),
    # out of range and not one of the choices
    ({"target": {"width_ratio": -1.0}}, "target.width_ratio = -1.0: must be in [0.05, 20]"),
    ({"jet": {"width": 1e6}}, "jet.width = 1000000.0: must be in [4, 2000]"),
    ({"time": {"average": 0.0}}, "time.average = 0.0: must be in (0, 100000]"),
    ({"grains": {"restitution": 1.5}}, "grains.restitution = 1.5: must be in [0.05, 1]"),
    ({"grains": {"max_overlap": 0.0}}, "grains.max_overlap = 0.0: must be in [0.0001, 0.05]"),
    ({"run": {"ranks": 0}}, "run.ranks = 0: must be in [1, 4096]"),
    ({"analysis": {"min_samples": 0}}, "analysis.min_samples = 0: must be in [1, 1e+09]"),
    ({"seed": -3}, "seed = -3: must be in [1, 2.14748e+09]"),
    ({"seed": 2**31}, "seed = 2147483648: must be in [1, 2.14748e+09]"),
    ({"target": {"kind": "sticky"}}, "target.kind = 'sticky': must be one of 'slip', 'stick'"),
    ({"run": {"engine": "LAMMPS"}}, "run.engine = 'LAMMPS': must be one of 'lammps', 'liggghts'"),
    # non-finite
    ({"time": {"average": NAN}}, "time.average = nan: must be finite; must be in (0, 100000]"),
    ({"time": {"average": INF}}, "time.average = inf: must be finite; must be in (0, 100000]"),
    ({"time": {"transient": -INF}},
     "time.transient = -inf: must be finite; must be in [0, 100000]"),
    ({"run": {"ranks": INF}}, "run.ranks = inf: must be an integer; must be in [1, 4096]"),
    # unknown keys and sections
    ({"jet": {"widht": 20}}, "jet.widht: unknown setting; allowed in [jet]: geometry, "
                             "packing_fraction, polydispersity, repeat_length, tile_length, "
                             "width"),
    ({"jet": {"packing_fraction": 0.5}},
     "jet.packing_fraction = 0.5: must be 0 (just jammed) or in [0.7, 0.845)"),
    ({"jet": {"packing_fraction": 0.845}},
     "jet.packing_fraction = 0.845: must be in [0, 0.845)"),
    ({"colour": "red"}, "colour: unknown setting; allowed in [top level]: analysis, domain"),
    ({"jets": {"width": 20.0}}, "jets: unknown setting; allowed in [top level]: analysis"),
    # contradictory settings
    ({"output": {"dump_interval": 20.0}},
     "output.dump_interval = 20: must not exceed time.average = 8, or the averaging window "
     "holds no frame"),
    ({"output": {"log_interval": 0.2}},
     "output.log_interval = 0.2: must not exceed output.dump_interval = 0.1"),
    ({"analysis": {"bin_size": 15.0}},
     "analysis.bin_size = 15: must be at most half the jet width (10 d)"),
    ({"jet": {"tile_length": 5.0}},
     "jet.tile_length = 5: the packing tile must be at least 10 d long"),
    ({"target": {"width_ratio": 0.05}, "domain": {"side": 0.25}},
     "jet.width = 20: the jet must fit in the domain, whose width is 11 d; increase domain.side"),
    ({"analysis": {"blocks": 100}},
     "analysis.blocks = 100: must be at most the number of frames in the averaging window, "
     "time.average / output.dump_interval = 80"),
    ({"target": {"thickness": 25.0}},
     "target.thickness = 25: must be less than the depth of the domain below the target, "
     "domain.below x jet.width = 25 d, or the target pokes out of the box bottom; thin the "
     "target or increase domain.below"),
    ({"output": {"checkpoint_interval": 20.0}},
     "output.checkpoint_interval = 20: must be at most the run length, time.transient + "
     "time.average = 15"),
    ({"output": {"checkpoint_interval": 0.01}},
     "output.checkpoint_interval = 0.01: must be at least output.log_interval = 0.05"),
    ({"output": {"log_interval": 1e-6}},
     "output.log_interval = 1e-06: must be at least one time step, 1.48e-05 D_tar/U0 (the "
     "time step follows from grains.max_overlap and grains.steps_per_collision)"),
    ({"run": {"engine": "liggghts", "ranks": 2}},
     "run.ranks = 2: must be 1 with run.engine = 'liggghts'"),
]


@pytest.mark.parametrize("data, message", BAD_VALUES)
def test_bad_values_name_the_setting(data, message):
    with pytest.raises(ConfigError) as err:
        config.from_dict(data)
    assert message in str(err.value)


@pytest.mark.parametrize("data, message", BAD_VALUES)
def test_bad_values_in_a_file_give_one_line_and_exit_2(tmp_path, capsys, monkeypatch, data,
                                                       message):
    # the same settings as TOML in a real file (nan and inf as TOML's own literals)
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["config", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [err.rstrip("\n")]  # one line
    assert err.startswith("granjet: error: ") and message in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_interval_of_one_step_is_allowed():
    cfg = config.load()
    step = contact(cfg).dt / cfg.time_unit
    cfg = cfg.replace(**{"output.log_interval": step})
    assert derived.steps(cfg)["log_every"] == 1


def _write(path, content):
    if content == "DIRECTORY":
        path.mkdir()
    elif content == "DANGLING":
        path.symlink_to(path.parent / "gone.toml")
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    return path


@pytest.mark.parametrize("content, error, message", [
    (None, InputFileError, "config file {path}: not found"),
    ("DIRECTORY", InputFileError, "config file {path}: is a directory, expected a TOML file"),
    ("DANGLING", InputFileError,
     "config file {path}: not found (a dangling symbolic link to {dir}/gone.toml)"),
    (b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x00binary", InputFileError,
     "config file {path}: not a text file"),
    ("[jet\nwidth = 3", InputFileError, "config file {path}: not valid TOML (Expected ']'"),
    ("[jet]\nwidth = 20.0\nwidth = 30.0\n", InputFileError,
     "config file {path}: not valid TOML (Cannot overwrite a value"),
    ("[time]\naverage = nan\n", ConfigError, "time.average = nan: must be finite"),
    ("[output]\ndump_interval = inf\n", ConfigError,
     "output.dump_interval = inf: must be finite; must be in (0, 10000]"),
    ("[domain]\ngap = -inf\n", ConfigError,
     "domain.gap = -inf: must be finite; must be in [0, 10000]"),
    ("seed = 1979-05-27\n", ConfigError, "seed = datetime.date(1979, 5, 27): must be an integer"),
])
def test_file_errors(tmp_path, content, error, message):
    path = _write(tmp_path / "c.toml", content)
    with pytest.raises(error) as err:
        config.load(path)
    assert message.format(path=path, dir=tmp_path) in str(err.value)




@pytest.fixture
def places(tmp_path):
    """Paths the command lines below refer to, made by hand (no simulation)."""
    prior = tmp_path / "prior"
    prior.mkdir()
    (prior / "config.toml").write_text(config.load().to_toml())
    # the record of a run prepared and never started (no packing made: one made-up piece)
    record = run_record(config.load(), {}, 0.84, 20.0, [dict(file="tile.0.data", n=1,
                                                             mass=1.0)])
    (prior / "run.json").write_text(json.dumps(record.to_dict()))
    not_a_run = tmp_path / "not_a_run"
    not_a_run.mkdir()
    (not_a_run / "notes.txt").write_text("hello\n")
    _write(tmp_path / "bad.toml", "x = [")
    _write(tmp_path / "nan.toml", "[time]\naverage = nan\n")
    _write(tmp_path / "thick.toml", "[target]\nthickness = 30.0\n")
    _write(tmp_path / "binary.toml", b"\xff\xfe\x00binary\x80")
    _write(tmp_path / "dangling.toml", "DANGLING")
    return dict(prior=prior, not_a_run=not_a_run, tmp=tmp_path,
                small=config.EXAMPLES / "small.toml")


def _tree(root):
    return sorted((str(p.relative_to(root)), p.is_file() and not p.is_symlink() and p.read_bytes())
                  for p in root.rglob("*"))


CLI_CASES = [
    (["run", "missing.toml"], "granjet: error: config file missing.toml: not found"),
    (["run", "bad.toml"], "granjet: error: config file bad.toml: not valid TOML"),
    (["config", "bad.toml"], "granjet: error: config file bad.toml: not valid TOML"),
    (["config", "binary.toml"], "granjet: error: config file binary.toml: not a text file"),
    (["config", "dangling.toml"],
     "granjet: error: config file dangling.toml: not found (a dangling symbolic link"),
    (["config", "{tmp}"],
     "granjet: error: config file {tmp}: is a directory, expected a TOML file"),
    (["run", "nan.toml"],
     "granjet: error: time.average = nan: must be finite; must be in (0, 100000]"),
    (["run", "thick.toml"], "granjet: error: target.thickness = 30: must be less than the depth "
                            "of the domain below the target, domain.below x jet.width = 25 d"),
    (["run", "--np", "0"], "granjet run: error: --np = 0: must be an integer >= 1"),
    (["run", "--np", "abc"], "granjet run: error: --np = 'abc': must be an integer >= 1"),
    (["run", "--np", "2", "--engine", "liggghts"],
     "granjet: error: run.ranks = 2: must be 1 with run.engine = 'liggghts'"),
    (["run", "--engine", "gromacs"],
     "granjet run: error: argument --engine: invalid choice: 'gromacs' (choose from"),
    (["run", "--out", "{prior}"],
     "granjet: error: --out {prior}: already holds a run that has not finished; continue "
     "it with `granjet run --resume {prior}`, or pass --overwrite, or pick another --out"),
    (["run", "--out", "{not_a_run}"],
     "granjet: error: --out {not_a_run}: exists and is not empty (and holds no granjet run)"),
    (["run", "--resume", "/nonexistent/run"],
     "granjet: error: --resume /nonexistent/run: not a granjet run directory (no run.json)"),
    (["run", "--resume", "{not_a_run}"],
     "granjet: error: --resume {not_a_run}: not a granjet run directory (no run.json)"),
    (["run", "{small}", "--resume", "{prior}"],
     "granjet: error: --resume {prior}: must not be combined with CONFIG; a resumed run keeps "
     "its own config.toml"),
    (["run", "--resume", "{prior}", "--engine", "liggghts", "--overwrite"],
     "granjet: error: --resume {prior}: must not be combined with --engine, --overwrite"),
    (["analyze", "{not_a_run}"],
     "granjet: error: run directory {not_a_run}: not a granjet run directory (no run.json)"),
    (["analyze", "/nonexistent/run"], "granjet: error: run directory /nonexistent/run: not found"),
    (["analyze", "{prior}"], "granjet: error: dump directory {prior}/dumps: not found"),
    (["report", "{not_a_run}"],
     "granjet: error: run directory {not_a_run}: not a granjet run directory (no run.json)"),
    (["report", "{prior}"],
     "granjet: error: fields file {prior}/fields.h5: not found (run `granjet analyze` first)"),
    (["euler", "--target-ratio", "nan"],
     "granjet euler: error: --target-ratio = nan: must be in [0.05, 20]"),
    (["euler", "--target-ratio", "0"],
     "granjet euler: error: --target-ratio = 0: must be in [0.05, 20]"),
    (["euler", "--target-ratio=-inf"],
     "granjet euler: error: --target-ratio = -inf: must be in [0.05, 20]"),
    (["euler", "--target-ratio", "abc"],
     "granjet euler: error: --target-ratio = 'abc': must be a number in [0.05, 20]"),
    ([], "granjet: error: the following arguments are required: command"),
    (["simulate"], "granjet: error: argument command: invalid choice: 'simulate'"),
]


def _granjet(argv, cwd):
    return subprocess.run([sys.executable, "-m", "granjet.cli", *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("argv, message", CLI_CASES,
                         ids=[" ".join(argv) or "no-command" for argv, _ in CLI_CASES])
def test_cli_bad_input_is_one_line_and_non_zero(places, argv, message):
    tmp = places["tmp"]
    argv = [a.format(**places) for a in argv]
    before = _tree(tmp)
    proc = _granjet(argv, tmp)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    if lines[0].startswith("usage: "):  # argparse: its (wrapped) usage, then the message
        assert all(line.startswith(("usage: ", " ")) for line in lines[:-1])
    else:
        assert len(lines) == 1
    assert lines[-1].startswith(message.format(**places))
    assert "Traceback" not in proc.stderr
    assert _tree(tmp) == before  # nothing written: no run directory, no temporary file


def test_debug_shows_the_traceback(tmp_path):
    proc = _granjet(["--debug", "config", "missing.toml"], tmp_path)
    assert proc.returncode != 0
    assert proc.stderr.startswith("Traceback (most recent call last):")
    assert "granjet.errors.InputFileError: config file missing.toml: not found" in proc.stderr
    assert list(tmp_path.iterdir()) == []
