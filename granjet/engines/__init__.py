"""DEM engines: LAMMPS in-process through its Python module, LIGGGHTS as a subprocess.

Each implements :class:`granjet.engines.base.Engine`; :func:`engine` gives the one a
config's ``run.engine`` names. The registry names the runner classes by module so that
importing it (the config does, for the allowed ``run.engine`` values) loads no engine.
"""

from __future__ import annotations

from importlib import import_module

from granjet.engines.base import Engine

#: ``run.engine`` name -> (module of granjet.engines, runner class)
_RUNNERS = {
    "lammps": ("lammps", "LammpsEngine"),
    "liggghts": ("liggghts", "LiggghtsEngine"),
}
#: the engines ``run.engine`` may name
NAMES = tuple(_RUNNERS)


def engine_class(name: str) -> type[Engine]:
    """The runner class of the engine ``name`` (one of :data:`NAMES`)."""
    try:
        module, cls = _RUNNERS[name]
    except KeyError:
        raise ValueError(f"engine {name!r}: unknown; one of {', '.join(NAMES)}") from None
    return getattr(import_module(f"{__name__}.{module}"), cls)


def engine(name: str) -> Engine:
    """The engine ``name`` (``"lammps"`` or ``"liggghts"``), ready to run a directory."""
    return engine_class(name)()


__all__ = ["Engine", "NAMES", "engine", "engine_class"]
