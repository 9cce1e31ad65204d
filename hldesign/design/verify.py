"""Verification of a tuned design by independent re-simulation (simulate).

* :func:`monte_carlo` - ``M`` unseen realisations per speed (seeds from the
  verification stream, full band, fine step, faded start) in parallel workers: contact
  count, P(contact) with a 95 % Clopper-Pearson interval, peak/limit per crossing;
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
    realisation_seeds,
)
from hldesign.design.channels import default_channels

__all__ = ["monte_carlo", "clopper_pearson", "verify"]


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided ``level`` interval of a binomial proportion."""
    from scipy.stats import beta

    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def _mc_task(task):
    """Worker: one unseen crossing -> ``{channel: peak [m]}``."""
    from hldesign.execution import worker_cache
    from hldesign.irregularity import TrackIrregularity
    from hldesign.simulation import simulate

    problem, variant, case, seed, design, dt = task
    key = ("verify-models", repr(sorted(problem.to_dict().items())))
    model = worker_cache(key, lambda: build_models(problem))[variant]
    irr = TrackIrregularity.from_psd(level=case.level, seed=int(seed),
                                     wavelength_min=case.wavelength_min,
                                     wavelength_max=case.wavelength_max)
    irr = fade_in(irr, model, problem.fade_length)
    lim, com = default_channels(model, problem.limits, problem.comfort)
    kw = {} if problem.distance is None else {"distance": problem.distance}
    r = simulate(model, case.speed_kmh / 3.6, irr, parameters=design, dt=dt, fade_in=0.0,
                 **kw)
    return {"peaks": {n: float(np.max(np.abs(r[n]))) for n in lim},
            "comfort": _comfort(r, com, dt, problem.lateral_factor)}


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


def _speed_summary(case, seeds, results, lim) -> dict:
    peaks = [r["peaks"] for r in results]
    comfort = np.array([r["comfort"] for r in results])
    ratios = np.array([[p[n] / lim[n] for n in lim] for p in peaks])
    worst = ratios.max(axis=1)
    k = int(np.sum(worst >= 1.0))
    lo, hi = clopper_pearson(k, len(peaks))
    j = int(np.argmax(worst))
    return {"label": f"{case.speed_kmh:g} km/h", "case": case.label,
            "speed_kmh": case.speed_kmh, "crossings": len(peaks), "contacts": k,
            "p_contact": k / len(peaks), "p_contact_ci95": [lo, hi],
            "worst_ratio": worst.tolist(), "max_ratio": float(worst.max()),
            "max_ratio_channel": list(lim)[int(np.argmax(ratios[j]))],
            "max_ratio_seed": int(seeds[j]),
            "mean_ratio": {n: float(np.mean(ratios[:, i])) for i, n in enumerate(lim)},
            "comfort_mean": float(np.mean(comfort)), "comfort_std": float(np.std(comfort))}


def monte_carlo(design: dict, problem, n: int = 200, dt: float = 1e-4, root: int = 0,
                executor=None, progress=None) -> dict:
    """Contacts of ``design`` on ``n`` unseen realisations per statistical load case.

    Parameters
    ----------
    design : dict
        Parameter values ``{name: value}`` (e.g. ``TuningResult.optimum``).
    problem : TuningProblem
        Its statistical cases (speed, spectrum, band, variant) are verified; the full
        band ``wavelength_min .. wavelength_max`` is used, faded in at the start.
    n : int
        Realisations per case (verification seed stream, disjoint from tuning's).
    dt : float
        RK4 step [s].
    executor : Executor, optional
        Parallel workers (default in this process).
    progress : callable, optional
        ``progress(line)`` once per finished case.

    Returns
    -------
    dict
        ``{"speeds": [{"label", "crossings", "contacts", "p_contact",
        "p_contact_ci95", "worst_ratio" (per crossing), "max_ratio", "comfort_mean"
        (ISO 2631-1 as the objective, m/s^2), ...}],
        "dt_s", "n", "any_contact"}``.
    """
    from dataclasses import replace

    from hldesign.execution import make_executor

    stat = replace(problem, constraint="sample") if not problem.statistical else problem
    models = build_models(stat)
    ex = make_executor(executor or "serial")
    out = {"dt_s": dt, "n": n, "speeds": [], "stream": VERIFY_STREAM, "root": root}
    try:
        for ci, case in enumerate(stat.cases()):
            seeds = realisation_seeds(ci, n, root, stream=VERIFY_STREAM)
            tasks = [(stat, case.variant, case, s, dict(design), dt) for s in seeds]
            from hldesign.design.progress import crossings_eta

            peaks = ex.map(_mc_task, tasks, progress=crossings_eta(progress,
                                                                   f"verify {case.label}"))
            lim, _ = default_channels(models[case.variant], stat.limits, stat.comfort)
            sp = _speed_summary(case, seeds, peaks, lim)
            out["speeds"].append(sp)
            if progress:
                lo, hi = sp["p_contact_ci95"]
                progress(f"verify {sp['label']}: {sp['contacts']}/{n} crossings in contact, "
                         f"P(contact) 95 % CI [{lo:.2g}, {hi:.2g}], worst peak/limit "
                         f"{sp['max_ratio']:.3f} ({sp['max_ratio_channel']})")
    finally:
        if ex is not executor:
            ex.close()
    out["any_contact"] = any(s["contacts"] for s in out["speeds"])
    return out


