"""Evaluate simulation results into a JSON-ready clearance-study summary.

Everything here reads :class:`~hldesign.simulation.result.SimulationResult`
objects (or a reloaded ``.npz``) and calls the analysis library
(:mod:`hldesign.analysis`); nothing is simulated except the frozen-load
static deflection and the linear vehicle modes used for reference.

Quantities and units in the summary: lengths in m (``*_mm`` keys in mm),
accelerations in m/s², frequencies in Hz, margins in %, ride indices
dimensionless (Sperling ``Wz``) or m/s² (ISO 2631-1 weighted r.m.s.).
"""

from __future__ import annotations

import math

import numpy as np

from hldesign import __version__
from hldesign.analysis import (
    amplitude_spectrum,
    check_clearance,
    iso2631_weighted_rms,
    spectral_peaks,
    sperling_wz,
)
from hldesign.errors import ParameterError

__all__ = [
    "ACCELERATION_CHANNELS",
    "SUMMARY_UNITS",
    "SPECTRUM_CHANNELS",
    "build_summary",
    "clearance_channels",
    "clearance_report",
    "clearance_table",
    "guideway_frequencies",
    "passing_frequencies",
    "reference_frequencies",
    "result_parameter",
    "speed_key",
    "static_deflection",
    "vehicle_modes",
]

#: Accelerations evaluated for peak and r.m.s. [m/s²].
ACCELERATION_CHANNELS = (
    "acc_carbody_vertical", "acc_carbody_lateral",
    "acc_carbody_vertical_front", "acc_carbody_vertical_rear",
    "acc_carbody_lateral_front", "acc_carbody_lateral_rear",
    "acc_frame_vertical_front", "acc_frame_vertical_rear",
    "acc_frame_lateral_front", "acc_frame_lateral_rear",
)

#: Channels whose dominant spectral peaks are listed.
SPECTRUM_CHANNELS = (
    "gap_vertical_front_left", "gap_lateral_front_left",
    "disp_carbody_vertical", "disp_carbody_lateral",
    "acc_carbody_vertical", "acc_carbody_lateral",
    "acc_frame_vertical_front", "acc_frame_lateral_front",
)

#: Car-body measuring points for ride comfort: (label, vertical channel, lateral channel).
COMFORT_POINTS = (
    ("centre", "acc_carbody_vertical", "acc_carbody_lateral"),
    ("above_front_frame", "acc_carbody_vertical_front", "acc_carbody_lateral_front"),
    ("above_rear_frame", "acc_carbody_vertical_rear", "acc_carbody_lateral_rear"),
)


def speed_key(speed_kmh: float) -> str:
    """Key of a speed [km/h] in ``summary["speeds"]`` (e.g. ``"1000"``)."""
    return f"{float(speed_kmh):g}"


def result_parameter(result, name: str) -> float:
    """Parameter value used by a result (numeric or structural), by dotted name."""
    md = result.metadata
    for section in ("parameters", "structural"):
        if name in (md.get(section) or {}):
            return float(md[section][name])
    raise ParameterError(f"the result of model {md.get('model')!r} records no parameter {name!r}")


# --------------------------------------------------------------------------
# clearance
# --------------------------------------------------------------------------
def clearance_channels(result):
    """Gap excursions [m] of every magnet set and their clearance limits [m].

    Returns
    -------
    excursions : dict[str, numpy.ndarray]
        ``gap_vertical_<set>`` (levitation) and ``gap_lateral_<set>`` (guidance).
    limits : dict[str, float]
        ``magnets.vertical_clearance`` resp. ``magnets.lateral_clearance``.
    """
    lim_v = result_parameter(result, "magnets.vertical_clearance")
    lim_l = result_parameter(result, "magnets.lateral_clearance")
    exc, lim = {}, {}
    for name, x in result.channels.items():
        if name.startswith("gap_vertical_"):
            exc[name], lim[name] = x, lim_v
        elif name.startswith("gap_lateral_"):
            exc[name], lim[name] = x, lim_l
    if not exc:
        raise ParameterError("the result has no gap channels (gap_vertical_*/gap_lateral_*)")
    return exc, lim


