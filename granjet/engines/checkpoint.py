"""What both engine drivers do with a run directory's checkpoints.

A run directory's ``checkpoints/state.json`` names the last good restart file and the
driver's state at that step (tiles fed, inserted mass, timers). It is written atomically,
and only after the restart file it names is complete, so a run killed at any moment
resumes from a consistent checkpoint: :func:`truncate_after` then drops whatever the
killed run wrote after it (ledger rows, dump frames).
"""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

from granjet.fields.dumps import parse_name
from granjet.files import write_text_atomic
from granjet.errors import EngineError, GranjetError, InputFileError, OutputError, arg
from granjet.rundir import CHECKPOINTS_DIR, DUMPS_DIR, LEDGER_FILE, STATE_FILE, TARGET_FILE

# what LAMMPS and LIGGGHTS print when a write fails for want of space
_FULL_DISK_MESSAGES = ("No space left on device", "Disk full", "I/O error while writing")


def load_state(run_dir: Path, engine: str) -> dict:
    """The state of the last checkpoint in ``run_dir``, written by ``engine``."""
    path = Path(run_dir) / CHECKPOINTS_DIR / STATE_FILE
    if not path.exists():
        raise GranjetError(f"{arg('resume')} {run_dir}: no checkpoint yet ({path} is missing)")
    try:
        state = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        raise InputFileError(f"checkpoint state {path}: unreadable ({exc}); start the run "
                             "over with --overwrite") from None
    if not isinstance(state, dict) or not {"step", "restart"} <= set(state):
        raise InputFileError(f"checkpoint state {path}: not a granjet checkpoint state; "
                             "start the run over with --overwrite")
    if state.get("engine", "lammps") != engine:
        raise GranjetError(f"checkpoint {path} was written by {state.get('engine', 'lammps')}, "
                           f"not {engine}; resume it with the engine that wrote it")
    if not (Path(run_dir) / CHECKPOINTS_DIR / str(state["restart"])).exists():
        raise InputFileError(f"checkpoint {state['restart']} named by {path} is missing; "
                             "start the run over with --overwrite")
    return state


def has_checkpoint(run_dir: Path) -> bool:
    return (Path(run_dir) / CHECKPOINTS_DIR / STATE_FILE).exists()


def truncate_after(run_dir: Path, step: int) -> None:
    """Forget the ledger (and target.csv) rows and dumps a stopped run wrote after its
    last checkpoint.

    ``step = -1`` forgets them all (a run that stopped before its first checkpoint).
    A row cut short by a kill has too few fields and goes too, whatever its step.
    """
    run_dir = Path(run_dir)
    for name in (LEDGER_FILE, TARGET_FILE):  # one row per chunk, the step first
        table = run_dir / name
        if not table.exists():
            continue
        lines = table.read_text(errors="replace").splitlines(keepends=True)
        if lines:
            width = lines[0].count(",")
            keep = [lines[0]] + [ln for ln in lines[1:] if ln.endswith("\n")
                                 and ln.count(",") == width and ln.split(",")[0].isdigit()
                                 and int(ln.split(",")[0]) <= step]
            write_text_atomic(table, "".join(keep))
    for dump in (run_dir / DUMPS_DIR).glob("dump.*"):
        parsed = parse_name(dump.name)  # any dump format: .txt, .txt.gz, .bin
        if parsed is not None and parsed[0] > step:
            dump.unlink()


def full_disk_error(run_dir: Path, exc: BaseException, saved: dict | None) -> OutputError | None:
    """If ``exc`` is a write that failed for want of space, the error that says so.

    ``saved`` is the driver state of the last checkpoint written (None if none was).
    """
    text = str(exc)
    full = (isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)
            or getattr(exc, "disk_full", False)
            or isinstance(exc, EngineError) and any(m in text for m in _FULL_DISK_MESSAGES))
    if not full:
        return None
    try:
        free = f"{shutil.disk_usage(run_dir).free / 2**20:.1f} MiB free"
    except OSError:
        free = "free space unknown"
    detail = getattr(exc, "engine_message", None) or getattr(exc, "strerror", None) or text
    if saved and saved.get("restart"):
        kept = (f"the last good checkpoint, step {saved['checkpoint_step']} "
                f"(checkpoints/{saved['restart']}), is kept")
    else:
        kept = "no checkpoint was written yet, so the run will start again from step 0"
    return OutputError(f"the disk holding {run_dir} is full ({free}; {detail.strip()}); the "
                       f"run stopped, {kept}. Free some space, then continue with: "
                       f"granjet run --resume {run_dir}")
