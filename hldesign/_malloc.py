"""glibc allocation thresholds for processes that cross repeatedly (standard library only).

A leaf module: the command line sets the thresholds at start without importing the
executors.
"""

from __future__ import annotations

import os

#: glibc ``mallopt`` parameters, and the values :func:`_tune_malloc` sets [bytes].
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MALLOC_MMAP_THRESHOLD = 32 << 20
MALLOC_TRIM_THRESHOLD = 64 << 20

#: ``None`` until :func:`_tune_malloc` ran in this process, then whether it changed glibc.
_MALLOC_TUNED: bool | None = None


def _tune_malloc(always: bool = False) -> bool:
    """Set glibc's allocation thresholds for repeated crossings in this process, once.

    Dask nannies start workers with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``).  Any fixed threshold switches off
    glibc's dynamic mmap threshold, so every array above 128 KiB becomes a fresh
    ``mmap`` with its page faults: measured, a sweep task took 30-32 ms in such
    a process instead of 20-21 ms.  This sets the thresholds to the ceiling the
    dynamic rule reaches by itself (mmap above 32 MiB, trim above 64 MiB of free
    heap top), which gives the 20 ms back and still returns memory to the OS.

    With the default dynamic thresholds a process that frees more than about
    14 MB at once returns it to the system and faults it back in on the next
    crossing: a 3-D + EDS crossing frees ~15 MB, and a process crossing only
    that model paid 1 400-1 900 page faults per crossing (2.15-2.2x a plain
    crossing instead of 1.83-1.87x with the thresholds set).  ``always=True``
    (the command line's process and the local process workers) sets them even
    when the variable is unset.  Nothing is changed when the C library is not glibc.

    Parameters
    ----------
    always : bool
        Set the thresholds even when ``MALLOC_TRIM_THRESHOLD_`` is not set.

    Returns
    -------
    bool
        Whether the thresholds were changed (now or earlier in this process).
    """
    global _MALLOC_TUNED
    if _MALLOC_TUNED is None:
        _MALLOC_TUNED = False
        if always or os.environ.get("MALLOC_TRIM_THRESHOLD_"):
            try:
                import ctypes

                libc = ctypes.CDLL(None)
                _MALLOC_TUNED = bool(libc.mallopt(_M_MMAP_THRESHOLD, MALLOC_MMAP_THRESHOLD)
                                     and libc.mallopt(_M_TRIM_THRESHOLD,
                                                      MALLOC_TRIM_THRESHOLD))
            except (OSError, AttributeError):
                pass
    return _MALLOC_TUNED
