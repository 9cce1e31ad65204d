"""Views of a :class:`~hldesign.simulation.result.SimulationResult` for a notebook.

Presentation only: a one-line ``repr``, an HTML summary, an :mod:`xarray`
Dataset and a figure.  Nothing here computes physics; the numbers come from
the result (its channels, units and metadata) and from
:mod:`hldesign.analysis.clearance`.  xarray and matplotlib are imported only
when these views are asked for.
"""

from __future__ import annotations

import html
import json

import numpy as np

from hldesign.channel_names import long_name  # re-exported: the views' channel names

__all__ = ["long_name", "result_repr", "result_html", "result_to_xarray", "plot_result"]


def _clearance(result):
    """:func:`hldesign.study.summary.clearance_report` of the result, or None when it has no
    gap histories (a ``record="peaks"`` run) or records no clearance limits."""
    from hldesign.errors import ParameterError
    from hldesign.study.summary import clearance_report

    if len(result.t) < 2:
        return None
    try:
        return clearance_report(result)
    except ParameterError:
        return None


def _headline(result) -> dict:
    meta = result.metadata
    out = {"model": meta.get("model", "?"),
           "speed": (f"{meta['speed_kmh']:.0f} km/h" if meta.get("speed_kmh") is not None
                     else "?") + (" (profile)" if meta.get("speed_profile") else ""),
           "duration": f"{float(result.t[-1] - result.t[0]) if len(result.t) else 0.0:.3g} s",
           "samples": len(result.t), "channels": len(result.channels),
           "record": meta.get("record", "full")}
    try:
        report = _clearance(result)
    except Exception:  # a damaged result still gets a repr
        report = None
    if report is not None:
        w = report.worst
        out["worst gap"] = (f"{w.name} {1e3 * w.peak:.3g} of {1e3 * w.limit:.3g} mm"
                            + (" CONTACT" if w.contact else ""))
    return out


def result_repr(result) -> str:
    """One line: model, speed, duration, size and the worst gap against its clearance."""
    h = _headline(result)
    text = ", ".join(f"{k}={v}" if k not in ("model", "speed") else str(v)
                     for k, v in h.items())
    return f"SimulationResult({text})"


def result_html(result) -> str:
    """A small HTML table of :func:`result_repr`'s facts (Jupyter ``_repr_html_``)."""
    rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                   f"<td style='text-align:left'>{html.escape(str(v))}</td></tr>"
                   for k, v in _headline(result).items())
    return f"<b>SimulationResult</b><table>{rows}</table>"


def _json_attr(value) -> str:
    return json.dumps(value, default=str, sort_keys=True)


def result_to_xarray(result):
    """The result as an :class:`xarray.Dataset`.

    One variable per channel over ``time`` [s] (attributes ``units`` and
    ``long_name``); coordinates ``distance`` [m] and ``speed`` [m/s] over
    ``time`` when the result has them; per-span arrays over ``span`` (and
    ``time``); the metadata as JSON strings in the attributes (``metadata``),
    so the Dataset round-trips through netCDF.  A ``record="peaks"`` result has
    no histories of the peak channels: its statistics become variables
    ``<channel>_<statistic>`` without dimensions.

    Returns
    -------
    xarray.Dataset
    """
    import xarray as xr

    t = np.asarray(result.t, dtype=float)
    coords = {"time": ("time", t, {"units": "s", "long_name": "time"})}
    data = {}
    for name, values in result.channels.items():
        v = np.asarray(values)
        if v.shape != t.shape:
            continue
        attrs = {"units": result.units.get(name, ""), "long_name": long_name(name)}
        if name in ("distance", "speed"):
            coords[name] = ("time", v, attrs)
        else:
            data[name] = ("time", v, attrs)
    for field_name in ("span_midspan_deflection", "span_midspan_lateral", "span_midspan_twist"):
        arr = getattr(result, field_name)
        if arr is not None and arr.ndim == 2 and arr.shape[1] == t.size:
            unit = "rad" if "twist" in field_name else "m"
            data[field_name] = (("span", "time"), arr,
                                {"units": unit, "long_name": long_name(field_name)})
    for field_name in ("span_peak_deflection", "span_peak_lateral", "span_peak_twist"):
        arr = getattr(result, field_name)
        if arr is not None:
            unit = "rad" if "twist" in field_name else "m"
            data[field_name] = ("span", np.asarray(arr, dtype=float),
                                {"units": unit, "long_name": long_name(field_name)})
    for name, stats in (result.statistics or {}).items():
        for stat, value in stats.items():
            unit = "s" if stat.startswith("t_") else result.units.get(name, "")
            data[f"{name}_{stat}"] = ((), float(value),
                                      {"units": unit,
                                       "long_name": f"{long_name(name)}: {stat}"})
    if any(d[0] and "span" in d[0] for d in data.values()):
        n_span = next(np.shape(d[1])[0] for d in data.values() if d[0] and d[0][0] == "span")
        coords["span"] = ("span", np.arange(n_span), {"long_name": "span index"})
    meta = result.metadata
    attrs = {"title": f"hldesign simulation: {meta.get('model', '?')}",
             "source": "hldesign", "metadata": _json_attr(meta)}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _unit_scale(unit: str):
    """Plot lengths in mm; other units as they are."""
    return (1e3, "mm") if unit == "m" else (1e3, "mm/s") if unit == "m/s" else (1.0, unit)


