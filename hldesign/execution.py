"""One executor layer for many independent crossings.

Everything that runs many independent tasks (Monte Carlo verification,
Pareto sweeps, robust-design case evaluations, ``hldesign sweep``) goes
through :func:`make_executor`:

* ``"serial"`` — in this process, in order (default; bit-for-bit reference);
* ``"processes"`` — local worker processes (``concurrent.futures``, spawn);
* ``"dask"`` — a ``dask.distributed`` client: a :class:`~distributed.LocalCluster`
  with one worker per core by default, or an existing scheduler given by
  its address (``tcp://host:8786``), which is how a batch system set up with
  dask-jobqueue is used (see ``docs/sweep.md``).

Tasks are ``fn(item)`` with ``fn`` a module-level (picklable) function.
Workers keep expensive objects (built and compiled models) between tasks with
:func:`worker_cache`.  BLAS / OpenMP pools are pinned to one thread in worker
processes (the variables are in the workers' environment before they start,
so OpenBLAS reads them when numpy loads).

Batches
-------
A Dask round trip costs a few milliseconds per task (client, scheduler and
pickling), as much as a short crossing.  The ``"processes"`` and ``"dask"``
executors therefore send several items per task (a *batch*) and yield each
item's result separately.  ``batch_size="auto"`` (the default) starts with
single items and then sizes each batch from the measured per-item time on
the workers so that a task lasts about ``target_seconds`` (default
:data:`TARGET_TASK_S`), never more than :data:`MAX_BATCH` items, and at
most a ``1 / (2 workers)`` share of the items not yet submitted (so that the
last tasks stay balanced); an integer fixes the batch size.  The serial
executor runs item by item.

Robustness
----------
* At most ``in_flight`` tasks (batches) are submitted at a time (default four
  per worker), so a million-task sweep does not build a million futures.
* A worker process that dies (killed, out of memory, lost node) does not lose
  its task: Dask reschedules it on another worker; the ``"processes"`` pool is
  restarted and the unfinished tasks are resubmitted (at most
  ``max_restarts`` times).  A batch is yielded only once all its items are
  finished, so a lost batch is redone whole and every item is yielded
  exactly once.
* ``KeyboardInterrupt`` (Ctrl-C) cancels every pending task; ``close()``
  stops worker pools this executor started within seconds.
* An unreachable scheduler is a one-line :class:`~hldesign.errors.ParameterError`.

Examples
--------
>>> from hldesign.execution import make_executor
>>> with make_executor("serial") as ex:
...     ex.map(abs, [-1, 2, -3])
[1, 2, 3]
"""

from __future__ import annotations

import contextlib
import logging
import math
import numbers
import os
import signal
import statistics
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from hldesign._cache import registered
from hldesign.errors import HLDesignError, ParameterError

__all__ = ["EXECUTOR_KINDS", "ExecutionError", "Executor", "make_executor", "worker_cache",
           "TARGET_TASK_S", "MAX_BATCH", "check_batch_size", "check_local_workers",
           "die_with_parent", "max_local_workers", "check_scheduler_address"]

log = logging.getLogger(__name__)

EXECUTOR_KINDS = ("serial", "processes", "dask")

#: Environment that pins BLAS / OpenMP pools to one thread in worker processes.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                     "MKL_NUM_THREADS": "1"}

KILLED_LIMIT_TEXT = "distributed.scheduler.allowed-failures + 1"

#: Seconds to wait for a Dask scheduler before giving up.
CONNECT_TIMEOUT_S = 10.0

#: Target duration of one batched task with ``batch_size="auto"`` [s].
TARGET_TASK_S = 0.3

#: Most items in one automatically sized batch.
MAX_BATCH = 256

_WORKER_CACHE: dict = registered("execution._WORKER_CACHE")


class ExecutionError(HLDesignError, RuntimeError):
    """Workers kept dying: a task was lost more often than the executor retries."""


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


def _getpid(_=None) -> int:
    return os.getpid()


