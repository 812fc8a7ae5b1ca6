"""What a scene file may read: the one rule every loader follows.

A scene file (glTF, GLB, OBJ) names other files: glTF buffers and images, OBJ
``mtllib`` libraries and ``map_Kd`` textures. Like a browser's same-origin rule,
such a reference may only reach files inside the scene file's own folder (or
below it):

- :func:`resolve_reference` turns a reference into a path: percent-decoded
  (glTF URIs; OBJ passes ``percent_decode=False``), joined to the scene's
  folder, ``..`` and symbolic links resolved, and refused if the result lies
  outside the (equally resolved) folder, unless ``allow_outside`` is true (the
  command line's ``--allow-outside-files``, ``load_scene(...,
  allow_outside_files=True)``). Absolute paths are refused the same way unless
  they lie inside the folder.
- :func:`read_limited` and :func:`read_whole` read only *regular* files: a
  FIFO, a device (``/dev/zero``), a socket or a folder is refused, checked on
  the opened descriptor (``fstat``; the path opened with ``O_NOFOLLOW``), so
  nothing blocks or streams without end, even if the file is swapped between
  the check and the open. :func:`read_limited` reads
  exactly the number of bytes the scene declares and refuses a shorter file;
  :func:`read_whole` refuses a file larger than its limit.

Every path :func:`resolve_reference` returns and every file the readers open
is noted while a :func:`recording_files` block is active: ``load_scene`` uses
it to give a :class:`~radiosity.scene.Scene` its ``source_files`` (the scene
file and every file it refers to), which no output may overwrite.

Every refusal raises :class:`FileAccessError` (a
:class:`~radiosity.errors.SceneError`) with one line that names the
reference (``what``) but not the scene file: loaders put their own
``file:`` or ``file:line:`` prefix in front.
"""

from __future__ import annotations

import errno
import os
import stat
import urllib.parse
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

from ..errors import SceneError

__all__ = ["OUTSIDE_HINT", "FileAccessError", "read_limited", "read_whole", "recording_files",
           "resolve_reference"]

OUTSIDE_HINT = ("pass --allow-outside-files (Python: allow_outside_files=True) "
                "if you trust the file")


# the largest scene file (OBJ text, glTF JSON, GLB) read at all: 4 GiB
MAX_SCENE_FILE_BYTES = 1 << 32


class FileAccessError(SceneError):
    """A scene file's reference to another file was refused or cannot be read."""


# the paths noted by the innermost recording_files() block, or None outside one
_RECORD: ContextVar[list[Path] | None] = ContextVar("radiosity_confine_record", default=None)


@contextmanager
def recording_files():
    """Collect, in a list yielded here, every path referred to or read in the block.

    The paths are resolved (absolute, no links), each once, in the order met:
    the references :func:`resolve_reference` resolved (read or not: a glTF
    image, a missing ``mtllib``) and the files :func:`read_limited` and
    :func:`read_whole` opened.
    """
    log: list[Path] = []
    token = _RECORD.set(log)
    try:
        yield log
    finally:
        _RECORD.reset(token)


def _note(path) -> None:
    log = _RECORD.get()
    if log is not None:
        path = Path(path)
        if path not in log:
            log.append(path)


def _show(ref: str, limit: int = 80) -> str:
    text = repr(ref)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def resolve_reference(base_dir: str | Path, ref: str, *, allow_outside: bool = False,
                      what: str = "file", percent_decode: bool = True) -> Path:
    """The resolved path a scene file's reference names, checked to be inside its folder.

    Parameters
    ----------
    base_dir : str or Path
        The folder of the scene file holding the reference.
    ref : str
        The reference as written in the file: a relative path (or relative URI
        reference); absolute paths are only accepted inside ``base_dir``.
    allow_outside : bool
        Lift the folder rule (for trusted files). The path is still resolved.
    what : str
        What the reference is, for the message, e.g. ``"buffers[0] URI"``.
    percent_decode : bool
        Decode ``%xx`` escapes first (glTF URIs); OBJ paths are taken verbatim.

    Returns
    -------
    Path
        Absolute, with no ``..`` and no symbolic links. It need not exist.

    Raises
    ------
    FileAccessError
        The reference is empty, holds a NUL byte, or leads outside ``base_dir``.
    """
    if not isinstance(ref, str) or not ref:
        raise FileAccessError(f"{what} {_show(ref)} is empty or not a path")
    try:
        name = urllib.parse.unquote(ref, errors="strict") if percent_decode else ref
    except UnicodeError:
        raise FileAccessError(f"{what} {_show(ref)} is not UTF-8 once percent-decoded") from None
    if "\0" in name:
        raise FileAccessError(f"{what} {_show(ref)} contains a NUL byte")
    try:
        base = Path(os.path.realpath(base_dir))
        target = Path(os.path.realpath(base / name))
    except (OSError, ValueError, UnicodeError) as exc:
        raise FileAccessError(f"{what} {_show(ref)} cannot be resolved: {exc}") from None
    if not allow_outside and target != base and base not in target.parents:
        raise FileAccessError(f"{what} {_show(ref)} leads outside the scene's folder "
                              f"{base} (to {target}); refused: {OUTSIDE_HINT}")
    _note(target)
    return target


