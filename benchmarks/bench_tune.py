"""Default two-speed tuning problem: hldesign (IPOPT + exact sensitivities) vs SLSQP + FD.

Both solve the same NLP (same cases, dt, objective, all path constraints): SLSQP
evaluates it with the compiled ``simulate`` and finite-difference gradients.
Run: ``.venv/bin/python benchmarks/bench_tune.py [--lbfgs]`` (``--lbfgs``: also solve with
IPOPT's limited-memory Hessian instead of the Gauss-Newton one).
"""

import sys
import time

import numpy as np
from scipy.optimize import minimize

t0 = time.perf_counter()
from hldesign.design import TuningProblem, default_variables, tune  # noqa: E402
from hldesign.design.cases import build_models, case_irregularity  # noqa: E402
from hldesign.design.channels import default_channels  # noqa: E402
from hldesign.design.comfort_filter import weighting_filter  # noqa: E402
from hldesign.simulation import simulate  # noqa: E402

pr = TuningProblem(constraint="path")  # the nominal two-seed problem
t1 = time.perf_counter()
res = tune(pr)
t_hl = time.perf_counter() - t1
print(f"hldesign: {t_hl:.1f} s (+{t1 - t0:.1f} s import), status {res.status}, "
      f"{res.timing['n_evaluations']} sensitivity runs, objective {res.objective_initial:.5g} -> "
      f"{res.objective_optimum:.5g} m/s^2, feasible {res.feasible}, rounds "
      f"{[(r['iterations'], r['status']) for r in res.timing['rounds']]}")
if "--lbfgs" in sys.argv:
    from dataclasses import replace  # noqa: E402

    t3 = time.perf_counter()
    rl = tune(replace(pr, hessian="limited-memory"))
    print(f"hldesign L-BFGS: {time.perf_counter() - t3:.1f} s, status {rl.status}, "
          f"{rl.timing['n_evaluations']} sensitivity runs, objective {rl.objective_optimum:.5g} "
          f"m/s^2, feasible {rl.feasible}, phase 1 {rl.timing['phase1']}, rounds "
          f"{[(r['iterations'], r['status']) for r in rl.timing['rounds']]}")

model = build_models(pr)[0]
var = default_variables(model)
p0 = np.array([v.initial for v in var])
lim, com = default_channels(model)
cases = [(c, case_irregularity(pr, c, model=model)) for c in pr.cases()]
n_eval = 0


def evaluate(z):
    global n_eval
    n_eval += 1
    design = {v.name: float(a * np.exp(zz)) for v, a, zz in zip(var, p0, z)}
    J, g = 0.0, []
    for c, irr in cases:
        r = simulate(model, c.speed_kmh / 3.6, irr, dt=pr.question.dt, parameters=design)
        c2 = 0.0
        for n, w in com.items():
            c2 += np.mean(weighting_filter(w, pr.question.dt).apply(r[n]) ** 2) / 2
        J += np.sqrt(c2) / len(cases)
        g.append(np.concatenate([1.0 - np.abs(r[n]) / lim[n] for n in lim]))
    return J, np.concatenate(g)


cache = {}


def f(z):
    k = z.tobytes()
    if k not in cache:
        cache[k] = evaluate(z)
    return cache[k]


J0 = f(np.zeros(len(var)))[0]
lb = [np.log(v.lower / a) for v, a in zip(var, p0)]
ub = [np.log(v.upper / a) for v, a in zip(var, p0)]
t2 = time.perf_counter()
sl = minimize(lambda z: f(z)[0] / J0, np.zeros(len(var)), method="SLSQP",
              bounds=list(zip(lb, ub)),
              constraints=[{"type": "ineq", "fun": lambda z: f(z)[1]}],
              options={"maxiter": 60, "ftol": 1e-6})
t_sl = time.perf_counter() - t2
print(f"SLSQP+FD: {t_sl:.1f} s, {n_eval} simulations of {len(cases)} cases, success {sl.success} "
      f"({sl.message}), objective {J0:.5g} -> {f(sl.x)[0]:.5g} m/s^2, "
      f"min constraint {f(sl.x)[1].min():.3g}")