def clearance_report(result, margin_fraction: float = 0.0):
    """:func:`hldesign.analysis.check_clearance` of all gaps of a result."""
    exc, lim = clearance_channels(result)
    return check_clearance(result.t, exc, lim, margin_fraction=margin_fraction)


def _magnet_table(report) -> dict:
    out: dict = {}
    for c in report.channels.values():
        direction, _, mset = c.name[len("gap_"):].partition("_")
        out.setdefault(mset, {})[direction] = {
            "channel": c.name,
            "peak_m": c.peak, "peak_mm": c.peak * 1e3,
            "peak_signed_mm": c.peak_signed * 1e3, "peak_time_s": c.peak_time,
            "limit_mm": c.limit * 1e3, "margin_percent": c.margin_percent,
            "contact": c.contact,
        }
    return out


# --------------------------------------------------------------------------
# frozen-load references: static deflection, vehicle modes, passing frequencies
# --------------------------------------------------------------------------
def static_deflection(model, n_positions: int = 21) -> float:
    """Largest static mid-span deflection of a span under the vehicle at rest [m, down > 0].

    The vehicle is placed (:func:`hldesign.simulation.equilibrium.static_equilibrium`)
    at ``n_positions`` positions of its centre along one span (the second, or
    the only one) and at the positions that put each magnet set at its
    mid-span; the largest downward mid-span deflection of any span is
    returned.  It is the reference of the dynamic amplification.
    """
    from hldesign.simulation.equilibrium import static_equilibrium

    beam = model.beam
    if beam is None:
        raise ParameterError("static_deflection needs a flexible-guideway model")
    L = beam.span_length
    j = 1 if beam.span_count > 1 else 0
    idx = [i for i, n in enumerate(model.output_names) if n.startswith("deflection_midspan_slot")]
    fout = model.function("outputs")
    p = model.parameter_values
    best = 0.0
    # a grid along the span plus the positions that put each magnet at mid-span
    offsets = np.concatenate([np.linspace(-0.5 * L, 0.5 * L, n_positions),
                              [-c.offset for c in model.magnets]])
    for xc in (j + 0.5) * L + offsets:
        x, u = static_equilibrium(model, float(xc))
        y = np.asarray(fout(x, u, p)).ravel()
        best = max(best, float(-np.min(y[idx])))
    return best


def vehicle_modes(parameters, magnets: str = "linear") -> list[dict]:
    """Modes of the vehicle on a rigid guideway (equivalent linear primary).

    The linearised 3-D model (:func:`hldesign.linear.linearize`) and its modal
    table (:func:`hldesign.linear.modal_analysis`); the EMS loop is tuned to the
    same equivalent stiffness and damping, so ``magnets`` does not change it.

    Returns
    -------
    list of dict
        ``frequency_hz`` (undamped, ``|lambda| / 2 pi``), ``damped_frequency_hz``,
        ``damping_ratio``, ``dof`` (dominant coordinate); oscillatory modes only,
        sorted by frequency.
    """
    from hldesign.linear import linearize, modal_analysis
    from hldesign.model import build_capsule_model

    del magnets
    model = build_capsule_model(parameters, layout="3d", guideway="rigid", magnets="linear")
    modes = modal_analysis(linearize(model))
    return [{"frequency_hz": m.frequency_hz, "damped_frequency_hz": m.damped_frequency_hz,
             "damping_ratio": m.damping_ratio, "dof": m.dominant}
            for m in modes if m.oscillatory]