def _start_worker(warm) -> None:
    """Initializer of ``"processes"`` workers: :func:`_pin_threads`, then the warm-up
    ``fn(*args)`` of :meth:`Executor.warm` (``warm = (fn, args)`` or ``None``)."""
    _pin_threads()
    if warm is not None:
        warm[0](*warm[1])


#: glibc ``mallopt`` parameters, and the values :func:`_tune_malloc` sets [bytes].
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MALLOC_MMAP_THRESHOLD = 32 << 20
MALLOC_TRIM_THRESHOLD = 64 << 20

#: ``None`` until :func:`_tune_malloc` ran in this process, then whether it changed glibc.
_MALLOC_TUNED: bool | None = None


def _tune_malloc() -> bool:
    """Undo a fixed ``MALLOC_TRIM_THRESHOLD_`` in this (worker) process, once.

    Dask nannies start workers with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``).  Any fixed threshold switches off
    glibc's dynamic mmap threshold, so every array above 128 KiB becomes a fresh
    ``mmap`` with its page faults: measured, a sweep task took 30-32 ms in such
    a process instead of 20-21 ms.  This sets the thresholds to the ceiling the
    dynamic rule reaches by itself (mmap above 32 MiB, trim above 64 MiB of free
    heap top), which gives the 20 ms back and still returns memory to the OS.
    Nothing is changed when the variable is unset or the C library is not glibc.

    Returns
    -------
    bool
        Whether the thresholds were changed (now or earlier in this process).
    """
    global _MALLOC_TUNED
    if _MALLOC_TUNED is None:
        _MALLOC_TUNED = False
        if os.environ.get("MALLOC_TRIM_THRESHOLD_"):
            try:
                import ctypes

                libc = ctypes.CDLL(None)
                _MALLOC_TUNED = bool(libc.mallopt(_M_MMAP_THRESHOLD, MALLOC_MMAP_THRESHOLD)
                                     and libc.mallopt(_M_TRIM_THRESHOLD,
                                                      MALLOC_TRIM_THRESHOLD))
            except (OSError, AttributeError):
                pass
    return _MALLOC_TUNED


def _run_batch(fn: Callable, items: list) -> tuple[list, float]:
    """Worker side of a batch: ``([fn(x) for x in items], seconds)``."""
    _tune_malloc()
    if os.environ.get(DIE_WITH_PARENT_ENV):    # a LocalCluster's worker (restarted ones too)
        die_with_parent()
    t0 = time.perf_counter()
    out = [fn(x) for x in items]
    return out, time.perf_counter() - t0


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


def _process_pool(n: int, warm=None):
    """A spawn ``ProcessPoolExecutor`` whose ``n`` workers started with one BLAS thread
    (and ran the warm-up ``warm = (fn, args)`` of :meth:`Executor.warm`, if given)."""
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


