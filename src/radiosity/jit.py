"""``njit`` for radiosity's kernels: numba's on-disk cache, keyed to the package's source.

numba caches a compiled function under a stamp of *its own* source file only,
so a kernel that calls a jitted function defined in another file keeps running
the callee's old code after that file is edited (numba issues 8851 and 8359):
the formfactors call the clipping in :mod:`radiosity.geometry`, Gauss-Seidel
calls :func:`radiosity.solvers.jacobi.update_rows`. :func:`njit` therefore
points numba's cache for radiosity's kernels at a directory named by a hash of
the sources of every package module that uses numba (:func:`source_key`), so
that editing any of them starts a fresh cache. A constant a kernel reads from
another module is frozen into the compiled code as well: keep such constants in
a module that uses numba, where the hash sees them.

The directory is ``$NUMBA_CACHE_DIR/radiosity-<key>`` when ``NUMBA_CACHE_DIR``
is set, else ``<user cache dir>/radiosity/numba/<key>`` (``$XDG_CACHE_HOME`` or
``~/.cache`` on Linux). When it cannot be written, numba's default locations
are used. Only radiosity's own decorations see the changed
``numba.config.CACHE_DIR``; it is restored after each, so other libraries'
caching is untouched. The few most recently used key directories are kept, older
ones removed once idle for an hour.

This module imports numba only when :func:`njit` is first called, so the
package can be imported, and the key computed, without it.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import sys
import tempfile
import threading
import time
import types
from pathlib import Path

__all__ = ["njit", "source_key", "cache_dir", "set_threads"]

PACKAGE_ROOT = Path(__file__).resolve().parent
#: Key directories kept besides the current one (other checkouts, recent edits),
#: and the idle time after which one beyond those is removed, in seconds.
KEEP_KEYS = 8
PRUNE_AGE_S = 3600.0
# A module "uses numba" when it imports numba or names njit; decorating through
# this module (``from ..jit import njit``) names njit, so every kernel module matches.
_USES_NUMBA = re.compile(rb"\bimport numba\b|\bfrom numba\b|\bnjit\b")
_lock = threading.Lock()


def source_key(root: str | os.PathLike = PACKAGE_ROOT) -> str:
    """Hash of the sources of the modules under ``root`` that use numba.

    Parameters
    ----------
    root : path, default the installed ``radiosity`` package
        A directory tree of ``.py`` files.

    Returns
    -------
    str
        16 hexadecimal digits of a SHA-256 over the relative path and the bytes
        of every ``.py`` file that imports numba or names ``njit``, in path
        order. It changes with the content of any such module (and with a module
        starting or ceasing to use numba), not with other modules or mtimes.
    """
    root = Path(root)
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py"), key=lambda p: p.relative_to(root).as_posix()):
        data = path.read_bytes()
        if _USES_NUMBA.search(data):
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:16]


def _user_cache_base() -> Path:
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "radiosity" / "numba"


def cache_dir(key: str | None = None) -> Path:
    """The directory radiosity's compiled kernels are cached in (not created here).

    Parameters
    ----------
    key : str, optional
        Default :func:`source_key` of the installed package.

    Returns
    -------
    pathlib.Path
        ``$NUMBA_CACHE_DIR/radiosity-<key>`` if ``NUMBA_CACHE_DIR`` is set (and
        not empty), else ``<user cache dir>/radiosity/numba/<key>``.
    """
    key = source_key() if key is None else key
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env) / f"radiosity-{key}"
    return _user_cache_base() / key


def _prune(current: Path) -> None:
    """Remove sibling key directories beyond the KEEP_KEYS most recently used.

    Only those unused for PRUNE_AGE_S: a process still running on an older key
    may compile (and save) another signature.
    """
    prefix = "radiosity-" if current.name.startswith("radiosity-") else ""
    try:
        siblings = [p for p in current.parent.iterdir()
                    if p != current and p.is_dir() and p.name.startswith(prefix)
                    and re.fullmatch(r"[0-9a-f]{16}", p.name[len(prefix):])]
        siblings.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    now = time.time()
    for old in siblings[KEEP_KEYS:]:
        try:
            idle = now - old.stat().st_mtime
        except OSError:
            continue
        if idle > PRUNE_AGE_S:
            shutil.rmtree(old, ignore_errors=True)


@functools.lru_cache(maxsize=None)
def _writable_cache_dir() -> str | None:
    """The keyed directory, created and marked as used; None if it cannot be written."""
    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
        os.utime(path)          # most recently used, for _prune
    except OSError:
        return None
    _prune(path)
    return str(path)


def njit(*args, cache: bool = True, **options):
    """``numba.njit`` with ``cache=True`` by default and the cache keyed to the sources.

    Use as ``@njit`` or ``@njit(parallel=True, inline="always", ...)``; every
    option is passed to :func:`numba.njit`. With ``cache=True`` the function's
    compiled code is stored under :func:`cache_dir` (see the module notes).

    Returns
    -------
    numba.core.registry.CPUDispatcher, or a decorator making one
    """
    import numba
    from numba.core import config

    def decorate(func):
        target = _writable_cache_dir() if cache else None
        if target is None:
            return numba.njit(func, cache=cache, **options)
        # numba reads CACHE_DIR when the dispatcher enables its cache, i.e. here
        with _lock:
            saved = config.CACHE_DIR
            config.CACHE_DIR = target
            try:
                return numba.njit(func, cache=True, **options)
            finally:
                config.CACHE_DIR = saved

    if len(args) == 1 and isinstance(args[0], types.FunctionType):
        return decorate(args[0])
    if args:
        raise TypeError("radiosity.jit.njit takes no signatures: kernels compile lazily")
    return decorate


def set_threads(n: int | None) -> None:
    """Run the calling thread's parallel kernels on ``n`` numba threads (None: leave it).

    At most numba's pool (``NUMBA_NUM_THREADS``, all cores by default). A Dask
    worker of a local cluster calls it so that N workers share the cores
    rather than each taking them all. Kept here so that the modules calling it
    need not import numba (which would make them part of :func:`source_key`).
    """
    if n:
        import numba
        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
