"""Figures of the clearance study (PNG, SVG or PDF), after seed 000 Figs. 6-29.

Built with matplotlib's object-oriented API (:class:`matplotlib.figure.Figure`
on an Agg canvas): importing this module never changes the user's backend or
pyplot state.  ``*_figure`` functions return a :class:`~matplotlib.figure.Figure`;
:func:`speed_figures` returns all figures of one crossing, :func:`plot_speed` and
:func:`plot_study` save them (``fmt`` png, svg or pdf).  Spectra are on log-log axes
with plain-number frequency ticks.  Nothing is simulated here.

Axes carry units: gaps in mm, gap rates in mm/s, displacements in mm,
accelerations in m/s², spectra in the signal's unit.  Each gap figure shades
the time spans in which a magnet's gap is beyond its clearance (one colour per
magnet set) and annotates the worst peak; left and right are told apart by the
line style (left solid, right dashed) and by a left − right difference panel;
legends sit outside the axes.  Layouts and title positions are fixed (no
``tight_layout``, no automatic title placement) and long traces are decimated
to a min/max envelope (every peak is kept).

=====================================  ==================================
file                                   seed 000
=====================================  ==================================
``gap_levitation_<v>kmh.png``          Figs. 6-7, 10-11 (gap and rate)
``gap_guidance_<v>kmh.png``            Figs. 8-9, 12-13 (left/right)
``capsule_displacement_<v>kmh.png``    Figs. 14-17
``capsule_displacement_spectra_...``   Figs. 18-21
``frame_acceleration_<v>kmh.png``      Figs. 22-25
``frame_acceleration_spectra_...``     Figs. 26-29
``gap_spectra_<v>kmh.png``             (gap spectra, section 5 text)
``guideway_<v>kmh.png``                (mid-span deflections)
``gap_spectra_speeds.png``             spectra shift with speed
=====================================  ==================================
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from hldesign.analysis import amplitude_spectrum
from hldesign.plotting import style
from hldesign.plotting.style import FORMATS, save_figure, styled  # noqa: F401 (re-exported)
from hldesign.study.summary import (
    guideway_frequencies,
    passing_frequencies,
    result_parameter,
)

__all__ = ["FIGURE_CAPTIONS", "case_label", "decimate", "plot_speed", "plot_speed_comparison",
           "plot_study", "save_figure", "speed_figures"]

_SETS = style.MAGNET_SETS
#: One colour per magnet set (front blue/orange, rear green/red); left solid, right dashed
#: (:mod:`hldesign.plotting.style`).
_COLOUR = style.MAGNET_COLOURS
_STYLE = style.MAGNET_LINESTYLES
_FONT = style.FONT
_MAX_POINTS = 3000  # per trace after decimation (min/max envelope)

#: Figure stem -> caption (``{v}`` is the case label, e.g. ``2000 km/h, realisation 1``).
FIGURE_CAPTIONS = {
    "gap_levitation": "Levitation (vertical) gap excursion of the four magnet sets, the left − "
                      "right difference and the gap rate at {v}, with the clearance limits; "
                      "shaded: a magnet beyond its limit (seed Figs. 6-7, 10-11).",
    "gap_guidance": "Guidance (lateral) gap excursion, left and right in anti-phase, the "
                    "left − right difference and the rate at {v}, with the clearance limits; "
                    "shaded: a magnet beyond its limit (seed Figs. 8-9, 12-13).",
    "capsule_displacement": "Capsule (car body) and frame vertical and lateral displacement "
                            "at {v} (seed Figs. 14-17).",
    "capsule_displacement_spectra": "Amplitude spectra of the car-body vertical and lateral "
                                    "displacement at {v} (seed Figs. 18-21).",
    "frame_acceleration": "Frame (levitation set) vertical and lateral acceleration at "
                          "{v} (seed Figs. 22-25).",
    "frame_acceleration_spectra": "Amplitude spectra of the frame accelerations at {v} "
                                  "(seed Figs. 26-29).",
    "gap_spectra": "Amplitude spectra of the front-left levitation and guidance gaps at "
                   "{v}, passing frequencies marked.",
    "guideway": "Guideway mid-span deflection of every span (colour = span index) and of the "
                "span under the car-body centre at {v}; peak per span against the static "
                "deflection.",
}


def _tag(v: float) -> str:
    return f"{float(v):g}kmh"


def case_label(result) -> str:
    """The case in words: ``"2000 km/h, realisation 1"`` (seed of the irregularity)."""
    md = result.metadata
    v = float(md["speed_kmh"])
    irr = md.get("irregularity")
    name = irr.get("name") if isinstance(irr, dict) else None
    opts = md.get("options") or {}
    if name is None:
        name = opts.get("irregularity")
    seed = md.get("seed")
    if isinstance(name, str) and name.lower() == "none":
        return f"{v:g} km/h, ideal guideway"
    if seed is None:
        return f"{v:g} km/h"
    return f"{v:g} km/h, realisation {int(seed)}"


def decimate(t: np.ndarray, y: np.ndarray, n: int = _MAX_POINTS):
    """Min/max envelope of a long trace for plotting: at most about ``n`` points.

    Every bucket of samples contributes its minimum and maximum in time order,
    so peaks (and limit crossings) survive exactly.
    """
    t = np.asarray(t)
    y = np.asarray(y)
    if y.size <= n:
        return t, y
    k = int(np.ceil(2 * y.size / n))
    m = (y.size // k) * k
    yb = y[:m].reshape(-1, k)
    tb = t[:m].reshape(-1, k)
    i_lo, i_hi = yb.argmin(axis=1), yb.argmax(axis=1)
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    rows = np.arange(yb.shape[0])
    ti = np.column_stack([tb[rows, first], tb[rows, second]]).ravel()
    yi = np.column_stack([yb[rows, first], yb[rows, second]]).ravel()
    return np.concatenate([ti, t[m:]]), np.concatenate([yi, y[m:]])


def _figure(height: float, nrows: int, sharex: bool = True, right: float = 0.78,
            top_in: float = 0.5):
    """A Figure on an Agg canvas with a fixed layout and room for legends on the right."""
    fig, axes = style.new_figure(height, nrows, sharex=sharex, right=right, top_in=top_in)
    return fig, list(axes[:, 0])


_legend = style.legend_outside


def _plot(ax, t, y, **kw):
    tt, yy = decimate(t, y)
    return ax.plot(tt, yy, **kw)


def _spans_beyond(t, x, limit):
    """(start, end) times [s] of the runs in which ``|x| >= limit``."""
    over = np.abs(x) >= limit
    if not over.any():
        return []
    d = np.diff(np.concatenate([[0], over.astype(np.int8), [0]]))
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0] - 1
    return [(t[a], t[b] if b > a else t[a] + (t[1] - t[0])) for a, b in zip(starts, ends)]


# --------------------------------------------------------------------------
def _position(result):
    """Position of the car-body centre along the guideway [m] over ``result.t``, or None."""
    md = result.metadata
    x0 = float(md.get("start_position_m", 0.0))
    if "distance" in getattr(result, "channels", ()):      # distance travelled since t = 0
        x = x0 + np.asarray(result["distance"], dtype=float)
    else:
        if md.get("speed_profile") or "speed_m_s" not in md:
            return None
        x = x0 + md["speed_m_s"] * np.asarray(result.t)
    return x if x.size > 1 and np.all(np.diff(x) > 0) else None


def _distance_axis(ax, result) -> None:
    """A second x axis on top of ``ax``: the car-body position [m], span ends as ticks."""
    x = _position(result)
    if x is None:
        return
    t = np.asarray(result.t, dtype=float)
    sec = ax.secondary_xaxis("top", functions=(lambda tt: np.interp(tt, t, x),
                                               lambda xx: np.interp(xx, x, t)))
    sec.set_xlabel(style.label("car-body position along the guideway", "m"),
                   fontsize=_FONT["note"] + 1)
    try:
        L = float(result_parameter(result, "guideway.span_length"))
    except (KeyError, TypeError, ValueError):
        L = 0.0
    if L > 0:
        from matplotlib.ticker import MultipleLocator

        step = L * max(1, int(np.ceil((x[-1] - x[0]) / L / 12)))
        sec.xaxis.set_major_locator(MultipleLocator(step))
    sec.tick_params(labelsize=style.FONT["note"])


# --------------------------------------------------------------------------
# gap figures
# --------------------------------------------------------------------------
def _gap_sets(a1, a3, result, direction: str, limit: float):
    """Each magnet set's gap (top panel, limit crossings shaded) and gap rate (bottom);
    returns the worst ``(set, t, x)`` and the sets that went beyond the limit."""
    t = result.t
    worst = None
    beyond: list[str] = []
    for s in _SETS:
        n = f"gap_{direction}_{s}"
        if n not in result:
            continue
        x = result[n]
        _plot(a1, t, x * 1e3, lw=1, color=_COLOUR[s], ls=_STYLE[s], label=s.replace("_", " "))
        _plot(a3, t, result[f"gap_rate_{direction}_{s}"] * 1e3, lw=0.8, color=_COLOUR[s],
              ls=_STYLE[s], label=s.replace("_", " "))
        spans = _spans_beyond(t, x, limit)
        k = _SETS.index(s)
        for t0, t1 in spans:
            # light shading over the whole height, and a solid band per magnet set at the top
            a1.axvspan(t0, t1, color="tab:red", alpha=0.08, lw=0)
            a1.axvspan(t0, t1, ymin=0.96 - 0.04 * k, ymax=1.0 - 0.04 * k, color=_COLOUR[s],
                       alpha=0.9, lw=0)
        if spans:
            beyond.append(s.replace("_", " "))
        i = int(np.argmax(np.abs(x)))
        if worst is None or abs(x[i]) > abs(worst[2]):
            worst = (s, t[i], x[i])
    return worst, beyond


def _annotate_peak(a1, t, worst: tuple, limit: float) -> None:
    """Mark and label the worst peak ``(set, t, x)`` (red when beyond the limit)."""
    s, tw, xw = worst
    over = abs(xw) >= limit
    a1.plot([tw], [xw * 1e3], marker="o", color="k", ms=5)
    right_half = tw > 0.5 * (t[0] + t[-1])
    a1.annotate(f"peak: {s.replace('_', ' ')} {xw * 1e3:+.2f} mm at {tw:.3f} s"
                + (" (beyond the limit)" if over else ""),
                xy=(tw, xw * 1e3), xytext=(-12 if right_half else 12, -14 if xw > 0 else 14),
                textcoords="offset points", ha="right" if right_half else "left",
                va="top" if xw > 0 else "bottom", fontsize=_FONT["note"] + 1,
                color="darkred" if over else "k",
                arrowprops={"arrowstyle": "-", "lw": 0.6, "color": "0.3"},
                bbox={"boxstyle": "round", "fc": "white", "ec": "0.6", "alpha": 0.9})


@styled
def gap_figure(result, direction: str) -> Figure:
    """Gap excursion (limit crossings shaded, worst peak annotated), left − right, rate."""
    limit = result_parameter(result, f"magnets.{direction}_clearance")
    label = case_label(result)
    kind = "levitation (vertical)" if direction == "vertical" else "guidance (lateral)"
    fig, (a1, a2, a3) = _figure(8.0, 3, top_in=0.95)   # the title above the distance axis
    t = result.t
    worst, beyond = _gap_sets(a1, a3, result, direction, limit)
    for sgn in (1, -1):
        style.limit_line(a1, sgn * limit * 1e3,
                         f"clearance ±{limit * 1e3:g} mm" if sgn > 0 else None)
    if worst is not None:
        _annotate_peak(a1, t, worst, limit)
    if beyond:
        a1.plot([], [], color="tab:red", alpha=0.3, lw=6,
                label="beyond the limit (top bands,\none row per set): "
                + "".join("\n  " + b for b in beyond))
    ymax = max(limit * 1e3, abs(worst[2]) * 1e3 if worst else 0) * 1.35
    a1.set_ylim(-ymax, ymax)
    a1.set_ylabel("gap excursion [mm]")
    a1.set_title(f"{kind} gap excursion, {label} (+ = gap opens)", fontsize=_FONT["title"],
                 y=1.0, pad=30)
    _distance_axis(a1, result)
    for end in ("front", "rear"):
        left, right = f"gap_{direction}_{end}_left", f"gap_{direction}_{end}_right"
        if left in result and right in result:
            _plot(a2, t, (result[left] - result[right]) * 1e3, lw=0.9,
                  color=_COLOUR[f"{end}_left"], label=f"{end}: left − right")
    a2.set_ylabel("left − right [mm]")
    a2.set_title("difference of the left and right gaps (zero when they coincide)",
                 fontsize=_FONT["subtitle"], y=1.0)
    a3.set_ylabel("gap rate [mm/s]")
    a3.set_xlabel("time [s]")
    a3.set_title(f"{kind} gap rate", fontsize=_FONT["subtitle"], y=1.0)
    for ax in (a1, a2, a3):
        ax.grid(alpha=0.3)
    _legend(a1)
    _legend(a2)  # the rate panel uses the colours and line styles of the top panel
    return fig


@styled
def _pairs_figure(result, rows, scale, unit, title) -> Figure:
    from hldesign.channel_names import long_name

    fig, axes = _figure(3.0 * len(rows) + 0.6, len(rows))
    styles = ("-", "--", ":")
    for ax, (label, names) in zip(axes, rows):
        for k, n in enumerate(names):
            if n in result:
                _plot(ax, result.t, result[n] * scale, lw=1, ls=styles[k % 3],
                      label=long_name(n))
        ax.set_ylabel(f"{label} [{unit}]")
        ax.grid(alpha=0.3)
        _legend(ax)
    axes[0].set_title(title, fontsize=_FONT["title"], y=1.0)
    axes[-1].set_xlabel("time [s]")
    return fig


# --------------------------------------------------------------------------
# spectra
# --------------------------------------------------------------------------
#: Passing frequencies drawn on the spectra: key -> (label, colour).
_PASSING = {"span": ("v/L_span (span passing)", "tab:red"),
            "magnet_length": ("v/L_magnet (magnet length)", "tab:purple"),
            "frame_spacing": ("v/2a (frame spacing 2a)", "tab:green")}


def _mark_frequencies(ax, result, fmin, fmax):
    pf = passing_frequencies(result)
    for k, f in pf.items():
        if fmin <= f < fmax:
            label, colour = _PASSING[k]
            ax.axvline(f, color=colour, ls=":", lw=1, label=f"{label} = {f:.1f} Hz")
    for n, f in enumerate(guideway_frequencies(result), start=1):
        if fmin <= f < fmax:
            ax.axvline(f, color="grey", ls="--", lw=0.8,
                       label=f"span bending modes n² f1, f1 = {f:.2f} Hz" if n == 1 else None)


def _resolution_note(ax, result, modes):
    """Say so when the record is too short to resolve the vehicle's lowest modes."""
    T = float(result.t[-1] - result.t[0]) + result.dt
    df = 1.0 / T
    low = [m["frequency_hz"] for m in modes or [] if m.get("frequency_hz")]
    note = f"resolution Δf = 1/T = {df:.2f} Hz (record {T:.2f} s)"
    if low and min(low) < 3 * df:
        note += (f"\nvehicle modes below 3 Δf = {3 * df:.1f} Hz (lowest {min(low):.2f} Hz)\n"
                 "are not resolved: the record is too short")
    ax.text(0.02, 0.04, note, transform=ax.transAxes, ha="left", va="bottom",
            fontsize=_FONT["note"],
            bbox={"boxstyle": "round", "fc": "lightyellow", "ec": "0.7", "alpha": 0.9})


