"""Executor backends: one class per backend behind one interface, and their registry.

* :mod:`~hldesign.executors.base` — :class:`Executor` (the interface: submit, batched
  ``as_completed`` / ``map`` with progress, warm-up, close, context manager);
* :mod:`~hldesign.executors.serial`, :mod:`~hldesign.executors.processes`,
  :mod:`~hldesign.executors.dask` — :class:`SerialExecutor`, :class:`ProcessExecutor`,
  :class:`DaskExecutor`;
* :mod:`~hldesign.executors.registry` — the kinds by name (:func:`register_executor`);
* :mod:`~hldesign.executors.worker` — what runs in the workers (:func:`worker_cache`).

:func:`hldesign.execution.make_executor` is the usual way to make one.  Only the
standard library is imported here (``distributed`` when a Dask executor is made).
"""

from __future__ import annotations

from hldesign.executors.base import ExecutionError, Executor
from hldesign.executors.dask import DaskExecutor
from hldesign.executors.processes import ProcessExecutor
from hldesign.executors.registry import (
    EXECUTORS,
    executor_class,
    executor_kinds,
    register_executor,
    unregister_executor,
)
from hldesign.executors.serial import SerialExecutor
from hldesign.executors.worker import worker_cache

__all__ = ["Executor", "ExecutionError", "SerialExecutor", "ProcessExecutor", "DaskExecutor",
           "EXECUTORS", "register_executor", "unregister_executor", "executor_class",
           "executor_kinds", "worker_cache"]