def plot_result(result, channels=None, x: str = "time", ax=None):
    """Time (or distance) histories of channels, with the clearance lines of gap channels.

    Parameters
    ----------
    result : SimulationResult
    channels : str or sequence of str, optional
        Channels to draw (default: every air-gap excursion).  Channels of one
        unit share an axis; one axis per unit.
    x : {"time", "distance"}
        Abscissa: time [s] or distance travelled [m].
    ax : matplotlib.axes.Axes, optional
        Draw into this axis (one unit only).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    from hldesign.errors import ParameterError

    if channels is None:
        channels = [n for n in result.channels if n.startswith(("gap_vertical_", "gap_lateral_"))]
    elif isinstance(channels, str):
        channels = [channels]
    channels = list(channels)
    for n in channels:
        result[n]  # KeyError naming the channels
    if not channels:
        raise ParameterError("no channels to plot (this result holds no gap histories; "
                             "give channels=...)")
    if x not in ("time", "distance"):
        raise ParameterError(f"x = {x!r}: use 'time' or 'distance'")
    if x == "distance" and "distance" not in result.channels:
        raise ParameterError("x = 'distance': this result has no distance channel")
    xs = result.t if x == "time" else result["distance"]
    groups: dict = {}
    for n in channels:
        key = ("vertical gap" if n.startswith("gap_vertical_") else
               "lateral gap" if n.startswith("gap_lateral_") else result.units.get(n, ""))
        groups.setdefault(key, []).append(n)
    if ax is not None and len(groups) > 1:
        raise ParameterError("ax= takes channels of one kind only; leave ax out for several")
    if ax is None:
        fig, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False,
                                 figsize=(7.0, 2.4 * len(groups) + 0.6), layout="constrained")
        axes = axes[:, 0]
    else:
        fig, axes = ax.figure, [ax]
    report = _clearance(result)
    for a, (key, names) in zip(axes, groups.items()):
        scale, unit = _unit_scale(result.units.get(names[0], ""))
        for i, n in enumerate(names):
            a.plot(xs, scale * np.asarray(result[n]), lw=1.0,
                   ls=("-", "--", "-.", ":")[i % 4], label=n.replace("_", " "))
        if report is not None and key.endswith("gap"):
            limit = report.channels[names[0]].limit * scale
            for sign in (1, -1):
                a.axhline(sign * limit, color="k", lw=1.2, ls=":")
            a.annotate("clearance", xy=(1.0, limit), xycoords=("axes fraction", "data"),
                       ha="right", va="bottom", fontsize=8)
        a.set_ylabel(f"{key} [{unit}]" if key.endswith("gap") else f"[{unit}]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=2, loc="lower left", framealpha=0.8)
    axes[-1].set_xlabel("time [s]" if x == "time" else "distance travelled [m]")
    meta = result.metadata
    axes[0].set_title(f"{meta.get('model', '')} at {meta.get('speed_kmh', float('nan')):.0f} "
                      "km/h", fontsize=10)
    return fig
