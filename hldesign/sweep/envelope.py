"""Operating envelope: P(contact per crossing) against speed, and the admissible speed.

For every grid point (speed, track, varied parameter) the sweep holds ``n``
crossings on independent track realisations, ``k`` of them in contact.  The
probability of contact per crossing is estimated as ``k / n`` with the exact
(Clopper–Pearson) binomial confidence interval::

    lower = Beta^-1(alpha/2; k, n - k + 1)         (0 when k = 0)
    upper = Beta^-1(1 - alpha/2; k + 1, n - k)     (1 when k = n)

The **maximum admissible speed** of a track is the highest grid speed ``v``
such that at ``v`` and at every lower grid speed the one-sided upper
confidence bound ``Beta^-1(confidence; k + 1, n - k)`` of P(contact) is at
most ``p_max``: with the given confidence, the probability of contact per
crossing is below ``p_max`` everywhere up to that speed.  With ``n``
crossings and none in contact the bound is ``1 - (1 - confidence)^(1/n)``,
so ``p_max`` below that (e.g. 0.139 for n = 20 at 95 %) cannot be shown
with ``n`` realisations: the table says so instead of returning a speed.
"""

from __future__ import annotations

import math

import numpy as np

from hldesign.errors import ParameterError
from hldesign.sweep.task import STATUS

__all__ = ["clopper_pearson", "upper_bound", "contact_probability", "admissible_speeds",
           "envelope_figure", "envelope_table", "min_realisations"]


def _check(k, n):
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    if np.any(n < 0) or np.any(k < 0) or np.any(k > n) or np.any(k != np.round(k)):
        raise ParameterError(f"need integers 0 <= k <= n, got k={k!r}, n={n!r}")
    return k, n


def clopper_pearson(k, n, confidence: float = 0.95):
    """Two-sided exact binomial confidence interval of a proportion.

    Parameters
    ----------
    k, n : int or array_like
        Successes (contacts) and trials (crossings).
    confidence : float
        Coverage, e.g. 0.95.

    Returns
    -------
    lower, upper : float or ndarray
        Bounds of P; NaN where ``n = 0``.
    """
    from scipy.stats import beta

    if not 0 < confidence < 1:
        raise ParameterError(f"confidence = {confidence!r} must lie in (0, 1)")
    k, n = _check(k, n)
    a = 1.0 - confidence
    with np.errstate(invalid="ignore", divide="ignore"):
        lo = np.where(k > 0, beta.ppf(a / 2, np.maximum(k, 1e-300), n - k + 1), 0.0)
        hi = np.where(k < n, beta.ppf(1 - a / 2, k + 1, np.maximum(n - k, 1e-300)), 1.0)
    lo = np.where(n > 0, lo, np.nan)
    hi = np.where(n > 0, hi, np.nan)
    return (float(lo), float(hi)) if lo.ndim == 0 else (lo, hi)


def upper_bound(k, n, confidence: float = 0.95):
    """One-sided upper confidence bound of a proportion (Clopper–Pearson)."""
    from scipy.stats import beta

    k, n = _check(k, n)
    with np.errstate(invalid="ignore", divide="ignore"):
        hi = np.where(k < n, beta.ppf(confidence, k + 1, np.maximum(n - k, 1e-300)), 1.0)
    hi = np.where(n > 0, hi, np.nan)
    return float(hi) if hi.ndim == 0 else hi


def min_realisations(p_max: float, confidence: float = 0.95) -> int:
    """Crossings without contact needed to show P(contact) <= ``p_max``."""
    return int(math.ceil(math.log(1 - confidence) / math.log(1 - p_max)))


def contact_probability(ds, confidence: float = 0.95):
    """Contacts, crossings, P(contact) and its two-sided interval per grid point.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep (:func:`hldesign.sweep.open_sweep`); only done records count.

    Returns
    -------
    xarray.Dataset
        ``k``, ``n``, ``p``, ``lower``, ``upper`` over (speed, track, <varied>).
    """
    import xarray as xr

    done = ds["status"] == STATUS["done"]
    k = (ds["contact"] & done).sum("realisation")
    n = done.sum("realisation")
    lo, hi = clopper_pearson(k.values, n.values, confidence)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.where(n.values > 0, k.values / np.maximum(n.values, 1), np.nan)
    out = xr.Dataset({"k": k, "n": n, "p": (k.dims, p), "lower": (k.dims, lo),
                      "upper": (k.dims, hi)})
    out.attrs["confidence"] = confidence
    return out


def admissible_speeds(ds, p_max: float = 0.1, confidence: float = 0.95):
    """Maximum admissible speed per track (and varied value) [km/h] (NaN: none).

    Returns
    -------
    xarray.DataArray
        Over (track, <varied>); see the module docstring for the definition.
    """
    import xarray as xr

    if not 0 < p_max < 1:
        raise ParameterError(f"p_max = {p_max!r} must lie in (0, 1)")
    cp = contact_probability(ds, confidence)
    ub = upper_bound(cp["k"].values, cp["n"].values, confidence)
    ok = np.where(np.isnan(ub), False, ub <= p_max)          # (speed, track, value)
    order = np.argsort(cp["speed"].values)
    speeds = cp["speed"].values[order]
    ok = ok[order]
    # admissible up to the first speed that fails
    prefix = np.cumprod(ok, axis=0).astype(bool)
    idx = prefix.sum(axis=0) - 1
    vmax = np.where(idx >= 0, speeds[np.maximum(idx, 0)], np.nan)
    dims = cp["k"].dims[1:]
    return xr.DataArray(vmax, dims=dims, coords={d: cp[d] for d in dims},
                        attrs={"units": "km/h", "p_max": p_max, "confidence": confidence})


