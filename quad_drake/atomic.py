"""Atomic file writes: results appear whole or not at all (a temporary file renamed into place)."""

from __future__ import annotations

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


def write_json_atomic(path, data, indent: int | None = None) -> Path:
    """Write ``data`` as JSON to ``path`` atomically."""

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(data, f, indent=indent)

    return write_atomic(path, write)
