"""The files granjet ships: deck templates and example configs (package ``granjet.inputs``).

In the repository they live in ``inputs/`` at the top; pyproject.toml maps that directory
into the package as ``granjet.inputs``, so a wheel and an editable install both carry it,
and they are read here through :mod:`importlib.resources`. A checkout put on ``sys.path``
without being installed (``PYTHONPATH=checkout``) has no ``granjet.inputs`` package; then
the checkout's ``inputs/`` is used directly.
"""

from __future__ import annotations

from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

#: the checkout (or, for an installed package, the directory above it)
REPO = Path(__file__).resolve().parents[2]


def _inputs_root() -> Traversable:
    try:
        return resources.files("granjet.inputs")
    except ModuleNotFoundError:
        return REPO / "inputs"


#: the root of the shipped inputs (a directory for any ordinary install)
INPUTS = _inputs_root()
#: the example configs, ``examples/<name>.toml``
EXAMPLES = INPUTS / "examples"


def template_source(name: str):
    """A template's text for :class:`jinja2.FunctionLoader`: None if there is none."""
    path = INPUTS.joinpath(*name.split("/"))
    try:
        text = path.read_text(encoding="utf-8")
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        return None
    return text, str(path), lambda: True


def example_names() -> list[str]:
    """Names of the shipped example configs (``granjet run NAME``), sorted."""
    return sorted(p.name[:-5] for p in EXAMPLES.iterdir() if p.name.endswith(".toml"))


def example_path(name: str) -> Traversable | None:
    """The shipped example called ``name`` (``small`` or ``small.toml``), or None."""
    stem = name[:-5] if name.endswith(".toml") else name
    if stem not in example_names():
        return None
    return EXAMPLES / f"{stem}.toml"


def examples() -> dict[str, str]:
    """Shipped example configs: name -> the first sentence of the comment they start with
    (the comment's lines joined up to its first full stop or blank comment line)."""
    out = {}
    for name in example_names():
        words = []
        for line in (EXAMPLES / f"{name}.toml").read_text(encoding="utf-8").splitlines():
            text = line.lstrip("#").strip()
            if not line.startswith("#") or not text:
                break
            words.append(text)
            if text.endswith("."):
                break
        out[name] = " ".join(words)
    return out
