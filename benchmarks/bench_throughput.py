"""Throughput of simulate() (issue 11 item 5): crossings per second, loop share, peak RSS.

Case: the seed-000 capsule (``kisilowski2020``, 3d, 24 x 25 m flexible spans, 3
modes, linear magnets) crossing the guideway (the default run, 625 m) at 2000
km/h with the automatic step (1e-4 s, 11 250 steps) on German low-interference
track.  Measured, each in a fresh subprocess so that two code trees can be
compared on the same machine state (``--before DIR`` runs the same measurements
with ``PYTHONPATH=DIR``, e.g. the main branch):

* ``loop``: the compiled RK4 loop alone (``Simulator.run`` on a ready schedule);
* ``kernel``: the fused crossing kernel (``hldesign.simulation.crossing``: stage inputs,
  steps and outputs in one C loop; trees that have it);
* ``simulate``: the whole ``simulate()`` call on one realisation (warm);
* ``monte carlo``: ``simulate()`` on a new realisation per crossing
  (``TrackIrregularity.from_psd(seed=i)``, synthesis included), crossings per second;
* ``peaks``: the same with ``record="peaks"`` (if the tree has it);
* ``rss 10 km``: peak resident memory of a process that runs one 10 km crossing at
  2000 km/h (default record, and ``record="peaks"``).

Run ``python benchmarks/bench_throughput.py [--before /work/main] [--repeats 15]``;
prints ``uptime`` first (the machine is shared: compare rows of one run only).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

TIMING = r"""
import inspect, json, sys, time
import numpy as np
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate
from hldesign.simulation import simulate as _s
from hldesign.simulation.schedule import build_schedule
sim_mod = sys.modules["hldesign.simulation.simulate"]
reps = int(sys.argv[1])
has = inspect.signature(simulate).parameters
kw = {"fade_in": 0.0} if "fade_in" in has else {}
model = build_capsule_model("kisilowski2020")
v = kmh(2000.0)
irr = TrackIrregularity.from_psd("low", seed=1)
res = simulate(model, v, irr, **kw)
dt, n = res.metadata["dt_s"], res.metadata["n_steps"]
sched = build_schedule(model, v, dt, n, res.metadata["start_position_m"], irr)
U = np.array(sched.packed())
p = model.parameter_vector(None)
sim = sim_mod._simulator(model, "rk4", dt, None)
def best(fn):
    b = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter(); fn(); b = min(b, time.perf_counter() - t0)
    return b
out = {"steps": n, "dt": dt, "backend": res.metadata["backend"]}
out["loop"] = best(lambda: sim.run(np.zeros(model.nx), U, p))
try:  # the fused kernel (trees that have hldesign.simulation.crossing)
    from hldesign.simulation import crossing
    from hldesign.simulation.schedule import make_samplers, track_range, grid_step
    x0 = res.metadata["start_position_m"]
    lo, hi = track_range(model, x0, x0 + v * dt * n)
    plan = crossing.plan_for(sim, model, v, dt, x0, make_samplers(irr, lo, hi, grid_step(irr)))
    bufs = (np.empty((model.nx, n)), np.empty((sim.nd, n)), np.empty(n + 1, dtype=np.int64),
            np.empty((sim.ny, n + 1)))
    out["kernel"] = best(lambda: crossing.run_crossing(sim, plan, np.zeros(model.nx), p, 0,
                                                       *bufs))
except ImportError:
    pass
out["simulate"] = best(lambda: simulate(model, v, irr, **kw))
t = simulate(model, v, irr, **kw).metadata["timing_s"]
out["inputs"], out["integration"] = t["inputs"], t["integration"]
def mc(extra):
    t0 = time.perf_counter()
    for s in range(reps):
        simulate(model, v, TrackIrregularity.from_psd("low", seed=100 + s), **kw, **extra)
    return reps / (time.perf_counter() - t0)
out["mc_per_s"] = mc({})
if "record" in has:
    out["peaks"] = best(lambda: simulate(model, v, irr, record="peaks", **kw))
    out["mc_peaks_per_s"] = mc({"record": "peaks"})
print(json.dumps(out))
"""

RSS = r"""
import inspect, json, resource, sys
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate
record = sys.argv[1]
has = inspect.signature(simulate).parameters
if record != "full" and "record" not in has:
    print(json.dumps({"rss_mib": None})); sys.exit()
kw = {"record": record} if "record" in has else {}
model = build_capsule_model("kisilowski2020")
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
simulate(model, kmh(2000.0), TrackIrregularity.from_psd("low", seed=1), distance=10000.0, **kw)
print(json.dumps({"rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "before_run_mib": base}))
"""


def run(code: str, tree: str, *args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=tree, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True,
                         text=True, check=True, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def report(label: str, tree: str, reps: int) -> None:
    t = run(TIMING, tree, str(reps))
    rss = {r: run(RSS, tree, r)["rss_mib"] for r in ("full", "peaks")}
    print(f"{label}: {tree}  ({t['steps']} steps of {t['dt']:g} s, {t['backend']})")
    print(f"  compiled loop alone         {1e3 * t['loop']:8.1f} ms   (ready schedule)")
    if "kernel" in t:
        print(f"  fused kernel                {1e3 * t['kernel']:8.1f} ms   "
              f"(inputs + steps + outputs)")
    print(f"  simulate() wall             {1e3 * t['simulate']:8.1f} ms   "
          f"({t['simulate'] / t['loop']:.1f} x the loop"
          + (f", {t['simulate'] / t['kernel']:.1f} x the kernel" if "kernel" in t else "")
          + f"; inputs {1e3 * t['inputs']:.1f} ms, "
          f"integration {1e3 * t['integration']:.1f} ms)")
    print(f"  Monte Carlo (new track)     {t['mc_per_s']:8.1f} crossings/s")
    if "peaks" in t:
        print(f"  simulate(record='peaks')    {1e3 * t['peaks']:8.1f} ms   "
              f"Monte Carlo {t['mc_peaks_per_s']:.1f} crossings/s")
    print(f"  peak RSS, 10 km at 2000 km/h: full {rss['full']:.0f} MiB"
          + (f", peaks {rss['peaks']:.0f} MiB" if rss["peaks"] else ""))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", help="another source tree to measure first (e.g. /work/main)")
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    here = str(Path(__file__).resolve().parents[1])
    if args.before:
        report("before", args.before, args.repeats)
    report("after", here, args.repeats)
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
