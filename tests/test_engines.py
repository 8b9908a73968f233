"""The engine registry: every ``run.engine`` value names a runner implementing Engine."""

import pytest

from granjet import config
from granjet import engines
from granjet.engines.base import Engine


def test_every_allowed_engine_has_a_runner():
    assert setting_choices() == engines.NAMES
    for name in engines.NAMES:
        runner = engines.engine(name)
        assert isinstance(runner, Engine)
        assert runner.name == name


def setting_choices():
    return config.setting("run.engine").metadata["choices"]


def test_mpi_support_is_declared():
    assert engines.engine("lammps").supports_mpi
    assert not engines.engine("liggghts").supports_mpi


def test_an_unknown_engine_is_refused_naming_the_known_ones():
    with pytest.raises(ValueError, match="lammps, liggghts"):
        engines.engine("gromacs")


def test_the_interface_is_abstract():
    with pytest.raises(TypeError):
        Engine()


def test_every_import_in_a_function_resolves():
    """Imports deferred into functions (to keep engines and plotting out of start-up) are
    not run by importing the module: check each names a module or name that exists."""
    import ast
    import importlib
    import importlib.util
    from pathlib import Path

    import granjet

    root = Path(granjet.__file__).parent
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        package = module if parts[-1] == "__init__" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                target = importlib.util.resolve_name("." * node.level + (node.module or ""),
                                                     package)
                mod = importlib.import_module(target)
                for alias in node.names:
                    assert hasattr(mod, alias.name) or importlib.util.find_spec(
                        f"{target}.{alias.name}"), f"{path}:{node.lineno}: {target}.{alias.name}"
