"""Where one crossing's time goes: samplers, kernel (or schedule + loop + outputs), spans.

The seed-000 capsule at 2000 km/h over the whole guideway (625 m, 11 250 steps of
1e-4 s), German low interference, no fade-in; every row is the minimum of 15 calls in
one process.  Rows:

* ``track samplers``: synthesis (chirp z-transform) and cubic splines of both profiles;
* ``fused kernel``: ``hl_cross`` (stage inputs + RK4 steps + all outputs in one C loop,
  what ``simulate()`` runs), and the same without outputs;
* ``schedule fill`` / ``compiled loop`` / ``outputs``: the schedule path (still used by
  the sensitivities, cvodes, the virtual machine and non-smooth tracks); the loop is the
  bare step loop on a ready schedule (the "compiled loop" of issue 11);
* ``span deflections``: mid-span histories and peaks (full) or peaks only;
* ``simulate()`` (full and ``record="peaks"``), ``simulate()`` on a new realisation per
  call (Monte Carlo: synthesis included), and the whole sweep task (start state,
  simulate, clearance and comfort analysis) on new realisations.

Run ``python benchmarks/breakdown_simulate.py`` (prints ``uptime`` before and after).
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import time

import numpy as np

from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import crossing, kmh, simulate
from hldesign.simulation import schedule as S
from hldesign.simulation.spans import SpanTracker


def best(fn, k=15):
    """Minimum wall time [s] of ``fn()`` over ``k`` calls and its last result."""
    b, out = float("inf"), None
    for _ in range(k):
        t0 = time.perf_counter()
        out = fn()
        b = min(b, time.perf_counter() - t0)
    return b, out


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _sweep_task_row():
    from hldesign.sweep import SweepDefinition, plan_sweep, run_task

    d = SweepDefinition(speeds_kmh=(2000.0,), tracks=("german-low",), realisations=40,
                        seed=7, name="breakdown").validated()
    tasks = iter(plan_sweep(d).tasks)
    run_task(next(tasks))
    return best(lambda: run_task(next(tasks)), k=15)[0]


def main() -> int:
    print(uptime())
    sim_mod = sys.modules["hldesign.simulation.simulate"]
    model, v = build_capsule_model("kisilowski2020"), kmh(2000.0)
    irr = TrackIrregularity.from_psd("low", seed=1)
    r = simulate(model, v, irr, fade_in=0.0)
    dt, n, x0 = r.metadata["dt_s"], r.metadata["n_steps"], r.metadata["start_position_m"]
    p = model.parameter_vector(None)
    sim = sim_mod._simulator(model, "rk4", dt, None)
    x_lo, x_hi = S.track_range(model, x0, x0 + v * dt * n)
    rows = {}
    rows["track samplers"], samp = best(lambda: S.make_samplers(irr, x_lo, x_hi,
                                                                 S.grid_step(irr)))
    plan = crossing.plan_for(sim, model, v, dt, x0, samp)
    xs = np.zeros(model.nx)
    Xk, Dk = np.empty((model.nx, n)), np.empty((sim.nd, n))
    Yk, n0 = np.empty((sim.ny, n + 1)), np.empty(n + 1, dtype=np.int64)
    rows["fused kernel (all outputs)"], _ = best(
        lambda: crossing.run_crossing(sim, plan, xs, p, 0, Xk, Dk, n0, Yk))
    rows["fused kernel (no outputs)"], _ = best(
        lambda: crossing.run_crossing(sim, plan, xs, p, 0, Xk, Dk, n0, None))
    rows["schedule fill"], sched = best(lambda: S.build_schedule(model, v, dt, n, x0, irr,
                                                                  samplers=samp))
    rows["compiled loop (ready schedule)"], (X, D) = best(lambda: sim.run(xs, sched.packed(), p))
    X = np.hstack([np.zeros((model.nx, 1)), X])
    rows["outputs (separate pass)"], _ = best(lambda: sim.evaluate_outputs(X, sched.u_start, p))

    def spans(full):
        s = SpanTracker(model, p, dt, n + 1, full)
        s.add_times(0, sched.n0, X)
        s.add_steps(0, sched.n0[:-1], sched.shift, D)
        return s.finish(int(sched.n0[-1]), float(sched.position[-1]), X[:, -1])

    rows["span deflections (full)"], _ = best(lambda: spans(True))
    rows["span deflections (peaks)"], _ = best(lambda: spans(False))
    rows["simulate()"], _ = best(lambda: simulate(model, v, irr, fade_in=0.0))
    rows["simulate(record='peaks')"], _ = best(
        lambda: simulate(model, v, irr, fade_in=0.0, record="peaks"))
    seeds = itertools.count(100)
    rows["simulate(), new track each"], _ = best(
        lambda: simulate(model, v, TrackIrregularity.from_psd("low", seed=next(seeds)),
                         fade_in=0.0))
    rows["sweep task, new track each"] = _sweep_task_row()
    for k, val in rows.items():
        print(f"{k:32s} {1e3 * val:7.2f} ms")
    loop, kernel, wall = (rows["compiled loop (ready schedule)"],
                          rows["fused kernel (all outputs)"], rows["simulate()"])
    print(f"simulate() / compiled loop on a ready schedule: {wall / loop:.2f}; "
          f"simulate() / fused kernel: {wall / kernel:.2f}; "
          f"crossings/s (new track each): {1 / rows['simulate(), new track each']:.1f}; "
          f"sweep tasks/s: {1 / rows['sweep task, new track each']:.1f}")
    print(uptime())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
