"""Numba compilation for the shield's per-step kernels (one place for the options).

The shield runs every control step on arrays of a few dozen numbers, where each NumPy call costs
about a microsecond of overhead no matter how little it computes; the kernels are therefore
written as scalar loops and compiled once (``cache=True`` keeps the machine code beside the
module, so only the first run on a machine compiles). ``fastmath`` stays off: the shield's
inequalities must be evaluated exactly as written.

Caching never stops an import. Numba caches beside the module (``__pycache__``), else in the
user's cache directory, else in ``NUMBA_CACHE_DIR`` when set; where none is writable (a read-only
install and no writable home), :func:`kernel` caches in a private per-user directory under
:func:`tempfile.gettempdir` and, if that is not safe to use either, compiles without a cache,
saying so once with a :class:`KernelCacheWarning`. The first compilation in a process (a cache
miss, which takes a while) is announced once on the ``shields._jit`` logger.

Numba checks a cached kernel against its own file only, not against the kernels it calls in
other files, so an edited callee would leave stale machine code inlined in its callers' caches.
Before the first kernel of a directory is decorated, :func:`_drop_stale_caches` compares a digest
of the sources (this package's and that directory's ``.py`` files) with the one stored beside
the cache and removes the directory's cached kernels when it differs. An installed package
never changes, so this only matters while the sources are edited.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import stat
import tempfile
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import numba
from numba.core import config, event

_LOG = logging.getLogger(__name__)


class KernelCacheWarning(UserWarning):
    """Numba found no writable cache directory for the kernels: a fallback is in use."""


#: What the first compilation of a process says (once, at WARNING on the ``shields._jit`` logger).
COMPILE_NOTICE = ("rsis-gym: compiling the shield and planner kernels with numba; the first run on a "
                  "machine takes about a minute, later runs load them from the cache")

_kernels: set[int] = set()  # ids of the dispatchers made by `kernel` (module-level, never freed)
_announced = False


def kernel(func: Callable) -> Callable:
    """Decorator for the shield's compiled kernels: ``numba.njit`` with caching that cannot fail."""
    _drop_stale_caches(Path(func.__code__.co_filename).resolve().parent)
    try:
        dispatcher = _njit(func, cache=True)
    except RuntimeError as err:  # raised by numba when it finds no writable cache directory
        if "cannot cache function" not in str(err):
            raise
        directory = _fallback_directory()
        if directory is None:
            dispatcher = _njit(func, cache=False)
        else:
            with _cache_dir(directory):
                dispatcher = _njit(func, cache=True)
    _kernels.add(id(dispatcher))
    return dispatcher


#: The file beside a directory's cached kernels that holds the digest of the sources they were built from.
STAMP = "rsis-kernel-sources.sha256"


@functools.cache
def _drop_stale_caches(directory: Path) -> None:
    """Remove ``directory``'s cached kernels if the sources changed since they were cached (module doc)."""
    cache = directory / "__pycache__"
    digest = _sources_digest(directory)
    stamp = cache / STAMP
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        for path in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            path.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # read-only install: its sources do not change either
        pass


def _sources_digest(directory: Path) -> str:
    """SHA-256 of every ``.py`` file of this package and of ``directory`` (names and bytes)."""
    package = Path(__file__).resolve().parent
    files = sorted(set(package.rglob("*.py")) | set(directory.glob("*.py")))
    h = hashlib.sha256()
    for path in files:
        h.update(str(path.relative_to(package.parent) if package.parent in path.parents else path.name).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _njit(func: Callable, cache: bool) -> Callable:
    return numba.njit(func, cache=cache, nogil=True, fastmath=False, error_model="numpy")


@functools.cache
def _fallback_directory() -> Path | None:
    """The per-user cache directory under the temp dir, or ``None`` if it is not private; warns once."""
    directory = _private_directory(Path(tempfile.gettempdir()) / f"rsis-gym-numba-{_user()}")
    where = f"in {directory}" if directory is not None else "nowhere (every run compiles anew)"
    warnings.warn(
        "numba cannot cache the rsis-gym kernels beside the package or in the user's cache directory "
        f"(none is writable); caching {where}. Set NUMBA_CACHE_DIR to a writable directory to choose one.",
        KernelCacheWarning, stacklevel=3)
    return directory


def _user() -> str:
    return str(os.getuid()) if hasattr(os, "getuid") else "user"


def _private_directory(path: Path) -> Path | None:
    """``path`` as a directory only this user can write (created 0o700), else ``None``.

    Numba's cache files are pickles, so a directory in a shared temp dir is used only if it is
    ours, no symlink, and closed to others: anyone who could write there could run code here.
    """
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        info = path.lstat()
    except OSError:
        return None
    if not stat.S_ISDIR(info.st_mode) or info.st_mode & 0o077:
        return None
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        return None
    return path if os.access(path, os.W_OK | os.X_OK) else None


@contextlib.contextmanager
def _cache_dir(directory: Path) -> Iterator[None]:
    """Point numba's user-provided cache locator at ``directory`` while a kernel is decorated.

    The locator reads the setting when the kernel is made and keeps its path, so the change does
    not outlive the decoration nor touch other packages' caching.
    """
    saved = config.CACHE_DIR  # type: ignore[attr-defined]  # set from the environment by numba
    config.CACHE_DIR = str(directory)  # type: ignore[attr-defined]
    try:
        yield
    finally:
        config.CACHE_DIR = saved  # type: ignore[attr-defined]


class _CompileNotice(event.Listener):
    """Announces, once per process, the first kernel that numba compiles (not found in the cache)."""

    def on_start(self, ev: event.Event) -> None:
        global _announced
        if not _announced and id((ev.data or {}).get("dispatcher")) in _kernels:
            _announced = True
            _LOG.warning(COMPILE_NOTICE)

    def on_end(self, ev: event.Event) -> None:
        pass


event.register("numba:compile", _CompileNotice())
