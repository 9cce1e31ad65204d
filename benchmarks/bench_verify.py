"""Verification throughput (crossings / s, 1 and 2 workers) and the tail estimator's cost.

1. ``--n`` unseen crossings per speed of a design (``--from`` a ``tuning_result.json``:
   its optimum; else the nominal design) through :func:`monte_carlo` with ``processes``
   executors of 1 and 2 workers: wall time, crossings / s, and the time the spec level
   (2 996 per speed) would take at that rate;
2. the peaks-over-threshold estimator: time per fit (1000 bootstrap resamples) on 300
   and 2 996 ratios, and (with ``--from`` holding a spec-level verification) its error
   against brute force at a pilot-chosen clearance with P ~ 1e-2
   (``studies/verification_tail.py`` prints the full comparison).

Run: ``python benchmarks/bench_verify.py [--from OUT/tuning_result.json] [--n 60]``.
"""

import argparse
import json
import os
import time


def main(argv=None):
    import numpy as np

    from hldesign.design import TuningProblem
    from hldesign.design.tail import realisations_for, tail_probability
    from hldesign.design.verify import monte_carlo
    from hldesign.execution import make_executor

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", default=None)
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args(argv)
    saved = json.load(open(args.source)) if args.source else None
    design = saved["optimum"] if saved else {}
    pr = TuningProblem()
    spec = realisations_for(pr.probability)
    print(f"load: {os.popen('uptime').read().strip()}")
    for w in args.workers:
        ex = make_executor("processes", workers=w)
        try:
            t0 = time.perf_counter()
            mc = monte_carlo(design, pr, n=args.n, executor=ex)
            wall = time.perf_counter() - t0
        finally:
            ex.close()
        rate = mc["crossings_per_s"]
        print(f"{w} worker(s): {args.n} x {len(mc['speeds'])} crossings in {wall:.1f} s "
              f"(estimate before: {mc['estimate']['estimated_wall_s']:.1f} s for them); "
              f"{rate:.2f} crossings/s; spec level ({spec} per speed) -> "
              f"~{spec * len(mc['speeds']) / rate / 60:.1f} min")
    rng = np.random.default_rng(0)
    for n in (300, spec):
        r = rng.gumbel(0.5, 0.06, n)
        t0 = time.perf_counter()
        tail_probability(r)
        print(f"tail fit on {n} ratios: {1e3 * (time.perf_counter() - t0):.0f} ms")
    if saved and saved.get("verification", {}).get("monte_carlo"):
        for sp in saved["verification"]["monte_carlo"]["speeds"]:
            r = np.asarray(sp["worst_ratio"])
            c = float(np.quantile(r[:300], 0.99))
            rest = r[300:]
            brute = float(np.mean(rest >= c))
            e = tail_probability(rest[:300] / c)
            print(f"{sp['label']}: brute force P = {brute:.4f} ({rest.size} crossings) vs "
                  f"tail fit on 300: {e['p']:.4f} [{e['ci'][0]:.4f}, {e['ci'][1]:.4f}] "
                  f"(error {100 * (e['p'] / brute - 1):+.0f} %)")


if __name__ == "__main__":
    main()
