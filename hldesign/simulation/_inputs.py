"""Checks of :func:`hldesign.simulation.simulate`'s arguments (what a hostile caller passes).

Each refusal is a :class:`~hldesign.errors.ParameterError` in one line naming the
argument, its value (plain numbers) and what to pass instead.
"""

from __future__ import annotations

import math
import numbers

from hldesign.errors import ParameterError

__all__ = ["MAX_DESIGN_SPEED", "check_model", "check_speed_unit", "check_irregularity",
           "check_position", "check_inputs"]

#: Fastest design speed [m/s] (4000 km/h, as the command line's ``--speeds``).  A number
#: above it is almost always km/h passed where m/s are expected.
MAX_DESIGN_SPEED = 4000.0 / 3.6


def _plain(x) -> str:
    try:
        return f"{float(x):g}"
    except (TypeError, ValueError):
        return repr(x)[:80]


def check_model(model) -> None:
    """Refuse something that is not a model (``None``, a parameter set, a name)."""
    if not (hasattr(model, "nx") and hasattr(model, "function")):
        raise ParameterError(
            f"model = {_plain(model) if isinstance(model, numbers.Number) else repr(model)[:80]}"
            f" is not a model ({type(model).__name__}); build one with "
            "hldesign.model.build_capsule_model()")


def check_speed_unit(speed, orbital: float) -> None:
    """Refuse a speed in m/s above :data:`MAX_DESIGN_SPEED` (km/h typed for m/s).

    Speeds above ``orbital`` and non-numbers are left to the simulator's own check.
    """
    if isinstance(speed, bool) or not isinstance(speed, numbers.Real):
        return
    v = float(speed)
    if math.isfinite(v) and MAX_DESIGN_SPEED < v <= orbital:
        raise ParameterError(
            f"speed = {v:g} m/s ({3.6 * v:g} km/h) is above the fastest design speed "
            f"{MAX_DESIGN_SPEED:.1f} m/s (4000 km/h); the speed is in m/s: for {v:g} km/h "
            f"pass kmh({v:g})")


def check_irregularity(irregularity) -> None:
    """Refuse a number, a string or an array given as the track irregularity."""
    if irregularity is None:
        return
    if isinstance(irregularity, (numbers.Number, str, bytes)) or (
            hasattr(irregularity, "shape") and hasattr(irregularity, "dtype")):
        raise ParameterError(
            f"irregularity = {_plain(irregularity) if isinstance(irregularity, numbers.Number) else repr(irregularity)[:60]}"  # noqa: E501
            " is not a track irregularity; pass None (ideal track) or one from "
            "hldesign.irregularity (e.g. make_irregularity('german-low', seed=1))")


def check_position(value, name: str = "start_position") -> None:
    """Refuse a non-finite or non-numeric position [m] (``None`` means the default)."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(float(value)):
        raise ParameterError(f"{name} = {_plain(value)} m must be a finite number (m)")


def check_inputs(model, speed, irregularity, start_position, orbital: float) -> None:
    """All of the above, in the order a caller reads the arguments."""
    check_model(model)
    check_speed_unit(speed, orbital)
    check_irregularity(irregularity)
    check_position(start_position)
