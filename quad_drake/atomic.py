"""Atomic file writes: results appear whole or not at all (a temporary file renamed into place)."""

from __future__ import annotations

import errno
import json
import os
import tempfile
from pathlib import Path


def write_atomic(path, write) -> Path:
    """Call ``write(temporary_path)`` and rename the result to ``path``; on failure nothing is left.

    The temporary file lives in the same directory (so the rename is atomic) and gets a normal
    file's permissions.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def check_writable(path) -> Path:
    """Make sure :func:`write_atomic` can write ``path``, before the work that makes it starts.

    Refuses an existing directory and a parent that is a file, makes the missing parent folders
    (as the write would) and creates and removes a temporary file there; an :class:`OSError`
    names the offending path (``filename``) and the reason (``strerror``).
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a file", str(path))
    existing = next(parent for parent in path.parents if parent.exists())
    if not existing.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, f"is a file, so {path} cannot be made", str(existing))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise type(err)(err.errno, f"cannot write here ({err.strerror})", str(path.parent)) from None
    os.close(fd)
    os.unlink(tmp)
    return path


def write_json_atomic(path, data, indent: int | None = None) -> Path:
    """Write ``data`` as JSON to ``path`` atomically."""

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(data, f, indent=indent)

    return write_atomic(path, write)
