"""The engine registry: every ``run.engine`` value names a runner implementing Engine."""

import pytest

from granjet import config, engines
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
