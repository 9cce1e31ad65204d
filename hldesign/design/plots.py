"""Figures of a tuning result (matplotlib object-oriented API; the backend is not touched).

* :func:`gap_figure` / :func:`save_gap_figures` - before/after gap envelopes against the
  clearance, one figure per crossing;
* :func:`peak_distribution_figure` - Monte Carlo distribution of peak gap / limit per
  speed, with a predicted exceedance curve overlaid when one is given.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hldesign.plotting import style

__all__ = ["describe_run", "gap_figure", "save_gap_figures", "peak_distribution_figure"]

_RUN = re.compile(r"^v(?P<v>[\d.]+)_(?:s(?P<seed>\d+)|(?P<level>[a-z]+))"
                  r"(?:_(?P<track>[a-z_]+?))?_g(?P<variant>\d+)(?:_r(?P<r>\d+))?$")


def describe_run(label: str) -> str:
    """A crossing's label in words: ``"v1000_s3_g0"`` -> ``"1000 km/h, track realisation 3"``
    (the variant is named when it is not the first); an unknown label is returned as is."""
    m = _RUN.match(label)
    if m is None:
        return label
    words = [f"{float(m['v']):g} km/h"]
    if m["seed"] is not None:
        words.append(f"track realisation {m['seed']}")
    else:
        words.append(f"{m['level']}-interference spectrum")
    if m["track"]:
        words.append(m["track"].replace("_", " "))
    if m["r"] is not None:
        words.append(f"sample {m['r']}")
    if m["variant"] != "0":
        words.append(f"variant {m['variant']}")
    return ", ".join(words)


@style.styled
def gap_figure(label: str, history: dict, margin: float = 0.0) -> Figure:
    """Envelope of |gap| over the magnets, initial vs optimum, against the clearance.

    Parameters
    ----------
    label : str
        The crossing's label (``v<speed>_s<seed>_g<variant>``), written out in the title.
    history : dict
        ``t`` [s], ``channels``, ``initial`` and ``optimum`` gap histories [m] (one row
        per channel), ``limits`` [m] per channel (a stored history of a
        :class:`~hldesign.design.result.TuningResult`).
    margin : float
        The problem's safety margin [-]: the design keeps every gap within
        ``limit (1 - margin)``, drawn as a second limit line when positive.

    Returns
    -------
    matplotlib.figure.Figure
    """
    chans = history["channels"]
    groups = [g for g in ("vertical", "lateral") if any(g in c for c in chans)] or ["gap"]
    fig, axes = style.new_figure(3.0 * len(groups) + 0.4, len(groups), sharex=True,
                                 right=0.72)
    for ax, grp in zip(axes[:, 0], groups):
        sel = [i for i, c in enumerate(chans) if grp in c or grp == "gap"]
        for tag, ls, colour in (("initial", ":", "0.45"), ("optimum", "-", "tab:blue")):
            env = np.max(np.abs(np.asarray(history[tag])[sel]), axis=0)
            ax.plot(history["t"], 1e3 * env, ls=ls, color=colour, lw=0.9,
                    label=f"{tag} design: max |gap| over {len(sel)} "
                    f"magnet{'s' if len(sel) != 1 else ''}")
        lim = 1e3 * history["limits"][sel[0]]
        style.limit_line(ax, lim, f"clearance {lim:g} mm")
        if margin and margin > 0:
            style.limit_line(ax, lim * (1 - margin),
                             f"design limit {lim * (1 - margin):.3g} mm "
                             f"(safety margin {100 * margin:g} %)", color="tab:red", lw=1.0)
        ax.set_ylim(0, 1.12 * lim)
        ax.set_ylabel(style.label(f"{grp} gap excursion |Δδ|", "mm"))
        ax.set_title(f"{grp} air-gap excursion, {describe_run(label)}")
        style.legend_outside(ax)
    axes[-1, 0].set_xlabel(style.label("time", "s"))
    return fig


def save_gap_figures(result, outdir, fmt: str = "png", dpi: float | None = None) -> list:
    """One ``gaps_<crossing>.<fmt>`` per stored history of ``result``; return the paths.

    ``fmt`` is png, svg or pdf, ``dpi`` the raster resolution [dots per inch].
    """
    fmt = style.check_format(fmt)
    margin = float((getattr(result, "problem", None) or {}).get("margin") or 0.0)
    files = []
    for label, h in result.histories.items():
        f = Path(outdir) / f"gaps_{label}.{fmt}"
        style.save_figure(gap_figure(label, h, margin), f, dpi)
        files.append(f)
    return files


@style.styled
def peak_distribution_figure(mc: dict, predicted: dict | None = None) -> Figure:
    """Empirical exceedance ``P(peak/limit > x)`` per speed from a Monte Carlo verification.

    Parameters
    ----------
    mc : dict
        :func:`hldesign.design.verify.monte_carlo` output.
    predicted : dict, optional
        ``{speed label: (x array, P(peak/limit > x) array)}`` to overlay (e.g. the
        spectral extreme-value prediction).

    Returns
    -------
    matplotlib.figure.Figure
        The specified probability and the clearance are limit lines
        (:func:`hldesign.plotting.style.limit_line`); per speed, the level the crossings
        demonstrate (95 % upper bound) and the best level that many crossings can show.
    """
    fig, axes = style.new_figure(4.8, 1, width=11.0, right=0.66, top_in=0.7)
    ax = axes[0, 0]
    for sp in mc["speeds"]:
        r = np.sort(np.asarray(sp["worst_ratio"]))
        n = r.size
        p = 1.0 - np.arange(n) / n  # P(R >= r_i)
        line, = ax.step(r, p, where="post", label=f"{sp['label']}: {n} crossings, "
                        f"{sp['contacts']} contacts")
        if predicted and sp["label"] in predicted:
            x, q = predicted[sp["label"]]
            ax.plot(x, np.maximum(q, 1e-300), "--", color=line.get_color(),
                    label=f"{sp['label']}: spectral prediction (union over magnets)")
        tail = sp.get("tail")
        if tail and "sigma" in tail:
            from hldesign.design.tail import gpd_sf

            xs = np.linspace(tail["threshold"], max(1.05, r[-1]), 200)
            ps = tail["n_tail"] / tail["n"] * gpd_sf(xs - tail["threshold"], tail["xi"],
                                                    tail["sigma"])
            ax.plot(xs[ps > 0], ps[ps > 0], ":", color=line.get_color(), lw=1.2,
                    label=f"{sp['label']}: GPD tail fit above {tail['threshold']:.2f}")
        if tail:
            ax.errorbar([1.0], [max(tail["p"], 1e-12)], yerr=[[max(tail["p"], 1e-12) - max(
                tail["ci"][0], 1e-12)], [tail["ci"][1] - max(tail["p"], 1e-12)]], fmt="o",
                color=line.get_color(), ms=4, capsize=3,
                label=f"{sp['label']}: tail fit P = {tail['p']:.2g} (95 % CI)")
        if "p_upper95" in sp:
            best = 1.0 - 0.05 ** (1.0 / n)   # Clopper-Pearson 95 % upper bound, 0 of n
            k = sp.get("failures", 0)
            ax.axhline(sp["p_upper95"], color=line.get_color(), lw=0.9, ls="-.",
                       label=f"{sp['label']}: level shown P ≤ {sp['p_upper95']:.2g} "
                       f"(95 %, {k} of {n} failed"
                       + ("; the best level this many crossings can show)" if k == 0 else
                          f"; {n} crossings can show at best P ≤ {best:.2g})"))
    if mc.get("probability"):
        style.limit_line(ax, mc["probability"], f"specified p = {mc['probability']:g}")
    style.limit_line(ax, 1.0, "clearance / capacity reached (ratio 1)", axis="x",
                     color="tab:red", ls="-", lw=1.0)
    ax.set_yscale("log")
    n_max = max((len(sp["worst_ratio"]) for sp in mc["speeds"]), default=1)
    lows = [0.5 / n_max, 0.3 * (mc.get("probability") or 1e-4)]
    lows += [0.3 * sp["tail"]["p"] for sp in mc["speeds"] if sp.get("tail", {}).get("p", 0) > 0]
    ax.set_ylim(max(min(lows), 1e-9), 1.5)
    ax.set_xlabel(style.label("worst peak gap / clearance over all magnets in one crossing",
                              "-"))
    ax.set_ylabel(style.label("exceedance probability P(ratio ≥ x)", "-"))
    ax.set_title("Monte Carlo verification on unseen track realisations"
                 + (f"\n{mc['verdict']}" if mc.get("verdict") else ""),
                 fontsize=style.FONT["subtitle"])
    style.legend_outside(ax, width=48)
    return fig