def _kill_cluster_workers(cluster) -> None:
    """SIGKILL the worker processes of a LocalCluster (their tasks were cancelled)."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        proc = getattr(getattr(nanny, "process", None), "process", None)
        pid = getattr(proc, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


class Executor:
    """Runs ``fn(item)`` for many items; see :func:`make_executor`.

    Attributes
    ----------
    kind : str
        ``"serial"``, ``"processes"`` or ``"dask"``.
    workers : int
        Number of workers (1 for serial).
    in_flight : int
        Most tasks (batches) submitted at a time.
    max_restarts : int
        How often a broken ``"processes"`` pool is restarted in one run.
    batch_size : int or "auto"
        Items per task for ``"processes"`` and ``"dask"`` (see the module notes).
    target_seconds : float
        Target duration of an automatic batch [s].
    last_batches : object or None
        Batching of the last ``as_completed`` / ``map`` run (``n_batches``,
        ``n_items``); None before the first and for ``"serial"``.
    """

    def __init__(self, kind: str, workers: int, backend=None, owned=(),
                 in_flight: int | None = None, max_restarts: int = 3,
                 batch_size: int | str = "auto", target_seconds: float = TARGET_TASK_S):
        check_batch_size(batch_size)
        if not (isinstance(target_seconds, numbers.Real) and math.isfinite(target_seconds)
                and target_seconds > 0):
            raise ParameterError(f"target_seconds = {target_seconds!r} s must be a finite "
                                 "number > 0")
        self.kind = kind
        self.workers = workers
        self._backend = backend
        self._owned = list(owned)
        self.in_flight = in_flight or max(4 * workers, 8)
        self.max_restarts = max_restarts
        self.batch_size = batch_size
        self.target_seconds = target_seconds
        #: the batching of the last run (``n_batches``, ``n_items``; None when serial)
        self.last_batches = None
        self._abandoned = False
        self._warm = None

    # -- warm-up ------------------------------------------------------------------
    def warm(self, fn: Callable, *args) -> float:
        """Run ``fn(*args)`` once in every worker now, and in every worker started later.

        For the per-worker work that every task would otherwise pay on its first call
        (imports, building and compiling a model into :func:`worker_cache`, reading the
        compile cache), done before the caller's clock starts: the first tasks then
        run at the warm rate.  ``"processes"`` workers run it as their initializer
        (the pool is restarted with it, before any task), Dask workers through a
        worker plugin (also on workers that join or restart later), the serial
        executor in this process.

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
        if self.kind == "serial":
            fn(*args)
        elif self.kind == "processes":
            self._warm = (fn, tuple(args))
            old = self._backend
            _kill_pool(old)
            self._backend = _process_pool(self.workers, self._warm)
            self._owned = [self._backend if o is old else o for o in self._owned]
        else:
            from hldesign._warm import WarmPlugin

            self._backend.register_plugin(WarmPlugin(fn, args), name=WarmPlugin.NAME)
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
        if self.kind == "serial":
            for i, item in enumerate(items):
                yield i, fn(item)
            return
        batches = self.last_batches = _Batcher(
            items, self.batch_size if batch_size is None else batch_size,
            self.target_seconds, self.workers)
        if self.kind == "processes":
            yield from self._as_completed_processes(fn, batches)
            return
        yield from self._as_completed_dask(fn, batches)

    def _as_completed_processes(self, fn, batches: _Batcher):
        import concurrent.futures as cf
        from concurrent.futures.process import BrokenProcessPool

        pending: dict = {}          # future -> batch of (index, item)
        lost: list = []             # batches to resubmit after a restart
        restarts = 0

        def fill():
            while len(pending) < self.in_flight:
                batch = lost.pop() if lost else batches.next()
                if not batch:
                    return
                pending[self._backend.submit(_run_batch, fn, [x for _, x in batch])] = batch

        try:
            fill()
            while pending:
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    batch = pending.pop(fut)
                    try:
                        values, seconds = fut.result()
                    except BrokenProcessPool:
                        lost.append(batch)
                        continue
                    batches.record(len(batch), seconds)
                    for (i, _), value in zip(batch, values):
                        yield i, value
                if lost:
                    restarts += 1
                    lost.extend(pending.values())
                    pending.clear()
                    self._restart_pool(restarts)
                fill()
        finally:
            if pending:
                self._abandoned = True
            for fut in pending:
                fut.cancel()

    def _restart_pool(self, restarts: int) -> None:
        if restarts > self.max_restarts:
            raise ExecutionError(f"worker processes died {restarts} times; giving up "
                                 f"(a task may crash its worker or exhaust memory)")
        log.warning("a worker process died; restarting the pool (%d of at most %d)",
                    restarts, self.max_restarts)
        old = self._backend
        _kill_pool(old)
        self._backend = _process_pool(self.workers, self._warm)
        self._owned = [self._backend if o is old else o for o in self._owned]

    def _as_completed_dask(self, fn, batches: _Batcher):
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        live: dict = {}             # key -> (batch of (index, item), future)
        stream = as_completed(loop=self._backend.loop)

        def submit_one() -> None:
            batch = batches.next()
            if batch:
                fut = self._backend.submit(_run_batch, fn, [x for _, x in batch], pure=False)
                live[fut.key] = (batch, fut)
                stream.add(fut)

        try:
            for _ in range(self.in_flight):
                submit_one()
            for fut in stream:
                try:
                    values, seconds = fut.result()
                except KilledWorker as exc:
                    first = live[fut.key][0][0][0]
                    raise ExecutionError(
                        f"task {first} was running on {KILLED_LIMIT_TEXT} workers "
                        f"that died ({str(exc)[:200]})") from None
                batch, _ = live.pop(fut.key)
                batches.record(len(batch), seconds)
                for (i, _), value in zip(batch, values):
                    yield i, value
                submit_one()
        finally:
            if live:
                self._abandoned = True      # close() stops the workers without waiting
                with contextlib.suppress(Exception):
                    self._backend.cancel([f for _, f in live.values()])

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

    def worker_pids(self) -> list[int]:
        """Process ids of the workers (this process for ``"serial"``)."""
        if self.kind == "serial":
            return [os.getpid()]
        if self.kind == "processes":
            return sorted(p.pid for p in (self._backend._processes or {}).values())
        return sorted(self._backend.run(_getpid).values())

    # -- lifetime -----------------------------------------------------------------
    def close(self) -> None:
        """Shut down worker pools this executor started (within a few seconds).

        After an interrupted run (tasks were still running) the worker
        processes of a LocalCluster are killed instead of waited for.
        """
        if self._abandoned:
            for obj in self._owned:
                if hasattr(obj, "workers") and not hasattr(obj, "submit"):   # a LocalCluster
                    _kill_cluster_workers(obj)
        for obj in reversed(self._owned):
            try:
                if hasattr(obj, "shutdown"):
                    _kill_pool(obj)
                else:
                    obj.close(timeout=5)
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        self._owned.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"Executor(kind={self.kind!r}, workers={self.workers})"


