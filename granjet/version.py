"""granjet's version (one place: the package, the wheel and every output's provenance)."""

__version__ = "0.1.0"
