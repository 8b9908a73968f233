"""granjet's messages go through :mod:`logging`, to the logger ``"granjet"``.

The library only logs; it installs no handler (a notebook decides what it sees, e.g.
``logging.basicConfig(level=logging.INFO)``). The ``granjet`` command installs
:func:`cli_handler`, which prints each message to stderr as ``granjet: MESSAGE`` (on rank 0
alone when an MPI launcher started several granjet processes: :func:`silence`).
"""

from __future__ import annotations

import logging
import sys

logger = logging.getLogger("granjet")


def info(msg: str) -> None:
    """Progress: what granjet is doing now (a ``progress`` callback of the library)."""
    logger.info(msg)


def warning(msg: str) -> None:
    logger.warning(msg)


class _Stderr(logging.StreamHandler):
    """A stream handler on whatever ``sys.stderr`` is at the time of each message (so
    pytest's capture and a redirected stderr both see the messages)."""

    def __init__(self):
        super().__init__()

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


class _Formatter(logging.Formatter):
    def format(self, record):
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            text = f"warning: {text}"
        return f"granjet: {text}"


def cli_handler() -> logging.Handler:
    """Install (once) the handler that prints ``granjet: MESSAGE`` lines on stderr."""
    for handler in logger.handlers:
        if isinstance(handler, _Stderr):
            return handler
    handler = _Stderr()
    handler.setFormatter(_Formatter())
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    return handler


def silence() -> None:
    """Print no messages at all: granjet under an MPI launcher, on every rank but 0."""
    if not any(isinstance(h, logging.NullHandler) for h in logger.handlers):
        logger.addHandler(logging.NullHandler())
    logger.propagate = False
