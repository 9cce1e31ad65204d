"""Bounded per-process caches (simulation, irregularity synthesis)."""

from __future__ import annotations


def trim(cache: dict, size: int) -> None:
    """Drop the oldest entries of ``cache`` (insertion order) until it holds ``size``.

    Safe when another thread changes the dict meanwhile (it then stops early).
    """
    while len(cache) > size:
        try:
            cache.pop(next(iter(cache)), None)
        except (RuntimeError, StopIteration):
            return
