"""Cost of a run at varying speed against the constant-speed crossing (issue 19, item 4).

Case: ``kisilowski2020`` 3-D capsule, flexible 24 x 25 m spans, 3 modes, linear
magnets, German low-interference track (seed 1), dt = 1e-4 s.  Rows (minimum of
``--repeats`` process-CPU and wall times of the whole ``simulate`` call, warm
compile cache):

1. the constant-speed crossing at 2000 km/h (default run, 11 250 steps);
2. the same through ``SpeedProfile.constant`` (the same arithmetic);
3. a profile of the same number of steps that accelerates from 1000 to 2000 km/h
   and back (``from_time_table``, three knots): the per-step cost of the closed
   form x(t), v(t), a(t) in the fused kernel;
4. the same profile through the schedule path (no fused kernel).

Run ``python benchmarks/bench_speed_profile.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import time

from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import crossing, kmh, simulate
from hldesign.simulation.speed_profile import SpeedProfile


def best(fn, repeats):
    fn()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        res = fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return min(cpu), min(wall), res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args(argv)
    model = build_capsule_model("kisilowski2020", layout="3d", guideway="flexible",
                                magnets="linear", modes_per_span=3)
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    v = kmh(2000)
    base = simulate(model, v, irr, dt=1e-4)
    T = base.t[-1]
    prof = SpeedProfile.from_time_table([0.0, 0.5 * T, T], [0.5 * v, v, 0.5 * v])
    rows = {
        "constant speed 2000 km/h": lambda: simulate(model, v, irr, dt=1e-4),
        "SpeedProfile.constant": lambda: simulate(model, SpeedProfile.constant(v), irr,
                                                  dt=1e-4),
        "1000 -> 2000 -> 1000 km/h profile": lambda: simulate(model, prof, irr, dt=1e-4,
                                                             duration=T),
    }
    out = {}
    for name, fn in rows.items():
        out[name] = best(fn, args.repeats)
    real = crossing.plan_for
    crossing.plan_for = lambda *a, **k: None
    try:
        out["profile, schedule path"] = best(rows["1000 -> 2000 -> 1000 km/h profile"],
                                             max(3, args.repeats // 3))
    finally:
        crossing.plan_for = real
    ref = out["constant speed 2000 km/h"][0]
    print(f"{'run':36s} {'steps':>7s} {'cpu [ms]':>9s} {'wall [ms]':>9s} {'cpu ratio':>9s}")
    for name, (cpu, wall, res) in out.items():
        print(f"{name:36s} {res.metadata['n_steps']:7d} {1e3 * cpu:9.2f} {1e3 * wall:9.2f} "
              f"{cpu / ref:9.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