def guideway_frequencies(result) -> list[float]:
    """Bending frequencies of one simply supported span [Hz], ``f_n = n² f_1``."""
    md = result.metadata
    n_modes = int(md.get("options", {}).get("modes_per_span", 0) or 0)
    if md.get("options", {}).get("guideway") != "flexible" or n_modes < 1:
        return []
    from hldesign.model.guideway import span_frequencies

    omegas = span_frequencies(*(result_parameter(result, f"guideway.{k}") for k in (
        "span_length", "mass_per_length", "youngs_modulus", "second_moment_of_area")), n_modes)
    return [w / (2 * math.pi) for w in omegas]


def passing_frequencies(result) -> dict:
    """Frequencies [Hz] at which the vehicle passes the guideway's periodic features.

    ``span``: v / L_span (supports; the spans' deflection repeats with it),
    ``magnet_length``: v / magnet length (first zero of the magnet's averaging
    filter), ``frame_spacing``: v / (2 frame half spacing) (front-rear delay).
    """
    v = float(result.metadata["speed_m_s"])
    out = {}
    for key, name, factor in (("span", "guideway.span_length", 1.0),
                              ("magnet_length", "magnets.length", 1.0),
                              ("frame_spacing", "vehicle.frame_half_spacing", 2.0)):
        try:
            out[key] = v / (factor * result_parameter(result, name))
        except ParameterError:
            continue
    return out


def reference_frequencies(result, modes: list[dict] | None = None,
                          direction: str | None = None) -> dict:
    """Labelled physical frequencies [Hz] to interpret spectral peaks with.

    Harmonics 1-4 of v / L_span, 1-2 of v / magnet length and v / frame
    spacing, the span bending modes and the vehicle modes (of ``direction``
    ``"vertical"`` or ``"lateral"`` only, when given; front/rear pairs merged).
    """
    refs = {}
    for lab, f in passing_frequencies(result).items():
        for k in range(1, 5 if lab == "span" else 3):
            refs[f"{k} x v/{'L_span' if lab == 'span' else lab.replace('_', ' ')}"] = k * f
    for n, f in enumerate(guideway_frequencies(result), start=1):
        refs[f"span bending mode {n}"] = f
    for m in modes or []:
        lab = _MODE_LABELS.get(m["dof"].replace("_front", "").replace("_rear", ""), m["dof"])
        if direction is not None and _MODE_DIRECTION.get(lab, direction) != direction:
            continue
        refs.setdefault(f"vehicle mode: {lab}", m["frequency_hz"])
    return refs


_MODE_LABELS = {
    "carbody_vertical": "car-body bounce", "carbody_pitch": "car-body pitch",
    "carbody_lateral": "car-body sway", "carbody_yaw": "car-body yaw",
    "carbody_roll": "car-body roll", "frame_vertical": "frame bounce on primary",
    "frame_lateral": "frame sway on primary", "frame_roll": "frame roll on primary",
}
_MODE_DIRECTION = {
    "car-body bounce": "vertical", "car-body pitch": "vertical",
    "frame bounce on primary": "vertical", "car-body sway": "lateral",
    "car-body yaw": "lateral", "car-body roll": "lateral",
    "frame sway on primary": "lateral", "frame roll on primary": "lateral",
}


def _interpret(f: float, refs: dict, df: float):
    best, err = None, math.inf
    for lab, fr in refs.items():
        e = abs(f - fr)
        if e < err:
            best, err = lab, e
    if best is not None and err <= max(1.5 * df, 0.05 * f):
        return best, refs[best]
    return None, None


# --------------------------------------------------------------------------
# per-speed evaluation
# --------------------------------------------------------------------------
def _stats(x: np.ndarray) -> dict:
    return {"peak": float(np.max(np.abs(x))), "rms": float(np.sqrt(np.mean(x**2)))}


def _acceleration_stats(result) -> dict:
    """Peak and r.m.s. of each acceleration channel the result has, with its unit."""
    return {n: _stats(result[n]) | {"unit": result.units.get(n, "m/s^2")}
            for n in ACCELERATION_CHANNELS if n in result}