_log_frequency_axis = style.log_frequency_axis


def _spectrum_axes(ax, result, names, scale, unit, fmax, title, modes=None):
    """Amplitude spectra on log-log axes: the first bin above 0 Hz to ``fmax`` [Hz];
    amplitudes down to 1e-4 of the largest (the numerical floor below is not drawn)."""
    from hldesign.channel_names import long_name

    styles = ("-", "--")
    top, fmin = 0.0, fmax
    for k, n in enumerate(names):
        if n in result:
            f, a = amplitude_spectrum(result[n], result.dt)
            sel = (f > 0) & (f <= fmax)
            ax.plot(f[sel], a[sel] * scale, lw=1, ls=styles[k % 2], label=long_name(n))
            top = max(top, float(np.max(a[sel] * scale, initial=0.0)))
            fmin = min(fmin, float(f[sel][0]) if np.any(sel) else fmax)
    fmin = min(fmin, fmax / 10)
    _mark_frequencies(ax, result, fmin, fmax)
    _resolution_note(ax, result, modes)
    ax.set_xlabel("frequency [Hz] (log scale)")
    ax.set_ylabel(f"amplitude [{unit}]")
    ax.set_yscale("log")
    if top > 0:
        ax.set_ylim(top * 1e-4, top * 2.0)
    _log_frequency_axis(ax, fmin, fmax)
    ax.set_title(title, fontsize=_FONT["title"], y=1.0)
    ax.grid(alpha=0.3, which="both")
    _legend(ax)


