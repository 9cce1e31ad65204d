"""Per-process caches: one registry, bounded, counted, and cleared in one call.

Every module-level cache of hldesign is created through :func:`registered` (a dict)
or :func:`registered_function` (an ``functools.lru_cache``-wrapped function), so
:func:`clear_caches` empties them all and :func:`cache_info` counts their entries
(``hldesign.clear_caches()`` is the public name).  A test walks the package and
fails on a module-level cache that is not registered.
"""

from __future__ import annotations

__all__ = ["trim", "registered", "registered_function", "clear_caches", "cache_info"]

#: name -> the cache (a dict, or a function with ``cache_clear``/``cache_info``).
_REGISTRY: dict = {}


def trim(cache: dict, size: int) -> None:
    """Drop the oldest entries of ``cache`` (insertion order) until it holds ``size``.

    Safe when another thread changes the dict meanwhile (it then stops early).
    """
    while len(cache) > size:
        try:
            cache.pop(next(iter(cache)), None)
        except (RuntimeError, StopIteration):
            return


def registered(name: str, cache: dict | None = None) -> dict:
    """A module-level cache dict known to :func:`clear_caches` (returns it).

    Parameters
    ----------
    name : str
        ``"<module>.<cache>"``, unique (re-registering a name replaces the entry,
        as a module reload does).
    cache : dict, optional
        The dict to register (default: a new one).
    """
    cache = {} if cache is None else cache
    _REGISTRY[name] = cache
    return cache


def registered_function(name: str, function):
    """Register an ``functools.lru_cache`` function (returns it, for use as a decorator
    argument: ``f = registered_function("mod.f", functools.lru_cache(8)(f))``)."""
    _REGISTRY[name] = function
    return function


def clear_caches() -> dict:
    """Empty every hldesign cache in this process; returns ``{name: entries dropped}``.

    Compiled libraries on disk (``$HLDESIGN_CACHE``) stay; only what this process
    holds in memory (built simulators, spectral radii, synthesis plans, filter and
    free-vibration tables, root finders, per-worker models) is dropped.
    """
    dropped = cache_info()
    for cache in _REGISTRY.values():
        if isinstance(cache, dict):
            cache.clear()
        else:
            cache.cache_clear()
    return dropped


def cache_info() -> dict:
    """``{name: number of entries}`` of every registered cache."""
    out = {}
    for name, cache in _REGISTRY.items():
        out[name] = len(cache) if isinstance(cache, dict) else cache.cache_info().currsize
    return out
