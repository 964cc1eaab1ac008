"""Write a file so that readers see either the old content or the whole new one, never a part; and
check an output path before the work that produces it starts."""

from __future__ import annotations

import os
import tempfile
from typing import BinaryIO, Callable


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names the path and the reason."""


def atomic_write(path: str, write: Callable[[BinaryIO], None], suffix: str = "") -> None:
    """Call write(f) on a temporary file beside `path`, flush it to disk, then rename it into place."""
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)       # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _nearest_existing(path: str) -> str:
    """`path` itself or its nearest ancestor that exists (as anything: file, directory, link target)."""
    p = os.path.abspath(path)
    while not os.path.exists(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    return p


def _check_ancestor(path: str, anchor: str, create_parents: bool) -> None:
    if not os.path.isdir(anchor):
        raise OutputPathError(f"{path}: {anchor} is not a directory")
    if not create_parents and anchor != os.path.dirname(os.path.abspath(path)):
        raise OutputPathError(f"{path}: directory {os.path.dirname(os.path.abspath(path))} does not exist")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{path}: cannot write in {anchor} (permission denied)")


def check_output_file(path: str | os.PathLike[str], create_parents: bool = False) -> None:
    """Refuse, before any work, an output file path that cannot be written: a directory, a path through
    a file, a missing directory (unless create_parents), a directory without write permission."""
    path = os.fspath(path)
    if not path:
        raise OutputPathError("output path is empty")
    if os.path.isdir(path):
        raise OutputPathError(f"{path}: is a directory (give a file name)")
    if os.path.lexists(path) and not os.path.isfile(path):
        raise OutputPathError(f"{path}: exists and is not a regular file")
    target = os.path.abspath(path)
    _check_ancestor(path, _nearest_existing(os.path.dirname(target)), create_parents)


def check_output_dir(path: str | os.PathLike[str]) -> None:
    """Refuse, before any work, an output directory that cannot be written: an existing file, a path
    through a file, a location without write permission. A missing directory (and parents) is fine."""
    path = os.fspath(path)
    if not path:
        raise OutputPathError("output directory is empty")
    if os.path.lexists(path) and not os.path.isdir(path):
        raise OutputPathError(f"{path}: exists and is not a directory")
    anchor = _nearest_existing(path)
    if not os.path.isdir(anchor):
        raise OutputPathError(f"{path}: {anchor} is not a directory")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{path}: cannot write in {anchor} (permission denied)")


def make_dirs(path: str | os.PathLike[str]) -> list[str]:
    """os.makedirs(path, exist_ok=True); returns the directories it created, deepest first, so that a
    caller whose work then fails can remove them again (remove_dirs)."""
    created = []
    p = os.path.abspath(os.fspath(path))
    while not os.path.exists(p):
        created.append(p)
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    os.makedirs(path, exist_ok=True)
    return created


def remove_dirs(created: list[str]) -> None:
    """Remove directories make_dirs created, deepest first, if they are still empty."""
    for d in created:
        try:
            os.rmdir(d)
        except OSError:
            break
