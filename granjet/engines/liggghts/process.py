"""The LIGGGHTS binary as a subprocess: where it is, its version, and a pseudo-terminal
to run it on (an MPI_Abort through a pipe loses LIGGGHTS's last words)."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from granjet.errors import GranjetError
from granjet.rundir.lock import die_with_parent, held_fd
import subprocess
import pty
import termios
import select

#: the LIGGGHTS binary (Debian's package)
LIGGGHTS = "/usr/bin/liggghts"


def liggghts_binary() -> str:
    """Path of the LIGGGHTS binary, or a GranjetError saying how to install it."""
    path = shutil.which("liggghts") or (LIGGGHTS if os.path.exists(LIGGGHTS) else None)
    if path is None:
        raise GranjetError("LIGGGHTS is not installed (no `liggghts` on PATH, no "
                           f"{LIGGGHTS}); install it with `apt-get install -y liggghts`")
    return path


def liggghts_version() -> str:
    """``LIGGGHTS-PUBLIC 3.8.0`` or similar, from ``liggghts -h``."""
    # -log none: `liggghts -h` alone leaves a log.liggghts in the working directory
    out = subprocess.run([liggghts_binary(), "-log", "none", "-h"], capture_output=True,
                         text=True, timeout=30).stdout
    m = re.search(r"\(Version ([^,)]+)", out)
    return f"LIGGGHTS {m.group(1)}" if m else "LIGGGHTS (unknown version)"


def _spawn_pty(argv: list[str], cwd: Path, env: dict):
    """Start argv on a new pseudo-terminal; return (process, master fd)."""
    master, slave = pty.openpty()
    try:
        # a wide, raw-ish terminal: no line wrapping games, no echo

        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~termios.ECHO
        attrs[1] &= ~termios.ONLCR
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
    except Exception:
        pass
    # LIGGGHTS keeps the run directory's lock while it lives, and ends if this process
    # dies (nothing else would turn its output into the ledger and checkpoint state)
    lock = held_fd(cwd)
    proc = subprocess.Popen(argv, cwd=cwd, env=env, stdin=slave, stdout=slave, stderr=slave,
                            close_fds=True, start_new_session=True,
                            pass_fds=() if lock is None else (lock,),
                            preexec_fn=die_with_parent)
    os.close(slave)
    return proc, master


def _read_lines(master: int, proc, on_line, out_file) -> None:
    """Read the pty until LIGGGHTS exits, calling on_line for every complete line."""
    buf = b""
    while True:
        try:
            ready, _, _ = select.select([master], [], [], 0.5)
        except InterruptedError:
            continue
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the child side closed
                chunk = b""
            if not chunk:
                break
            out_file.write(chunk)
            out_file.flush()
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for raw in lines:
                on_line(raw.decode("utf-8", "replace").rstrip("\r"))
        elif proc.poll() is not None:
            # drain what is left
            try:
                while True:
                    chunk = os.read(master, 65536)
                    if not chunk:
                        break
                    out_file.write(chunk)
                    buf += chunk
            except OSError:
                pass
            break
    if buf:
        for raw in buf.split(b"\n"):
            on_line(raw.decode("utf-8", "replace").rstrip("\r"))
