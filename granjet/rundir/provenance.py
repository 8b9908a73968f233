"""What produced an output: the config, the seed and the versions of everything involved."""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
from functools import lru_cache

from granjet.version import __version__
from granjet.config.shipped import REPO


@lru_cache(maxsize=None)
def _git_commit() -> str:
    if not (REPO / "pyproject.toml").is_file() or not (REPO / ".git").exists():
        return "unknown"  # an installed package, not a checkout: no commit of ours to name
    try:
        out = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=10)
        if out.returncode != 0:
            return "unknown"
        # "+dirty": the checkout had uncommitted changes to tracked files
        status = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain",
                                 "--untracked-files=no"], capture_output=True, text=True,
                                timeout=10)
        return out.stdout.strip() + ("+dirty" if status.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def versions(engine_version: str | None = None) -> dict[str, str]:
    """Versions of granjet, Python and the libraries that shape results."""
    out = {"granjet": __version__, "granjet_commit": _git_commit(),
           "python": platform.python_version()}
    for dist in ("numpy", "scipy", "MDAnalysis", "h5py", "matplotlib", "lammps"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "not installed"
    if engine_version:
        out["engine"] = engine_version
    return out


def record(cfg, engine_version: str | None = None) -> dict:
    """The provenance block every output file carries."""
    return {"config": cfg.to_dict(), "config_toml": cfg.to_toml(), "seed": cfg.seed,
            "versions": versions(engine_version)}
