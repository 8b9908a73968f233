"""What a pip install needs: shipped examples by name, declared dependencies, one version.

The wheel itself is built, installed and run in tests/test_install.py.
"""

from __future__ import annotations

import ast
import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import granjet
from granjet import config
from granjet.config import shipped
from granjet.errors import InputFileError

REPO = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())


def test_an_example_loads_by_name_as_by_file():
    assert config.load("small") == config.load(REPO / "inputs" / "examples" / "small.toml")
    assert config.load("small.toml") == config.load("small")  # when no such file is here
    assert config.load() == config.load("default")


def test_an_unknown_name_lists_the_examples():
    with pytest.raises(InputFileError) as err:
        config.load("smal")
    assert str(err.value) == ("config file smal: not found; nor is it a shipped example "
                              "(one of: " + ", ".join(shipped.example_names()) + ")")


def test_a_file_in_the_working_directory_wins_over_an_example(tmp_path, monkeypatch):
    (tmp_path / "small").write_text("seed = 99\n[jet]\nwidth = 12.0\n")
    monkeypatch.chdir(tmp_path)
    assert config.load("small").seed == 99


def test_examples_command_lists_every_example_whole_with_its_cost(tmp_path):
    out = subprocess.run([sys.executable, "-m", "granjet.cli", "examples"], cwd=tmp_path,
                         capture_output=True, text=True, check=True).stdout
    # one entry per example: its name, then (wrapped) its description and its cost
    entries = {}
    for line in out.splitlines()[:-1]:
        if line[:1] != " ":
            name, _, text = line.partition(" ")
            entries[name] = text.strip()
        else:
            entries[name] += " " + line.strip()
    for path in sorted((REPO / "inputs" / "examples").glob("*.toml")):
        # the comment's first sentence, whole: its lines up to the first full stop
        words = []
        for line in path.read_text().splitlines():
            words.append(line.lstrip("#").strip())
            if words[-1].endswith("."):
                break
        text = entries[path.stem]
        assert text.startswith(" ".join(words)), (path, text)
        assert re.search(r"\(~[\d.]+ (min|h|days) on one core\)$", text), text


def test_config_command_takes_an_example_name_from_anywhere(tmp_path):
    out = subprocess.run([sys.executable, "-m", "granjet.cli", "config", "stick"],
                         cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0 and 'kind = "stick"' in out.stdout
    assert config.config_name("small") == "small" and config.config_name(None) == "default"


def test_templates_are_read_through_importlib_resources():
    from granjet.deck import render as decks

    text, filename, _ = shipped.template_source("lammps/feed.lmp.j2")
    assert "{{" in text and filename.endswith("feed.lmp.j2")
    assert shipped.template_source("lammps/nosuch.j2") is None
    assert "fix" in decks.lammps_deck(config.load("small"))


def _imported_top_level_names() -> set[str]:
    names = set()
    for path in (REPO / "granjet").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"granjet", "__future__"}


def test_every_imported_library_is_a_declared_dependency():
    declared = {re.split(r"[\[<>=!~ ;]", d)[0].lower().replace("_", "-")
                for d in PYPROJECT["project"]["dependencies"]}
    optional = {"xarray"}  # imported only inside Fields.to_xarray, with a clear ImportError
    owners = importlib.metadata.packages_distributions()
    missing = {}
    for name in sorted(_imported_top_level_names() - optional):
        dists = {d.lower().replace("_", "-") for d in owners.get(name, [name])}
        if not dists & declared:
            missing[name] = sorted(dists)
    assert not missing, f"imported but not in [project] dependencies: {missing}"


def test_python_version_licence_and_one_version():
    project = PYPROJECT["project"]
    assert project["requires-python"] == ">=3.11"  # tomllib
    assert project["license"] == "MIT" and (REPO / "LICENSE").is_file()
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "granjet.version.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", granjet.__version__)