@styled
def _spectra_figure(result, rows, fmax, modes) -> Figure:
    fig, axes = _figure(6.8, len(rows), sharex=False)
    for ax, (names, scale, unit, title) in zip(axes, rows):
        _spectrum_axes(ax, result, names, scale, unit, fmax, title, modes)
    return fig


# --------------------------------------------------------------------------
# guideway
# --------------------------------------------------------------------------
@styled
def guideway_figure(result, static=None) -> Figure:
    """Mid-span deflection of every span (colour bar = span index) and peak per span."""
    fig, (a1, a2) = _figure(7.0, 2, sharex=False, right=0.76)
    label = case_label(result)
    D = result.span_midspan_deflection
    L = result_parameter(result, "guideway.span_length")
    cmap = colormaps["viridis"]
    if D is not None:
        norm = Normalize(0, max(1, D.shape[0] - 1))
        for j in range(D.shape[0]):
            _plot(a1, result.t, D[j] * 1e3, lw=0.6, color=cmap(norm(j)))
        pos = result.metadata["start_position_m"] + result.metadata["speed_m_s"] * result.t
        j = np.floor(pos / L).astype(int)
        ok = (j >= 0) & (j < D.shape[0])
        under = np.full(result.t.size, np.nan)
        under[ok] = D[j[ok], np.nonzero(ok)[0]]
        a1.plot(result.t, under * 1e3, color="tab:red", lw=1.6,
                label="span under the car-body centre")
        sm = ScalarMappable(norm=norm, cmap=cmap)
        cax = fig.add_axes((0.80, 0.58, 0.012, 0.28))
        fig.colorbar(sm, cax=cax, label="span index")
        _legend(a1)
    a1.set_xlabel("time [s]")
    a1.set_ylabel("mid-span deflection [mm] (+ up)")
    a1.set_title(f"guideway mid-span deflection of each span, {label}",
                 fontsize=_FONT["title"], y=1.0)
    a1.grid(alpha=0.3)
    pk = np.asarray(result.span_peak_deflection)
    idx = np.arange(pk.size)
    a2.bar(idx, pk * 1e3, color=[cmap(j / max(1, pk.size - 1)) for j in idx],
           label="dynamic peak (down)")
    jmax = int(np.argmax(pk))
    a2.annotate(f"span {jmax}: {pk[jmax] * 1e3:.2f} mm", xy=(jmax, pk[jmax] * 1e3),
                xytext=(0, 4), textcoords="offset points", ha="center", fontsize=_FONT["note"] + 1)
    if static:
        a2.axhline(static * 1e3, color="k", ls="--",
                   label=f"static under the vehicle: {static * 1e3:.2f} mm")
    a2.set_xticks(idx if pk.size <= 30 else idx[:: int(np.ceil(pk.size / 30))])
    a2.set_xlabel("span index [-] (0 = first span the vehicle enters)")
    a2.set_ylabel("peak downward deflection [mm]")
    a2.set_title("peak mid-span deflection per span", fontsize=_FONT["subtitle"], y=1.0)
    a2.set_ylim(0, max(pk.max(), static or 0) * 1e3 * 1.2 if pk.size else 1)
    _legend(a2)
    a2.grid(alpha=0.3, axis="y")
    return fig


