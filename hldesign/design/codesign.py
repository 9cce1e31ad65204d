"""Co-design of the passive suspension and the active secondary's controller.

:func:`codesign` answers "how much does the active secondary buy over the best
passive design, under the same constraints?":

1. the best passive design: :func:`hldesign.design.tune` of the problem without
   actuators;
2. the active candidates, each tuned from the passive optimum under the same
   statistical clearance, force-capacity and design limits plus the actuators'
   force limit (``actuator.force_limit`` [N] per actuator, the sample
   formulation's ``actuator force`` groups):

   * ``"skyhook"``: one tune with the skyhook gains (``actuator.skyhook_<dir>``
     [N s/m]) as design variables beside the passive k / c (IPOPT sees their
     exact sensitivities);
   * ``"lqg"``: per weight set (default: force weights 0.2, 0.5, 2), the LQG
     controller (:func:`hldesign.linear.lqg.design_lqg`) is designed on the
     passive optimum, then the passive k / c are tuned with that controller's
     numbers fixed.  The Riccati solution has no symbolic derivative here, so the
     weights are chosen by this outer search (the design is a function of them),
     not by IPOPT;

3. the comparison on the same cases (:func:`comparison`): ride objective,
   gap and stroke margins, actuator peak force, actuator power (one simulated
   crossing per speed), closed-loop poles and, for LQG, the loop margins at the
   tuned plant (:func:`hldesign.linear.lqg.loop_margins`).

:func:`bandwidth_study` states how the ride of an LQG design degrades with the
actuator bandwidth and a one-tick delay (linear stochastic response).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from hldesign.errors import ParameterError

__all__ = ["CodesignResult", "codesign", "comparison", "bandwidth_study",
           "DEFAULT_FORCE_WEIGHTS"]

#: Force weights of the default LQG candidates (comfort 1, stroke and gap 0.1).
DEFAULT_FORCE_WEIGHTS = (0.2, 0.5, 2.0)


@dataclass
class CodesignResult:
    """Outcome of :func:`codesign`.

    Attributes
    ----------
    controller : str
        ``"skyhook"`` or ``"lqg"``.
    passive : TuningResult
        The best passive design.
    candidates : list[dict]
        ``{"label", "problem", "result", "design"}`` per active candidate.
    best : int or None
        Index of the feasible candidate of lowest objective (None: none feasible).
    timing : dict
        Wall times [s].
    """

    controller: str
    passive: object
    passive_problem: object
    candidates: list
    best: int | None
    timing: dict = field(default_factory=dict)

    @property
    def best_candidate(self):
        """The best active candidate's dict, or None."""
        return None if self.best is None else self.candidates[self.best]

    @property
    def improvement(self) -> float:
        """Relative ride improvement of the best active design over the passive [-]."""
        b = self.best_candidate
        if b is None:
            return math.nan
        return 1.0 - b["result"].objective_optimum / self.passive.objective_optimum


def _gain_variables(model):
    from hldesign.design.problem import DesignVariable

    out = []
    for n in ("actuator.skyhook_vertical", "actuator.skyhook_lateral"):
        if n in model.parameter_names:
            v = float(model.parameter_values[model.parameter_names.index(n)])
            if v > 0:
                out.append(DesignVariable(n, 0.05 * v, 5.0 * v, v))
    return out


