"""Runs at varying speed as a study: peaks, forces and comfort per speed band.

:func:`run_speed_profile_study` simulates a 0 -> v_max -> 0 km/h trapezoid run
(:class:`~hldesign.simulation.speed_profile.SpeedProfile`) of the 3-D capsule on a
flexible guideway long enough for the whole run, with ``record="peaks"`` plus the
histories of the gaps and forces; :func:`band_table` reports per speed band and
phase (accelerating / braking) the peak gaps against the clearances, the peak
dynamic magnet forces, the secondary forces, the car body's pitch and the ride
(ISO 2631-1 Wk r.m.s., Sperling Wz of the vertical car-body acceleration above
the front frame); :func:`figure` draws the peak gaps per 50 m against distance
with the speed on a twin axis.  ``studies/speed_profile_run.py`` is the script.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from hldesign.analysis.comfort import iso2631_weighted_rms, sperling_wz

__all__ = ["KEEP_PREFIXES", "band_table", "bands", "figure", "markdown",
           "run_speed_profile_study"]

#: Outputs whose whole history the study keeps (with the car-body accelerations).
KEEP_PREFIXES = ("gap_vertical_", "gap_lateral_", "force_vertical_", "force_lateral_",
                 "force_secondary_vertical_", "disp_carbody_pitch")


def bands(res, band_kmh: float):
    """Per speed band and phase: index ranges of the result's samples.

    Returns ``[(phase, lo_kmh, hi_kmh, index array), ...]``: phase ``"accelerating"``
    while ``a > 0`` (or before the speed peak), ``"braking"`` after it.
    """
    v_kmh = 3.6 * res["speed"]
    top = int(np.argmax(v_kmh))
    out = []
    n_band = int(math.ceil(v_kmh.max() / band_kmh - 1e-9))
    for phase, sl in (("accelerating", slice(0, top + 1)), ("braking", slice(top, None))):
        idx = np.arange(v_kmh.size)[sl]
        b = np.minimum((v_kmh[idx] / band_kmh).astype(int), n_band - 1)
        for k in range(n_band):
            sel = idx[b == k]
            if sel.size > 1:
                out.append((phase, k * band_kmh, (k + 1) * band_kmh, sel))
    return out


def band_table(res, model, band_kmh: float) -> list[dict]:
    """Per phase (accelerating, braking) and speed band of ``band_kmh`` [km/h]: gaps,
    forces, pitch, span deflection and ride of the run ``res``, one row each."""
    ps = model.parameter_set
    lim_v, lim_l = ps["magnets.vertical_clearance"], ps["magnets.lateral_clearance"]
    g_v = [n for n in res.channels if n.startswith("gap_vertical_")]
    g_l = [n for n in res.channels if n.startswith("gap_lateral_")]
    f_v = [n for n in res.channels if n.startswith("force_vertical_")]
    f_l = [n for n in res.channels if n.startswith("force_lateral_")]
    f_s = [n for n in res.channels if n.startswith("force_secondary_vertical_")]
    n_sets = len(f_v)
    static = 9.80665 * (ps["vehicle.carbody_mass"] / 2 + ps["vehicle.frame_mass"]) / (n_sets / 2)
    dt = res.dt
    span_peak = res.span_peak_deflection
    if span_peak is not None:  # where each span's mid-point is, as distance travelled [m]
        L = ps["guideway.span_length"]
        span_x = (np.arange(span_peak.size) + 0.5) * L - res.metadata["start_position_m"]
    rows = []
    for phase, lo, hi, sel in bands(res, band_kmh):
        def peak(names, sel=sel):
            return max(float(np.max(np.abs(res[n][sel]))) for n in names)

        acc = res["acc_carbody_vertical_front"][sel]
        rows.append({
            "phase": phase, "band_kmh": [lo, hi],
            "t_s": [float(res.t[sel[0]]), float(res.t[sel[-1]])],
            "x_km": [float(res["distance"][sel[0]] / 1e3), float(res["distance"][sel[-1]] / 1e3)],
            "gap_vertical_mm": 1e3 * peak(g_v), "gap_vertical_usage": peak(g_v) / lim_v,
            "gap_lateral_mm": 1e3 * peak(g_l), "gap_lateral_usage": peak(g_l) / lim_l,
            # total vertical magnet force per set minus its static load
            "force_vertical_dyn_kN": 1e-3 * max(float(np.max(np.abs(res[n][sel] - static)))
                                                for n in f_v),
            "force_vertical_dyn_over_static": max(float(np.max(np.abs(res[n][sel] - static)))
                                                  for n in f_v) / static,
            "force_lateral_kN": 1e-3 * peak(f_l),
            "force_secondary_kN": 1e-3 * peak(f_s),
            "pitch_mrad": 1e3 * peak(["disp_carbody_pitch"]),
            # the largest peak mid-span deflection of the spans whose middle the car body
            # passed in the band (free vibration after it left included)
            "span_deflection_mm": (None if span_peak is None else 1e3 * float(np.max(
                span_peak[(span_x >= res["distance"][sel[0]])
                          & (span_x <= res["distance"][sel[-1]])], initial=0.0))),
            "iso2631_wk_rms_m_s2": float(iso2631_weighted_rms(acc, dt, "Wk")),
            "sperling_wz": float(sperling_wz(acc, dt, "vertical")) if sel.size * dt > 4 else None,
        })
    return rows


def markdown(rows) -> str:
    """The rows of :func:`band_table` as a markdown table."""
    head = ("| phase | band [km/h] | x [km] | gap v [mm] | gap l [mm] | F_v dyn / static | "
            "F_l [kN] | F_sec [kN] | pitch [mrad] | span defl. [mm] | Wk r.m.s. [m/s^2] | Wz |")
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        wz = "-" if r["sperling_wz"] is None else f"{r['sperling_wz']:.2f}"
        lines.append(
            f"| {r['phase']} | {r['band_kmh'][0]:g}-{r['band_kmh'][1]:g} | "
            f"{r['x_km'][0]:.2f}-{r['x_km'][1]:.2f} | {r['gap_vertical_mm']:.3f} | "
            f"{r['gap_lateral_mm']:.3f} | {r['force_vertical_dyn_over_static']:.3f} | "
            f"{r['force_lateral_kN']:.1f} | {r['force_secondary_kN']:.2f} | "
            f"{r['pitch_mrad']:.3f} | "
            f"{'-' if r['span_deflection_mm'] is None else format(r['span_deflection_mm'], '.2f')}"
            f" | {r['iso2631_wk_rms_m_s2']:.4f} | {wz} |")
    return "\n".join(lines)


def speed_profile_figure(res, model, bin_m: float = 50.0):
    """Speed, gaps and the lateral clearance along a varying-speed run, in bins of ``bin_m``.

    Parameters
    ----------
    res : SimulationResult
        A run with a speed profile (``distance`` [m] and ``speed`` [m/s] channels).
    model : Model
        Its model (the clearance comes from its parameter set).
    bin_m : float
        Bin length [m] of the peak gap envelope.

    Returns
    -------
    matplotlib.figure.Figure
        Object-oriented (the user's backend is never switched), in the style of
        :mod:`hldesign.plotting.style`.
    """
    from hldesign.plotting import style

    return style.styled(_speed_profile_figure)(res, model, bin_m)


def _speed_profile_figure(res, model, bin_m):
    from hldesign.plotting import style

    ps = model.parameter_set
    x = res["distance"]
    edges = np.arange(0.0, x[-1] + bin_m, bin_m)
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)

    def envelope(prefix):
        names = [n for n in res.channels if n.startswith(prefix)]
        m = np.max(np.abs(np.vstack([res[n] for n in names])), axis=0)
        out = np.zeros(edges.size - 1)
        np.maximum.at(out, which, m)
        return out

    mid = 0.5 * (edges[1:] + edges[:-1]) / 1e3
    fig, axes = style.new_figure(4.6, 1, right=0.70)
    ax = axes[0, 0]
    ax.plot(mid, 1e3 * envelope("gap_vertical_"), color=style.CYCLE[0],
            label="vertical gap (max of 4 sets)")
    ax.plot(mid, 1e3 * envelope("gap_lateral_"), color=style.CYCLE[1],
            label="lateral gap (max of 4 sets)")
    lat = 1e3 * ps["magnets.lateral_clearance"]
    style.limit_line(ax, lat, f"lateral clearance {lat:g} mm", color=style.CYCLE[1])
    ax.set_xlabel(style.label("distance", "km"))
    ax.set_ylabel(style.label(f"peak |gap excursion| per {bin_m:g} m", "mm"))
    tw = ax.twinx()
    tw.grid(False)
    step = max(1, x.size // 5000)
    tw.plot(x[::step] / 1e3, 3.6 * res["speed"][::step], color="k", lw=1, label="speed")
    tw.set_ylabel(style.label("speed", "km/h"))
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = tw.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", bbox_to_anchor=(1.08, 1.0),
              borderaxespad=0.0)
    ax.set_title(f"{res.metadata['model']}: 0 -> {3.6 * res['speed'].max():.0f} km/h -> 0")
    return fig


def figure(res, model, path: Path, bin_m: float = 50.0, dpi: float | None = 120) -> Path:
    """Save :func:`speed_profile_figure` to ``path`` (png, svg or pdf by its suffix;
    ``dpi`` [dots per inch]); return the path."""
    from hldesign.plotting.style import save_figure

    return save_figure(speed_profile_figure(res, model, bin_m), path, dpi)


def run_speed_profile_study(v_max_kmh: float = 2000.0, accel: float = 0.5 * 9.80665,
                            decel: float | None = None, magnets: str = "linear",
                            seed: int = 1, span_length: float = 25.0, dt: float | None = None,
                            band_kmh: float = 250.0, parameters: str = "kisilowski2020"):
    """Simulate 0 -> ``v_max_kmh`` -> 0 and tabulate it per speed band.

    Parameters
    ----------
    v_max_kmh : float
        Top speed [km/h].
    accel, decel : float
        Acceleration and braking rate [m/s^2] (default 0.5 g; ``decel`` = ``accel``).
    magnets : {"linear", "ems"}
        Primary model (both levitate at standstill: the run starts at v = 0).
    seed : int
        German low-interference track realisation.
    span_length : float
        Span length [m]; the span count covers the run.
    dt : float, optional
        Step [s] (default: from the model at the top speed).
    band_kmh : float
        Width of the speed bands [km/h].
    parameters : str
        Parameter set.

    Returns
    -------
    (SimulationResult, Model, list of dict, dict)
        The result, the model, :func:`band_table` and a summary (profile, run
        length, step, timings [s]).
    """
    from hldesign.irregularity import TrackIrregularity
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set
    from hldesign.simulation import simulate
    from hldesign.simulation.speed_profile import SpeedProfile

    t_wall = time.perf_counter()
    prof = SpeedProfile.trapezoid(0.0, v_max_kmh / 3.6, accel,
                                  accel if decel is None else decel)
    ps = load_parameter_set(parameters, {
        "guideway.span_length": span_length,
        "guideway.span_count": int(math.ceil(prof.total_distance / span_length)) + 4})
    model = build_capsule_model(ps, layout="3d", guideway="flexible", magnets=magnets)
    irr = TrackIrregularity.from_psd("low", seed=seed)
    keep = [n for n in model.output_names if n.startswith(KEEP_PREFIXES)]
    t_sim = time.perf_counter()
    res = simulate(model, prof, irr, dt=dt, record="peaks", keep_channels=keep, seed=seed,
                   chunk_steps=50000)
    t_sim = time.perf_counter() - t_sim
    rows = band_table(res, model, band_kmh)
    md = res.metadata
    summary = {
        "model": md["model"], "profile": prof.to_dict()["spec"],
        "duration_s": prof.duration, "distance_m": prof.total_distance,
        "spans": ps["guideway.span_count"], "dt_s": md["dt_s"], "n_steps": md["n_steps"],
        "backend": md["backend"],
        "timing_s": {**md["timing_s"], "simulate_wall": t_sim,
                     "study_wall": time.perf_counter() - t_wall},
        "peak_span_deflection_mm": (None if res.span_peak_deflection is None
                                    else 1e3 * float(np.max(res.span_peak_deflection))),
        "bands": rows,
    }
    return res, model, rows, summary
