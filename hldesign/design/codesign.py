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
   * ``"lqg"``: per weight set (:data:`DEFAULT_LQG_CANDIDATES`) the LQG
     controller (:func:`hldesign.linear.lqg.design_lqg`) is designed on the
     passive optimum and judged with the passive k / c on unseen realisations
     (``screen_n``); then the passive k / c are re-tuned with the best one's
     numbers fixed and the result judged on the same realisations.  The Riccati
     solution has no symbolic derivative here, so the weights are chosen by
     this outer search (the design is a function of them), not by IPOPT;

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
           "DEFAULT_LQG_CANDIDATES"]

#: ``(gap, force)`` weights of the default LQG candidates (comfort 1, stroke 0.1).  The
#: passive optimum sits on its gap limit, so the candidates weight the gap 100-1000 x
#: the controller's default (measured at the vertical passive optimum, linear,
#: 1000 km/h: gap r.m.s. -1 %, car-body acceleration -52 % with (10, 1)).
DEFAULT_LQG_CANDIDATES = ((10.0, 0.5), (10.0, 1.0), (30.0, 0.5), (30.0, 1.0), (100.0, 0.5))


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
    screen : dict
        LQG: the passive optimum on the candidates' unseen realisations.
    """

    controller: str
    passive: object
    passive_problem: object
    candidates: list
    best: int | None
    timing: dict = field(default_factory=dict)
    screen: dict = field(default_factory=dict)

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
        if self.screen:       # LQG: both on the same unseen realisations
            ref = float(np.mean([sp["comfort_mean"] for sp in self.screen["speeds"]]))
            return 1.0 - b["objective"] / ref
        return 1.0 - b["objective"] / self.passive.objective_optimum


def _gain_variables(model):
    from hldesign.design.problem import DesignVariable

    out = []
    for n in ("actuator.skyhook_vertical", "actuator.skyhook_lateral"):
        if n in model.parameter_names:
            v = float(model.parameter_values[model.parameter_names.index(n)])
            if v > 0:
                out.append(DesignVariable(n, 0.05 * v, 5.0 * v, v))
    return out


def _mc_summary(mc) -> dict:
    """What the co-design keeps of a :func:`~hldesign.design.verify.monte_carlo` run."""
    return {"n": mc["n"], "wall_s": mc.get("wall_s"), "speeds": [
        {k: sp.get(k) for k in ("label", "crossings", "failures", "contacts", "max_ratio",
                                "max_ratio_channel", "comfort_mean", "designer_max")}
        for sp in mc["speeds"]]}


def _screened(label, problem, design, parameters, mc) -> dict:
    """A candidate judged on unseen realisations: feasible when no crossing fails and no
    actuator force reaches its limit; objective the mean ride over the cases."""
    summ = _mc_summary(mc)
    act = max((v for sp in summ["speeds"] for g, v in (sp["designer_max"] or {}).items()
               if g.startswith("actuator force")), default=0.0)
    ok = all(sp["failures"] == 0 for sp in summ["speeds"]) and act < 1.0
    return {"label": label, "problem": problem, "design": design, "result": None,
            "parameters": dict(parameters), "screen": summ, "actuator_ratio": act,
            "feasible": bool(ok),
            "objective": float(np.mean([sp["comfort_mean"] for sp in summ["speeds"]]))}


def codesign(problem, controller: str = "lqg", weights=None, progress=None, executor=None,
             passive=None, screen_n: int = 20, retune: bool = True) -> CodesignResult:
    """Tune the best passive design and the active candidates (see the module notes).

    Parameters
    ----------
    problem : TuningProblem
        The cases and limits (its ``active`` / ``controller`` are replaced).
    controller : {"skyhook", "lqg"}
        The active law.
    weights : sequence of LQGWeights, optional
        LQG candidates (default: :data:`DEFAULT_LQG_CANDIDATES`).
    progress : callable, optional
        ``progress(line)``.
    executor : Executor, optional
        Passed to :func:`hldesign.design.tune`.
    passive : TuningResult, optional
        A best passive design already tuned on the same problem.
    screen_n : int
        LQG: unseen realisations per case (verification stream, at the tuning's dt)
        on which the passive optimum and each candidate are judged: a candidate is
        feasible with no failed crossing and every actuator force below its limit;
        the ride is the mean ISO 2631-1 objective over them (the same seeds for all).
    retune : bool
        LQG: re-tune the passive k / c with the best candidate's controller fixed
        (IPOPT; the best feasible candidate, else the best one whose actuators stay
        within their limit); kept as a further candidate, judged on the same screen.

    Returns
    -------
    CodesignResult
    """
    from hldesign.design.tune import tune

    if controller not in ("skyhook", "lqg"):
        raise ParameterError(f"--active {controller!r}: use skyhook or lqg")
    say = progress or (lambda line: None)
    t0 = time.perf_counter()
    base = replace(problem, active=None, controller=None)
    if passive is None:
        say("co-design: the best passive design")
        passive = tune(base, progress=say, executor=executor)
    t_passive = time.perf_counter() - t0
    if controller == "lqg":
        candidates, best, passive_mc = _lqg_candidates(problem, base, passive, weights, say,
                                                       executor, screen_n, retune)
        return CodesignResult(controller, passive, base, candidates, best,
                              {"passive_s": t_passive, "total_s": time.perf_counter() - t0},
                              screen=_mc_summary(passive_mc))
    candidates = [_skyhook_candidate(problem, passive, say, executor)]
    for c in candidates:
        c.update(objective=c["result"].objective_optimum, feasible=c["result"].feasible,
                 parameters=dict(c["result"].optimum))
    feas = [i for i, c in enumerate(candidates) if c["feasible"]]
    best = min(feas, key=lambda i: candidates[i]["objective"]) if feas else None
    return CodesignResult(controller, passive, base, candidates, best,
                          {"passive_s": t_passive, "total_s": time.perf_counter() - t0})


def _skyhook_candidate(problem, passive, say, executor) -> dict:
    """The skyhook candidate: its gains tuned together with the passive k / c."""
    from hldesign.design.cases import build_models
    from hldesign.design.problem import default_variables
    from hldesign.design.tune import tune

    pr = replace(problem, active="skyhook", controller=None, variables=None)
    model = build_models(pr)[0]
    pr = replace(pr, variables=(list(problem.question.variables)
                                if problem.question.variables
                                else default_variables(model)) + _gain_variables(model))
    # the gains start on their lower bound: next to the (feasible) passive optimum
    # (from the set's gains on top of it IPOPT restored feasibility at a worse
    # point, measured: 0.2339 against the passive 0.2184 m/s^2)
    start_sky = dict(passive.optimum, **{v.name: v.lower for v in pr.question.variables
                                         if v.name.startswith("actuator.skyhook_")})
    say("co-design: skyhook gains with the passive k / c")
    return {"label": "skyhook", "problem": pr, "design": None,
            "result": tune(pr, start=start_sky, progress=say, executor=executor)}


def _lqg_candidates(problem, base, passive, weights, say, executor, screen_n, retune):
    """``(candidates, best index or None, the passive optimum's screen)`` of LQG."""
    from hldesign.design.verify import monte_carlo
    from hldesign.linear.lqg import LQGWeights, design_lqg
    from hldesign.parameters import load_parameter_set

    q = problem.question
    ps = load_parameter_set(q.parameters).updated(dict(passive.optimum))
    start = dict(passive.optimum)
    weights = list(weights) if weights else [LQGWeights(gap=g, force=f)
                                             for g, f in DEFAULT_LQG_CANDIDATES]
    speed = max(q.speeds_kmh) / 3.6
    say(f"co-design: the passive optimum on {screen_n} unseen realisations per case")
    passive_mc = monte_carlo(start, base, n=screen_n, dt=q.dt, executor=executor)
    candidates = []
    for w in weights:
        d = design_lqg(ps, layout=q.layout, weights=w, magnets=q.magnets,
                       speed=speed, level=q.level)
        pr = replace(problem, active="lqg", controller=d)
        label = (f"lqg comfort {w.comfort:g} stroke {w.stroke:g} gap {w.gap:g} "
                 f"force {w.force:g}")
        say(f"co-design: {label} with the passive k / c on {screen_n} unseen "
            "realisations per case")
        mc = monte_carlo(start, pr, n=screen_n, dt=q.dt, executor=executor)
        candidates.append(_screened(label, pr, d, start, mc))
    if retune:
        _retune_best(candidates, start, say, executor, screen_n, q.dt)
    feas = [i for i, c in enumerate(candidates) if c["feasible"]]
    best = min(feas, key=lambda i: candidates[i]["objective"]) if feas else None
    return candidates, best, passive_mc


def _retune_best(candidates, start, say, executor, screen_n, dt) -> None:
    """Re-tune the passive k / c with the best feasible candidate's controller (else the
    best whose actuators stay in their limit); append it, screened, to ``candidates``."""
    from hldesign.design.tune import tune
    from hldesign.design.verify import monte_carlo

    feas = [i for i, c in enumerate(candidates) if c["feasible"]]
    pool = feas or [i for i, c in enumerate(candidates) if c["actuator_ratio"] < 1.0]
    if not pool:
        return
    c = candidates[min(pool, key=lambda j: candidates[j]["objective"])]
    say(f"co-design: the passive k / c re-tuned with {c['label']}")
    res = tune(c["problem"], start=start, progress=say, executor=executor)
    c["retune"] = {"feasible": res.feasible, "objective": res.objective_optimum,
                   "optimum": dict(res.optimum), "status": res.status}
    if res.objective_optimum == res.objective_optimum:   # not nan
        mc = monte_carlo(res.optimum, c["problem"], n=screen_n, dt=dt, executor=executor)
        r2 = _screened(c["label"] + " re-tuned k/c", c["problem"], c["design"],
                       dict(res.optimum), mc)
        r2["result"] = res
        candidates.append(r2)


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
        kw = {} if problem.question.distance is None else {"distance": problem.question.distance}
        r = simulate(model, case.speed_kmh / 3.6, irr, parameters=design, dt=problem.question.dt,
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

    ps = load_parameter_set(problem.question.parameters).updated(dict(design))
    q = problem.question
    m = build_capsule_model(ps, layout=q.layout, guideway="rigid",
                            magnets=q.magnets, active=q.active, controller=lqg)
    ev = np.linalg.eigvals(np.asarray(linearize(m).A))
    out = {"max_real_pole": float(np.max(ev.real)), "stable": bool(np.all(ev.real < 0))}
    if lqg is not None:
        plant_model = build_capsule_model(ps, layout=problem.question.layout, guideway="rigid",
                                          magnets=problem.question.magnets, active="open-loop")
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
    def one(pr, params, res, lqg, objective, screen=None, feasible=None):
        feasible = (res.feasible if res is not None else True) if feasible is None \
            else feasible
        d = {"objective": objective, "feasible": bool(feasible),
             "design": dict(params), "closed_loop": _closed_loop(pr, params, lqg)}
        if res is not None:
            d["constraints"] = _constraint_summary(res)
            d["tune_objective"] = res.objective_optimum
            d["tune_s"] = res.timing.get("total")
        if screen is not None:
            d["screen"] = screen
        if power and pr.question.active:
            d["actuator"] = _crossing_power(pr, params)
        if lqg is not None:
            d["controller"] = lqg.summary()
        return d

    p_obj = (float(np.mean([sp["comfort_mean"] for sp in result.screen["speeds"]]))
             if result.screen else result.passive.objective_optimum)
    out = {"controller": result.controller,
           "objective_kind": ("mean ISO 2631-1 ride over the screen's unseen realisations"
                              if result.screen else "the tuning objective (ISO 2631-1)"),
           "passive": one(result.passive_problem, result.passive.optimum, result.passive,
                          None, p_obj, result.screen or None),
           "candidates": [{"label": c["label"], "objective": c["objective"],
                           "feasible": c["feasible"],
                           "actuator_ratio": c.get("actuator_ratio"),
                           "retune": c.get("retune")} for c in result.candidates],
           "improvement": result.improvement, "timing": dict(result.timing)}
    b = result.best_candidate
    if b is not None:
        out["active"] = one(b["problem"], b["parameters"], b["result"], b["design"],
                            b["objective"], b.get("screen"), b["feasible"])
        out["active"]["label"] = b["label"]
    return out


def bandwidth_study(problem, design: dict, lqg, bandwidths=(10.0, 20.0, 25.0, 50.0),
                    speed: float | None = None) -> list:
    """Ride of an LQG design against the actuator bandwidth and a one-tick delay.

    Linear stochastic response (German spectrum of ``problem.question.level``, rigid
    guideway, ``problem.question.layout``) of the car-body accelerations above the frames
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

    speed = max(problem.question.speeds_kmh) / 3.6 if speed is None else float(speed)
    ps0 = load_parameter_set(problem.question.parameters).updated(dict(design))

    def rms(m):
        worst = 0.0
        for d in ("vertical", "lateral"):
            outs = [n for n in m.output_names if n.startswith(f"acc_carbody_{d}_")]
            if outs:
                r = stochastic_response(m, speed, outputs=outs, direction=d, n_points=1500)
                worst = max(worst, max(r.rms.values()))
        return worst

    q = problem.question
    kw = {"layout": q.layout, "guideway": "rigid", "magnets": q.magnets}
    rows = []
    for bw in bandwidths:
        for delay in (0.0, 1.0 / lqg.rate):
            ch = {"actuator.bandwidth": bw}
            if delay > 0:
                ch["actuator.delay"] = delay
            ps = ps0.updated(ch)
            fixed = build_capsule_model(ps, active="lqg", controller=lqg, **kw)
            stable = bool(np.max(np.linalg.eigvals(np.asarray(linearize(fixed).A)).real) < 0)
            red = design_lqg(ps, layout=q.layout, weights=lqg.weights,
                             magnets=q.magnets, speed=lqg.speed, level=q.level,
                             controller_rate=lqg.rate)
            rows.append({"bandwidth_hz": bw, "delay_s": delay,
                         "fixed": rms(fixed) if stable else math.inf, "stable_fixed": stable,
                         "redesigned": rms(build_capsule_model(ps, active="lqg",
                                                               controller=red, **kw)),
                         "passive": rms(build_capsule_model(ps0, **kw))})
    return rows
