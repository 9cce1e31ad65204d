"""Where one crossing's time goes: samplers, schedule, loop, outputs, span deflections.

The seed-000 capsule at 2000 km/h over the whole guideway (625 m, 11 250 steps of
1e-4 s), German low interference, no fade-in; every row is the minimum of 15 calls in
one process.  Run ``python benchmarks/breakdown_simulate.py`` (prints ``uptime``).
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate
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


def main() -> int:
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
    rows["schedule fill"], sched = best(lambda: S.build_schedule(model, v, dt, n, x0, irr,
                                                                  samplers=samp))
    rows["compiled loop"], (X, D) = best(lambda: sim.run(np.zeros(model.nx), sched.packed(), p))
    X = np.hstack([np.zeros((model.nx, 1)), X])
    rows["outputs"], _ = best(lambda: sim.evaluate_outputs(X, sched.u_start, p))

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
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    for k, val in rows.items():
        print(f"{k:26s} {1e3 * val:7.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
