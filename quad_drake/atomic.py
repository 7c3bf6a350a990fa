"""Atomic file writes under one output rule: results appear whole or not at all (a temporary
file, or a temporary directory for a set of files, renamed into place), and nothing a user owns
is ever replaced or deleted (docs/decisions.md, Failure contract and outputs).

**The output rule** (:func:`output_target`, used by every writer and by the checks made before
the work):

- A symbolic link is followed: what is written is the file or directory the link finally points
  to (a dangling link: where it points); the link itself stays.
- A file output must be absent or a regular file, and is never one of the run's own inputs.
  A device, FIFO, socket or directory there is refused.
- A set of outputs (a directory replaced as a whole) may replace only a directory that is
  absent, empty, or one this program wrote: it holds :data:`MARKER`, which lists the set's
  files, and nothing else. Any other file in it (a user's, or one added to an earlier set) and
  any input of the run inside it stop the write.

Refusals raise :class:`OutputPathError` (one line: the path and why).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import stat
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path


_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)

MARKER = ".quad-drake-outputs.json"
"""The file that proves a directory is a set of outputs this program wrote: ``{"written_by":
"quad-drake", "what": ..., "files": [...]}``, written last into every set."""


class OutputPathError(ValueError):
    """An output path that cannot be written (one line: the path and why)."""


FILE, FOLDER, SET = "file", "folder", "set"
"""What an output path is: a file; a folder files are written into by name (figures, reports);
a set of outputs that replaces its directory as a whole (a flight, a rendezvous run)."""


def output_target(path, kind: str, inputs=(), what: str = "a set of outputs") -> Path:
    """The path the output rule (module docstring) lets a writer write for ``path`` of ``kind``
    (:data:`FILE`, :data:`FOLDER`, :data:`SET`): the target of a symbolic link, checked, and
    none of ``inputs`` (the run's input files) nor, for a set, holding one; else
    :class:`OutputPathError` (``what`` names the set's writer). Nothing is created."""
    path = Path(path)
    target = Path(os.path.realpath(path))
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        mode = None
    except NotADirectoryError:  # a path through a file
        ancestor = next(p for p in target.parents if p.exists())
        raise OutputPathError(f"{path}: cannot be created ({ancestor} is not a directory)") from None
    except OSError as err:  # a symbolic link loop
        raise OutputPathError(f"{path}: cannot be written ({err.strerror})") from None
    sources = [Path(os.path.realpath(p)) for p in inputs if p is not None]
    if kind == FILE:
        if mode is not None and stat.S_ISDIR(mode):
            raise OutputPathError(f"{path}: is a directory, not a file")
        if mode is not None and not stat.S_ISREG(mode):
            raise OutputPathError(f"{path}: is not a regular file (a device, FIFO or socket); give a file path")
        if target in sources:
            raise OutputPathError(f"{path}: is an input of this run; give another file")
        return target
    if mode is not None and not stat.S_ISDIR(mode):
        raise OutputPathError(f"{path}: exists and is not a directory")
    if kind == SET:
        if mode is not None:
            _check_own_set(path, target, what)
        inside = [s for s in sources if s == target or target in s.parents]
        if inside:
            raise OutputPathError(f"{path}: holds an input of this run ({inside[0].name}); {what} replaces its "
                                  "directory as a whole, so give another one")
    return target


def _check_own_set(path: Path, target: Path, what: str) -> None:
    """Refuse a directory that is not empty and not a set this program wrote (:data:`MARKER`)."""
    names = sorted(p.name for p in target.iterdir() if p.name != MARKER)
    listed = listed_outputs(target)
    foreign = [n for n in names if listed is None or n not in listed]
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        why = "holds files that are not" if listed is not None else "was not written by quad-drake as"
        raise OutputPathError(f"{path}: {why} {what}'s outputs ({shown}); {what} replaces its directory as a "
                              "whole, so give a new or empty one")


def listed_outputs(directory) -> set[str] | None:
    """The file names :data:`MARKER` in ``directory`` lists, or None without a valid marker."""
    marker = Path(directory) / MARKER
    try:
        if marker.is_symlink() or not marker.is_file() or marker.stat().st_size > 1 << 20:
            return None
        data = json.loads(marker.read_text())
        files = data["files"]
        if data.get("written_by") != "quad-drake" or not all(isinstance(f, str) for f in files):
            return None
        return set(files)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_marker(directory, what: str, files) -> Path:
    """Write :data:`MARKER` into ``directory``, listing ``files`` (names) as ``what``'s outputs."""
    data = {"written_by": "quad-drake", "what": what, "files": sorted(files)}
    return write_json_atomic(Path(directory) / MARKER, data, indent=1)


def check_writable(path, kind: str, inputs=(), what: str = "a set of outputs") -> Path:
    """``path`` if it can be written as ``kind`` under the output rule (:func:`output_target`)
    and its nearest existing ancestor is a writable directory, else :class:`OutputPathError`;
    checked before the work starts, nothing is created."""
    path = Path(path)
    target = output_target(path, kind, inputs, what)
    ancestor = target if target.is_dir() else target.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputPathError(f"{path}: cannot be created ({ancestor} is not a directory)")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{path}: cannot be written ({ancestor} is not writable)")
    return path


@contextmanager
def signals_deferred():
    """Hold SIGINT and SIGTERM until the block ends, then deliver the first one to its own
    handler, so creating, swapping or removing temporary files is never cut in half.
    Outside the main thread (where handlers cannot be set) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in _HELD_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if caught:
            signal.raise_signal(caught[0])


def _default_mode(path, mode: int) -> None:
    """Give ``path`` the permissions ``mode`` minus the umask (``mkstemp``/``mkdtemp`` make it private)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, mode & ~umask)


def write_atomic(path, write) -> Path:
    """Call ``write(temporary_path)`` and rename the result to ``path``; on failure nothing is left.

    ``path`` must be writable under the output rule (a symbolic link is written at its target;
    a device or directory is refused), checked again just before the rename. The temporary file
    lives in the same directory (so the rename is atomic) and gets a normal file's permissions.
    """
    path = Path(path)
    target = output_target(path, FILE)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with signals_deferred():
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
            os.close(fd)
        _default_mode(tmp, 0o666)
        write(tmp)
        output_target(path, FILE)  # still a regular file or absent (the work may have taken minutes)
        os.replace(tmp, target)
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


def json_safe(value):
    """JSON-safe: numpy to Python, NaN/inf to None (recursively through dicts, lists, tuples).
    numpy is imported here, not with the module: the CLI imports this module before its interrupt
    handlers are in place, and numpy would double that window."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    return value


def write_json_atomic(path, data, indent: int | None = None) -> Path:
    """Write ``data`` as JSON to ``path`` atomically."""

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(data, f, indent=indent)

    return write_atomic(path, write)


@contextmanager
def replaced_directory(path, what: str = "a set of outputs"):
    """Yield an empty temporary directory ``.<name>.tmp-XXXX`` beside ``path``; when the block
    ends normally it gets :data:`MARKER` (listing what the block wrote) and replaces ``path`` as a
    whole, otherwise it is removed and ``path`` is untouched. An interrupt therefore leaves the
    previous set of files or the new one, never a mix.

    ``path`` must be absent, empty or a set this program wrote (:func:`output_target`, ``what``
    naming the writer), checked before the block and again, with signals held, just before the
    swap: an existing ``path`` is renamed aside to ``.<name>.old-XXXX``, the new directory renamed
    to ``path``, the old one removed. A symbolic link is swapped at its target.
    """
    path = output_target(path, SET, what=what)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with signals_deferred():
            tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.tmp-"))
        _default_mode(tmp, 0o777)
        yield tmp
        write_marker(tmp, what, [p.name for p in tmp.iterdir()])
        with signals_deferred():
            output_target(path, SET, what=what)
            _swap(tmp, path)
    finally:
        if tmp is not None:
            with signals_deferred():
                shutil.rmtree(tmp, ignore_errors=True)


def prune_outputs(folder, keep, what: str) -> None:
    """In a ``folder`` written into by name: delete the files an earlier run listed in its
    :data:`MARKER` that ``keep`` (names) no longer holds, then list ``keep`` there. Files the
    marker does not list (a user's) are never touched."""
    folder = Path(folder)
    keep = set(keep)
    for name in (listed_outputs(folder) or set()) - keep:
        stale = folder / name
        if stale.is_file() and not stale.is_symlink() and stale.parent == folder:
            stale.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    write_marker(folder, what, [name for name in keep if (folder / name).is_file()])


def _swap(new: Path, path: Path) -> None:
    if not path.exists():
        os.rename(new, path)
        return
    aside = new.with_name(new.name.replace(".tmp-", ".old-", 1))
    os.rename(path, aside)
    try:
        os.rename(new, path)
    except OSError:
        os.rename(aside, path)
        raise
    shutil.rmtree(aside, ignore_errors=True)
