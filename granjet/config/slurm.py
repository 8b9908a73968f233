"""How a sweep's points are submitted to Slurm: the ``[slurm]`` section of a config file.

These settings say where and how long the jobs run, not what they compute: they are no
part of :class:`granjet.config.Config` (a run's ``config.toml`` does not carry them, and a
config file with a ``[slurm]`` section loads as the same run without one). The sweep's
flags (``--partition``, ``--time``, ...) override the file's values.

.. code-block:: toml

    [slurm]
    partition = "short"
    time = "12:00:00"       # each allocation's limit (sbatch --time)
    account = "myproject"
    ntasks = 1              # MPI ranks per point (srun starts them)
    mpi = "pmi2"            # srun --mpi (default: the site's MpiDefault)
    signal = 300            # SIGTERM this many seconds before the limit: checkpoint, requeue
    max_requeues = 20       # allocations a point may take after its first
    extra = ["--mem-per-cpu=2G", "--qos=normal"]   # more #SBATCH lines
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from granjet.errors import ConfigError

#: sbatch's --time forms: minutes, minutes:seconds, hours:minutes:seconds, days-hours,
#: days-hours:minutes, days-hours:minutes:seconds
_TIME = re.compile(r"^(\d+-)?\d+(:\d+){0,2}$|^\d+-\d+$")


@dataclass(frozen=True)
class SlurmOptions:
    """Scheduler settings of a submitted sweep (see the module)."""

    partition: str = ""
    time: str = "24:00:00"
    account: str = ""
    ntasks: int = 1
    mpi: str = ""
    signal: int = 300
    max_requeues: int = 20
    extra: tuple[str, ...] = field(default_factory=tuple)

    def sbatch_lines(self) -> list[str]:
        """The #SBATCH options every job of the sweep shares (not --time, --ntasks)."""
        lines = []
        if self.partition:
            lines.append(f"--partition={self.partition}")
        if self.account:
            lines.append(f"--account={self.account}")
        return lines + [e if e.startswith("-") else f"--{e}" for e in self.extra]


def check(name: str, value, where: str = "[slurm]"):
    """``value`` of setting ``name``, validated, or a ConfigError naming it."""
    known = {f.name for f in fields(SlurmOptions)}
    if name not in known:
        raise ConfigError(f"{where} {name}: unknown setting; allowed: {', '.join(sorted(known))}")
    if name in ("partition", "account", "mpi"):
        if not isinstance(value, str) or not re.fullmatch(r"[\w.,-]*", value):
            raise ConfigError(f"{where} {name} = {value!r}: must be a {name} name (letters, "
                              "digits, _ . , -)")
        return value
    if name == "time":
        if not isinstance(value, str) or not _TIME.match(value):
            raise ConfigError(f"{where} time = {value!r}: must be a Slurm time limit: MINUTES, "
                              "HH:MM:SS or D-HH:MM:SS (e.g. \"12:00:00\")")
        return value
    if name == "extra":
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, str) and v.strip() and "\n" not in v for v in value):
            raise ConfigError(f"{where} extra = {value!r}: must be a list of sbatch options, "
                              "one line each (e.g. [\"--mem-per-cpu=2G\"])")
        return tuple(v.strip() for v in value)
    lowest = {"ntasks": 1, "signal": 10, "max_requeues": 0}[name]
    if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
        raise ConfigError(f"{where} {name} = {value!r}: must be an integer >= {lowest}")
    return value


def from_file(path) -> SlurmOptions:
    """The ``[slurm]`` section of the TOML file ``path`` (defaults where absent)."""
    if path is None:
        return SlurmOptions()
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8")).get("slurm", {})
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return SlurmOptions()  # config.load says what is wrong with the file
    if not isinstance(data, dict):
        raise ConfigError(f"slurm = {data!r}: must be a table [slurm]")
    return SlurmOptions(**{k: check(k, v) for k, v in data.items()})


def merged(options: SlurmOptions, **flags) -> SlurmOptions:
    """``options`` with the flags that were given (not None) in place of its values."""
    given = {k: check(k, v, where=f"--{k.replace('_', '-')}") for k, v in flags.items()
             if v is not None and v != []}
    return replace(options, **given)
