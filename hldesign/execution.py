"""One executor layer for many independent crossings.

Everything that runs many independent tasks (Monte Carlo verification,
Pareto sweeps, robust-design case evaluations, ``hldesign sweep``) goes
through :func:`make_executor`:

* ``"serial"`` — in this process, in order (default; bit-for-bit reference);
* ``"processes"`` — local worker processes (``concurrent.futures``, spawn);
* ``"dask"`` — a ``dask.distributed`` client: a :class:`~distributed.LocalCluster`
  with one worker per core by default, or an existing scheduler given by
  its address (``tcp://host:8786``), which is how a batch system set up with
  dask-jobqueue is used.

Tasks are ``fn(item)`` with ``fn`` a module-level (picklable) function.
Workers keep expensive objects (built and compiled models) between tasks with
:func:`worker_cache`.  BLAS is pinned to one thread in worker processes.

Examples
--------
>>> from hldesign.execution import make_executor
>>> with make_executor("serial") as ex:
...     ex.map(abs, [-1, 2, -3])
[1, 2, 3]
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from hldesign.errors import ParameterError

__all__ = ["Executor", "make_executor", "worker_cache", "EXECUTOR_KINDS"]

EXECUTOR_KINDS = ("serial", "processes", "dask")

#: Environment that pins BLAS / OpenMP pools to one thread in worker processes.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                     "MKL_NUM_THREADS": "1"}

_WORKER_CACHE: dict = {}


def worker_cache(key, factory: Callable[[], Any]):
    """Return the object cached under ``key`` in this process, building it once.

    Parameters
    ----------
    key : hashable
        Identifies the object (e.g. model options and parameter-set name).
    factory : callable
        Builds the object when it is not cached yet.
    """
    try:
        return _WORKER_CACHE[key]
    except KeyError:
        value = _WORKER_CACHE[key] = factory()
        if len(_WORKER_CACHE) > 32:
            _WORKER_CACHE.pop(next(iter(_WORKER_CACHE)))
        return value


def _pin_threads() -> None:
    os.environ.update(SINGLE_THREAD_ENV)


class Executor:
    """Runs ``fn(item)`` for many items; see :func:`make_executor`.

    Attributes
    ----------
    kind : str
        ``"serial"``, ``"processes"`` or ``"dask"``.
    workers : int
        Number of workers (1 for serial).
    """

    def __init__(self, kind: str, workers: int, backend=None, owned=()):
        self.kind = kind
        self.workers = workers
        self._backend = backend
        self._owned = list(owned)

    # -- running ------------------------------------------------------------------
    def as_completed(self, fn: Callable, items: Iterable) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(items[index]))`` as tasks finish (any order)."""
        items = list(items)
        if self.kind == "serial":
            for i, item in enumerate(items):
                yield i, fn(item)
            return
        if self.kind == "processes":
            import concurrent.futures as cf

            futures = {self._backend.submit(fn, item): i for i, item in enumerate(items)}
            try:
                for fut in cf.as_completed(futures):
                    yield futures[fut], fut.result()
            finally:
                for fut in futures:
                    fut.cancel()
            return
        from distributed import as_completed

        futures = self._backend.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                yield index[fut.key], fut.result()
        finally:
            self._backend.cancel(futures)

    def map(self, fn: Callable, items: Iterable, progress: Callable | None = None) -> list:
        """Return ``[fn(item) for item in items]`` in order.

        Parameters
        ----------
        fn : callable
            Module-level function of one argument.
        items : iterable
            Task arguments (picklable).
        progress : callable, optional
            Called as ``progress(done, total)`` after each finished task.
        """
        items = list(items)
        out: list = [None] * len(items)
        for done, (i, value) in enumerate(self.as_completed(fn, items), start=1):
            out[i] = value
            if progress is not None:
                progress(done, len(items))
        return out

    # -- lifetime -----------------------------------------------------------------
    def close(self) -> None:
        """Shut down worker pools this executor started."""
        for obj in reversed(self._owned):
            try:
                obj.shutdown(cancel_futures=True) if hasattr(obj, "shutdown") else obj.close()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        self._owned.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"Executor(kind={self.kind!r}, workers={self.workers})"


def make_executor(kind: str | Executor | None = "serial", workers: int | None = None,
                  scheduler: str | None = None) -> Executor:
    """Return an :class:`Executor`.

    Parameters
    ----------
    kind : {"serial", "processes", "dask"} or Executor, optional
        Where tasks run; an :class:`Executor` is returned as it is.
    workers : int, optional
        Worker processes (default: one per core) for ``"processes"`` and a
        LocalCluster.
    scheduler : str, optional
        Address of a running Dask scheduler (implies ``"dask"``).

    Raises
    ------
    ParameterError
        Unknown kind, bad worker count, dask not installed or scheduler unreachable.
    """
    if isinstance(kind, Executor):
        return kind
    if scheduler is not None:
        kind = "dask"
    kind = kind or "serial"
    if kind not in EXECUTOR_KINDS:
        raise ParameterError(f"executor = {kind!r} is not one of {', '.join(EXECUTOR_KINDS)}")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ParameterError(f"workers = {workers!r} must be a positive integer")
    n = workers or os.cpu_count() or 1
    if kind == "serial":
        return Executor("serial", 1)
    if kind == "processes":
        import concurrent.futures as cf
        import multiprocessing as mp

        pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                      initializer=_pin_threads)
        return Executor("processes", n, pool, owned=[pool])
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - dask is a dependency
        raise ParameterError("executor = 'dask' needs dask.distributed: "
                             "pip install 'dask[distributed]'") from exc
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ParameterError(
                f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc
        return Executor("dask", len(client.scheduler_info().get("workers", {})) or 1,
                        client, owned=[client])
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, env=dict(SINGLE_THREAD_ENV))
    client = Client(cluster)
    return Executor("dask", n, client, owned=[client, cluster])
