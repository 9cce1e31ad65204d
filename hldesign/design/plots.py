"""Figures of a tuning result (matplotlib object-oriented API; the backend is not touched).

* :func:`gap_figure` / :func:`save_gap_figures` - before/after gap envelopes against the
  clearance, one figure per crossing;
* :func:`peak_distribution_figure` - Monte Carlo distribution of peak gap / limit per
  speed, with a predicted exceedance curve overlaid when one is given.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hldesign.atomic import save_figure_atomic

__all__ = ["gap_figure", "save_gap_figures", "peak_distribution_figure"]


def gap_figure(label: str, history: dict) -> Figure:
    """Envelope of |gap| over the magnets, initial vs optimum, against the limit."""
    chans = history["channels"]
    groups = [g for g in ("vertical", "lateral") if any(g in c for c in chans)] or ["gap"]
    fig = Figure(figsize=(9, 3.2 * len(groups)), layout="constrained")
    axes = fig.subplots(len(groups), 1, squeeze=False)[:, 0]
    for ax, grp in zip(axes, groups):
        sel = [i for i, c in enumerate(chans) if grp in c or grp == "gap"]
        for tag, style in (("initial", ":"), ("optimum", "-")):
            env = np.max(np.abs(np.asarray(history[tag])[sel]), axis=0)
            ax.plot(history["t"], 1e3 * env, style, lw=0.8,
                    label=f"{tag}: max |gap| over {len(sel)} magnets")
        ax.axhline(1e3 * history["limits"][sel[0]], color="r", lw=1, label="clearance")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(f"{grp} gap excursion |Δδ| [mm]")
        ax.set_title(f"{label}: {grp} air-gap excursion")
        ax.legend(fontsize=7, loc="lower right")
        ax.grid(alpha=0.3)
    return fig


def save_gap_figures(result, outdir) -> list:
    """One ``gaps_<crossing>.png`` per stored history of ``result``."""
    files = []
    for label, h in result.histories.items():
        f = Path(outdir) / f"gaps_{label}.png"
        save_figure_atomic(gap_figure(label, h), f, dpi=100)
        files.append(f)
    return files


def peak_distribution_figure(mc: dict, predicted: dict | None = None) -> Figure:
    """Empirical exceedance ``P(peak/limit > x)`` per speed from a Monte Carlo verification.

    Parameters
    ----------
    mc : dict
        :func:`hldesign.design.verify.monte_carlo` output.
    predicted : dict, optional
        ``{speed label: (x array, P(peak/limit > x) array)}`` to overlay (e.g. the
        spectral extreme-value prediction).
    """
    fig = Figure(figsize=(10.5, 4.6), layout="constrained")
    ax = fig.subplots()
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
            ax.axhline(sp["p_upper95"], color=line.get_color(), lw=0.8, ls="-.",
                       label=f"{sp['label']}: level shown P ≤ {sp['p_upper95']:.2g} "
                       f"(95 %, {sp.get('failures', 0)} of {n})")
    if mc.get("probability"):
        ax.axhline(mc["probability"], color="k", lw=1.2, ls="--",
                   label=f"specified p = {mc['probability']:g}")
    ax.axvline(1.0, color="r", lw=1, label="clearance / capacity reached")
    ax.set_yscale("log")
    n_max = max((len(sp["worst_ratio"]) for sp in mc["speeds"]), default=1)
    lows = [0.5 / n_max, 0.3 * (mc.get("probability") or 1e-4)]
    lows += [0.3 * sp["tail"]["p"] for sp in mc["speeds"] if sp.get("tail", {}).get("p", 0) > 0]
    ax.set_ylim(max(min(lows), 1e-9), 1.5)
    ax.set_xlabel("worst peak gap / clearance over all magnets in one crossing")
    ax.set_ylabel("exceedance probability P(ratio ≥ x)")
    ax.set_title("Monte Carlo verification on unseen track realisations"
                 + (f"\n{mc['verdict']}" if mc.get("verdict") else ""), fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return fig
