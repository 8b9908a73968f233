"""granjet's own files: atomic writes, and reads that name the broken file.

A reader (or a crash) never sees half a file.

Every output granjet writes (summary.json, fields.h5, figures, checkpoint state, the
ledger when it is rewritten) goes through :func:`atomic_file`: the content is written
to a temporary file in the same directory, flushed to disk, and renamed over the
target. A crash, a kill or a full disk at any moment leaves either the old file or the
new one, never a mixture; the temporary file is removed when the write fails.

A full disk (or any other ``OSError`` while writing) becomes an
:class:`~granjet.errors.OutputError` naming the file, with the old file kept.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from granjet.errors import InputFileError, OutputError


def output_error(path, exc: OSError) -> OutputError:
    """The user-facing error for a failed write of ``path``."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        why = "the disk is full" if exc.errno != errno.EFBIG else "the file size limit is reached"
        return OutputError(f"cannot write {path}: {why} ({exc.strerror}); the previous "
                           "version of the file, if any, is kept", disk_full=True)
    return OutputError(f"cannot write {path}: {exc.strerror or exc}")


@contextmanager
def atomic_file(path):
    """Yield a temporary path beside ``path``; rename it to ``path`` if the block succeeds.

    The block writes the temporary path by any means (``open``, ``h5py.File``,
    ``savefig``, ``np.savez``). On success the file is fsynced and renamed; on any
    exception it is deleted and the exception propagates (an ``OSError`` as
    :class:`OutputError`).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise output_error(path, exc) from None
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise output_error(path, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path, text: str) -> None:
    with atomic_file(path) as tmp:
        Path(tmp).write_text(text)


def write_json_atomic(path, data: dict) -> None:
    """Write ``data`` as indented JSON, atomically."""
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def read_json(path, what: str) -> dict:
    """The JSON object in ``path``; an InputFileError naming ``what`` and the file if it
    is missing, unreadable, truncated, corrupt or not an object."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputFileError(f"{what} {path}: not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{what} {path}: not valid JSON, truncated or corrupt "
                             f"({exc})") from None
    except OSError as exc:
        raise InputFileError(f"{what} {path}: cannot be read ({exc.strerror or exc})") \
            from None
    if not isinstance(data, dict):
        raise InputFileError(f"{what} {path}: must hold a JSON object")
    return data
