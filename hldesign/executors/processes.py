"""The ``"processes"`` executor: a local ``concurrent.futures`` pool of spawned workers.

The workers start with one BLAS thread, SIGINT blocked (Ctrl-C is the driver's) and
a death signal tied to the driver (:mod:`hldesign.executors.worker`).  A worker that
dies breaks the pool: the pool is restarted and the unfinished batches are resubmitted
(at most ``max_restarts`` times per run).  :meth:`ProcessExecutor.close` terminates the
workers at once.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable

from hldesign.executors.base import Executor
from hldesign.executors.worker import (
    _children_ignore_sigint,
    _getpid,
    _single_thread_environ,
    _start_worker,
)

__all__ = ["ProcessExecutor"]

log = logging.getLogger("hldesign.execution")


def _process_pool(n: int, warm=None):
    """A spawn ``ProcessPoolExecutor`` whose ``n`` workers started with one BLAS thread
    (and ran the warm-up ``warm = (fn, args)`` of
    :meth:`~hldesign.executors.base.Executor.warm`, if given)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    pool = None
    try:
        with _single_thread_environ(), _children_ignore_sigint():
            pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                          initializer=_start_worker, initargs=(warm,))
            # start every worker now, while the environment is pinned
            list(pool.map(_getpid, range(n)))
    except BaseException:   # an interrupt while the workers start: stop them
        if pool is not None:
            _kill_pool(pool)
        raise
    return pool


def _kill_pool(pool) -> None:
    """Stop a process pool now: cancel queued work, terminate its workers."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(timeout=5)
    # let the pool's manager thread finish closing its wake-up pipe: otherwise the
    # interpreter's exit hook (concurrent.futures.process._python_exit) can write to the
    # pipe while the thread closes it and print an "OSError: Bad file descriptor" traceback
    thread = getattr(pool, "_executor_manager_thread", None)
    if thread is not None:
        with contextlib.suppress(Exception):
            thread.join(timeout=5)


class ProcessExecutor(Executor):
    """Tasks in ``workers`` local spawned processes (``concurrent.futures``).

    Parameters
    ----------
    workers : int
        Worker processes, started now.
    warm : (callable, tuple), optional
        ``(fn, args)`` every worker runs when it starts (:meth:`warm`).
    **options
        As :class:`~hldesign.executors.base.Executor`.
    """

    kind = "processes"

    def __init__(self, workers: int, *, warm: tuple | None = None, **options):
        super().__init__(workers, **options)
        self._warm = None if warm is None else (warm[0], tuple(warm[1]))
        #: the pool (:meth:`abandon` / :meth:`close` terminate its processes)
        self._backend = _process_pool(self.workers, self._warm)

    @classmethod
    def start(cls, workers: int, *, scheduler: str | None = None,
              timeout: float | None = None, warm: tuple | None = None) -> ProcessExecutor:
        """A pool of ``workers`` processes that start with the warm-up (once)."""
        return cls(workers, warm=warm)

    def submit(self, fn: Callable, *args):
        """``fn(*args)`` on the pool; a :class:`concurrent.futures.Future`."""
        return self._backend.submit(fn, *args)

    def worker_pids(self) -> list[int]:
        """Process ids of the pool's workers."""
        return sorted(p.pid for p in (self._backend._processes or {}).values())

    def _warm_workers(self, fn: Callable, args: tuple) -> None:
        self._warm = (fn, tuple(args))
        self._replace_pool()

    def _is_lost(self, exc: BaseException) -> bool:
        from concurrent.futures.process import BrokenProcessPool

        return isinstance(exc, BrokenProcessPool)

    def _recover(self, restarts: int) -> None:
        log.warning("a worker process died; restarting the pool (%d of at most %d)",
                    restarts, self.max_restarts)
        self._replace_pool()

    def _replace_pool(self) -> None:
        _kill_pool(self._backend)
        self._backend = _process_pool(self.workers, self._warm)

    def _shutdown(self) -> None:
        with contextlib.suppress(Exception):  # best effort at shutdown
            _kill_pool(self._backend)
