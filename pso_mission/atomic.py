"""Atomic file output: write a temporary file beside the target, then rename.

A failed run leaves no partial file and never replaces a good file with a bad one.
The name ``-`` (:data:`STDOUT`) means standard output, as in most Unix tools: the whole
text is written there at once, at the point where the file would have been renamed.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from .errors import InputError

__all__ = ["atomic_write_text", "atomic_write_bytes", "check_writable", "is_stdout", "STDOUT"]

#: The file name that means standard output.
STDOUT = "-"


def is_stdout(path: str | os.PathLike | None) -> bool:
    """Whether ``path`` is ``-``, standard output."""
    return path is not None and os.fspath(path) == STDOUT


def check_writable(path: str | os.PathLike) -> Path:
    """Fail early, with a fix, when ``path`` cannot be written (``-``, stdout, always can)."""
    target = Path(path)
    if is_stdout(path):
        return target
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise InputError(f"output path {target} is a directory: give a file name")
    if not parent.is_dir():
        raise InputError(f"output folder {parent} does not exist: create it or choose another path")
    if not os.access(parent, os.W_OK):
        raise InputError(f"output folder {parent} is not writable: choose another path")
    return target


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (``-``: to stdout); returns the path."""
    target = check_writable(path)
    if is_stdout(path):
        stream = sys.stdout
        stream.flush()
        buffer = getattr(stream, "buffer", None)
        if buffer is not None:
            buffer.write(data)
            buffer.flush()
        else:  # a text-only stream (pytest's capture): decode what we were given
            stream.write(data.decode("utf-8"))
            stream.flush()
        return target
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        if target.exists():
            os.chmod(tmp_name, target.stat().st_mode & 0o777)
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp_name, 0o666 & ~umask)
        os.replace(tmp_name, target)
    except OSError as exc:
        try:
            os.unlink(tmp_name)
        except OSError:
            pass
        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    except BaseException:
        try:
            os.unlink(tmp_name)
        except OSError:
            pass
        raise
    return target


def atomic_write_text(path: str | os.PathLike, text: str, newline: str = "\n") -> Path:
    """Write ``text`` (UTF-8, with the given line ending) atomically."""
    return atomic_write_bytes(path, text.replace("\n", newline).encode("utf-8"))