# --------------------------------------------------------------------------
# per speed, per study
# --------------------------------------------------------------------------
def speed_figures(result, static_deflection_m=None, fmax: float = 400.0,
                  modes: list[dict] | None = None) -> dict:
    """All figures of one crossing, ``{stem: Figure}`` (not saved).

    Parameters
    ----------
    result : SimulationResult
        One crossing.
    static_deflection_m : float, optional
        Static mid-span deflection [m] drawn on the guideway figure.
    fmax : float
        Upper frequency of the spectra [Hz] (covers the seed's 350 Hz peak).
    modes : list of dict, optional
        Vehicle modes (``frequency_hz``), for the spectra's resolution note.
    """
    label = case_label(result)
    out = {"gap_levitation": gap_figure(result, "vertical"),
           "gap_guidance": gap_figure(result, "lateral")}
    out["capsule_displacement"] = _pairs_figure(
        result, [("vertical displacement", ("disp_carbody_vertical", "disp_frame_vertical_front",
                                            "disp_frame_vertical_rear")),
                 ("lateral displacement", ("disp_carbody_lateral", "disp_frame_lateral_front",
                                           "disp_frame_lateral_rear"))],
        1e3, "mm", f"capsule and frame displacement from equilibrium, {label}")
    out["capsule_displacement_spectra"] = _spectra_figure(result, [
        (("disp_carbody_vertical",), 1e3, "mm",
         f"car-body vertical displacement spectrum, {label}"),
        (("disp_carbody_lateral",), 1e3, "mm", f"car-body lateral displacement spectrum, {label}"),
    ], 60.0, modes)
    out["frame_acceleration"] = _pairs_figure(
        result, [("vertical acceleration", ("acc_frame_vertical_front", "acc_frame_vertical_rear")),
                 ("lateral acceleration", ("acc_frame_lateral_front", "acc_frame_lateral_rear"))],
        1.0, "m/s²", f"frame (levitation set) acceleration, {label}")
    out["frame_acceleration_spectra"] = _spectra_figure(result, [
        (("acc_frame_vertical_front", "acc_frame_vertical_rear"), 1.0, "m/s²",
         f"frame vertical acceleration spectrum, {label}"),
        (("acc_frame_lateral_front", "acc_frame_lateral_rear"), 1.0, "m/s²",
         f"frame lateral acceleration spectrum, {label}"),
    ], fmax, modes)
    out["gap_spectra"] = _spectra_figure(result, [
        (("gap_vertical_front_left",), 1e3, "mm", f"levitation gap spectrum, {label}"),
        (("gap_lateral_front_left",), 1e3, "mm", f"guidance gap spectrum, {label}"),
    ], fmax, modes)
    if result.span_peak_deflection is not None:
        out["guideway"] = guideway_figure(result, static_deflection_m)
    return out