def _comfort(result) -> dict:
    """Sperling Wz (r.m.s. form) and ISO 2631-1 a_w [m/s²] at each comfort point."""
    dt = result.dt
    comfort = {}
    for label, zc, yc in COMFORT_POINTS:
        if zc in result and yc in result:
            comfort[label] = {
                "sperling_wz_vertical": float(sperling_wz(result[zc], dt, "vertical",
                                                          method="rms")),
                "sperling_wz_lateral": float(sperling_wz(result[yc], dt, "lateral",
                                                         method="rms")),
                "iso2631_wk_vertical_m_s2": float(iso2631_weighted_rms(result[zc], dt, "Wk")),
                "iso2631_wd_lateral_m_s2": float(iso2631_weighted_rms(result[yc], dt, "Wd")),
            }
    return comfort


def _guideway(result, static_deflection_m: float | None) -> dict:
    """Span deflections [m] (dynamic amplification, speed parameter), lateral deflection
    and twist of a 3-D guideway, deck acceleration; ``{"flexible": False}`` when rigid."""
    gw: dict = {"flexible": result.span_peak_deflection is not None}
    fr = guideway_frequencies(result)
    if result.span_peak_deflection is not None:
        pk = np.asarray(result.span_peak_deflection, dtype=float)
        j = int(np.argmax(pk))
        gw.update({"peak_deflection_m": float(pk[j]), "peak_span": j,
                   "span_peak_deflection_m": [float(v) for v in pk]})
        if static_deflection_m:
            gw["static_deflection_m"] = float(static_deflection_m)
            gw["dynamic_amplification"] = float(pk[j] / static_deflection_m)
        if fr:
            L = result_parameter(result, "guideway.span_length")
            gw["first_frequency_hz"] = fr[0]
            gw["speed_parameter_alpha"] = float(result.metadata["speed_m_s"]) / (2 * fr[0] * L)
    for key, arr, unit in (("lateral_deflection", result.span_peak_lateral, "m"),
                           ("twist", result.span_peak_twist, "rad")):
        if arr is not None:  # 3-D guideway: largest magnitude over the spans
            pk = np.asarray(arr, dtype=float)
            j = int(np.argmax(pk))
            gw[f"peak_{key}_{unit}"] = float(pk[j])
            gw[f"peak_{key}_span"] = j
    if result.span_peak_deflection is not None:
        gw["deck_acceleration"] = result.deck_acceleration().to_dict()
    return gw


def _spectral_peaks(result, modes: list[dict] | None, n_peaks: int) -> dict:
    """The ``n_peaks`` largest amplitude-spectrum peaks of each spectrum channel, each
    with the nearest physical frequency (passing, span, vehicle mode)."""
    dt = result.dt
    peaks = {}
    for n in SPECTRUM_CHANNELS:
        if n not in result:
            continue
        f, a = amplitude_spectrum(result[n], dt)
        df = float(f[1] - f[0])
        refs = reference_frequencies(result, modes,
                                     "vertical" if "vertical" in n else "lateral")
        found = spectral_peaks(f, a, n=n_peaks, fmin=max(0.3, 1.5 * df), fmax=1000.0,
                               min_separation_hz=3 * df)
        rows = []
        for pk_ in found:
            lab, fref = _interpret(pk_.frequency_hz, refs, df)
            rows.append({"frequency_hz": pk_.frequency_hz, "amplitude": pk_.amplitude,
                         "nearest_reference": lab, "reference_hz": fref})
        peaks[n] = {"unit": result.units.get(n, ""), "resolution_hz": df, "peaks": rows}
    return peaks


