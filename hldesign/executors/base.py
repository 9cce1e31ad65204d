"""The interface every executor backend implements, and what they share.

:class:`Executor` runs ``fn(item)`` for many items.  A backend is a subclass with a
class attribute :attr:`~Executor.kind` (its name in the registry,
:mod:`hldesign.executors.registry`) and three methods:

* :meth:`~Executor.submit` — ``fn(*args)`` on a worker, returning a
  :class:`concurrent.futures.Future`;
* :meth:`~Executor.worker_pids` — the process ids of its workers;
* :meth:`~Executor._warm_workers` — run a warm-up in every worker;

and, when it starts workers, :meth:`~Executor._shutdown` (stop them) and the class
method :meth:`~Executor.start` (make one from a worker count, a scheduler address, a
time-out and a warm-up).  Everything else — batches (:class:`_Batcher`), the bound on
tasks in flight, progress, ordered :meth:`~Executor.map`, resubmitting the batches of a
lost worker (:meth:`~Executor._is_lost`, :meth:`~Executor._recover`), cancelling on
an interrupt, :meth:`~Executor.close` and the context manager — is here.

Only the standard library is imported here.
"""

from __future__ import annotations

import abc
import math
import numbers
import os
import statistics
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any, ClassVar

from hldesign.errors import HLDesignError, ParameterError
from hldesign.executors.worker import _run_batch

__all__ = ["Executor", "ExecutionError", "TARGET_TASK_S", "MAX_BATCH", "MAX_WORKERS_PER_CORE",
           "check_batch_size", "check_local_workers", "max_local_workers"]

#: Target duration of one batched task with ``batch_size="auto"`` [s].
TARGET_TASK_S = 0.3

#: Most items in one automatically sized batch.
MAX_BATCH = 256


class ExecutionError(HLDesignError, RuntimeError):
    """Workers kept dying: a task was lost more often than the executor retries."""


def check_batch_size(batch_size) -> None:
    """Raise :class:`~hldesign.errors.ParameterError` unless a positive integer or ``"auto"``."""
    if batch_size == "auto":
        return
    if isinstance(batch_size, bool) or not isinstance(batch_size, numbers.Integral) \
            or batch_size < 1:
        raise ParameterError(f"batch_size = {batch_size!r} must be a positive integer "
                             "or 'auto'")