_check_format = style.check_format


def plot_speed(result, out_dir, static_deflection_m=None, fmax: float = 400.0,
               modes: list[dict] | None = None, fmt: str = "png",
               dpi: float | None = None) -> dict:
    """Write the per-speed figures of one crossing; return ``{stem: path}``.

    See :func:`speed_figures` for the parameters; ``out_dir`` must exist; ``fmt`` is
    ``"png"``, ``"svg"`` or ``"pdf"``, ``dpi`` the raster resolution [dots per inch].
    """
    out_dir = Path(out_dir)
    tag = _tag(result.metadata["speed_kmh"])
    fmt = _check_format(fmt)
    figs = speed_figures(result, static_deflection_m, fmax, modes)
    return {stem: save_figure(fig, out_dir / f"{stem}_{tag}.{fmt}", dpi)
            for stem, fig in figs.items()}


@styled
def speed_comparison_figure(results: dict, fmax: float = 100.0) -> Figure:
    """Levitation and guidance gap spectra of all speeds on common axes (spectra shift with v)."""
    fig, (a1, a2) = _figure(6.8, 2, sharex=False)
    fmin = fmax / 10
    for r in results.values():
        for ax, n in ((a1, "gap_vertical_front_left"), (a2, "gap_lateral_front_left")):
            f, a = amplitude_spectrum(r[n], r.dt)
            sel = (f > 0) & (f <= fmax)
            if np.any(sel):
                fmin = min(fmin, float(f[sel][0]))
            line, = ax.plot(f[sel], a[sel] * 1e3, lw=1, label=case_label(r))
            fs = passing_frequencies(r).get("span")
            if fs is not None:
                ax.axvline(fs, color=line.get_color(), ls=":", lw=1,
                           label=f"v/L_span (span passing) = {fs:.1f} Hz")
    for ax, kind in ((a1, "levitation"), (a2, "guidance")):
        ax.set_xlabel("frequency [Hz] (log scale)")
        ax.set_ylabel("amplitude [mm]")
        ax.set_title(f"front-left {kind} gap spectrum at each speed",
                     fontsize=_FONT["title"], y=1.0)
        _log_frequency_axis(ax, fmin, fmax)
        ax.grid(alpha=0.3, which="both")
        _legend(ax)
    return fig