def evaluate_result(result, static_deflection_m: float | None = None,
                    modes: list[dict] | None = None, n_peaks: int = 5) -> dict:
    """Summary of one crossing (see :func:`build_summary` for the layout)."""
    md = result.metadata
    rep = clearance_report(result)
    worst = rep.worst
    out: dict = {
        "speed_kmh": float(md["speed_kmh"]),
        "speed_m_s": float(md["speed_m_s"]),
        "duration_s": float(result.t[-1] - result.t[0]),
        "clearance": {
            "any_contact": rep.any_contact,
            "worst_channel": {"name": worst.name, "peak": worst.peak, "limit": worst.limit,
                              "margin_percent": worst.margin_percent,
                              "contact": worst.contact},
            "magnets": _magnet_table(rep),
            "channels": rep.to_dict()["channels"],
        },
    }
    out["accelerations"] = _acceleration_stats(result)
    out["forces"] = result.force_demand().to_dict()
    out["comfort"] = _comfort(result)
    out["comfort_method"] = ("Sperling Wz: energy (r.m.s.) form over 0.5-30 Hz, "
                             "hldesign.analysis.sperling_wz(method='rms'); ISO 2631-1: "
                             "weighted r.m.s. over the whole crossing (Wk vertical, Wd lateral)")
    out["guideway"] = _guideway(result, static_deflection_m)
    out["passing_frequencies_hz"] = passing_frequencies(result)
    out["spectral_peaks"] = _spectral_peaks(result, modes, n_peaks)
    out["metadata"] = {k: md.get(k) for k in (
        "model", "options", "parameter_set", "parameter_source", "parameters", "structural",
        "irregularity", "seed", "dt_s", "n_steps", "integrator", "backend", "versions",
        "start_position_m")}  # the creation time goes to provenance.json (byte-reproducible)
    return out


def build_summary(results: dict, static_deflection_m: float | None = None,
                  vehicle_modes: list[dict] | None = None, options: dict | None = None) -> dict:
    """JSON-ready summary of a clearance study.

    Parameters
    ----------
    results : dict[float, SimulationResult]
        One crossing per speed [km/h].
    static_deflection_m : float, optional
        Static mid-span deflection under the vehicle weight [m]
        (:func:`static_deflection`); the reference of the dynamic amplification.
    vehicle_modes : list of dict, optional
        From :func:`vehicle_modes`, to interpret spectral peaks.
    options : dict, optional
        Study inputs, copied to the summary.

    Returns
    -------
    dict
        ``{"study", "hldesign_version", "options", "limits_mm", "vehicle_modes",
        "guideway_frequencies_hz", "any_contact", "speeds": {"<v>": {...}}}``; each
        speed has ``clearance`` (``magnets[<set>][vertical|lateral]`` with
        ``peak_mm``, ``limit_mm``, ``margin_percent``, ``contact``, and the full
        :meth:`ClearanceReport.to_dict` channels), ``accelerations`` (peak and
        r.m.s. [m/s²]), ``forces`` (:meth:`ForceReport.to_dict`: per magnet set and
        direction the force range, capacity, ``peak_over_capacity``, ``usage`` and
        flags), ``comfort`` (Sperling Wz and ISO 2631-1 weighted r.m.s.
        at the car-body centre and above each frame), ``guideway`` (peak
        deflection [m], static deflection [m], dynamic amplification,
        alpha = v / (2 f1 L)), ``passing_frequencies_hz``, ``spectral_peaks``
        (with the nearest physical reference frequency) and ``metadata``
        (parameters, seed, irregularity, versions).
    """
    if not results:
        raise ParameterError("build_summary: no results")
    first = next(iter(results.values()))
    speeds = {speed_key(v): evaluate_result(r, static_deflection_m, vehicle_modes)
              for v, r in results.items()}
    return {
        "study": "clearance",
        "hldesign_version": __version__,
        "options": dict(options or {}),
        "limits_mm": {"vertical": 1e3 * result_parameter(first, "magnets.vertical_clearance"),
                      "lateral": 1e3 * result_parameter(first, "magnets.lateral_clearance")},
        "vehicle_modes": list(vehicle_modes or []),
        "guideway_frequencies_hz": guideway_frequencies(first),
        "any_contact": any(s["clearance"]["any_contact"] for s in speeds.values()),
        "any_force_exceedance": any(s["forces"]["any_exceedance"] for s in speeds.values()),
        "any_deck_acceleration_exceedance": any(
            (s["guideway"].get("deck_acceleration") or {}).get("exceeded", False)
            for s in speeds.values()),
        "speeds": speeds,
        "units": dict(SUMMARY_UNITS),
    }


