"""The executor backends by name: the one place that says which exist.

:func:`hldesign.execution.make_executor` takes its kinds and their validation from
here, and every CLI ``--executor`` option its choices
(:func:`hldesign.cli.common.executor_choices`).  Adding a backend::

    from hldesign.executors import Executor, register_executor

    @register_executor
    class ThreadExecutor(Executor):
        kind = "threads"
        def __init__(self, workers, **options): ...
        def submit(self, fn, *args): ...          # a concurrent.futures.Future
        def worker_pids(self): ...
        def _warm_workers(self, fn, args): ...
        def _shutdown(self): ...

Then ``make_executor("threads")`` makes one (``tests/test_execution.py`` has this
backend, complete).  The built-in backends are registered below, in the order the
CLI lists them.  This module imports the backend modules; none of them imports it.
"""

from __future__ import annotations

from hldesign._registry import ClassRegistry
from hldesign.errors import ParameterError
from hldesign.executors.base import Executor
from hldesign.executors.dask import DaskExecutor
from hldesign.executors.processes import ProcessExecutor
from hldesign.executors.serial import SerialExecutor

__all__ = ["EXECUTORS", "register_executor", "unregister_executor", "executor_class",
           "executor_kinds", "scheduler_executor"]

_REGISTRY = ClassRegistry(
    "executor", "kind", "executor",
    accepts=lambda cls: (isinstance(cls, type) and issubclass(cls, Executor)
                         and not getattr(cls, "__abstractmethods__", None)),
    expected="a concrete Executor subclass")
#: ``{kind: class}`` of the registered executor backends, in registration order.
EXECUTORS: dict = _REGISTRY.items


def register_executor(cls):
    """Register an :class:`~hldesign.executors.base.Executor` subclass under its
    :attr:`~hldesign.executors.base.Executor.kind`.

    Parameters
    ----------
    cls : type
        The class; :func:`~hldesign.execution.make_executor` calls its ``start``.

    Returns
    -------
    type
        ``cls`` (so that this works as a class decorator).

    Raises
    ------
    ParameterError
        ``cls`` is not a concrete executor class, has no kind of its own, or its kind
        is taken by another class.
    """
    return _REGISTRY.register(cls)


def unregister_executor(kind: str) -> None:
    """Remove the backend registered under ``kind`` (no error when there is none)."""
    _REGISTRY.unregister(kind)


def executor_kinds() -> tuple:
    """Kinds of the registered backends, in registration order."""
    return _REGISTRY.keys()


def executor_class(kind: str) -> type:
    """The class registered under ``kind``.

    Raises
    ------
    ParameterError
        No backend has that kind (the message lists the kinds).
    """
    return _REGISTRY.get(kind)


def scheduler_executor() -> type:
    """The first registered backend that connects to a scheduler address.

    Raises
    ------
    ParameterError
        None is registered.
    """
    for cls in EXECUTORS.values():
        if cls.accepts_scheduler:
            return cls
    raise ParameterError("no executor backend connects to a scheduler address")


for _cls in (SerialExecutor, ProcessExecutor, DaskExecutor):
    register_executor(_cls)
del _cls