def codesign(problem, controller: str = "lqg", weights=None, progress=None, executor=None,
             passive=None) -> CodesignResult:
    """Tune the best passive design and the active candidates (see the module notes).

    Parameters
    ----------
    problem : TuningProblem
        The cases and limits (its ``active`` / ``controller`` are replaced).
    controller : {"skyhook", "lqg"}
        The active law.
    weights : sequence of LQGWeights, optional
        LQG candidates (default: force weights :data:`DEFAULT_FORCE_WEIGHTS`).
    progress : callable, optional
        ``progress(line)``.
    executor : Executor, optional
        Passed to :func:`hldesign.design.tune`.
    passive : TuningResult, optional
        A best passive design already tuned on the same problem.

    Returns
    -------
    CodesignResult
    """
    from hldesign.design.cases import build_models
    from hldesign.design.problem import default_variables
    from hldesign.design.tune import tune
    from hldesign.linear.lqg import LQGWeights, design_lqg
    from hldesign.parameters import load_parameter_set

    if controller not in ("skyhook", "lqg"):
        raise ParameterError(f"--active {controller!r}: use skyhook or lqg")
    say = progress or (lambda line: None)
    t0 = time.perf_counter()
    base = replace(problem, active=None, controller=None)
    if passive is None:
        say("co-design: the best passive design")
        passive = tune(base, progress=say, executor=executor)
    t_passive = time.perf_counter() - t0
    ps = load_parameter_set(problem.parameters).updated(dict(passive.optimum))
    start = dict(passive.optimum)
    candidates = []
    if controller == "skyhook":
        pr = replace(problem, active="skyhook", controller=None, variables=None)
        model = build_models(pr)[0]
        pr.variables = (list(problem.variables) if problem.variables
                        else default_variables(model)) + _gain_variables(model)
        say("co-design: skyhook gains with the passive k / c")
        candidates.append({"label": "skyhook", "problem": pr, "design": None,
                           "result": tune(pr, start=start, progress=say, executor=executor)})
    else:
        weights = list(weights) if weights else [LQGWeights(force=f)
                                                 for f in DEFAULT_FORCE_WEIGHTS]
        speed = max(problem.speeds_kmh) / 3.6
        for w in weights:
            d = design_lqg(ps, layout=problem.layout, weights=w, magnets=problem.magnets,
                           speed=speed, level=problem.level)
            pr = replace(problem, active="lqg", controller=d)
            label = (f"lqg comfort {w.comfort:g} stroke {w.stroke:g} gap {w.gap:g} "
                     f"force {w.force:g}")
            say(f"co-design: {label}")
            candidates.append({"label": label, "problem": pr, "design": d,
                               "result": tune(pr, start=start, progress=say,
                                              executor=executor)})
    feas = [i for i, c in enumerate(candidates) if c["result"].feasible]
    best = min(feas, key=lambda i: candidates[i]["result"].objective_optimum) if feas else None
    return CodesignResult(controller, passive, base, candidates, best,
                          {"passive_s": t_passive, "total_s": time.perf_counter() - t0})


def _constraint_summary(res) -> dict:
    out = {}
    for c in res.constraints:
        ch = c["channel"]
        for key in ("gap vertical", "gap lateral", "secondary stroke vertical",
                    "secondary stroke lateral", "actuator force vertical",
                    "actuator force lateral", "magnet capacity vertical"):
            if ch.startswith(key):
                prev = out.get(key)
                if prev is None or c["peak"] / c["limit"] > prev["peak"] / prev["limit"]:
                    out[key] = {"peak": c["peak"], "limit": c["limit"],
                                "margin_fraction": c["margin_fraction"], "case": c["case"]}
    return out


def _crossing_power(problem, design, seed: int = 12345) -> dict:
    """Peak |force| [N], peak and mean actuator power [W] of one crossing per speed."""
    from hldesign.design.cases import build_models, realisation_irregularity
    from hldesign.simulation import simulate

    model = build_models(problem)[0]
    names = [n for n in model.output_names if n.startswith("power_actuator_")]
    if not names:
        return {}
    out = {}
    for case in problem.cases():
        if case.variant != 0:
            continue
        irr = realisation_irregularity(problem, case, seed, model=model)
        kw = {} if problem.distance is None else {"distance": problem.distance}
        r = simulate(model, case.speed_kmh / 3.6, irr, parameters=design, dt=problem.dt,
                     **kw)
        p = np.array([r[n] for n in names])
        f = np.array([r[n.replace("power_", "force_")] for n in names])
        out[case.label] = {"force_peak_N": float(np.max(np.abs(f))),
                           "power_peak_W": float(np.max(np.abs(p))),
                           "power_mean_W": float(np.mean(np.sum(p, axis=0)))}
    return out


def _closed_loop(problem, design, lqg) -> dict:
    """Slowest closed-loop pole [1/s] and, for LQG, the loop margins at the tuned plant."""
    from hldesign.linear import linearize
    from hldesign.linear.lqg import loop_margins
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set

    ps = load_parameter_set(problem.parameters).updated(dict(design))
    m = build_capsule_model(ps, layout=problem.layout, guideway="rigid",
                            magnets=problem.magnets, active=problem.active, controller=lqg)
    ev = np.linalg.eigvals(np.asarray(linearize(m).A))
    out = {"max_real_pole": float(np.max(ev.real)), "stable": bool(np.all(ev.real < 0))}
    if lqg is not None:
        plant_model = build_capsule_model(ps, layout=problem.layout, guideway="rigid",
                                          magnets=problem.magnets, active="open-loop")
        plant = linearize(plant_model, inputs=list(lqg.commands), outputs=list(lqg.measured))
        lm = loop_margins(lqg, plant=plant)
        out.update({k: lm[k] for k in ("disk", "gain_margin", "phase_margin_deg",
                                       "gain_range")})
    return out


