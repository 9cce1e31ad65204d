"""One executor layer for many independent crossings.

Everything that runs many independent tasks (Monte Carlo verification,
Pareto sweeps, robust-design case evaluations, ``hldesign sweep``) goes
through :func:`make_executor`, which makes one of the backends registered in
:mod:`hldesign.executors` (one :class:`~hldesign.executors.base.Executor` subclass
each, :func:`~hldesign.executors.registry.register_executor`):

* ``"serial"`` — in this process, in order (default; bit-for-bit reference;
  :class:`~hldesign.executors.serial.SerialExecutor`);
* ``"processes"`` — local worker processes (``concurrent.futures``, spawn;
  :class:`~hldesign.executors.processes.ProcessExecutor`);
* ``"dask"`` (:class:`~hldesign.executors.dask.DaskExecutor`) — a ``dask.distributed``
  client: a :class:`~distributed.LocalCluster` with one worker per core by default,
  or an existing scheduler given by its address (``tcp://host:8786``), which is
  how a batch system set up with dask-jobqueue is used (see ``docs/sweep.md``).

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

import os

from hldesign.errors import ParameterError
from hldesign.executors.base import (
    MAX_BATCH,
    MAX_WORKERS_PER_CORE,
    TARGET_TASK_S,
    ExecutionError,
    Executor,
    _Batcher,
    check_batch_size,
    check_local_workers,
    max_local_workers,
)
from hldesign.executors.dask import CONNECT_TIMEOUT_S, check_scheduler_address
from hldesign.executors.registry import (
    EXECUTORS,
    executor_class,
    executor_kinds,
    register_executor,
    scheduler_executor,
)
from hldesign.executors.worker import (
    DIE_WITH_PARENT_ENV,
    SINGLE_THREAD_ENV,
    die_with_parent,
    worker_cache,
)

__all__ = ["EXECUTOR_KINDS",  # noqa: F822 - module __getattr__ (follows the registry)
           "ExecutionError", "Executor", "make_executor", "worker_cache",
           "TARGET_TASK_S", "MAX_BATCH", "check_batch_size", "check_local_workers",
           "die_with_parent", "max_local_workers", "check_scheduler_address",
           "executor_kinds", "register_executor"]

# re-exported for the callers that import them from here
_REEXPORTED = (_Batcher, MAX_WORKERS_PER_CORE, DIE_WITH_PARENT_ENV, SINGLE_THREAD_ENV)


def __getattr__(name: str):
    # EXECUTOR_KINDS follows the registry (a backend registered later is in it)
    if name == "EXECUTOR_KINDS":
        return executor_kinds()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_executor(kind: str | Executor | None = "serial", workers: int | None = None,
                  scheduler: str | None = None,
                  timeout: float | None = None,
                  batch_size: int | str = "auto", warm: tuple | None = None) -> Executor:
    """Return an :class:`~hldesign.executors.base.Executor`.

    Parameters
    ----------
    kind : str or Executor, optional
        Where tasks run: a registered kind (built in: ``"serial"``, ``"processes"``,
        ``"dask"``); an :class:`Executor` is returned as it is.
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
        ``(fn, args)``: :meth:`~hldesign.executors.base.Executor.warm` ``fn(*args)`` in
        every worker before the executor is returned (``"processes"``: the pool starts
        with it, once).

    Raises
    ------
    ParameterError
        Unknown kind, bad worker count or batch size, dask not installed or
        scheduler unreachable.
    """
    if isinstance(kind, Executor):
        return kind
    check_batch_size(batch_size)
    cls = _executor_for(kind, scheduler)
    n = _worker_count(cls, workers, scheduler)
    ex = cls.start(n, scheduler=scheduler,
                   timeout=CONNECT_TIMEOUT_S if timeout is None else timeout,
                   warm=None if warm is None else (warm[0], tuple(warm[1])))
    ex.batch_size = batch_size
    return ex


def _executor_for(kind, scheduler) -> type:
    """The backend class: ``kind``'s, or with a scheduler address the backend that
    connects to one (a kind that starts its own workers cannot)."""
    kind = kind or "serial"
    if scheduler is None:
        return executor_class(kind)
    cls = EXECUTORS.get(kind) if isinstance(kind, str) else None
    if cls is not None and cls.accepts_scheduler:
        return cls
    if cls is not None and cls.parallel:
        remote = scheduler_executor().kind
        raise ParameterError(f"executor = {kind!r} cannot use a scheduler address; "
                             f"a scheduler means executor = {remote!r}")
    return scheduler_executor()


def _worker_count(cls: type, workers, scheduler) -> int:
    """``workers`` checked (local processes against the cores), or one per core."""
    if workers is not None:
        if scheduler is None and cls.parallel:
            check_local_workers(workers)
        elif isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ParameterError(f"workers = {workers!r} must be a positive integer")
    return workers or os.cpu_count() or 1
