"""The worker-level cache: compiled CasADi kernels and other expensive builds, made once per process.

A campaign's tasks run in long-lived worker processes (dask workers, or the one process of a
serial run). Whatever a task builds that does not depend on the task's own data (a system's
CVODES integrators, an NMPC's compiled NLP, the nominal rig's calibration) is kept here, keyed by
the build parameters, so a worker builds each once and reuses it across all its tasks.

The cache is a plain module-level dict: every process (worker) has its own, nothing is shared or
sent over the network. Builds are counted per kind (:func:`build_counts`), which is how the
tests check that a worker builds a kernel once.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

T = TypeVar("T")

_LOCK = threading.RLock()
_ENTRIES: dict[tuple[str, Hashable], Any] = {}
_BUILDS: Counter[str] = Counter()


def worker_cached(kind: str, key: Hashable, build: Callable[[], T]) -> T:
    """The object of ``(kind, key)`` in this process, built by ``build()`` the first time.

    Parameters
    ----------
    kind : str
        What is built (``"wire_system"``, ``"nmpc"``...), for the build counts.
    key : hashable
        Everything the build depends on (names, canonical JSON of settings).
    build : callable
        Makes the object; called once per process and ``(kind, key)``.

    Returns
    -------
    object
        The cached object (shared by every task of this worker: tasks must not change it, or
        must copy it first).
    """
    entry = (kind, key)
    with _LOCK:  # one thread per worker by default; the lock keeps a threaded worker from building twice
        if entry not in _ENTRIES:
            _ENTRIES[entry] = build()
            _BUILDS[kind] += 1
        return _ENTRIES[entry]


def build_counts() -> dict[str, int]:
    """How many objects of each kind this process has built (the cache's misses)."""
    with _LOCK:
        return dict(_BUILDS)


def clear() -> None:
    """Forget every cached object and the counts (tests; a serial run that must start cold)."""
    with _LOCK:
        _ENTRIES.clear()
        _BUILDS.clear()
