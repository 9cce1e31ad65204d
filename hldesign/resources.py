"""Resource budget: estimate memory before allocating, refuse with the knob to turn.

Every piece of work that allocates in proportion to its inputs (time steps ×
states, sensitivities, sample constraints, sweep tasks) calls
:func:`check_memory` with its estimate *before* it allocates.  Above the limit
it raises :class:`~hldesign.errors.ResourceLimitError` naming the estimate,
the limit and what to change; the command line turns that into one line and
exit code 2.

The limit is, in this order: :func:`set_memory_limit` (the CLI's
``--memory-limit``), the environment variable ``HLDESIGN_MEMORY_LIMIT``
(bytes, or with a suffix ``K``/``M``/``G``/``T``), or half of the memory
available on this machine.
"""

from __future__ import annotations

import os
import re

from hldesign.errors import ParameterError, ResourceLimitError

__all__ = ["memory_limit_bytes", "set_memory_limit", "check_memory", "format_bytes",
           "parse_bytes"]

_override: int | None = None
_SUFFIX = {"": 1, "B": 1, "K": 1024, "M": 1024**2, "G": 1024**3, "T": 1024**4}


def parse_bytes(text: str | int | float, name: str = "memory limit") -> int:
    """Parse ``"8G"``, ``"512M"``, ``"1e9"`` or a number into bytes.

    Hand-written rather than :func:`dask.utils.parse_bytes`, for two reasons: dask reads
    ``"8G"`` and ``"8GB"`` as 8e9 bytes (powers of 1000; only ``"8GiB"`` is 2**33) while
    ``--memory-limit`` and ``HLDESIGN_MEMORY_LIMIT`` have always meant powers of 1024 for
    ``K``/``M``/``G``/``T``, so existing limits would shrink by 7 %; and importing
    ``dask.utils`` takes ~0.3 s (``python -X importtime``, 281-372 ms on a loaded
    2-core machine) against ~25 ms for the whole ``hldesign.cli.main``, paid by every command
    that reads a limit.

    Parameters
    ----------
    text : str or int or float
        The size: a number of bytes or a number with a suffix ``K``/``M``/``G``/``T``
        (optionally ``iB``/``B``), powers of 1024.
    name : str
        The field named in the error message.

    Returns
    -------
    int
        The size [bytes].

    Raises
    ------
    ParameterError
        When the text is not a positive size.
    """
    if isinstance(text, (int, float)):
        value = float(text)
    else:
        m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([KMGT]?)i?B?\s*", str(text), flags=re.IGNORECASE)
        if not m:
            raise ParameterError(f"{name} = {text!r} is not a size (e.g. 8G, 512M, 1e9)")
        try:
            value = float(m.group(1)) * _SUFFIX[m.group(2).upper()]
        except ValueError:
            raise ParameterError(f"{name} = {text!r} is not a size (e.g. 8G, 512M, 1e9)") from None
    if not (value > 0 and value < 1e18):
        raise ParameterError(f"{name} = {text!r} must be a positive size below 1e18 bytes")
    return int(value)


def _available_bytes() -> int:
    """Memory available to new work on this machine [bytes] (:func:`psutil.virtual_memory`).

    4 GiB is assumed where psutil cannot read the figure on this platform.
    """
    import psutil

    try:
        return int(psutil.virtual_memory().available)
    except (OSError, RuntimeError, NotImplementedError):  # no figure on this platform
        return 4 * 1024**3


def set_memory_limit(limit: int | str | None) -> None:
    """Set (or with ``None`` clear) the memory limit for this process [bytes]."""
    global _override
    _override = None if limit is None else parse_bytes(limit)


def memory_limit_bytes() -> int:
    """The memory a single piece of work may allocate [bytes]."""
    if _override is not None:
        return _override
    env = os.environ.get("HLDESIGN_MEMORY_LIMIT")
    if env:
        return parse_bytes(env, "HLDESIGN_MEMORY_LIMIT")
    return max(256 * 1024**2, _available_bytes() // 2)


def format_bytes(n: float) -> str:
    """``1.5e9`` -> ``"1.4 GiB"``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # pragma: no cover


def check_memory(estimate_bytes: float, what: str, knob: str) -> None:
    """Refuse work whose memory estimate exceeds the limit.

    Parameters
    ----------
    estimate_bytes : float
        Estimated peak allocation [bytes].
    what : str
        The work, in words with its size, e.g. ``"1000 km/h over 600 m at dt 1e-9 s
        (2.2e9 steps x 120 states)"``.
    knob : str
        What to change, e.g. ``"use --dt >= 1e-5 or a shorter --distance"``.

    Raises
    ------
    ResourceLimitError
        ``estimate_bytes`` is above :func:`memory_limit_bytes` (or not finite).
    """
    limit = memory_limit_bytes()
    if not (estimate_bytes == estimate_bytes) or estimate_bytes > limit:  # NaN or too big
        raise ResourceLimitError(
            f"{what} needs ~{format_bytes(estimate_bytes)}, above the memory limit "
            f"{format_bytes(limit)}; {knob} (or raise the limit: --memory-limit / "
            f"HLDESIGN_MEMORY_LIMIT)")