def envelope_table(ds, p_max: float = 0.1, confidence: float = 0.95,
                   markdown: bool = False) -> str:
    """Text (or Markdown) table: P(contact) [CI] per speed and track, then v_max."""
    cp = contact_probability(ds, confidence)
    vmax = admissible_speeds(ds, p_max, confidence)
    vary = cp["k"].dims[2]
    tracks = [str(t) for t in cp["track"].values]
    sep = " | " if markdown else "  "
    lines = []
    for iv, value in enumerate(cp[vary].values):
        head = [f"{'speed [km/h]':>12}"] + [f"{t:^22}" for t in tracks]
        lines.append(f"{vary} = {value:g}: P(contact per crossing), k/n "
                     f"[{100 * confidence:g} % Clopper-Pearson]")
        lines.append(sep.join(head))
        if markdown:
            lines.append(sep.join(["---:"] + [":---:"] * len(tracks)))
        for i, v in enumerate(cp["speed"].values):
            cells = [f"{v:>12g}"]
            for j in range(len(tracks)):
                k = int(cp["k"].values[i, j, iv])
                n = int(cp["n"].values[i, j, iv])
                lo, hi = cp["lower"].values[i, j, iv], cp["upper"].values[i, j, iv]
                cells.append(f"{k:>3}/{n:<3} [{lo:.2f}, {hi:.2f}]".center(22) if n else
                             f"{'-':^22}")
            lines.append(sep.join(cells))
        vm = [vmax.values[j, iv] for j in range(len(tracks))]
        cells = [f"{'v_max':>12}"] + [(f"{x:g}" if np.isfinite(x) else
                                       f"< {cp['speed'].values.min():g}").center(22)
                                      for x in vm]
        lines.append(sep.join(cells))
        n_min = min_realisations(p_max, confidence)
        lines.append(f"v_max: highest speed up to which the one-sided {100 * confidence:g} % "
                     f"upper bound of P(contact) is <= {p_max:g} at every grid speed "
                     f"(needs >= {n_min} realisations per point)")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def envelope_figure(ds, p_max: float = 0.1, confidence: float = 0.95, value_index: int = 0):
    """P(contact per crossing) against speed, one line per track, with intervals.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep store's dataset (``contact`` over speed, track, one varied parameter and
        realisation).
    p_max : float
        Admissible contact probability per crossing [-], drawn as a limit line.
    confidence : float
        Confidence of the Clopper-Pearson intervals [-].
    value_index : int
        Which value of the varied parameter to draw.

    Returns
    -------
    matplotlib.figure.Figure
        Built with the object-oriented API (no pyplot state, no backend change), in the
        style of :mod:`hldesign.plotting.style`.
    """
    from hldesign.plotting import style

    return style.styled(_envelope_figure)(ds, p_max, confidence, value_index)


def _envelope_figure(ds, p_max, confidence, value_index):
    from hldesign.plotting import style

    cp = contact_probability(ds, confidence)
    vmax = admissible_speeds(ds, p_max, confidence)
    vary = cp["k"].dims[2]
    fig, axes = style.new_figure(4.6, 1, width=9.5, right=0.70, top_in=0.7)
    ax = axes[0, 0]
    v = cp["speed"].values
    for j, track in enumerate(cp["track"].values):
        p = cp["p"].values[:, j, value_index]
        lo = cp["lower"].values[:, j, value_index]
        hi = cp["upper"].values[:, j, value_index]
        vm = vmax.values[j, value_index]
        vm_text = f"{vm:g} km/h" if np.isfinite(vm) else f"< {v.min():g} km/h"
        line, = ax.plot(v, p, marker="o", ms=3, color=style.CYCLE[j % len(style.CYCLE)],
                        label=f"{track} (v_max {vm_text})")
        ax.fill_between(v, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
    style.limit_line(ax, p_max, f"admissible p_max = {p_max:g}")
    ax.set_xlabel(style.label("speed", "km/h"))
    ax.set_ylabel(style.label("P(contact per crossing)", "-"))
    ax.set_ylim(-0.02, 1.02)
    n = int(cp["n"].values.max()) if cp["n"].size else 0
    unit = ds[vary].attrs.get("units", "") if vary in ds else ""
    ax.set_title(f"Operating envelope, {vary} = {cp[vary].values[value_index]:g}"
                 + (f" {unit}" if unit else "")
                 + f"\n{n} realisations per point; bands: {100 * confidence:g} % "
                 "Clopper-Pearson intervals", fontsize=style.FONT["subtitle"])
    style.legend_outside(ax)
    return fig
