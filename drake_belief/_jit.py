"""``njit``: numba's ``njit(cache=True)`` that still works where nothing can be cached.

numba caches compiled kernels next to their source file, or under the user's
cache folder (``$NUMBA_CACHE_DIR``, ``$XDG_CACHE_HOME`` or ``~/.cache``). On a
read-only install with no writable home (a container running as a non-root
user) neither exists, and ``numba.njit(cache=True)`` raises
``RuntimeError: cannot cache function ...: no locator available`` when the
module is imported. :func:`njit` tries, in order:

1. numba's own cache locators (``cache=True``);
2. a private folder of this user under the system's temporary folder
   (``tempfile.gettempdir()``), created with mode 0700 and used only if this
   user owns it and nobody else may write to it (numba's cache index is a
   pickle: a folder that others can write is not safe to load from);
3. no cache: the kernels compile on first use in every process (a few seconds).
"""

from __future__ import annotations

import os
import stat
import tempfile
import threading

import numba
from numba.core import config as _numba_config

_LOCK = threading.Lock()
_TEMP_CACHE_DIR: str | None = None
_TEMP_CACHE_CHECKED = False


def _temporary_cache_dir() -> str | None:
    """A private, writable cache folder under the temporary folder, or None."""
    global _TEMP_CACHE_DIR, _TEMP_CACHE_CHECKED
    if _TEMP_CACHE_CHECKED:
        return _TEMP_CACHE_DIR
    _TEMP_CACHE_CHECKED = True
    try:
        uid = os.getuid() if hasattr(os, "getuid") else None
        path = os.path.join(tempfile.gettempdir(), f"drake_belief-numba-cache-{uid if uid is not None else 'user'}")
        os.makedirs(path, mode=0o700, exist_ok=True)
        info = os.lstat(path)
        if not stat.S_ISDIR(info.st_mode) or info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return None
        if uid is not None and info.st_uid != uid:
            return None
        tempfile.TemporaryFile(dir=path).close()  # writable?
    except OSError:
        return None
    _TEMP_CACHE_DIR = path
    return path


def _compile(function, options: dict):
    try:
        return numba.njit(cache=True, **options)(function)
    except RuntimeError as error:  # "cannot cache function ...: no locator available"
        if "cache" not in str(error):
            raise
    folder = _temporary_cache_dir()
    if folder is not None:
        with _LOCK:  # numba reads config.CACHE_DIR while it picks a locator, at decoration
            # numba.core.config sets its options at run time (from the environment): pyright cannot see them.
            saved = _numba_config.CACHE_DIR  # pyright: ignore[reportAttributeAccessIssue]
            _numba_config.CACHE_DIR = folder  # pyright: ignore[reportAttributeAccessIssue]
            try:
                return numba.njit(cache=True, **options)(function)
            except RuntimeError as error:
                if "cache" not in str(error):
                    raise
            finally:
                _numba_config.CACHE_DIR = saved  # pyright: ignore[reportAttributeAccessIssue]
    return numba.njit(**options)(function)


def njit(function=None, **options):
    """``numba.njit(cache=True, **options)``, falling back to a temporary folder's cache, then to no cache.

    Use as ``@njit`` or ``@njit(inline="always")``.
    """
    options.pop("cache", None)
    if function is not None:
        return _compile(function, options)
    return lambda f: _compile(f, options)


def caches(kernel) -> bool:
    """Whether a kernel made by :func:`njit` caches its compiled code (tests, diagnostics)."""
    return getattr(kernel, "_cache", None) is not None and type(kernel._cache).__name__ != "NullCache"
