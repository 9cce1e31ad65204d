"""The serial executor: every task in this process, in order (the bit-for-bit reference)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future
from typing import Any

from hldesign.executors.base import Executor

__all__ = ["SerialExecutor"]


class SerialExecutor(Executor):
    """Runs every task here, item by item, in order (no batches, no workers).

    Parameters
    ----------
    workers : int
        Ignored (always 1).
    **options
        As :class:`~hldesign.executors.base.Executor` (``batch_size`` is ignored).
    """

    kind = "serial"
    parallel = False

    def __init__(self, workers: int = 1, **options):
        super().__init__(1, **options)

    def submit(self, fn: Callable, *args) -> Future:
        """Run ``fn(*args)`` now; a finished future with its value or its exception."""
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001 - handed to the caller through the future
            fut.set_exception(exc)
        return fut

    def as_completed(self, fn: Callable, items: Iterable,
                     batch_size: int | str | None = None) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(item))`` in order, computed here (``batch_size`` ignored; a
        ``batched`` function gets the items in groups of its ``batch_items``, default 8)."""
        from hldesign.executors.worker import is_batched

        if not is_batched(fn):
            for i, item in enumerate(items):
                yield i, fn(item)
            return
        items, lanes = list(items), max(1, int(getattr(fn, "batch_items", 8)))
        for lo in range(0, len(items), lanes):
            yield from enumerate(fn(items[lo:lo + lanes]), start=lo)

    def worker_pids(self) -> list[int]:
        """This process."""
        return [os.getpid()]

    def _warm_workers(self, fn: Callable, args: tuple) -> None:
        fn(*args)
