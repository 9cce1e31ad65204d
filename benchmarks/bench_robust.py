"""Robust default tuning vs the nominal two-seed problem; spectral constraint cost.

For each problem: tuning wall time, objective (initial -> optimum), then a Monte Carlo
verification of the optimum on ``--n`` unseen realisations per speed (verification seed
stream, German low interference 1-300 m, faded start, RK4 dt = 1e-4 s, parallel workers):
contacts, P(contact) with its 95 % Clopper-Pearson interval, worst peak / clearance and
the mean ISO 2631-1 comfort on the unseen tracks; the initial design is verified the same
way (``--n-initial`` realisations) for the comfort baseline.  Last: one evaluation of the
spectral peak function (if :mod:`hldesign.design.spectral` exists) vs one time-domain
crossing.

Run: ``python benchmarks/bench_robust.py [--n 200] [--n-initial 40] [--skip-nominal]``;
writes ``--json`` (default ``bench_robust.json`` in the working directory).
"""

import argparse
import json
import os
import sys
import time
from dataclasses import replace


def uptime():
    return os.popen("uptime").read().strip()


def verify(design, pr, n, ex, label):
    from hldesign.design.verify import monte_carlo

    t = time.perf_counter()
    mc = monte_carlo(design, pr, n=n, executor=ex, progress=lambda s: print(f"  {label}: {s}",
                                                                             file=sys.stderr))
    mc["seconds"] = time.perf_counter() - t
    for sp in mc["speeds"]:
        sp.pop("worst_ratio")
    return mc


def tuned(pr, ex, label):
    from hldesign.design import tune

    t = time.perf_counter()
    res = tune(pr, executor=ex, progress=lambda s: print(f"  {label}: {s}", file=sys.stderr))
    return res, time.perf_counter() - t


def spectral_cost(pr):
    try:
        from hldesign.design.spectral import spectral_peak_function
    except ImportError:
        return None
    import numpy as np

    from hldesign.design.cases import build_models
    from hldesign.design.problem import default_variables
    from hldesign.simulation import simulate

    m = build_models(pr)[0]
    names = [v.name for v in default_variables(m)]
    case = pr.cases()[0]
    t = time.perf_counter()
    f, _ = spectral_peak_function(m, case, names)
    build = time.perf_counter() - t
    p = np.array([float(m.parameter_values[m.parameter_index(n)]) for n in names])
    f(p)
    t = time.perf_counter()
    for _ in range(20):
        f(p)
    ev = (time.perf_counter() - t) / 20
    from hldesign.design.cases import realisation_irregularity

    irr = realisation_irregularity(pr, replace(case, statistical=False, seed=1), 1, model=m)
    simulate(m, case.speed_kmh / 3.6, irr, dt=pr.question.dt)
    t = time.perf_counter()
    simulate(m, case.speed_kmh / 3.6, irr, dt=pr.question.dt)
    return {"build_s": build, "evaluation_s": ev, "simulation_s": time.perf_counter() - t}


def released_nominal():
    """The first release's default: two seeds, every sample, old bounds, no designer limits."""
    from hldesign.design import DesignVariable, TuningProblem
    from hldesign.design.cases import build_models

    old = {"primary.vertical_stiffness": (0.05, 4.0), "primary.vertical_damping": (0.05, 5.0),
           "primary.lateral_stiffness": (0.05, 4.0), "primary.lateral_damping": (0.05, 5.0),
           "secondary.vertical_stiffness": (0.5, 2.0), "secondary.vertical_damping": (0.2, 5.0),
           "secondary.lateral_stiffness": (0.5, 2.0), "secondary.lateral_damping": (0.2, 5.0)}
    pr = TuningProblem(constraint="path", design_limits=False)
    m = build_models(pr)[0]
    variables = []
    for n, (lo, hi) in old.items():
        v = float(m.parameter_values[m.parameter_index(n)])
        variables.append(DesignVariable(n, lo * v, hi * v, v))
    return replace(pr, variables=variables)


def main():
    from hldesign.design import TuningProblem
    from hldesign.execution import make_executor

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--n-initial", type=int, default=40)
    ap.add_argument("--skip-nominal", action="store_true")
    ap.add_argument("--json", default="bench_robust.json")
    args = ap.parse_args()
    out = {"uptime_start": uptime()}
    robust = TuningProblem()
    with make_executor("processes") as ex:
        problems = [("robust (sample, default)", robust)]
        if not args.skip_nominal:
            problems.append(("nominal (path, seeds 0 1)", TuningProblem(constraint="path")))
            problems.append(("nominal as released", released_nominal()))
        for label, pr in problems:
            res, wall = tuned(pr, ex, label)
            out[label] = {"wall_s": wall, "feasible": res.feasible, "status": res.status,
                          "objective_initial": res.objective_initial,
                          "objective_optimum": res.objective_optimum,
                          "optimum": res.optimum, "active_bounds": res.active_bounds,
                          "active": [(c["case"], c["channel"]) for c in res.active_constraints],
                          "verification": verify(res.optimum, robust, args.n, ex, label)}
            print(json.dumps({k: v for k, v in out[label].items() if k != "verification"}),
                  flush=True)
        out["initial"] = {"verification": verify({}, robust, args.n_initial, ex, "initial")}
    out["spectral"] = spectral_cost(robust)
    out["uptime_end"] = uptime()
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=2, default=str)
    for label, d in out.items():
        if not isinstance(d, dict) or "verification" not in d:
            continue
        for sp in d["verification"]["speeds"]:
            lo, hi = sp["p_contact_ci95"]
            print(f"{label:28s} {sp['label']:10s} contacts {sp['contacts']:3d}/{sp['crossings']}"
                  f" P95 [{lo:.2g}, {hi:.2g}] worst {sp['max_ratio']:.3f} "
                  f"({sp['max_ratio_channel']}) comfort {sp['comfort_mean']:.4f} m/s^2")
        if "wall_s" in d:
            print(f"{label:28s} tune {d['wall_s']:.1f} s, objective {d['objective_initial']:.4f}"
                  f" -> {d['objective_optimum']:.4f} m/s^2, feasible {d['feasible']}")
    print("spectral:", out["spectral"])
    print(out["uptime_start"], "|", out["uptime_end"])


if __name__ == "__main__":
    main()
