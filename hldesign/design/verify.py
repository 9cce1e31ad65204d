"""Verification of a tuned design by independent re-simulation (simulate).

* :func:`monte_carlo` - unseen realisations per statistical case (seeds from the
  verification stream, full band, fine step, faded start) in parallel workers, at a
  *level*: ``"spec"`` runs the :func:`~hldesign.design.tail.realisations_for` crossings
  that show ``P(failure per crossing) <= probability`` at 95 % confidence when none
  fails (2 996 for 1e-3, rounded up to whole hundreds: 3 000), ``"quick"`` 200; a
  crossing *fails* by :func:`crossing_failure`
  (a gap reaches its clearance, a force-capacity ratio reaches 1, a flag channel is
  set).  Per case: failures, the one-sided 95 % Clopper-Pearson bound (the level
  shown), the verdict in words, and a peaks-over-threshold tail estimate of ``P``
  with its bootstrap interval (:func:`~hldesign.design.tail.tail_probability`);
* :func:`verify` - the nominal checks: tuning realisations at a fine step, CVODES vs
  RK4 on a short run, and (nominal problems) a few unseen seeds.
"""

from __future__ import annotations

import math

import numpy as np

from hldesign.design.cases import (
    VERIFY_STREAM,
    build_models,
    case_irregularity,
    fade_in,
    realisation_irregularity,
    realisation_seeds,
)
from hldesign.design.channels import default_channels

__all__ = ["monte_carlo", "clopper_pearson", "verify", "crossing_failure",
           "verification_size", "verdict", "FAILURE_PATTERNS", "VERIFY_LEVELS"]

#: Verification levels: ``"spec"`` shows the problem's probability at
#: :data:`VERIFY_CONFIDENCE` by brute force; ``"quick"`` runs :data:`QUICK_REALISATIONS`.
VERIFY_LEVELS = ("spec", "quick")
QUICK_REALISATIONS = 200
#: The spec level's count is rounded up to a multiple of this [crossings].
SPEC_ROUND = 100
VERIFY_CONFIDENCE = 0.95

#: Output-name patterns (fnmatch) that make a crossing fail besides the gap limits:
#: ``*force*capacity*`` channels are demand / capacity ratios (failure at >= 1; they
#: enter the worst ratio like a gap / clearance), ``*flag*`` channels are 0 / 1 flags
#: (failure when set).  A model without such outputs fails on its gaps only.
FAILURE_PATTERNS = {"ratio": ("*force*capacity*",), "flag": ("*flag*",)}


def _matching(names, patterns):
    from fnmatch import fnmatch

    return [n for n in names if any(fnmatch(n, p) for p in patterns)]


def crossing_failure(result, limits: dict) -> dict:
    """The failure predicate of one crossing (a :class:`SimulationResult`).

    Parameters
    ----------
    result : SimulationResult
        The crossing (channels by name).
    limits : dict
        ``{gap channel: clearance [m]}``.

    Returns
    -------
    dict
        ``{"peaks": {gap: max |gap| [m]}, "capacity": {channel: max ratio},
        "flags": [set flag channels], "worst_ratio": max over gap / clearance and
        capacity ratios, "failed": worst_ratio >= 1 or a flag set}``.
    """
    names = list(result.channels)
    peaks = {n: float(np.max(np.abs(result[n]))) for n in limits}
    cap = {n: float(np.max(result[n])) for n in _matching(names, FAILURE_PATTERNS["ratio"])}
    flags = [n for n in _matching(names, FAILURE_PATTERNS["flag"])
             if n not in cap and float(np.max(result[n])) > 0.5]
    worst = max([peaks[n] / limits[n] for n in limits] + list(cap.values()), default=0.0)
    return {"peaks": peaks, "capacity": cap, "flags": flags, "worst_ratio": worst,
            "failed": bool(worst >= 1.0 or flags)}


