"""Time the LQG synthesis of the active secondary, its margins and the closed-loop model.

Per layout (vertical, 3d; rigid guideway, kisilowski2020, default weights): the
synthesis :func:`hldesign.linear.lqg.design_lqg` (open-loop model build, exact
linearisation, two Riccati equations), :func:`~hldesign.linear.lqg.loop_margins`
(2000 frequencies plus the eigenvalue bisection) and the build of the closed-loop
model; the minimum of ``--repeats`` runs in one process (the machine is shared: state
the load).  The co-design wall time is that of ``hldesign tune --active lqg``
(docs/active.md).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_lqg.py [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import time

from hldesign.linear.lqg import design_lqg, loop_margins
from hldesign.model import build_capsule_model


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}")
    for layout in ("vertical", "3d"):
        t = {"design": [], "margins": [], "model": []}
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            d = design_lqg("kisilowski2020", layout=layout)
            t1 = time.perf_counter()
            loop_margins(d)
            t2 = time.perf_counter()
            build_capsule_model("kisilowski2020", layout=layout, guideway="rigid",
                                active="lqg", controller=d)
            t3 = time.perf_counter()
            t["design"].append(t1 - t0)
            t["margins"].append(t2 - t1)
            t["model"].append(t3 - t2)
        print(f"{layout:8s} {len(d.states):3d} controller states: synthesis "
              f"{min(t['design']):.3f} s, margins {min(t['margins']):.3f} s, closed-loop "
              f"model {min(t['model']):.3f} s (min of {args.repeats})")


if __name__ == "__main__":
    main()
