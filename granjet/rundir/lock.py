"""One process per run directory: an exclusive ``flock`` on ``RUN_DIR/.lock``.

``granjet run``, ``run --resume`` and ``analyze`` hold it for as long as they work on a
run directory; a second process that wants it refuses at once with a message naming the
holder's pid. The kernel releases a ``flock`` when its holder dies, however it dies
(SIGKILL, a crash, a pre-empted node), so a stale ``.lock`` file never blocks: only a
live holder does. The file itself is never removed (removing it would let a third
process lock a new file while the second still holds the old one).

The lock is re-entrant within a process (``run`` analyses while it holds it): it is
keyed by the lock file's inode, which also survives ``prepare``'s final rename of the
directory it was taken in.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import signal
from pathlib import Path

from granjet.errors import GranjetError

LOCK_FILE = ".lock"

# (st_dev, st_ino) of the lock files this process holds -> [fd, depth]
_held: dict[tuple[int, int], list[int]] = {}


class RunDirBusy(GranjetError):
    """Another live process works on this run directory."""

    exit_code = 75  # EX_TEMPFAIL: try again when the other process is done


def _describe(path: Path) -> str:
    try:
        text = path.read_text().strip()
    except OSError:
        text = ""
    pid, _, what = text.partition(" ")
    if not pid.isdigit():
        return "another granjet process (pid not yet written)"
    return f"pid {pid}" + (f" ({what})" if what else "")


def _busy(run_dir: Path, who: str) -> RunDirBusy:
    return RunDirBusy(
        f"{run_dir}: in use by {who}; one granjet process at a time per run directory: "
        "wait for it to finish, or stop it (Ctrl-C or kill PID) and then "
        f"`granjet run --resume {run_dir}`")


class RunLock:
    """``with RunLock(run_dir, "granjet analyze"):`` holds the run directory's lock.

    Raises
    ------
    RunDirBusy
        If another live process holds it.
    """

    def __init__(self, run_dir, what: str):
        self.run_dir = Path(run_dir)
        self.what = what
        self._key = None

    def acquire(self, directory=None) -> "RunLock":
        """Take the lock on ``directory/.lock`` (default: the run directory)."""
        path = Path(directory or self.run_dir) / LOCK_FILE
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        st = os.fstat(fd)
        key = (st.st_dev, st.st_ino)
        if key in _held:  # this process holds it already
            os.close(fd)
            _held[key][1] += 1
            self._key = key
            return self
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise _busy(self.run_dir, _describe(path)) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {self.what}\n".encode())
        _held[key] = [fd, 1]
        self._key = key
        return self

    def release(self) -> None:
        if self._key is None:
            return
        entry = _held[self._key]
        entry[1] -= 1
        if entry[1] == 0:
            del _held[self._key]
            fcntl.flock(entry[0], fcntl.LOCK_UN)
            os.close(entry[0])
        self._key = None

    def __enter__(self) -> "RunLock":
        return self if self._key is not None else self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def held_fd(run_dir) -> int | None:
    """The descriptor of the run directory's lock if this process holds it, else None.

    An engine started as a subprocess inherits it (``pass_fds``): a ``flock`` belongs to
    the open file, so the lock is then held until the holder *and* every child that kept
    the descriptor (mpiexec, its ranks, LIGGGHTS) have ended; a holder killed alone
    (SIGKILL) leaves its children locking the directory, and a resume is refused until
    they are gone.
    """
    try:
        st = os.stat(Path(run_dir) / LOCK_FILE)
    except OSError:
        return None
    entry = _held.get((st.st_dev, st.st_ino))
    return None if entry is None else entry[0]


def die_with_parent(signum: int = signal.SIGTERM) -> None:
    """In a child, before it executes its program: get ``signum`` when the parent dies
    (Linux's PR_SET_PDEATHSIG; elsewhere nothing happens)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signum))  # PR_SET_PDEATHSIG
    except Exception:  # not Linux (no libc.so.6 or no prctl): the lock still holds
        pass


def holder(run_dir) -> str | None:
    """Who holds the run directory's lock ("pid N (command)"), or None if nobody does."""
    path = Path(run_dir) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    try:
        st = os.fstat(fd)
        if (st.st_dev, st.st_ino) in _held:
            return f"pid {os.getpid()} (this process)"
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _describe(path)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def check_free(run_dir) -> None:
    """Raise :class:`RunDirBusy` if another live process holds the run directory."""
    who = holder(run_dir)
    if who is not None and "(this process)" not in who:
        raise _busy(Path(run_dir), who)
