"""Which model outputs a tuning problem constrains and rides on, and how comfort is named.

* :func:`default_channels` - clearance channels ``{gap output: limit [m]}`` and comfort
  channels ``{acceleration output: weighting}`` of a model;
* :func:`comfort_weightings` - the weightings for the ISO 2631-1 or Sperling objective;
* :func:`objective_label` - title and unit of an objective, for reports;
* :func:`limit_key` - ``"vertical"`` / ``"lateral"`` group of a channel.

Used by :mod:`hldesign.design.tune`, :mod:`hldesign.design.sensitivity` and the
CLI; this module imports nothing else from :mod:`hldesign.design` except the
filter names, so there is no import cycle.
"""

from __future__ import annotations

from hldesign.design.comfort_filter import SPERLING_WEIGHTINGS
from hldesign.errors import ParameterError

__all__ = ["default_channels", "comfort_weightings", "objective_label", "limit_key",
           "SPERLING_C2"]

#: Sperling Wz = (sqrt(2) * 100 a_B)^0.3 = (SPERLING_C2 * c2)^0.15, c2 = a_B^2 in (m/s^2)^2
SPERLING_C2 = 2.0 * 100.0**2


def _default_comfort(model) -> dict:
    comfort = {}
    for n in model.output_names:
        if n.startswith("acc_carbody_vertical_") and n != "acc_carbody_vertical":
            comfort[n] = "Wk"
        elif n.startswith("acc_carbody_lateral_") and n != "acc_carbody_lateral":
            comfort[n] = "Wd"
    if not comfort:  # planar / custom models: the car-body accelerations that exist
        for n, w in (("acc_carbody_vertical", "Wk"), ("acc_carbody_lateral", "Wd")):
            if n in model.output_names:
                comfort[n] = w
    return comfort


def default_channels(model, limits=None, comfort=None):
    """Clearance channels ``{output: limit [m]}`` and comfort channels ``{output: weighting}``.

    Parameters
    ----------
    model : Model
        The model (its parameter set gives ``magnets.vertical_clearance`` /
        ``magnets.lateral_clearance``).
    limits, comfort : dict, optional
        Explicit channels; default every ``gap_vertical_*`` / ``gap_lateral_*`` output
        with its clearance and every car-body point acceleration (Wk vertical, Wd lateral).

    Raises
    ------
    ParameterError
        A named output does not exist, or there is no clearance channel.
    """
    ps = model.parameter_set
    if limits is None:
        limits = {}
        for n in model.output_names:
            if n.startswith("gap_vertical_"):
                limits[n] = float(ps["magnets.vertical_clearance"])
            elif n.startswith("gap_lateral_"):
                limits[n] = float(ps["magnets.lateral_clearance"])
    if comfort is None:
        comfort = _default_comfort(model)
    for n in list(limits) + list(comfort):
        if n not in model.output_names:
            raise ParameterError(f"model {model.name!r} has no output {n!r}")
    if not limits:
        raise ParameterError(f"model {model.name!r}: no clearance channels (give limits=)")
    return dict(limits), dict(comfort)


def comfort_weightings(com: dict, objective: str) -> dict:
    """The weighting of every comfort channel for ``objective``.

    ``"sperling"``: ``Wd`` (lateral) channels get ``Bw``, ``Bs`` / ``Bw`` stay, every
    other (vertical) weighting becomes ``Bs``.
    """
    if objective != "sperling":
        bad = [w for w in com.values() if w in SPERLING_WEIGHTINGS]
        if bad:
            raise ParameterError(f"comfort weighting {bad[0]!r} is Sperling's: use "
                                 "objective='sperling'")
        return dict(com)
    return {n: (w if w in SPERLING_WEIGHTINGS else ("Bw" if w == "Wd" else "Bs"))
            for n, w in com.items()}


def objective_label(objective: str) -> tuple[str, str]:
    """``(title, unit)`` of a comfort objective, for reports."""
    if objective == "sperling":
        return "Sperling Wz (r.m.s. form)", "Wz"
    return "ISO 2631-1 weighted r.m.s.", "m/s^2"


def limit_key(name: str) -> str:
    """``"vertical"``, ``"lateral"`` or the name itself: the limit a channel shares."""
    return "vertical" if "vertical" in name else ("lateral" if "lateral" in name else name)