def check_scheduler_address(scheduler: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse a malformed or unreachable Dask scheduler address in one line.

    Checked before a :class:`distributed.Client` is made: a client that fails to
    connect prints a traceback when it is garbage collected.  ``tcp://`` (and
    scheme-less) addresses are also probed with a TCP connection.

    Raises
    ------
    ParameterError
        The address does not parse (``notaurl``: no port) or nothing listens there.
    """
    import socket

    from distributed.comm.addressing import parse_address, parse_host_port

    text = str(scheduler)
    try:
        scheme, location = parse_address(text, strict=False)
        host, port = (parse_host_port(location) if scheme in ("tcp", "tls") else (None, None))
    except (ValueError, TypeError) as exc:
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise ParameterError(f"cannot reach the Dask scheduler at {text!r}: not an address "
                             f"like tcp://host:8786 ({why})") from None
    if scheme == "tcp" and port:
        try:
            socket.create_connection((host, int(port)), timeout=timeout).close()
        except OSError as exc:
            raise ParameterError(f"cannot reach the Dask scheduler at {text!r} within "
                                 f"{timeout:g} s ({exc.strerror or exc})") from None


def _connect(scheduler: str, timeout: float):
    from distributed import Client

    check_scheduler_address(scheduler, timeout)
    try:
        client = Client(scheduler, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ParameterError(
            f"cannot reach the Dask scheduler at {scheduler!r} within {timeout:g} s "
            f"({why[:200]})") from None
    n = len(client.scheduler_info().get("workers", {}))
    return Executor("dask", n or 1, client, owned=[client])


def _local_cluster(n: int):
    from distributed import Client, LocalCluster

    cluster = None
    try:
        with _children_ignore_sigint():
            # dashboard on a free port: None does not switch it off (dask/distributed#8136)
            # and the default 8787 warns when another cluster holds it
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0",
                                   env=dict(SINGLE_THREAD_ENV, **{DIE_WITH_PARENT_ENV: "1"}),
                                   silence_logs=logging.ERROR)
        client = Client(cluster, set_as_default=False)
        client.run(die_with_parent)   # the workers die with this driver (kill -9 included)
    except BaseException as exc:      # an interrupt while the workers start: stop them
        if cluster is not None:
            _kill_cluster_workers(cluster)
            with contextlib.suppress(Exception):
                cluster.close(timeout=5)
        if isinstance(exc, (RuntimeError, OSError, TimeoutError)):
            raise ExecutionError(
                f"cannot start a Dask LocalCluster of {n} worker(s): {exc} (a script that "
                "starts one needs an `if __name__ == '__main__':` guard)") from None
        raise
    return Executor("dask", n, client, owned=[client, cluster])


def make_executor(kind: str | Executor | None = "serial", workers: int | None = None,
                  scheduler: str | None = None,
                  timeout: float | None = None,
                  batch_size: int | str = "auto", warm: tuple | None = None) -> Executor:
    """Return an :class:`Executor`.

    Parameters
    ----------
    kind : {"serial", "processes", "dask"} or Executor, optional
        Where tasks run; an :class:`Executor` is returned as it is.
    workers : int, optional
        Worker processes (default: one per core) for ``"processes"`` and a
        LocalCluster.
    scheduler : str, optional
        Address of a running Dask scheduler, e.g. ``tcp://10.0.0.1:8786``
        (implies ``"dask"``; refused with ``"processes"``).
    timeout : float, optional
        Seconds to wait for the scheduler [s] (default :data:`CONNECT_TIMEOUT_S`).
    batch_size : int or "auto"
        Items per task for ``"processes"`` and ``"dask"``; ``"auto"`` sizes
        batches to about :data:`TARGET_TASK_S` of work (see the module notes).
        Not applied to an :class:`Executor` passed as ``kind``.
    warm : (callable, tuple), optional
        ``(fn, args)``: :meth:`Executor.warm` ``fn(*args)`` in every worker before the
        executor is returned (``"processes"``: the pool starts with it, once).

    Raises
    ------
    ParameterError
        Unknown kind, bad worker count or batch size, dask not installed or
        scheduler unreachable.
    """
    if isinstance(kind, Executor):
        return kind
    check_batch_size(batch_size)
    ex = _make(kind, workers, scheduler, timeout, warm)
    ex.batch_size = batch_size
    if warm is not None and ex.kind != "processes":
        ex.warm(warm[0], *warm[1])
    return ex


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


def _make(kind, workers, scheduler, timeout, warm=None) -> Executor:
    if scheduler is not None:
        if kind == "processes":
            raise ParameterError(f"executor = {kind!r} cannot use a scheduler address; "
                                 "a scheduler means executor = 'dask'")
        kind = "dask"
    kind = kind or "serial"
    if kind not in EXECUTOR_KINDS:
        raise ParameterError(f"executor = {kind!r} is not one of {', '.join(EXECUTOR_KINDS)}")
    if workers is not None:
        if scheduler is None and kind != "serial":
            check_local_workers(workers)
        elif isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ParameterError(f"workers = {workers!r} must be a positive integer")
    n = workers or os.cpu_count() or 1
    if kind == "serial":
        return Executor("serial", 1)
    if kind == "processes":
        pool = _process_pool(n, None if warm is None else (warm[0], tuple(warm[1])))
        ex = Executor("processes", n, pool, owned=[pool])
        ex._warm = None if warm is None else (warm[0], tuple(warm[1]))
        return ex
    try:
        import distributed  # noqa: F401
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ParameterError("executor = 'dask' needs dask.distributed: "
                             "pip install 'dask[distributed]'") from exc
    if scheduler is not None:
        return _connect(str(scheduler), float(CONNECT_TIMEOUT_S if timeout is None else timeout))
    return _local_cluster(n)
