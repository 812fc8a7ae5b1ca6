"""Atomic file writes: a temp file in the same directory, then a rename.

A failed or interrupted write leaves any earlier file at the path untouched,
and no half-written file ever carries the final name.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..errors import ArgumentError, RadiosityError, type_name

__all__ = ["as_path", "atomic_path", "atomic_write_bytes", "atomic_write_text",
           "check_output_path"]


def as_path(value, what: str = "path") -> Path:
    """``value`` as a Path if it is one (str or os.PathLike naming a str), else one line.

    Raises
    ------
    ArgumentError
        Not a str or path-like (None, a number, bytes).
    RadiosityError
        Empty, or holding a NUL byte.
    """
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str):
        raise ArgumentError(f"{what} must be a file path (str or pathlib.Path), "
                            f"got {type_name(value)}")
    if not value:
        raise RadiosityError(f"{what} must be a file path, got an empty string")
    if "\0" in value:
        raise RadiosityError(f"{what} {value!r} contains a NUL byte")
    return Path(value)


def check_output_path(path: str | os.PathLike, label: str | None = None,
                      error: type[RadiosityError] = RadiosityError) -> Path:
    """Refuse, with one line, an output ``path`` that cannot be written where it is asked for.

    The one output-directory check (the command line's option checks, the
    export and statistics writers, :func:`atomic_path`): the folder must exist,
    be a folder and be writable, and ``path`` itself must not be a folder.
    Touches no file.

    Parameters
    ----------
    label : str, optional
        The option that named the file (``"--export"``), put before the path.
    error : type
        The exception raised: the command line passes its usage error (exit 2).

    Returns
    -------
    Path
        ``path`` as a Path.
    """
    path = as_path(path, label or "output path")
    prefix = f"{label} {path}" if label else str(path)
    parent = path.parent                  # Path("x").parent is Path(".")
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise error(f"{prefix}: the directory {parent} {what}")
    if path.is_dir():
        raise error(f"{prefix}: is a directory")
    if not os.access(parent, os.W_OK):
        raise error(f"{prefix}: the directory {parent} is not writable")
    return path


@contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    The data is flushed to disk before the rename, so a crash leaves either the
    old file or the new one. On any failure the temporary file is removed; an
    OS error (disk full, permissions) becomes one RadiosityError line, and any
    other exception (a bug in the writer, KeyboardInterrupt) passes through
    unchanged after the clean-up. The command line turns SIGTERM into an
    exception too, so a terminated write leaves no temporary file either (a
    SIGKILL or a power cut can: the name ``.NAME.*.tmp.EXT`` says what it is).
    """
    path = check_output_path(path)
    directory = path.parent
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix,
                                   dir=directory)
    except OSError as e:
        raise RadiosityError(f"{path}: cannot write here ({e.strerror})") from None
    # everything after mkstemp is inside the clean-up: a Ctrl-C between the two (a
    # progress frame being written when it came) left the temporary file behind
    try:
        os.close(fd)
        # mkstemp makes the file 0600; the output should get the usual permissions
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        yield Path(tmp)
        _fsync(tmp)
        os.replace(tmp, path)
    except RadiosityError:
        raise
    except OSError as e:
        raise RadiosityError(f"{path}: write failed ({e.strerror or e})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _fsync(p) -> None:
    fd = os.open(p, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