#: The unit of every number in ``summary.json`` whose key does not end in its unit
#: (``_m``, ``_mm``, ``_s``, ``_hz``, ``_kmh``, ``_m_s``, ``_percent``, ...): key path
#: (``*`` one level, ``#`` a list item) -> unit (``-`` dimensionless).  Written into the
#: summary as ``"units"``; ``options`` and ``speeds.*.metadata`` hold the run's inputs,
#: in the SI units of the parameter schema (:mod:`hldesign.parameters.schema`).
SUMMARY_UNITS = {
    "limits_mm.*": "mm",
    "run.dt_s.*": "s",
    "vehicle_modes.#.damping_ratio": "-",
    "speeds.*.clearance.worst_channel.peak": "m",
    "speeds.*.clearance.worst_channel.limit": "m",
    "speeds.*.clearance.channels.*.peak": "m",
    "speeds.*.clearance.channels.*.peak_signed": "m",
    "speeds.*.clearance.channels.*.limit": "m",
    "speeds.*.clearance.channels.*.peak_time": "s",
    "speeds.*.clearance.channels.*.first_contact_time": "s",
    "speeds.*.clearance.channels.*.contact_duration": "s",
    "speeds.*.clearance.channels.*.usage": "-",
    "speeds.*.accelerations.*.peak": "the entry's unit (m/s^2 or rad/s^2)",
    "speeds.*.accelerations.*.rms": "the entry's unit (m/s^2 or rad/s^2)",
    "speeds.*.comfort.*.sperling_wz_vertical": "-",
    "speeds.*.comfort.*.sperling_wz_lateral": "-",
    "speeds.*.forces.sets.*.*.usage": "-",
    "speeds.*.forces.sets.*.*.peak_over_capacity": "-",
    "speeds.*.forces.sets.*.vertical.unloading": "-",
    "speeds.*.guideway.deck_acceleration.usage": "-",
    "speeds.*.guideway.dynamic_amplification": "-",
    "speeds.*.guideway.speed_parameter_alpha": "-",
    "speeds.*.guideway.peak_span": "span index",
    "speeds.*.guideway.peak_lateral_deflection_span": "span index",
    "speeds.*.guideway.peak_twist_span": "span index",
    "speeds.*.passing_frequencies_hz.*": "Hz",
    "speeds.*.spectral_peaks.*.peaks.#.amplitude": "the entry's unit",
}


def clearance_table(summary: dict, markdown: bool = False) -> str:
    """Per speed and magnet set: peak vertical/lateral excursion, limit, margin, contact.

    Lengths in mm, margins in %.  ``markdown=True`` gives a Markdown table.
    """
    head = ["speed [km/h]", "magnet set", "vert. peak [mm]", "limit [mm]", "margin [%]",
            "lat. peak [mm]", "limit [mm]", "margin [%]", "contact"]
    rows = []
    for s in summary["speeds"].values():
        for mset, d in s["clearance"]["magnets"].items():
            v, la = d.get("vertical"), d.get("lateral")
            cells = [f"{s['speed_kmh']:g}", mset]
            for g in (v, la):
                cells += (["-", "-", "-"] if g is None else
                          [f"{g['peak_mm']:.3f}", f"{g['limit_mm']:g}",
                           f"{g['margin_percent']:.1f}"])
            contact = [g["contact"] for g in (v, la) if g is not None]
            cells.append("YES" if any(contact) else "no")
            rows.append(cells)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    width = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(  # noqa: E731
        c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, width)))
    lines = [fmt(head), "-" * len(fmt(head))] + [fmt(r) for r in rows]
    return "\n".join(lines)