def _margins(problem, m, v, irr, design, label, seed, dt=None, kind="", say=None):
    from hldesign.analysis import check_clearance
    from hldesign.simulation import simulate

    lim, _ = default_channels(m, problem.limits, problem.comfort)
    kw = {} if problem.distance is None else {"distance": problem.distance}
    r = simulate(m, v / 3.6, irr, parameters=design, dt=dt, fade_in=0.0, **kw)
    eff = {n: (1 - problem.margin) * L for n, L in lim.items()}
    rep = check_clearance(r.t, {n: r[n] for n in lim}, eff)
    worst = min(((eff[n] - float(np.max(np.abs(r[n])))) / lim[n], n) for n in lim)
    if say:
        say(f"verify {kind} {label}: dt {1e3 * r.metadata['dt_s']:.3g} ms, worst margin "
            f"{100 * worst[0]:+.2f} % of the limit ({worst[1]})")
    return {"case": label, "speed_kmh": v, "seed": seed, "dt_s": r.metadata["dt_s"],
            "worst_channel": worst[1], "worst_margin_fraction": worst[0],
            "physical_margin_fraction": worst[0] + problem.margin,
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
    lim, _ = default_channels(m, problem.limits, problem.comfort)
    ra = simulate(m, case.speed_kmh / 3.6, irr, parameters=design, distance=distance,
                  fade_in=0.0)
    rc = simulate(m, case.speed_kmh / 3.6, irr, parameters=design, distance=distance,
                  fade_in=0.0, dt=ra.metadata["dt_s"], integrator="cvodes")
    diff = max(float(np.max(np.abs(ra[n] - rc[n]))) for n in lim)
    say(f"verify CVODES vs RK4 {case.label} ({distance:g} m): max gap difference "
        f"{1e3 * diff:.2e} mm")
    return {"case": case.label, "distance_m": distance, "max_gap_difference_m": diff,
            "max_gap_m": max(float(np.max(np.abs(rc[n]))) for n in lim)}


def verify(result, problem=None, model=None, seeds=(100, 101), cvodes_distance: float = 60.0,
           fine_dt=None, progress=None, monte_carlo_n: int = 0, executor=None) -> dict:
    """Re-simulate the optimum independently and report the margins.

    Nominal problems (``"path"`` / ``"ks"``): every tuning case with RK4 at ``fine_dt``
    (default ``dt / 4``) on the same band-limited track, and unseen ``seeds`` with the
    tuning band and with the full band.  Every problem: CVODES against RK4 on a short
    run (``cvodes_distance`` [m]), and with ``monte_carlo_n > 0`` :func:`monte_carlo`
    (stored under ``"monte_carlo"``).  The dict is also stored in ``result.verification``.
    """
    from dataclasses import replace

    from hldesign.design.problem import TuningProblem
    from hldesign.irregularity import TrackIrregularity

    problem = problem or TuningProblem()
    say = progress or (lambda _line: None)
    models = build_models(problem, model)
    design = result.optimum
    fine = fine_dt if fine_dt is not None else problem.dt / 4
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
                    design, label, s, dt=problem.dt, kind="unseen seed, tuning band", say=say))
                irr = fade_in(TrackIrregularity.from_psd(
                    level=case.level, seed=int(s), wavelength_min=problem.wavelength_min,
                    wavelength_max=problem.wavelength_max), m, problem.fade_length)
                out["out_of_sample"].append(_margins(problem, m, case.speed_kmh, irr, design,
                                                     label, s, kind="unseen seed, full band",
                                                     say=say))
    out["cvodes"] = _cvodes(problem, models, design, cvodes_distance, say)
    if monte_carlo_n:
        out["monte_carlo"] = monte_carlo(design, problem, n=monte_carlo_n, executor=executor,
                                         progress=say)
    oos = [c["worst_margin_fraction"] for c in out["out_of_sample"] + out["out_of_sample_band"]]
    allm = [c["worst_margin_fraction"] for c in out["in_sample"]] + oos
    out["worst_margin_fraction"] = min(allm) if allm else float("nan")
    out["worst_out_of_sample_fraction"] = min(oos) if oos else float("nan")
    phys = [c["physical_margin_fraction"] for c in out["out_of_sample"]
            + out["out_of_sample_band"]]
    out["worst_out_of_sample_physical_fraction"] = min(phys) if phys else float("nan")
    excess = max(0.0, -min(phys)) if phys else 0.0
    out["margin_hint"] = float(problem.margin if excess == 0.0 else min(
        0.9, math.ceil(100 * (problem.margin + excess)) / 100 + 0.02))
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
        lim, _ = default_channels(m, stat.limits, stat.comfort)
        p = np.zeros_like(x)
        for ch, L in lim.items():
            p = p + np.asarray(predicted_exceedance(m, case, dict(design), ch, x * L))
        out[f"{case.speed_kmh:g} km/h"] = (x, np.minimum(p, 1.0))
    return out
