"""Guideway sizing: which guideway makes the capsule buildable at the design speeds.

On the default 24 x 25 m spans the operating band sits on the spans' first
resonance (alpha = v / (2 f1 L) = 0.94 and 1.88 at 1000 and 2000 km/h): the
capsule's moving loads alone accelerate the deck beyond the railway-bridge limit,
and the untuned suspension's magnet forces beyond the capacity.  Measured
(docs/tuning.md, "Is the default design buildable?"): the stiffness fixes the deck,
but even a rigid guideway leaves the tuning infeasible on German-low track - the
track's geometric quality (``track_gain``) decides the capsule's feasibility.
This study scans guideway variants - a bending-stiffness factor on the
vertical and lateral second moments of area (EI; mass per length unchanged, so
f1 grows as sqrt(factor) and alpha falls as 1/sqrt(factor)) and optionally the
span length (span count chosen to keep the route length) - and reports for each
variant and design speed, with the parameter set's own (untuned) suspension:

* the deck criterion: the peak mid-span deck acceleration under the vehicle's static
  loads moving over the ideal track (as in the dynamic analyses of EN 1991-2 6.4.6),
  against ``design.guideway_deck_acceleration`` (EN 1990 A2.4.4.2.1, 5 m/s^2;
  :mod:`hldesign.analysis.deck`), and the peak mid-span deflection there;
* on the irregular track: the peak deck acceleration, vertical and lateral, with the
  untuned suspension (its magnet forces excite the spans beside the moving loads) and
  the peak mid-span deflection;
* the worst vertical and lateral gap as a fraction of its clearance;
* the largest magnet force usage (demand / capacity, :mod:`hldesign.analysis.forces`).

With ``tune_check`` the variants whose deck criterion holds are tuned in order of
increasing change (:func:`hldesign.design.tune`, force capacity on) until the first
feasible one: the smallest change for which (i) the deck holds and (ii) a design
within the magnets' force capacity exists.  The crossings run on the executor
layer (:mod:`hldesign.execution`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hldesign.errors import ParameterError

__all__ = ["GuidewayVariant", "GuidewaySizing", "variant_overrides", "run_guideway_sizing",
           "STIFFNESS_FIELDS"]

#: Fields multiplied by the stiffness factor: vertical and lateral bending (EI).
STIFFNESS_FIELDS = ("guideway.second_moment_of_area", "guideway.lateral_second_moment_of_area")


@dataclass(frozen=True, order=True)
class GuidewayVariant:
    """A guideway variant of a parameter set.

    Attributes
    ----------
    stiffness_factor : float
        Multiplier on the vertical and lateral second moments of area [-] (mass per
        length unchanged).
    span_length : float or None
        Span length [m] (``None``: the set's); the span count keeps the route length.
    """

    stiffness_factor: float = 1.0
    span_length: float | None = None

    def label(self) -> str:
        """``"EI x 4"`` or ``"EI x 4, L 12.5 m"``."""
        s = f"EI x {self.stiffness_factor:g}"
        return s if self.span_length is None else f"{s}, L {self.span_length:g} m"


def variant_overrides(ps, variant: GuidewayVariant) -> dict:
    """``{"section.key": value}`` of ``variant`` applied to parameter set ``ps`` [SI].

    Raises
    ------
    ParameterError
        A non-positive factor or span length, or a span length that does not divide
        the route into whole spans of at least 1 m.
    """
    f = float(variant.stiffness_factor)
    if not (math.isfinite(f) and f > 0):
        raise ParameterError(f"stiffness factor {variant.stiffness_factor!r} must be > 0")
    out = {k: f * float(ps[k]) for k in STIFFNESS_FIELDS if _has(ps, k)}
    if variant.span_length is not None:
        L = float(variant.span_length)
        route = float(ps["guideway.span_length"]) * int(ps["guideway.span_count"])
        n = int(round(route / L)) if L > 0 else 0
        if not (L >= 1.0 and n >= 1 and abs(n * L - route) <= 1e-6 * route):
            raise ParameterError(f"span length {variant.span_length!r} m must divide the "
                                 f"{route:g} m route into whole spans of >= 1 m")
        out["guideway.span_length"] = L
        out["guideway.span_count"] = n
    return out


def _has(ps, key) -> bool:
    try:
        ps[key]
    except KeyError:
        return False
    return True


def _run_one(item: dict) -> dict:
    """One crossing of the untuned design on one variant (executor task)."""
    from hldesign.analysis.deck import deck_limit
    from hldesign.execution import worker_cache
    from hldesign.irregularity import TrackIrregularity, make_irregularity
    from hldesign.model import build_capsule_model
    from hldesign.model.guideway import span_frequencies
    from hldesign.parameters import ParameterSet, load_parameter_set
    from hldesign.simulation import kmh, simulate
    from hldesign.study.clearance import initial_state
    from hldesign.study.summary import clearance_report

    spec = item["parameters"]  # a ParameterSet does not pickle: its dict travels
    key = (spec["name"], spec["source"], tuple(sorted(item["overrides"].items())))

    def build():
        base = ParameterSet.from_dict(spec["raw"], name=spec["name"], source=spec["source"])
        ps = load_parameter_set(base, item["overrides"])
        return ps, build_capsule_model(ps, layout="3d", guideway="flexible")

    ps, model = worker_cache(("guideway-sizing",) + key, build)
    t0 = time.perf_counter()
    # the code check (EN 1991-2 6.4.6 dynamic analyses): the vehicle's static loads moving
    # over the ideal track; the design on the irregular track beside it
    ideal = simulate(model, kmh(item["speed_kmh"]), None, x0=initial_state(model, None))
    irr = make_irregularity(item["irregularity"], item["seed"])
    gain = item.get("track_gain", 1.0)
    if gain != 1.0:
        level = {"german-low": "low", "german-high": "high"}.get(item["irregularity"])
        if level is None:
            raise ParameterError(f"track_gain = {gain:g} needs a German spectrum "
                                 f"(german-low, german-high), not {item['irregularity']!r}")
        irr = TrackIrregularity.from_psd(level, seed=item["seed"], gain=gain)
    res = simulate(model, kmh(item["speed_kmh"]), irr, seed=item["seed"],
                   x0=initial_state(model, irr))
    rep = clearance_report(res)
    ratio = {"vertical": 0.0, "lateral": 0.0}
    for c in rep.channels.values():
        d = "vertical" if "vertical" in c.name else "lateral"
        ratio[d] = max(ratio[d], c.peak / c.limit)
    forces = res.force_demand()
    usage = max((d["usage"] for s in forces.sets.values() for d in s.values()), default=None)
    deck, deck_ideal = res.deck_acceleration(), ideal.deck_acceleration()
    L = float(ps["guideway.span_length"])
    f1 = span_frequencies(L, ps["guideway.mass_per_length"], ps["guideway.youngs_modulus"],
                          ps["guideway.second_moment_of_area"], 1)[0] / (2 * math.pi)
    return {"speed_kmh": item["speed_kmh"], "seed": item["seed"], "f1_hz": f1,
            "alpha": kmh(item["speed_kmh"]) / (2 * f1 * L),
            "deck_ideal_m_s2": deck_ideal.peak_vertical,
            "deflection_ideal_m": float(np.max(ideal.span_peak_deflection)),
            "peak_deflection_m": float(np.max(res.span_peak_deflection)),
            "deck_vertical_m_s2": deck.peak_vertical, "deck_lateral_m_s2": deck.peak_lateral,
            "deck_limit_m_s2": deck_limit(ps)[0],
            "gap_vertical_ratio": ratio["vertical"], "gap_lateral_ratio": ratio["lateral"],
            "force_usage": usage, "seconds": time.perf_counter() - t0}


@dataclass
class GuidewaySizing:
    """Outcome of :func:`run_guideway_sizing`.

    Attributes
    ----------
    rows : list[dict]
        Per variant and speed (worst over the seeds): ``variant``, ``speed_kmh``,
        ``f1_hz``, ``alpha``, ``peak_deflection_m``, ``deck_vertical_m_s2``,
        ``deck_lateral_m_s2``, ``deck_limit_m_s2``, ``gap_vertical_ratio``,
        ``gap_lateral_ratio`` (peak / clearance), ``force_usage`` (demand / capacity).
    tuning : list[dict]
        With ``tune_check``: per variant tried, ``feasible``, the objective before /
        after [m/s^2], the largest constraint violation and the wall time [s].
    options : dict
        The study's inputs.
    runtime_s : float
        Wall time of the scan [s].
    """

    rows: list
    tuning: list = field(default_factory=list)
    options: dict = field(default_factory=dict)
    runtime_s: float = 0.0

    def deck_ok(self, variant: GuidewayVariant) -> bool:
        """Whether the deck criterion holds at every speed on ``variant``.

        The criterion is the code's: the peak deck acceleration under the vehicle's
        static loads moving over the ideal track (EN 1991-2 6.4.6 dynamic analysis,
        EN 1990 A2.4.4.2.1 limit), below ``design.guideway_deck_acceleration``.
        """
        rows = [r for r in self.rows if r["variant"] == variant]
        return bool(rows) and all(r["deck_ideal_m_s2"] < r["deck_limit_m_s2"] for r in rows)

    @property
    def variants(self) -> list:
        """Variants scanned, in order of increasing change (factor, then span length)."""
        return sorted({r["variant"] for r in self.rows}, key=_change_order)

    @property
    def smallest_deck_ok(self) -> GuidewayVariant | None:
        """The least-changed variant on which the deck criterion holds, or ``None``."""
        return next((v for v in self.variants if self.deck_ok(v)), None)

    @property
    def smallest_buildable(self) -> GuidewayVariant | None:
        """The least-changed variant tuned feasible (deck criterion holding), or ``None``."""
        return next((t["variant"] for t in self.tuning if t["feasible"]), None)

    def table(self) -> str:
        """Markdown table of the scan."""
        lines = ["| guideway | speed [km/h] | f1 [Hz] | alpha | deck, ideal track [m/s^2] | "
                 "deflection, ideal [mm] | deck vert. / lat. [m/s^2] | deflection [mm] | "
                 "gap vert. / clr | gap lat. / clr | force usage |",
                 "|---|---|---|---|---|---|---|---|---|---|---|"]
        for v in self.variants:
            for r in sorted((r for r in self.rows if r["variant"] == v),
                            key=lambda r: r["speed_kmh"]):
                flag = "" if r["deck_ideal_m_s2"] < r["deck_limit_m_s2"] else " (>)"
                lat = r["deck_lateral_m_s2"]
                lines.append(
                    f"| {v.label()} | {r['speed_kmh']:g} | {r['f1_hz']:.2f} | {r['alpha']:.2f} | "
                    f"{r['deck_ideal_m_s2']:.2f}{flag} | {r['deflection_ideal_m'] * 1e3:.2f} | "
                    f"{r['deck_vertical_m_s2']:.2f} / {'-' if lat is None else f'{lat:.2f}'} | "
                    f"{r['peak_deflection_m'] * 1e3:.2f} | {r['gap_vertical_ratio']:.2f} | "
                    f"{r['gap_lateral_ratio']:.2f} | "
                    f"{'-' if r['force_usage'] is None else format(r['force_usage'], '.2f')} |")
        if self.tuning:
            lines += ["", "| guideway | tuned feasible | objective [m/s^2] | worst violation | "
                      "wall [s] |", "|---|---|---|---|---|"]
            for t in self.tuning:
                lines.append(f"| {t['variant'].label()} | {'yes' if t['feasible'] else 'no'} | "
                             f"{t['objective_initial']:.4f} -> {t['objective_optimum']:.4f} | "
                             f"{t['worst_violation']:.3f} | {t['seconds']:.0f} |")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready form (SI units)."""
        def row(r):
            v = r["variant"]
            return {**{k: x for k, x in r.items() if k != "variant"},
                    "stiffness_factor": v.stiffness_factor, "span_length_m": v.span_length}

        best, deck = self.smallest_buildable, self.smallest_deck_ok
        return {"rows": [row(r) for r in self.rows],
                "tuning": [row(t) for t in self.tuning],
                "smallest_deck_ok": None if deck is None else deck.label(),
                "smallest_buildable": None if best is None else best.label(),
                "options": self.options, "runtime_s": self.runtime_s}


def _change_order(v: GuidewayVariant):
    return (v.stiffness_factor, -(v.span_length or 0.0))


def _worst(rows: list) -> dict:
    """Worst over seeds of one variant and speed (largest of every peak)."""
    out = dict(rows[0])
    for r in rows[1:]:
        for k in ("peak_deflection_m", "deck_vertical_m_s2", "deck_lateral_m_s2",
                  "deck_ideal_m_s2", "deflection_ideal_m",
                  "gap_vertical_ratio", "gap_lateral_ratio", "force_usage", "seconds"):
            if r[k] is not None and (out[k] is None or r[k] > out[k]):
                out[k] = r[k]
    out["seeds"] = [r["seed"] for r in rows]
    del out["seed"]
    return out


def run_guideway_sizing(parameters="kisilowski2020", speeds_kmh=(1000.0, 2000.0),
                        stiffness_factors=(1.0, 2.0, 4.0, 8.0, 16.0), span_lengths=(None,),
                        irregularity="german-low", seeds=(1,), executor="serial",
                        workers: int | None = None, track_gain: float = 1.0,
                        tune_check: bool = False,
                        tune_options: dict | None = None, progress=None) -> GuidewaySizing:
    """Scan guideway variants; optionally tune the ones whose deck holds.

    Parameters
    ----------
    parameters : str, path or ParameterSet
        Built-in parameter set, TOML file or set (its suspension is the untuned design).
    speeds_kmh : sequence of float
        Design speeds [km/h].
    stiffness_factors : sequence of float
        Multipliers on the bending second moments (:data:`STIFFNESS_FIELDS`).
    span_lengths : sequence of float or None
        Span lengths [m] (``None``: the set's).
    irregularity : str
        Track irregularity of the crossings (:func:`hldesign.irregularity.make_irregularity`).
    seeds : sequence of int
        Irregularity seeds; each table entry is the worst over them.
    track_gain : float
        Amplitude factor on a German spectrum (PSD x gain^2), the guideway's geometric
        quality; also the tunes' (``TuningProblem.track_gain``).
    executor : str or Executor
        Where the crossings run (:func:`hldesign.execution.make_executor`).
    workers : int, optional
        Worker processes.
    tune_check : bool
        Tune (force capacity on) the variants whose deck criterion holds, in order of
        increasing change, until one is feasible.
    tune_options : dict, optional
        :class:`~hldesign.design.TuningProblem` fields for those tunes (e.g.
        ``realisations``, ``max_seconds``, ``executor``, ``workers``).
    progress : callable, optional
        ``progress(message)`` after each crossing and each tune.

    Returns
    -------
    GuidewaySizing
    """
    from hldesign.execution import make_executor
    from hldesign.parameters import load_parameter_set

    ps = load_parameter_set(parameters)
    variants = [GuidewayVariant(float(f), None if L is None else float(L))
                for f in stiffness_factors for L in span_lengths]
    if not variants:
        raise ParameterError("give at least one stiffness factor and span length")
    spec = {"raw": ps.to_dict(), "name": ps.name, "source": ps.source}
    items = [{"parameters": spec, "overrides": variant_overrides(ps, v),
              "speed_kmh": float(s), "seed": int(seed), "irregularity": irregularity,
              "track_gain": float(track_gain), "_variant": v}
             for v in variants for s in speeds_kmh for seed in seeds]
    t0 = time.perf_counter()
    ex = make_executor(executor, workers)
    out: dict = {}
    try:
        tasks = [{k: x for k, x in it.items() if k != "_variant"} for it in items]
        for i, r in ex.as_completed(_run_one, tasks):
            v = items[i]["_variant"]
            out.setdefault((v, r["speed_kmh"]), []).append(r)
            if progress is not None:
                progress(f"{v.label()}, {r['speed_kmh']:g} km/h, seed {r['seed']}: deck "
                         f"{r['deck_ideal_m_s2']:.2f} m/s^2 (ideal track), "
                         f"{r['deck_vertical_m_s2']:.2f} (irregular), gaps "
                         f"{r['gap_vertical_ratio']:.2f} / {r['gap_lateral_ratio']:.2f} of the "
                         f"clearance, force usage {r['force_usage']:.2f}")
    finally:
        ex.close()
    rows = [{"variant": v, **_worst(rs)} for (v, _), rs in out.items()]
    sizing = GuidewaySizing(rows, options={
        "parameters": ps.name, "parameter_source": ps.source,
        "speeds_kmh": [float(s) for s in speeds_kmh],
        "stiffness_factors": [float(f) for f in stiffness_factors],
        "span_lengths_m": [None if L is None else float(L) for L in span_lengths],
        "irregularity": irregularity, "seeds": [int(s) for s in seeds],
        "track_gain": float(track_gain),
        "stiffness_fields": list(STIFFNESS_FIELDS)})
    if tune_check:
        for v in (v for v in sizing.variants if sizing.deck_ok(v)):
            t = _tune_variant(ps, v, speeds_kmh,
                              {"track_gain": float(track_gain), **dict(tune_options or {})})
            sizing.tuning.append(t)
            if progress is not None:
                progress(f"{v.label()}: tuned {'feasible' if t['feasible'] else 'infeasible'} "
                         f"(worst violation {t['worst_violation']:.3f}) in {t['seconds']:.0f} s")
            if t["feasible"]:
                break
    sizing.runtime_s = time.perf_counter() - t0
    return sizing


def _tune_variant(ps, variant: GuidewayVariant, speeds_kmh, options: dict) -> dict:
    """Tune the default problem (force capacity on) on one variant."""
    from hldesign.design import TuningProblem, tune

    vps = ps.updated(variant_overrides(ps, variant))
    t0 = time.perf_counter()
    res = tune(TuningProblem(parameters=vps, speeds_kmh=tuple(float(s) for s in speeds_kmh),
                             **options))
    worst = max((max(0.0, c["peak"] / c["limit"] - 1.0) for c in res.constraints
                 if c.get("limit")), default=0.0)
    return {"variant": variant, "feasible": bool(res.feasible),
            "objective_initial": float(res.objective_initial),
            "objective_optimum": float(res.objective_optimum),
            "worst_violation": worst, "seconds": time.perf_counter() - t0,
            "optimum": dict(res.optimum)}