def _open_regular(path: Path, what: str) -> tuple[int, int]:
    """An fd open for reading on a regular file, and its size; nothing else is opened.

    The path is resolved first (symbolic links followed once, here), then opened
    with ``O_NOFOLLOW`` where the OS has it, so a file swapped for a symbolic
    link between the resolution and the open is refused rather than followed;
    the regular-file check that counts is the ``fstat`` of the opened
    descriptor, so a FIFO or device swapped in after the first ``stat`` is
    refused too (``O_NONBLOCK`` keeps the open itself from blocking on a FIFO).
    """
    try:
        real = os.path.realpath(path)
        _note(real)
        st = os.stat(real)
    except FileNotFoundError:
        raise FileAccessError(f"{what}: no such file {path}") from None
    except (OSError, ValueError) as exc:
        raise FileAccessError(f"{what}: cannot read {path}: "
                              f"{getattr(exc, 'strerror', None) or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise FileAccessError(f"{what}: {path} is {_kind(st.st_mode)}, not a regular file; "
                              "refused")
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
             | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NOCTTY", 0))
    try:
        fd = os.open(real, flags)
    except FileNotFoundError:
        raise FileAccessError(f"{what}: no such file {path} (it went away while "
                              "being opened)") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise FileAccessError(f"{what}: {path} became a symbolic link while being "
                                  "opened; refused") from None
        raise FileAccessError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)  # what was opened, whatever the path names now
    except OSError as exc:
        os.close(fd)
        raise FileAccessError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise FileAccessError(f"{what}: {path} is {_kind(st.st_mode)}, not a regular file; "
                              "refused")
    if hasattr(os, "set_blocking"):
        os.set_blocking(fd, True)
    return fd, st.st_size


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a plain file"


def _read_fd(fd: int, n: int, path: Path, what: str) -> bytes:
    chunks, got = [], 0
    try:
        while got < n:
            chunk = os.read(fd, min(n - got, 1 << 24))
            if not chunk:
                break
            chunks.append(chunk)
            got += len(chunk)
    except OSError as exc:
        raise FileAccessError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def read_limited(path: str | Path, n_bytes: int, *, what: str = "file") -> bytes:
    """The first ``n_bytes`` of a regular file; a shorter file is refused.

    At most ``n_bytes`` are read, whatever the file's size. FIFOs, devices,
    sockets and folders are refused before they are opened.

    Raises
    ------
    FileAccessError
        Not a regular file, unreadable, or shorter than ``n_bytes``.
    """
    path = Path(path)
    if n_bytes < 0:
        raise FileAccessError(f"{what}: a negative length {n_bytes} cannot be read")
    fd, size = _open_regular(path, what)
    if size < n_bytes:
        os.close(fd)
        raise FileAccessError(f"{what}: declares {n_bytes} bytes but {path} holds only {size}")
    data = _read_fd(fd, n_bytes, path, what)
    if len(data) < n_bytes:
        raise FileAccessError(f"{what}: declares {n_bytes} bytes but {path} holds only "
                              f"{len(data)}")
    return data


def read_whole(path: str | Path, *, max_bytes: int, what: str = "file") -> bytes:
    """A whole regular file of at most ``max_bytes``; a larger one is refused unread.

    Raises
    ------
    FileAccessError
        Not a regular file, unreadable, or larger than ``max_bytes``.
    """
    path = Path(path)
    fd, size = _open_regular(path, what)
    if size > max_bytes:
        os.close(fd)
        raise FileAccessError(f"{what}: {path} has {size} bytes, more than the "
                              f"{max_bytes} allowed")
    data = _read_fd(fd, max_bytes + 1, path, what)
    if len(data) > max_bytes:
        raise FileAccessError(f"{what}: {path} has more than the {max_bytes} bytes allowed")
    return data