def plot_speed_comparison(results: dict, out_dir, fmax: float = 100.0, fmt: str = "png",
                          dpi: float | None = None) -> Path:
    """Save :func:`speed_comparison_figure` as ``gap_spectra_speeds.<fmt>``; return its path."""
    return save_figure(speed_comparison_figure(results, fmax),
                       Path(out_dir) / f"gap_spectra_speeds.{_check_format(fmt)}", dpi)


def plot_study(study, out_dir, progress=None, fmt: str = "png",
               dpi: float | None = None) -> dict:
    """All figures of a :class:`~hldesign.study.clearance.ClearanceStudy`, saved.

    Parameters
    ----------
    study : ClearanceStudy
    out_dir : path
        Existing directory.
    progress : callable, optional
        ``progress(done, total, message)`` after each speed's figures.
    fmt : {"png", "svg", "pdf"}
        File format.
    dpi : float, optional
        Raster resolution [dots per inch] (default 100).

    Returns
    -------
    dict
        ``{speed_kmh: {stem: path}}`` plus ``"comparison": path`` when there is
        more than one speed.
    """
    out_dir = Path(out_dir)
    out: dict = {}
    modes = study.summary.get("vehicle_modes")
    n = len(study.results)
    for i, (v, r) in enumerate(study.results.items()):
        static = study.summary["speeds"][f"{v:g}"]["guideway"].get("static_deflection_m")
        out[v] = plot_speed(r, out_dir, static, modes=modes, fmt=fmt, dpi=dpi)
        if progress is not None:
            progress(i + 1, n, f"figures of {case_label(r)} written")
    if n > 1:
        out["comparison"] = plot_speed_comparison(study.results, out_dir, fmt=fmt, dpi=dpi)
    return out