def comparison(result: CodesignResult, power: bool = True) -> dict:
    """Best passive against best active on the same cases (JSON data).

    Returns
    -------
    dict
        ``{"passive": {...}, "active": {...}, "improvement": float, "candidates": [...]}``
        with per design: ``objective`` (ride, the tuning's objective), ``feasible``,
        ``constraints`` (worst peak / limit / margin per group), ``actuator`` (one
        crossing per speed: peak force [N], peak and mean power [W]) and
        ``closed_loop`` (slowest pole [1/s], LQG loop margins).
    """
    def one(pr, res, lqg):
        d = {"objective": res.objective_optimum, "feasible": res.feasible,
             "design": dict(res.optimum), "constraints": _constraint_summary(res),
             "closed_loop": _closed_loop(pr, res.optimum, lqg),
             "tune_s": res.timing.get("total")}
        if power and pr.active:
            d["actuator"] = _crossing_power(pr, res.optimum)
        if lqg is not None:
            d["controller"] = lqg.summary()
        return d

    out = {"controller": result.controller,
           "passive": one(result.passive_problem, result.passive, None),
           "candidates": [{"label": c["label"], "objective": c["result"].objective_optimum,
                           "feasible": c["result"].feasible} for c in result.candidates],
           "improvement": result.improvement, "timing": dict(result.timing)}
    b = result.best_candidate
    if b is not None:
        out["active"] = one(b["problem"], b["result"], b["design"])
        out["active"]["label"] = b["label"]
    return out


def bandwidth_study(problem, design: dict, lqg, bandwidths=(10.0, 20.0, 25.0, 50.0),
                    speed: float | None = None) -> list:
    """Ride of an LQG design against the actuator bandwidth and a one-tick delay.

    Linear stochastic response (German spectrum of ``problem.level``, rigid
    guideway, ``problem.layout``) of the car-body accelerations above the frames
    at ``speed`` [m/s] (default the problem's highest): the passive design, the
    controller ``lqg`` as designed (mismatched when the actuator differs) and the
    controller redesigned for that actuator, each with and without a delay of one
    controller period (``actuator.delay`` = 1 / rate, Padé).

    Returns
    -------
    list of dict
        ``{"bandwidth_hz", "delay_s", "fixed", "redesigned", "passive", "stable_fixed"}``
        with the r.m.s. [m/s^2] (worst frame and direction).
    """
    from hldesign.linear import linearize, stochastic_response
    from hldesign.linear.lqg import design_lqg
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set

    speed = max(problem.speeds_kmh) / 3.6 if speed is None else float(speed)
    ps0 = load_parameter_set(problem.parameters).updated(dict(design))

    def rms(m):
        worst = 0.0
        for d in ("vertical", "lateral"):
            outs = [n for n in m.output_names if n.startswith(f"acc_carbody_{d}_")]
            if outs:
                r = stochastic_response(m, speed, outputs=outs, direction=d, n_points=1500)
                worst = max(worst, max(r.rms.values()))
        return worst

    kw = {"layout": problem.layout, "guideway": "rigid", "magnets": problem.magnets}
    rows = []
    for bw in bandwidths:
        for delay in (0.0, 1.0 / lqg.rate):
            ch = {"actuator.bandwidth": bw}
            if delay > 0:
                ch["actuator.delay"] = delay
            ps = ps0.updated(ch)
            fixed = build_capsule_model(ps, active="lqg", controller=lqg, **kw)
            stable = bool(np.max(np.linalg.eigvals(np.asarray(linearize(fixed).A)).real) < 0)
            red = design_lqg(ps, layout=problem.layout, weights=lqg.weights,
                             magnets=problem.magnets, speed=lqg.speed, level=problem.level,
                             controller_rate=lqg.rate)
            rows.append({"bandwidth_hz": bw, "delay_s": delay,
                         "fixed": rms(fixed) if stable else math.inf, "stable_fixed": stable,
                         "redesigned": rms(build_capsule_model(ps, active="lqg",
                                                               controller=red, **kw)),
                         "passive": rms(build_capsule_model(ps0, **kw))})
    return rows
