"""The ``granjet`` command: argument parsing (:mod:`.main`) and printing
(:mod:`.commands`) only; every subcommand calls the library."""

from granjet.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
