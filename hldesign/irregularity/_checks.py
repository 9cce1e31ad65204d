"""Argument checks shared by the irregularity modules."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hldesign.errors import ParameterError


def _as_float_array(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _check_finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    return v


def _check_positive(name: str, value: Any) -> float:
    v = _check_finite(name, value)
    if v <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {value!r}")
    return v


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)