def verification_size(probability: float, level: str = "spec", n: int | None = None) -> int:
    """Realisations per case of a verification ``level`` (``n`` given: that number)."""
    from hldesign.design.tail import realisations_for
    from hldesign.errors import ParameterError

    if n is not None:
        if int(n) < 1:
            raise ParameterError(f"{n} verification realisations: need >= 1")
        return int(n)
    if level not in VERIFY_LEVELS:
        raise ParameterError(f"verification level {level!r}: use one of "
                             f"{', '.join(VERIFY_LEVELS)}")
    if level != "spec":
        return QUICK_REALISATIONS
    # the zero-failure count, rounded up to whole hundreds (2 996 -> 3 000 for p = 1e-3):
    # the round figure a specification quotes, a reserve of under 100 crossings
    return SPEC_ROUND * math.ceil(realisations_for(probability, VERIFY_CONFIDENCE) / SPEC_ROUND)


def _n(x: int) -> str:
    return f"{x:,}".replace(",", " ")


def verdict(k: int, n: int, probability: float, confidence: float = VERIFY_CONFIDENCE) -> dict:
    """What ``k`` failures in ``n`` crossings show about ``P <= probability``.

    Returns ``{"shown": bool, "upper": one-sided Clopper-Pearson bound, "text"}``;
    the text names the level shown, e.g. ``"P <= 0.001 shown (0 of 3 000)"`` or
    ``"P <= 0.015 shown (0 of 200); 0.001 not demonstrated - run --verify-level spec"``.
    """
    from hldesign.design.tail import realisations_for, upper_bound

    ub = upper_bound(k, n, confidence)
    lo, _ = clopper_pearson(k, n, 2 * confidence - 1)  # one-sided lower bound
    shown = ub <= probability
    if shown:
        text = f"P ≤ {probability:g} shown ({k} of {_n(n)})"
    elif lo > probability:
        text = (f"P ≤ {ub:.2g} shown ({k} of {_n(n)}); {probability:g} NOT met: P > "
                f"{lo:.2g} at {100 * confidence:g} % confidence")
    elif n < realisations_for(probability, confidence) and k == 0:
        text = (f"P ≤ {ub:.2g} shown ({k} of {_n(n)}); {probability:g} not demonstrated "
                "— run --verify-level spec")
    else:
        text = (f"P ≤ {ub:.2g} shown ({k} of {_n(n)}); {probability:g} not demonstrated "
                f"({k} failures: more crossings or a better design)")
    return {"shown": bool(shown), "upper": ub, "text": text, "confidence": confidence}


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided ``level`` interval of a binomial proportion."""
    from scipy.stats import beta

    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def _mc_task(task):
    """Worker: one unseen crossing -> its :func:`crossing_failure` and comfort."""
    return _mc_crossings((*task[:3], [task[3]], *task[4:]))[0]


def _mc_crossings(task):
    """Worker: unseen crossings (a list of seeds), batched
    (:func:`~hldesign.simulation.batch.simulate_batch`) -> one :func:`_mc_task` dict each."""
    from hldesign.execution import worker_cache
    from hldesign.simulation.batch import simulate_batch

    problem, variant, case, seeds, design, dt = task[:6]
    given = task[6] if len(task) > 6 else None
    if given is not None:
        model = given
    else:
        key = ("verify-models", repr(sorted(problem.to_dict().items())))
        model = worker_cache(key, lambda: build_models(problem))[variant]
    irrs = [realisation_irregularity(problem, case, int(seed),
                                     wavelength_min=case.wavelength_min, model=model)
            for seed in seeds]
    lim, com = default_channels(model, problem.question.limits, problem.question.comfort)
    kw = {} if problem.question.distance is None else {"distance": problem.question.distance}
    runs = simulate_batch(model, case.speed_kmh / 3.6, irrs, parameters=design, dt=dt,
                          fade_in=0.0, **kw)
    return [_mc_outcome(model, problem, r, lim, com, dt) for r in runs]


def _mc_outcome(model, problem, r, lim, com, dt):
    """:func:`crossing_failure`, comfort, designer ratios and transients of one crossing."""
    out = crossing_failure(r, lim)
    out["comfort"] = _comfort(r, com, dt, problem.question.lateral_factor)
    out["designer"] = _designer_ratios(model, r, problem)
    cap = {g: v for g, v in out["designer"].items()
           if g.startswith(("magnet force", "magnet capacity"))}
    if cap:  # the [design] magnet force limits count like a force-capacity channel
        out["capacity"].update(cap)
        out["worst_ratio"] = max([out["worst_ratio"]] + list(cap.values()))
        out["failed"] = bool(out["failed"] or max(cap.values()) >= 1.0)
    out.update(_transients(r, com, dt))
    return out


def _designer_ratios(model, r, problem) -> dict:
    """Peak / limit of the ``[design]`` groups (secondary strokes, magnet force)."""
    if not problem.question.design_limits:
        return {}
    from hldesign.design.sample import SampleFormulation

    out = {}
    speed = (getattr(r, "metadata", None) or {}).get("speed_m_s")  # SC-EDS capacity at it
    for group, chans in SampleFormulation()._designer_groups(model, problem.question.force_capacity,
                                                             speed):
        # a channel is (name, combination, limit) or, for a capacity band, (..., centre)
        out[group] = max(
            float(np.max(np.abs(sum(c * r[o] for o, c in ch[1].items())
                                - (ch[3] if len(ch) > 3 else 0.0)))) / ch[2]
            for ch in chans)
    return out


#: Low-pass corner [Hz] of the car-body acceleration before the jerk is taken: the
#: car-body rigid-mode band, as EN 12299's transient comfort (P_CT) filters at 2 Hz;
#: unfiltered, the jerk of a 0.1 ms record measures the 5-20 Hz primary and beam modes
#: (23-40 m/s^3 on German-low track at 20 Hz).
JERK_CUTOFF_HZ = 2.0


def _transients(r, com, dt) -> dict:
    """Peak car-body acceleration [m/s^2] and jerk [m/s^3] (2 Hz low-pass) of a run."""
    from scipy.signal import butter, sosfiltfilt

    acc = [n for n in com if n in r.channels]
    if not acc:
        return {"acc_peak": float("nan"), "jerk_peak": float("nan")}
    sos = butter(2, JERK_CUTOFF_HZ, fs=1.0 / dt, output="sos")
    a_pk, j_pk = 0.0, 0.0
    for n in acc:
        raw = np.asarray(r[n], dtype=float)
        a = sosfiltfilt(sos, raw)
        a_pk = max(a_pk, float(np.max(np.abs(raw))))
        j_pk = max(j_pk, float(np.max(np.abs(np.diff(a)))) / dt)
    return {"acc_peak": a_pk, "jerk_peak": j_pk}


def _comfort(r, com, dt, lateral_factor):
    """ISO 2631-1 comfort of a crossing as the tuning objective defines it [m/s^2]."""
    from hldesign.analysis import iso2631_weighted_rms

    if not com:
        return float("nan")
    n_pts = max(1, sum(1 for w in com.values() if w != "Wd"))
    c2 = sum((lateral_factor**2 if w == "Wd" else 1.0)
             * iso2631_weighted_rms(r[n], dt, w, method="bilinear") ** 2
             for n, w in com.items()) / n_pts
    return float(np.sqrt(c2))


def _speed_summary(case, seeds, results, lim, probability) -> dict:
    from hldesign.design.tail import tail_probability

    peaks = [r["peaks"] for r in results]
    comfort = np.array([r["comfort"] for r in results])
    ratios = np.array([[p[n] / lim[n] for n in lim] for p in peaks])
    worst = np.array([r.get("worst_ratio", float(np.max(q))) for r, q in zip(results, ratios)])
    failed = np.array([r.get("failed", w >= 1.0) for r, w in zip(results, worst)])
    k = int(np.sum(failed))
    n = len(peaks)
    lo, hi = clopper_pearson(k, n)
    j = int(np.argmax(worst))
    ver = verdict(k, n, probability)
    cap = sorted({c for r in results for c in r.get("capacity", {})})
    out = {"label": f"{case.speed_kmh:g} km/h", "case": case.label,
           "describe": case.describe(), "speed_kmh": case.speed_kmh, "crossings": n,
           "contacts": int(np.sum(ratios.max(axis=1) >= 1.0)), "failures": k,
           "force_capacity_exceedances": int(sum(
               any(v >= 1.0 for v in r.get("capacity", {}).values()) for r in results)),
           "flagged": int(sum(bool(r.get("flags")) for r in results)),
           "failure_channels": list(lim) + cap,
           "p_contact": k / n, "p_contact_ci95": [lo, hi],
           "probability": probability, "p_upper95": ver["upper"], "shown": ver["shown"],
           "verdict": ver["text"],
           "worst_ratio": worst.tolist(), "max_ratio": float(worst.max()),
           "max_ratio_channel": list(lim)[int(np.argmax(ratios[j]))],
           "max_ratio_seed": int(seeds[j]),
           "mean_ratio": {n_: float(np.mean(ratios[:, i])) for i, n_ in enumerate(lim)},
           "comfort_mean": float(np.mean(comfort)), "comfort_std": float(np.std(comfort)),
           "acc_peak_max": float(np.nanmax([r.get("acc_peak", np.nan) for r in results])),
           "jerk_peak_max": float(np.nanmax([r.get("jerk_peak", np.nan) for r in results])),
           "designer_max": {g: float(max(r["designer"][g] for r in results))
                            for g in results[0].get("designer", {})}}
    if n >= 40:
        out["tail"] = tail_probability(worst)
    return out


def _estimate(stat, models, design, dt, n, workers, say, model=None) -> dict:
    """Time one crossing per case here (after a warm-up) and extrapolate the work."""
    import time

    tasks = [(stat, c.variant, c, realisation_seeds(ci, 1, 0, stream=VERIFY_STREAM + 7)[0],
              dict(design), dt, model) for ci, c in enumerate(stat.cases())]
    _mc_task(tasks[0])  # build and compile once
    per = []
    for t in tasks:
        t0 = time.perf_counter()
        _mc_task(t)
        per.append(time.perf_counter() - t0)
    total = n * sum(per)
    est = {"seconds_per_crossing": per, "crossings": n * len(tasks), "workers": workers,
           "estimated_wall_s": total / max(1, workers)}
    say(f"verify: {len(tasks)} cases x {_n(n)} unseen realisations = "
        f"{_n(n * len(tasks))} crossings at dt {dt:g} s; one crossing takes "
        + ", ".join(f"{s:.2f}" for s in per) + f" s here -> ~{est['estimated_wall_s'] / 60:.1f}"
        f" min on {workers} worker(s)")
    return est


def monte_carlo(design: dict, problem, n: int | None = None, dt: float = 1e-4,
                root: int = 0, executor=None, progress=None, level: str = "spec",
                model=None) -> dict:
    """Failures of ``design`` on unseen realisations per statistical load case.

    Parameters
    ----------
    design : dict
        Parameter values ``{name: value}`` (e.g. ``TuningResult.optimum``).
    problem : TuningProblem
        Its statistical cases (speed, spectrum, band, variant) are verified; the full
        band ``wavelength_min .. wavelength_max`` is used, faded in at the start.
        ``problem.question.probability`` is the level to show.
    n : int, optional
        Realisations per case (verification seed stream, disjoint from tuning's);
        default from ``level``.
    dt : float
        RK4 step [s].
    level : {"spec", "quick"}
        ``"spec"``: :func:`~hldesign.design.tail.realisations_for` crossings per case
        (0 failures in them show ``P <= probability`` at 95 %); ``"quick"``: 200.
    executor : Executor, optional
        Parallel workers (default in this process).
    progress : callable, optional
        ``progress(line)``: the work estimate, then one line per finished case.
    model : Model, optional
        Use this model (the crossings then run in this process).

    Returns
    -------
    dict
        ``{"speeds": [{"label", "crossings", "failures", "contacts",
        "force_capacity_exceedances", "p_upper95" (one-sided Clopper-Pearson),
        "shown", "verdict", "tail" (peaks-over-threshold estimate), "worst_ratio" (per
        crossing), "max_ratio", "comfort_mean" (ISO 2631-1 as the objective, m/s^2),
        ...}], "level", "n", "probability", "verdict", "shown", "dt_s",
        "any_contact", "estimate", "wall_s"}``.
    """
    import time
    from dataclasses import replace

    from hldesign.execution import make_executor

    stat = replace(problem, constraint="sample") if not problem.statistical else problem
    n = verification_size(stat.question.probability, level, n)
    models = build_models(stat, model)
    say = progress or (lambda _line: None)
    ex = make_executor("serial" if model is not None else (executor or "serial"))
    p_fail = stat.question.probability
    out = {"dt_s": dt, "n": n, "level": level if n == verification_size(
        p_fail, level) else f"{n} realisations", "probability": p_fail,
        "confidence": VERIFY_CONFIDENCE, "speeds": [], "stream": VERIFY_STREAM, "root": root}
    t0 = time.perf_counter()
    try:
        out["estimate"] = _estimate(stat, models, design, dt, n,
                                    getattr(ex, "workers", 1) or 1, say, model)
        for ci, case in enumerate(stat.cases()):
            seeds = realisation_seeds(ci, n, root, stream=VERIFY_STREAM)
            from hldesign.design.progress import crossings_eta
            from hldesign.simulation.batch import LANES

            tasks = [(stat, case.variant, case, list(seeds[i:i + LANES]), dict(design), dt,
                      model) for i in range(0, len(seeds), LANES)]  # one batch per task
            eta = crossings_eta(progress, f"verify {case.label}")
            res = [r for rs in ex.map(_mc_crossings, tasks, progress=eta and (
                lambda k, _t, eta=eta: eta(min(n, k * LANES), n))) for r in rs]
            lim, _ = default_channels(models[case.variant], stat.question.limits,
                                      stat.question.comfort)
            sp = _speed_summary(case, seeds, res, lim, p_fail)
            out["speeds"].append(sp)
            lo, hi = sp["p_contact_ci95"]
            tail = sp.get("tail")
            say(f"verify {sp['label']}: {sp['failures']}/{_n(n)} crossings failed "
                f"({sp['contacts']} contact, {sp['force_capacity_exceedances']} force "
                f"capacity), worst peak/limit {sp['max_ratio']:.3f} "
                f"({sp['max_ratio_channel']}): {sp['verdict']}"
                + (f"; tail fit P ~ {tail['p']:.2g} (95 % CI [{tail['ci'][0]:.2g}, "
                   f"{tail['ci'][1]:.2g}])" if tail else ""))
    finally:
        if ex is not executor:
            ex.close()
    out["wall_s"] = time.perf_counter() - t0
    out["crossings_per_s"] = n * len(out["speeds"]) / out["wall_s"] if out["speeds"] else 0.0
    out["any_contact"] = any(s["failures"] for s in out["speeds"])
    out["shown"] = bool(out["speeds"]) and all(s["shown"] for s in out["speeds"])
    worst = max(out["speeds"], key=lambda s: s["p_upper95"]) if out["speeds"] else None
    if out["shown"]:
        out["verdict"] = (f"P(failure per crossing) ≤ {stat.question.probability:g} shown at "
                          f"{100 * VERIFY_CONFIDENCE:g} % confidence in every case ("
                          + ", ".join(f"{s['failures']} of {_n(s['crossings'])}"
                                      for s in out["speeds"]) + ")")
    elif worst is not None:
        out["verdict"] = f"{worst['label']}: {worst['verdict']}"
    else:
        out["verdict"] = "no case verified"
    return out


def _margins(problem, m, v, irr, design, label, seed, dt=None, kind="", say=None):
    from hldesign.analysis import check_clearance
    from hldesign.simulation import simulate

    lim, _ = default_channels(m, problem.question.limits, problem.question.comfort)
    kw = {} if problem.question.distance is None else {"distance": problem.question.distance}
    r = simulate(m, v / 3.6, irr, parameters=design, dt=dt, fade_in=0.0, **kw)
    eff = {n: (1 - problem.question.margin) * L for n, L in lim.items()}
    rep = check_clearance(r.t, {n: r[n] for n in lim}, eff)
    worst = min(((eff[n] - float(np.max(np.abs(r[n])))) / lim[n], n) for n in lim)
    if say:
        say(f"verify {kind} {label}: dt {1e3 * r.metadata['dt_s']:.3g} ms, worst margin "
            f"{100 * worst[0]:+.2f} % of the limit ({worst[1]})")
    return {"case": label, "speed_kmh": v, "seed": seed, "dt_s": r.metadata["dt_s"],
            "worst_channel": worst[1], "worst_margin_fraction": worst[0],
            "physical_margin_fraction": worst[0] + problem.question.margin,
            "peaks_mm": {n: 1e3 * float(np.max(np.abs(r[n]))) for n in lim},
            "contact": bool(rep.any_contact)}


def _cvodes(problem, models, design, distance, say):
    from hldesign.simulation import simulate

    case = problem.cases()[0]
    m = models[case.variant]
    if case.statistical:
        from dataclasses import replace

        case = replace(case, seed=realisation_seeds(0, 1, 0, stream=VERIFY_STREAM)[0],
                       statistical=False)
    irr = case_irregularity(problem, case, model=m)
    lim, _ = default_channels(m, problem.question.limits, problem.question.comfort)
    ra = simulate(m, case.speed_kmh / 3.6, irr, parameters=design, distance=distance,
                  fade_in=0.0)
    rc = simulate(m, case.speed_kmh / 3.6, irr, parameters=design, distance=distance,
                  fade_in=0.0, dt=ra.metadata["dt_s"], integrator="cvodes")
    diff = max(float(np.max(np.abs(ra[n] - rc[n]))) for n in lim)
    say(f"verify CVODES vs RK4 {case.label} ({distance:g} m): max gap difference "
        f"{1e3 * diff:.2e} mm")
    return {"case": case.label, "distance_m": distance, "max_gap_difference_m": diff,
            "max_gap_m": max(float(np.max(np.abs(rc[n]))) for n in lim)}


#: Ride thresholds the other-track checks report against (assumed design values):
#: ISO 2631-1 Annex C "not uncomfortable" below 0.315 m/s^2 r.m.s. (the objective's
#: measure); a transient peak car-body acceleration of 1.0 m/s^2 (0.1 g, unfiltered) and
#: a jerk of 2.0 m/s^3 (2 Hz low-pass), customary passenger limits for transients.
RIDE_LIMITS = {"comfort_rms": 0.315, "acc_peak": 1.0, "jerk_peak": 2.0}


def other_tracks(design, problem, tracks=("events", "long-wave"), n: int = 50, dt=1e-4,
                 executor=None, progress=None) -> dict:
    """The design on track types it was not tuned for: failures, strokes, ride, transients.

    ``n`` unseen realisations per speed of each type
    (:data:`~hldesign.design.problem.TRACK_CASES`); a check, not a proof (the verdict
    names the level ``n`` shows).
    """
    from dataclasses import replace

    say = progress or (lambda _line: None)
    kinds = [t for t in tracks if t not in problem.question.track_cases]
    if not kinds or n <= 0:
        return {}
    pr = replace(problem, track_cases=tuple(kinds))
    mc = monte_carlo(design, pr, n=n, dt=dt, executor=executor, root=1)
    for sp in mc["speeds"]:
        strokes = {g: v for g, v in sp["designer_max"].items() if "stroke" in g}
        sp["ride_within_limits"] = bool(
            sp["comfort_mean"] <= RIDE_LIMITS["comfort_rms"]
            and sp["acc_peak_max"] <= RIDE_LIMITS["acc_peak"]
            and sp["jerk_peak_max"] <= RIDE_LIMITS["jerk_peak"])
        sp["strokes_within_limits"] = all(v < 1.0 for v in strokes.values())
        say(f"other track {sp['case']}: {sp['failures']}/{n} failed, worst peak/limit "
            f"{sp['max_ratio']:.3f}; strokes " + ", ".join(f"{g} {v:.2f}" for g, v in
                                                         strokes.items())
            + f" of the limit; ride {sp['comfort_mean']:.3f} m/s^2 r.m.s., peak |a| "
            f"{sp['acc_peak_max']:.2f} m/s^2, jerk {sp['jerk_peak_max']:.2f} m/s^3")
    mc["ride_limits"] = RIDE_LIMITS
    return mc


def verify(result, problem=None, model=None, seeds=(100, 101), cvodes_distance: float = 60.0,
           fine_dt=None, progress=None, monte_carlo_n: int | None = 0, executor=None,
           level: str | None = None, other_n: int = 0) -> dict:
    """Re-simulate the optimum independently and report the margins.

    Nominal problems (``"path"`` / ``"ks"``): every tuning case with RK4 at ``fine_dt``
    (default ``dt / 4``) on the same band-limited track, and unseen ``seeds`` with the
    tuning band and with the full band.  Every problem: CVODES against RK4 on a short
    run (``cvodes_distance`` [m]), and with ``monte_carlo_n > 0`` or a ``level``
    (``"spec"`` / ``"quick"``) :func:`monte_carlo` (stored under ``"monte_carlo"``;
    ``monte_carlo_n`` overrides the level's size); with ``other_n > 0``
    :func:`other_tracks` (``"other_tracks"``).  The dict is also stored in
    ``result.verification``.
    """
    from dataclasses import replace

    from hldesign.design.problem import TuningProblem
    from hldesign.irregularity import TrackIrregularity

    problem = problem or TuningProblem()
    say = progress or (lambda _line: None)
    models = build_models(problem, model)
    design = result.optimum
    fine = fine_dt if fine_dt is not None else problem.question.dt / 4
    out = {"in_sample": [], "out_of_sample_band": [], "out_of_sample": [], "cvodes": {}}
    if not problem.statistical:
        first_seed = problem.cases()[0].seed
        for case in problem.cases():
            m = models[case.variant]
            out["in_sample"].append(_margins(
                problem, m, case.speed_kmh, case_irregularity(problem, case, model=m), design,
                case.label, case.seed, dt=fine, kind="fine RK4", say=say))
            if case.seed != first_seed:
                continue
            for s in seeds:
                label = f"v{case.speed_kmh:g}_s{s}_g{case.variant}"
                unseen = replace(case, seed=int(s))
                out["out_of_sample_band"].append(_margins(
                    problem, m, case.speed_kmh, case_irregularity(problem, unseen, model=m),
                    design, label, s, dt=problem.question.dt, kind="unseen seed, tuning band",
                    say=say))
                irr = fade_in(TrackIrregularity.from_psd(
                    level=case.level, seed=int(s), wavelength_min=problem.question.wavelength_min,
                    wavelength_max=problem.question.wavelength_max, gain=case.track_gain), m,
                    problem.question.fade_length)
                out["out_of_sample"].append(_margins(problem, m, case.speed_kmh, irr, design,
                                                     label, s, kind="unseen seed, full band",
                                                     say=say))
    out["cvodes"] = _cvodes(problem, models, design, cvodes_distance, say)
    if monte_carlo_n or level:
        out["monte_carlo"] = monte_carlo(design, problem, n=monte_carlo_n or None,
                                         executor=executor, progress=say,
                                         level=level or "spec")
    if other_n and problem.statistical and model is None:
        out["other_tracks"] = other_tracks(design, problem, n=other_n, executor=executor,
                                           progress=say)
    oos = [c["worst_margin_fraction"] for c in out["out_of_sample"] + out["out_of_sample_band"]]
    allm = [c["worst_margin_fraction"] for c in out["in_sample"]] + oos
    out["worst_margin_fraction"] = min(allm) if allm else float("nan")
    out["worst_out_of_sample_fraction"] = min(oos) if oos else float("nan")
    phys = [c["physical_margin_fraction"] for c in out["out_of_sample"]
            + out["out_of_sample_band"]]
    out["worst_out_of_sample_physical_fraction"] = min(phys) if phys else float("nan")
    excess = max(0.0, -min(phys)) if phys else 0.0
    out["margin_hint"] = float(problem.question.margin if excess == 0.0 else min(
        0.9, math.ceil(100 * (problem.question.margin + excess)) / 100 + 0.02))
    result.verification = out
    return out


def spectral_overlay(design: dict, problem, ratios=None) -> dict | None:
    """Predicted ``P(worst peak / clearance >= x)`` per speed from the spectral method.

    The union bound over the gap channels, ``min(1, sum_ch P(peak_ch >= x L_ch))``, from
    :func:`hldesign.design.spectral.predicted_exceedance`; ``None`` when that module is
    not available.  Keys are the labels of :func:`monte_carlo` (``"1000 km/h"``).
    """
    try:
        from hldesign.design.spectral import predicted_exceedance
    except ImportError:
        return None
    from dataclasses import replace

    stat = replace(problem, constraint="sample") if not problem.statistical else problem
    models = build_models(stat)
    x = np.linspace(0.2, 1.2, 101) if ratios is None else np.asarray(ratios, dtype=float)
    out = {}
    for case in stat.cases():
        m = models[case.variant]
        lim, _ = default_channels(m, stat.question.limits, stat.question.comfort)
        p = np.zeros_like(x)
        for ch, L in lim.items():
            p = p + np.asarray(predicted_exceedance(m, case, dict(design), ch, x * L))
        out[f"{case.speed_kmh:g} km/h"] = (x, np.minimum(p, 1.0))
    return out
