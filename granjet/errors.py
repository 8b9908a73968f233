"""The errors granjet raises on purpose.

Every error a user can cause (a bad setting, a missing file, an engine failure) is a
:class:`GranjetError`; the CLI prints its message on one line and exits non-zero.
Anything else is a bug and keeps its traceback.

A message that names an argument of the function the user called spells it with
:func:`arg`: read from Python it is the argument's name (``out``), printed by the command
line it is the flag that sets it (``--out``, :meth:`GranjetError.render`).
"""

from __future__ import annotations

import signal

#: delimits an argument's name in a message (see :func:`arg`)
_ARG = "\x1f"


def arg(name: str) -> str:
    """``name``, a keyword argument of the library call, marked inside an error message."""
    return f"{_ARG}{name}{_ARG}"


class GranjetError(Exception):
    """Base class: a message meant for the user, printed without a traceback."""

    exit_code = 2

    def render(self, names: dict[str, str] | None = None) -> str:
        """The message with each argument (:func:`arg`) spelled as ``names`` says (the
        command line's flags), or as the library's own argument name."""
        parts = super().__str__().split(_ARG)
        names = names or {}
        return "".join(names.get(p, p) if k % 2 else p for k, p in enumerate(parts))

    def __str__(self) -> str:
        return self.render()


class ConfigError(GranjetError):
    """A setting is missing, unknown, of the wrong type or out of range.

    The message names the setting's dotted key, the value and what is allowed, e.g.
    ``target.width_ratio = -1.0: must be > 0``.
    """


class InputFileError(GranjetError):
    """A file granjet must read is missing, unreadable, truncated or malformed."""


class OutputError(GranjetError):
    """An output file cannot be written (a full disk, a read-only directory).

    The message names the file; the previous version of it, if any, is kept.
    ``disk_full`` says whether the write failed for want of space.
    """

    exit_code = 4

    def __init__(self, message, disk_full: bool = False):
        super().__init__(message)
        self.disk_full = disk_full


class Stopped(KeyboardInterrupt):
    """A run stopped on request (Ctrl-C, or SIGTERM from a scheduler), after a checkpoint.

    A KeyboardInterrupt, so that code which handles Ctrl-C handles it too. The CLI exits
    with 128 + ``signum`` (130 for SIGINT, 143 for SIGTERM), as a shell does.
    ``told``: the engine driver has already said where it stopped and how to resume.
    """

    def __init__(self, signum: int, told: bool = False):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.told = told


class EngineError(GranjetError):
    """A DEM engine failed.

    Parameters
    ----------
    stage : str
        What granjet was doing (``"packing"``, ``"setup"``, ``"run"``, ...).
    command : str
        The engine command or command line that failed.
    message : str
        The engine's own last message.
    run_dir : str or None
        The run directory, which is kept for inspection.
    exit_code : int or None
        The engine's exit code when it ran as a subprocess.
    """

    exit_code = 3

    def __init__(self, stage, command, message, run_dir=None, returncode=None):
        self.stage = stage
        self.command = command
        self.engine_message = message
        self.run_dir = None if run_dir is None else str(run_dir)
        self.returncode = returncode
        parts = [f"engine failed during {stage}: {message.strip()}", f"command: {command}"]
        if returncode is not None:
            parts.append(f"exit code {returncode}")
        if run_dir is not None:
            parts.append(f"run directory kept: {run_dir}")
        super().__init__("; ".join(parts))
