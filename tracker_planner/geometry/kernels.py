"""
The one loader of the optional compiled kernels: numba modules, the C extension, scipy's csgraph.

Every kernel has a numpy (or pure-Python) twin making the same decisions, so a
kernel is an accelerator, never a requirement.  Kernels are named in
:data:`KERNELS`:

- ``geometry``: :mod:`tracker_planner.geometry._numba` (predicates, ray caster,
  escape boundaries);
- ``dp``: :mod:`tracker_planner.offline._numba_kernel` (the offline DP's backups);
- ``c``: :mod:`tracker_planner.offline._ckernel` (C, built by setup.py when a
  compiler is present: the DP's backups and the rasteriser's winding numbers);
- ``csgraph``: ``scipy.sparse.csgraph`` (Dijkstra for the geodesic fields).

:func:`get` loads a kernel on first use.  A process that must answer soon after
(re)starting (planner_node, controller_node) calls :func:`defer` first: then
:func:`get` returns only what is loaded already (callers use the twins) until
:func:`load` has run, typically through :func:`load_in_background`.
:func:`require` loads at once whatever the deferral says (the offline DP,
large graphs).  ``TRACKER_PLANNER_NO_NUMBA`` (set, non-empty) keeps the numba
kernels out for good; it does not affect the C extension or scipy.
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib
import os
import threading
from typing import Iterable, Optional

#: Set (non-empty) to keep the numpy paths and never import numba.
NO_NUMBA_ENV = 'TRACKER_PLANNER_NO_NUMBA'


@dataclass(frozen=True)
class Kernel:
    """One optional kernel: its module, whether it is numba, and its warm-up."""

    module: str
    numba: bool
    warm: Optional[str] = None      # 'module:function', called with the loaded module


KERNELS = {
    'geometry': Kernel('tracker_planner.geometry._numba', True,
                       'tracker_planner.geometry._numba:warm'),
    'dp': Kernel('tracker_planner.offline._numba_kernel', True),
    'c': Kernel('tracker_planner.offline._ckernel', False),
    'csgraph': Kernel('scipy.sparse.csgraph', False),
}

#: Work (elements, e.g. segments x edges) from which :func:`get` loads a kernel.
MIN_WORK = 20_000

_LOCK = threading.RLock()
_LOADED: dict = {}
_MISSING: dict = {}
_DEFERRED = False
_HIDDEN: dict = {}  # name -> depth of ``twins_only`` blocks hiding it


def _check(name: str) -> Kernel:
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(f'unknown kernel {name!r}; known: {", ".join(KERNELS)}') from None


def numba_disabled() -> bool:
    """Return whether ``TRACKER_PLANNER_NO_NUMBA`` keeps the numba kernels out."""
    return bool(os.environ.get(NO_NUMBA_ENV))


def defer() -> None:
    """Make :func:`get` return only loaded kernels until :func:`load` has loaded them."""
    global _DEFERRED
    _DEFERRED = True


def deferred() -> bool:
    """Return whether :func:`defer` was called in this process."""
    return _DEFERRED


def loaded(name: str) -> bool:
    """Return whether kernel ``name`` is loaded."""
    _check(name)
    return name in _LOADED


def get(name: str, work: Optional[int] = None):
    """
    Return kernel ``name`` (a module), or None: the caller then uses the twin.

    None when the kernel is missing, disabled by ``TRACKER_PLANNER_NO_NUMBA``, or
    deferred and not loaded yet; otherwise loads it on first use (blocking).
    ``work`` (e.g. segments x edges) below :data:`MIN_WORK` does not load it: a
    small question is answered by the twin sooner than numba could be imported.
    """
    module = _LOADED.get(name)
    if module is not None:
        return module
    if work is not None and work < MIN_WORK:
        return None
    spec = _check(name)
    if _DEFERRED or _HIDDEN.get(name) or (spec.numba and numba_disabled()) or name in _MISSING:
        return None
    return require(name)


def require(name: str):
    """
    Load kernel ``name`` now, deferred or not, and return it; None when missing or disabled.

    Blocking (numba: ~1 s of CPU with a warm cache).  Thread-safe.
    """
    spec = _check(name)
    if _HIDDEN.get(name) or (spec.numba and numba_disabled()):
        return None
    module = _LOADED.get(name)
    if module is not None:
        return module
    with _LOCK:
        if name in _LOADED:
            return _LOADED[name]
        if name in _MISSING:
            return None
        try:
            module = importlib.import_module(spec.module)
            if spec.warm:
                path, func = spec.warm.split(':')
                getattr(importlib.import_module(path), func)(module)
        except ImportError as exc:
            _MISSING[name] = str(exc)
            return None
        _LOADED[name] = module
    return module


def missing_reason(name: str) -> str:
    """Return why kernel ``name`` is not loaded ('' when it is, or was never tried)."""
    _check(name)
    if name in _LOADED:
        return ''
    if _HIDDEN.get(name):
        return 'hidden (twins_only)'
    if KERNELS[name].numba and numba_disabled():
        return f'{NO_NUMBA_ENV} is set'
    return _MISSING.get(name, '')


def load(names: Iterable[str] = ('geometry', 'csgraph')) -> None:
    """Load the named kernels (blocking); :func:`get` returns them afterwards."""
    for name in names:
        require(name)


def load_in_background(names: Iterable[str] = ('geometry', 'csgraph')
                       ) -> Optional[threading.Thread]:
    """
    Start a daemon thread running :func:`load` of ``names``; return it.

    Returns None when there is nothing to load (all loaded, missing or disabled).
    Callers never wait: they keep using the twins until the kernels are in.
    """
    names = tuple(names)
    todo = [n for n in names if not loaded(n) and n not in _MISSING
            and not (KERNELS[n].numba and numba_disabled())]
    if not todo:
        return None
    thread = threading.Thread(target=load, args=(todo,), name='kernel-loader', daemon=True)
    thread.start()
    return thread


class twins_only:  # noqa: N801 - used like a function: ``with kernels.twins_only():``
    """
    Context manager: within it :func:`get` and :func:`require` return None for ``names``.

    No names: every kernel.  For tests and benches (the twins run); loaded
    kernels stay loaded and come back on exit.
    """

    def __init__(self, *names: str) -> None:
        for name in names:
            _check(name)
        self.names = names or tuple(KERNELS)

    def __enter__(self):
        with _LOCK:
            self._saved = {n: _LOADED.pop(n) for n in self.names if n in _LOADED}
            for n in self.names:
                _HIDDEN[n] = _HIDDEN.get(n, 0) + 1
        return self

    def __exit__(self, *exc) -> None:
        with _LOCK:
            for n in self.names:
                _HIDDEN[n] -= 1
            _LOADED.update(self._saved)
