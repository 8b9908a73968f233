"""What both engine drivers do with a run directory's checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

from ..atomic import write_text_atomic
from ..errors import GranjetError


def load_state(run_dir: Path, engine: str) -> dict:
    """The state of the last checkpoint in ``run_dir``, written by ``engine``."""
    path = Path(run_dir) / "checkpoints" / "state.json"
    if not path.exists():
        raise GranjetError(f"--resume {run_dir}: no checkpoint yet "
                           f"({path} is missing); start the run again without --resume")
    try:
        state = json.loads(path.read_text())
    except (json.JSONDecodeError, OSError) as exc:
        raise GranjetError(f"checkpoint state {path}: unreadable ({exc})") from None
    if state.get("engine", "lammps") != engine:
        raise GranjetError(f"checkpoint {path} was written by {state.get('engine', 'lammps')}, "
                           f"not {engine}; resume it with the engine that wrote it")
    if not (Path(run_dir) / "checkpoints" / state["restart"]).exists():
        raise GranjetError(f"checkpoint {state['restart']} named by {path} is missing")
    return state


def truncate_after(run_dir: Path, step: int) -> None:
    """Forget the ledger rows and dumps a stopped run wrote after its last checkpoint."""
    run_dir = Path(run_dir)
    ledger = run_dir / "ledger.csv"
    if ledger.exists():
        lines = ledger.read_text().splitlines(keepends=True)
        keep = [lines[0]] + [ln for ln in lines[1:] if ln.split(",")[0].isdigit()
                             and int(ln.split(",")[0]) <= step]
        write_text_atomic(ledger, "".join(keep))
    for dump in (run_dir / "dumps").glob("dump.*.txt"):
        if int(dump.name.split(".")[1]) > step:
            dump.unlink()