class _Batcher:
    """Cuts ``enumerate(items)`` into batches of a fixed or a measured size.

    Parameters
    ----------
    items : iterable
        The items (``len()`` is used when it has one).
    batch_size : int or "auto"
        Items per batch, or sized from the measured per-item time.
    target_seconds : float
        Target compute time of an automatic batch [s].
    workers : int
        Workers sharing the items (caps automatic batches near the end).
    """

    def __init__(self, items: Iterable, batch_size, target_seconds: float, workers: int):
        check_batch_size(batch_size)
        self._source = iter(enumerate(items))
        self.remaining = len(items) if hasattr(items, "__len__") else None
        self.fixed = None if batch_size == "auto" else batch_size
        self.target_seconds = float(target_seconds)
        self.workers = max(int(workers), 1)
        #: per-item seconds of the last finished batches (the first ones include
        #: the workers' model builds; the median forgets them)
        self._per_item: deque = deque(maxlen=8)
        #: batches and items handed out so far
        self.n_batches = self.n_items = 0

    def record(self, n_items: int, seconds: float) -> None:
        """Remember that a batch of ``n_items`` took ``seconds`` on its worker."""
        if n_items > 0:
            self._per_item.append(seconds / n_items)

    def size(self) -> int:
        """Items in the next batch."""
        if self.fixed is not None:
            return self.fixed
        n = 1
        if self._per_item:
            per_item = statistics.median(self._per_item)
            n = MAX_BATCH if per_item <= 0 else int(self.target_seconds / per_item)
            n = min(max(n, 1), MAX_BATCH)
        if self.remaining is not None:
            n = min(n, max(1, -(-self.remaining // (2 * self.workers))))
        return n

    def next(self) -> list:
        """The next batch of ``(index, item)`` pairs (empty when the items are used up)."""
        batch = []
        for _ in range(self.size()):
            nxt = next(self._source, None)
            if nxt is None:
                break
            batch.append(nxt)
        if self.remaining is not None:
            self.remaining -= len(batch)
        if batch:
            self.n_batches += 1
            self.n_items += len(batch)
        return batch


#: Most local worker processes per core (more only contend for the cores and memory).
MAX_WORKERS_PER_CORE = 4


def max_local_workers() -> int:
    """The most local worker processes :func:`make_executor` starts (4 per core, at least 8)."""
    return max(MAX_WORKERS_PER_CORE * (os.cpu_count() or 1), 8)


def check_local_workers(workers, name: str = "workers") -> int:
    """Refuse a local worker count that is not a positive integer or far above the cores.

    Raises
    ------
    ParameterError
        ``workers`` < 1, not an integer, or above :func:`max_local_workers`.
    """
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise ParameterError(f"{name} = {workers!r} must be a positive integer")
    cap = max_local_workers()
    if workers > cap:
        raise ParameterError(
            f"{name} = {int(workers)}: at most {cap} local worker processes on this machine "
            f"({os.cpu_count() or 1} cores; each worker holds its own compiled models); use a "
            "Dask scheduler (--scheduler) for more")
    return int(workers)


def _check_target_seconds(target_seconds) -> None:
    if not (isinstance(target_seconds, numbers.Real) and math.isfinite(target_seconds)
            and target_seconds > 0):
        raise ParameterError(f"target_seconds = {target_seconds!r} s must be a finite "
                             "number > 0")


class Executor(abc.ABC):
    """Runs ``fn(item)`` for many items; one subclass per backend (see the module notes).

    Made by :func:`hldesign.execution.make_executor` from a registered kind, or directly
    from a subclass.  A context manager: leaving the block calls :meth:`close`.

    Parameters
    ----------
    workers : int
        Number of workers (1 for serial).
    in_flight : int, optional
        Most tasks (batches) submitted at a time (default four per worker, at least 8).
    max_restarts : int
        How often lost workers are replaced in one run before :class:`ExecutionError`.
    batch_size : int or "auto"
        Items per task for the batched backends (see :mod:`hldesign.execution`).
    target_seconds : float
        Target duration of an automatic batch [s].

    Attributes
    ----------
    kind : str
        The backend's name in the registry (``"serial"``, ``"processes"``, ``"dask"``).
    parallel : bool
        Class attribute: tasks run in worker processes of their own (a worker count
        given to :func:`~hldesign.execution.make_executor` is then checked against the
        cores); False for the serial executor.
    accepts_scheduler : bool
        Class attribute: the backend connects to a scheduler address
        (``make_executor(scheduler=...)`` picks the first registered one that does).
    workers, in_flight, max_restarts, batch_size, target_seconds
        As given.
    last_batches : object or None
        Batching of the last ``as_completed`` / ``map`` run (``n_batches``,
        ``n_items``); None before the first and for ``"serial"``.
    """

    kind: ClassVar[str] = ""
    parallel: ClassVar[bool] = True
    accepts_scheduler: ClassVar[bool] = False

    def __init__(self, workers: int = 1, *, in_flight: int | None = None,
                 max_restarts: int = 3, batch_size: int | str = "auto",
                 target_seconds: float = TARGET_TASK_S):
        check_batch_size(batch_size)
        _check_target_seconds(target_seconds)
        self.workers = int(workers)
        self.in_flight = in_flight or max(4 * self.workers, 8)
        self.max_restarts = max_restarts
        self.batch_size = batch_size
        self.target_seconds = target_seconds
        #: the batching of the last run (``n_batches``, ``n_items``; None when serial)
        self.last_batches = None
        #: tasks were still running when a run ended (an interrupt): stop, do not wait
        self._abandoned = False
        self._closed = False

    # -- the backend's part -------------------------------------------------------
    @classmethod
    def start(cls, workers: int, *, scheduler: str | None = None,
              timeout: float | None = None, warm: tuple | None = None) -> Executor:
        """Start an executor of this kind (what :func:`~hldesign.execution.make_executor`
        calls once it has checked the options).

        The default makes ``cls(workers)`` and then runs the warm-up; a backend that
        connects to a scheduler or starts its workers with the warm-up overrides it.

        Parameters
        ----------
        workers : int
            Workers to start (checked by the caller).
        scheduler : str, optional
            Address of a running scheduler (only for ``accepts_scheduler`` backends).
        timeout : float, optional
            Seconds to wait for the scheduler [s].
        warm : (callable, tuple), optional
            ``(fn, args)`` for :meth:`warm`, run before the executor is returned.

        Returns
        -------
        Executor
        """
        ex = cls(workers)
        if warm is not None:
            ex.warm(warm[0], *warm[1])
        return ex

    @abc.abstractmethod
    def submit(self, fn: Callable, *args):
        """Run ``fn(*args)`` on a worker.

        Parameters
        ----------
        fn : callable
            Module-level (picklable) function.
        *args
            Its (picklable) arguments.

        Returns
        -------
        concurrent.futures.Future
            Or an object with the same ``result()`` and ``cancel()`` (Dask's future).
        """

    @abc.abstractmethod
    def worker_pids(self) -> list[int]:
        """Process ids of the workers (this process for ``"serial"``)."""

    @abc.abstractmethod
    def _warm_workers(self, fn: Callable, args: tuple) -> None:
        """Run ``fn(*args)`` in every worker now and in every worker started later."""

    def _shutdown(self) -> None:
        """Stop the workers this executor started (:meth:`close` calls it once)."""
        return None     # the default: none started

    def _is_lost(self, exc: BaseException) -> bool:
        """Whether ``exc`` from a task's future means its worker died (the batch is redone)."""
        return False

    def _recover(self, restarts: int) -> None:
        """Replace the lost workers before the lost batches are resubmitted."""
        return None     # the default: nothing is ever lost (:meth:`_is_lost`)

    # -- warm-up ------------------------------------------------------------------
    def warm(self, fn: Callable, *args) -> float:
        """Run ``fn(*args)`` once in every worker now, and in every worker started later.

        For the per-worker work that every task would otherwise pay on its first call
        (imports, building and compiling a model into
        :func:`~hldesign.execution.worker_cache`, reading the compile cache), done before
        the caller's clock starts: the first tasks then run at the warm rate.
        ``"processes"`` workers run it as their initializer (the pool is restarted with
        it, before any task), Dask workers through a worker plugin (also on workers
        that join or restart later), the serial executor in this process.

        Parameters
        ----------
        fn : callable
            Module-level (picklable) function; its result is dropped.
        *args
            Its (picklable) arguments.

        Returns
        -------
        float
            Wall time of the warm-up [s].
        """
        t0 = time.perf_counter()
        self._warm_workers(fn, tuple(args))
        return time.perf_counter() - t0

    # -- running ------------------------------------------------------------------
    def as_completed(self, fn: Callable, items: Iterable,
                     batch_size: int | str | None = None) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(items[index]))`` as tasks finish (any order).

        Each index is yielded exactly once, also when worker processes die
        on the way.  An exception raised by ``fn`` is re-raised here (the
        remaining tasks are cancelled).

        Parameters
        ----------
        fn : callable
            Module-level function of one argument.
        items : iterable
            Task arguments (picklable).
        batch_size : int or "auto", optional
            Items per task (default: the executor's :attr:`batch_size`);
            ignored by the serial executor.
        """
        batches = self.last_batches = _Batcher(
            items, self.batch_size if batch_size is None else batch_size,
            self.target_seconds, self.workers)
        yield from self._run_batches(fn, batches)

    def _run_batches(self, fn: Callable, batches: _Batcher) -> Iterator[tuple[int, Any]]:
        """Submit batches (at most :attr:`in_flight` at a time) and yield their items.

        A batch whose future fails with a lost worker (:meth:`_is_lost`) is
        resubmitted, with every batch still pending, after :meth:`_recover`; a batch
        is yielded only once all its items are finished.
        """
        import concurrent.futures as cf

        pending: dict = {}          # future -> batch of (index, item)
        lost: list = []             # batches to resubmit after a recovery
        restarts = 0
        try:
            self._fill(pending, lost, fn, batches)
            while pending:
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    batch = pending.pop(fut)
                    for (i, _), value in zip(batch, self._values(fut, batch, batches, lost)):
                        yield i, value
                if lost:
                    restarts += 1
                    lost.extend(pending.values())
                    pending.clear()
                    self._check_restarts(restarts)
                    self._recover(restarts)
                self._fill(pending, lost, fn, batches)
        finally:
            if pending:
                self._abandoned = True
            for fut in pending:
                fut.cancel()

    def _fill(self, pending: dict, lost: list, fn: Callable, batches: _Batcher) -> None:
        """Submit lost batches first, then new ones, until :attr:`in_flight` are pending."""
        while len(pending) < self.in_flight:
            batch = lost.pop() if lost else batches.next()
            if not batch:
                return
            pending[self.submit(_run_batch, fn, [x for _, x in batch])] = batch

    def _values(self, fut, batch: list, batches: _Batcher, lost: list) -> list:
        """The values of a finished batch (none when its worker was lost: queued again)."""
        try:
            values, seconds = fut.result()
        except Exception as exc:
            if not self._is_lost(exc):
                raise
            lost.append(batch)
            return []
        batches.record(len(batch), seconds)
        return values

    def _check_restarts(self, restarts: int) -> None:
        if restarts > self.max_restarts:
            raise ExecutionError(f"worker processes died {restarts} times; giving up "
                                 f"(a task may crash its worker or exhaust memory)")

    def map(self, fn: Callable, items: Iterable, progress: Callable | None = None,
            batch_size: int | str | None = None) -> list:
        """Return ``[fn(item) for item in items]`` in order.

        Parameters
        ----------
        fn : callable
            Module-level function of one argument.
        items : iterable
            Task arguments (picklable).
        progress : callable, optional
            Called as ``progress(done, total)`` after each finished item.
        batch_size : int or "auto", optional
            Items per task (default: the executor's :attr:`batch_size`).
        """
        items = list(items)
        out: list = [None] * len(items)
        for done, (i, value) in enumerate(self.as_completed(fn, items, batch_size),
                                          start=1):
            out[i] = value
            if progress is not None:
                progress(done, len(items))
        return out

    # -- lifetime -----------------------------------------------------------------
    def close(self) -> None:
        """Shut down worker pools this executor started (within a few seconds).

        After an interrupted run (tasks were still running) the worker
        processes are killed instead of waited for.  A second call does nothing.
        """
        if not self._closed:
            self._closed = True
            self._shutdown()

    def abandon(self) -> None:
        """Stop the workers now, without waiting for the tasks they are running (after an
        interrupt: a process pool is terminated, a LocalCluster's workers are killed)."""
        self._abandoned = True
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"{type(self).__name__}(kind={self.kind!r}, workers={self.workers})"
