"""The worker side of the executors: what runs in a worker process, and how it starts.

* :func:`worker_cache` keeps expensive objects (built and compiled models) between the
  tasks of one worker process;
* :func:`_run_batch` is the task every batched backend ships (``fn`` over a batch of
  items, timed on the worker);
* worker processes run with one BLAS / OpenMP thread (:data:`SINGLE_THREAD_ENV`, set
  in their environment before they start), leave Ctrl-C to the driver and die with it
  (:func:`die_with_parent`); every worker keeps a crossing's freed heap for the next
  one (glibc thresholds, :func:`hldesign._malloc._tune_malloc`).

Only the standard library is imported here.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from hldesign._cache import registered
from hldesign._malloc import _tune_malloc

__all__ = ["SINGLE_THREAD_ENV", "DIE_WITH_PARENT_ENV", "worker_cache", "die_with_parent",
           "is_batched"]

#: Environment that pins BLAS / OpenMP pools to one thread in worker processes.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                     "MKL_NUM_THREADS": "1"}

_WORKER_CACHE: dict = registered("executors.worker._WORKER_CACHE")


def worker_cache(key, factory: Callable[[], Any]):
    """Return the object cached under ``key`` in this process, building it once.

    Parameters
    ----------
    key : hashable
        Identifies the object (e.g. model options and parameter-set name).
    factory : callable
        Builds the object when it is not cached yet.

    Notes
    -----
    The cache holds the 32 most recently used objects per process.
    """
    try:
        value = _WORKER_CACHE.pop(key)
        _WORKER_CACHE[key] = value      # most recently used last
        return value
    except KeyError:
        value = _WORKER_CACHE[key] = factory()
        if len(_WORKER_CACHE) > 32:
            _WORKER_CACHE.pop(next(iter(_WORKER_CACHE)))
        return value


#: Set in the environment of the workers this module starts: they die with their driver.
DIE_WITH_PARENT_ENV = "HLDESIGN_DIE_WITH_PARENT"
_PR_SET_PDEATHSIG = 1
_DEATH_SIGNAL_SET = False


def die_with_parent() -> bool:
    """Make this (worker) process die with SIGKILL when its parent dies (Linux).

    ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through :mod:`ctypes`; a driver killed
    with ``kill -9`` then leaves no orphan workers.  If the parent is already
    gone (it died before this call), the process exits at once.  Elsewhere than
    Linux nothing is done.

    Returns
    -------
    bool
        Whether the death signal is set (now or earlier in this process).
    """
    global _DEATH_SIGNAL_SET
    if _DEATH_SIGNAL_SET or not sys.platform.startswith("linux"):
        return _DEATH_SIGNAL_SET
    import ctypes
    import multiprocessing

    parent = multiprocessing.parent_process()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        _DEATH_SIGNAL_SET = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
    if parent is not None and parent.pid is not None and os.getppid() != parent.pid:
        os._exit(1)    # the driver died before the death signal was set
    return _DEATH_SIGNAL_SET


def _pin_threads() -> None:
    """Initializer of ``"processes"`` workers: one BLAS thread, Ctrl-C left to the parent,
    death with the parent."""
    os.environ.update(SINGLE_THREAD_ENV)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    _tune_malloc(always=True)


def _getpid(_=None) -> int:
    return os.getpid()


def _start_worker(warm) -> None:
    """Initializer of ``"processes"`` workers: :func:`_pin_threads`, then the warm-up
    ``fn(*args)`` of :meth:`Executor.warm` (``warm = (fn, args)`` or ``None``)."""
    _pin_threads()
    if warm is not None:
        warm[0](*warm[1])


def _run_batch(fn: Callable, items: list) -> tuple[list, float]:
    """Worker side of a batch: ``([fn(x) for x in items], seconds)``; a function marked
    ``batched`` (:func:`is_batched`) takes the whole batch: ``fn(items)``."""
    _tune_malloc()
    if os.environ.get(DIE_WITH_PARENT_ENV):    # a LocalCluster's worker (restarted ones too)
        die_with_parent()
    t0 = time.perf_counter()
    out = list(fn(items)) if is_batched(fn) else [fn(x) for x in items]
    return out, time.perf_counter() - t0


def is_batched(fn: Callable) -> bool:
    """Whether ``fn`` maps a list of items to the list of their values (attribute
    ``fn.batched = True``: e.g. crossings run as lanes of one compiled loop), rather
    than one item to its value."""
    return getattr(fn, "batched", False) is True


@contextlib.contextmanager
def _single_thread_environ():
    """Set :data:`SINGLE_THREAD_ENV` in this process while children are spawned."""
    old = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
    os.environ.update(SINGLE_THREAD_ENV)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _children_ignore_sigint():
    """Processes spawned inside start with SIGINT blocked: Ctrl-C is the driver's to handle.

    (A terminal sends Ctrl-C to the whole process group; workers that died of it
    would print tracebacks and lose their tasks while the driver shuts down.)
    SIGINT is *blocked* in this thread meanwhile, not ignored: the children
    inherit the mask, and a SIGINT that reaches the driver in the window is
    delivered when the block ends (never lost).
    """
    main = threading.current_thread() is threading.main_thread()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if main else None
    try:
        yield
    finally:
        if main:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
