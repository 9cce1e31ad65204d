"""The ``"dask"`` executor: a ``dask.distributed`` client.

Either a :class:`~distributed.LocalCluster` this executor starts (one single-threaded
worker process per core by default, killed with the driver) or an existing scheduler
given by its address (``tcp://host:8786``), which is how a batch system set up with
dask-jobqueue is used (see ``docs/sweep.md``).  Dask reschedules the task of a worker
that dies; a task that killed too many workers ends the run in one
:class:`~hldesign.executors.base.ExecutionError`.  ``distributed`` is imported only
when a Dask executor is made.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
from collections.abc import Callable, Iterator
from typing import Any

from hldesign.errors import ParameterError
from hldesign.executors.base import ExecutionError, Executor, _Batcher
from hldesign.executors.worker import (
    DIE_WITH_PARENT_ENV,
    SINGLE_THREAD_ENV,
    _children_ignore_sigint,
    _getpid,
    _run_batch,
    die_with_parent,
)

__all__ = ["DaskExecutor", "check_scheduler_address", "CONNECT_TIMEOUT_S", "MISSING_EXTRA_TEXT",
           "require_distributed", "dask_log_level"]

KILLED_LIMIT_TEXT = "distributed.scheduler.allowed-failures + 1"

#: Seconds to wait for a Dask scheduler before giving up.
CONNECT_TIMEOUT_S = 10.0


def _kill_cluster_workers(cluster) -> None:
    """SIGKILL the worker processes of a LocalCluster (their tasks were cancelled)."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        proc = getattr(getattr(nanny, "process", None), "process", None)
        pid = getattr(proc, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def check_scheduler_address(scheduler: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse a malformed or unreachable Dask scheduler address in one line.

    Checked before a :class:`distributed.Client` is made: a client that fails to
    connect prints a traceback when it is garbage collected.  ``tcp://`` (and
    scheme-less) addresses are also probed with a TCP connection.

    Raises
    ------
    ParameterError
        The address does not parse (``notaurl``: no port) or nothing listens there, or
        ``distributed`` is not installed (the ``[distributed]`` extra).
    """
    import socket

    require_distributed()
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


MISSING_EXTRA_TEXT = ("executor = 'dask' needs dask.distributed, not installed: "
                      "install hldesign[distributed] (pip install 'hldesign[distributed]')")


def require_distributed() -> None:
    """Import ``distributed`` or refuse with the extra to install.

    Raises
    ------
    ParameterError
        ``distributed`` is not importable (the ``[distributed]`` extra is not installed).
    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ParameterError(MISSING_EXTRA_TEXT) from None


class DaskExecutor(Executor):
    """Tasks on the workers of a ``dask.distributed`` client.

    Parameters
    ----------
    client : distributed.Client
        Connected client (closed by :meth:`close`).
    workers : int
        Workers behind it.
    cluster : distributed.LocalCluster, optional
        The cluster this executor started (its workers are killed after an
        interrupted run, and it is closed by :meth:`close`).
    **options
        As :class:`~hldesign.executors.base.Executor`.
    """

    kind = "dask"
    accepts_scheduler = True

    def __init__(self, client, workers: int, cluster=None, **options):
        super().__init__(workers, **options)
        #: the client (``benchmarks/bench_sweep.py`` runs functions on its workers)
        self._backend = client
        self._cluster = cluster

    @classmethod
    def start(cls, workers: int, *, scheduler: str | None = None,
              timeout: float | None = None, warm: tuple | None = None) -> DaskExecutor:
        """Connect to ``scheduler`` (time-out ``timeout`` s, default
        :data:`CONNECT_TIMEOUT_S`) or start a LocalCluster of ``workers``; then warm."""
        require_distributed()
        # importing distributed set its loggers to INFO (its dask config), and in this
        # process they reach the root handler (the CLI's): ~30 nanny / scheduler lines
        logging.getLogger("distributed").setLevel(dask_log_level())
        if scheduler is not None:
            ex = _connect(str(scheduler),
                          float(CONNECT_TIMEOUT_S if timeout is None else timeout))
        else:
            ex = _local_cluster(workers)
        if warm is not None:
            ex.warm(warm[0], *warm[1])
        return ex

    def submit(self, fn: Callable, *args):
        """``fn(*args)`` on a worker (``pure=False``: never deduplicated); a Dask future."""
        return self._backend.submit(fn, *args, pure=False)

    def worker_pids(self) -> list[int]:
        """Process ids of the client's workers."""
        return sorted(self._backend.run(_getpid).values())

    def _warm_workers(self, fn: Callable, args: tuple) -> None:
        from hldesign._warm import WarmPlugin

        self._backend.register_plugin(WarmPlugin(fn, args), name=WarmPlugin.NAME)

    def _run_batches(self, fn: Callable, batches: _Batcher) -> Iterator[tuple[int, Any]]:
        """Batches through ``distributed.as_completed``; a task that killed
        :data:`KILLED_LIMIT_TEXT` workers ends the run in an :class:`ExecutionError`
        (Dask reschedules the tasks of a lost worker by itself)."""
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

    def _shutdown(self) -> None:
        if self._abandoned and self._cluster is not None:
            _kill_cluster_workers(self._cluster)
        for obj in (self._cluster, self._backend):
            if obj is None:
                continue
            try:
                obj.close(timeout=5)
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass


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
    return DaskExecutor(client, n or 1)


def dask_log_level() -> int:
    """The level of Dask's own log lines for a LocalCluster this process starts.

    ``logging.ERROR`` (quiet: no ``distributed.nanny`` / ``distributed.scheduler`` INFO
    lines) unless the ``hldesign`` logger shows INFO (the CLI's ``--verbose``); then
    ``logging.INFO``, Dask's start-up and worker lines included.

    Returns
    -------
    int
        A :mod:`logging` level, passed as ``LocalCluster(silence_logs=...)``.
    """
    verbose = logging.getLogger("hldesign").getEffectiveLevel() <= logging.INFO
    return logging.INFO if verbose else logging.ERROR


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
                                   silence_logs=dask_log_level())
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
    return DaskExecutor(client, n, cluster)
