"""Benchmark of issue 11: sweep throughput, scaling, simulate() vs the loop, peak RSS.

Case: the default crossing -- ``kisilowski2020`` 3d capsule, 24 x 25 m flexible
spans with 3 modes per span, linear magnets, German low-interference track
(a new seed per crossing), 2000 km/h, the default run (625 m, 11 250 steps).

Rows:

1. crossings per second, end to end (:func:`hldesign.sweep.run_sweep` into a
   Zarr store: track synthesis, start state, ``simulate``, clearance and
   comfort analysis, commit), for the serial executor and a Dask LocalCluster
   of 1 and 2 workers; the workers are started and warmed up (model built,
   compiled code loaded) and the sweep path imported (xarray, zarr: a tiny
   sweep) before the clock starts.  Scaling efficiency =
   rate(2 workers) / (2 rate(1 worker)).  Three Dask variants, each on fresh
   workers: ``before`` = one crossing per task with the nanny's fixed
   ``MALLOC_TRIM_THRESHOLD_`` left alone (as before batching), ``batch 1`` =
   one crossing per task with glibc's allocation thresholds restored in the
   workers, ``auto`` = the default (batches of ~0.3 s, same thresholds).
   ``--targets 0.1 0.3 1`` adds ``auto`` rows for other target task durations.
2. one crossing in this process: ``simulate()`` wall time against its fused
   kernel (``metadata["timing_s"]["integration"]``: stage inputs, steps and
   outputs in C), the track samplers (``["inputs"]``) and the bare compiled step
   loop on a ready schedule; the whole sweep task (new track each) for comparison.
3. peak RSS of a 10 km crossing at 2000 km/h (400 spans), measured in a fresh
   subprocess (``ru_maxrss``), with the sweep's memory estimate for it.

The machine may be shared: ``uptime`` is printed before and after.  Run::

    python benchmarks/bench_sweep.py [--crossings N] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hldesign.execution import make_executor
from hldesign.sweep import SweepDefinition, plan_sweep, run_sweep, run_task

SPEED_KMH = 2000.0


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return f"load average {os.getloadavg()}"


def definition(n: int, seed: int) -> SweepDefinition:
    return SweepDefinition(speeds_kmh=(SPEED_KMH,), tracks=("german-low",), realisations=n,
                           seed=seed, name="bench").validated()


def rate(ex, n: int, seed: int, folder: Path, batch=None) -> float:
    """Crossings per second of an n-crossing sweep (after two warm-up tasks per worker)."""
    warm = plan_sweep(definition(max(ex.workers, 1) * 2, seed + 100_000))
    ex.map(run_task, warm.tasks, batch_size=1)
    t0 = time.perf_counter()
    out = run_sweep(definition(n, seed), folder / f"{seed}.zarr", executor=ex,
                    batch_size=batch)
    dt = time.perf_counter() - t0
    assert out.n_run == n
    return n / dt


def _keep_nanny_malloc() -> None:
    """Run on the workers before any batch: leave MALLOC_TRIM_THRESHOLD_ as the nanny set it."""
    import hldesign.executors.worker

    hldesign._malloc._MALLOC_TUNED = False


def dask_rates(w: int, n: int, folder: Path, targets=()) -> dict:
    """``before``, ``batch 1`` and ``auto`` (and per-target) rates on ``w`` fresh workers."""
    out = {}
    with make_executor("dask", workers=w) as ex:
        ex._backend.run(_keep_nanny_malloc)
        out["before"] = rate(ex, n, 20_000 * w, folder, batch=1)
    with make_executor("dask", workers=w) as ex:
        out["batch 1"] = rate(ex, n, 20_000 * w + 1000, folder, batch=1)
        out["auto"] = rate(ex, n, 20_000 * w + 2000, folder, batch="auto")
        out["auto_batch"] = ex.last_batches.n_items / ex.last_batches.n_batches
        for k, t in enumerate(targets):
            ex.target_seconds = t
            out[f"auto {t:g} s"] = rate(ex, n, 20_000 * w + 3000 + 1000 * k, folder, "auto")
    return out


def _bare_loop(model, res, irr) -> float:
    """Best of 15: the compiled step loop alone on a ready input schedule [s]."""
    import numpy as np

    from hldesign.simulation.schedule import build_schedule
    from hldesign.simulation.simulate import _simulator

    md = res.metadata
    sched = build_schedule(model, md["speed_m_s"], md["dt_s"], md["n_steps"],
                           md["start_position_m"], irr)
    sim = _simulator(model, "rk4", md["dt_s"], None)
    U, p, x = sched.packed(), model.parameter_vector(None), np.zeros(model.nx)
    best = float("inf")
    for _ in range(15):
        t0 = time.perf_counter()
        sim.run(x, U, p)
        best = min(best, time.perf_counter() - t0)
    return best


def single_crossing() -> dict:
    """simulate() wall, its kernel and samplers, best of 5; the bare loop; the whole task.

    ``kernel_s`` is ``metadata["timing_s"]["integration"]``: the fused kernel (stage
    inputs, steps, outputs) on the default path; ``inputs_s`` the track samplers.
    """
    from hldesign.model import build_capsule_model
    from hldesign.simulation import kmh, simulate
    from hldesign.study.clearance import initial_state, make_irregularity

    model = build_capsule_model("kisilowski2020")
    irr = make_irregularity("german-low", 1)
    x0 = initial_state(model, irr)
    simulate(model, kmh(SPEED_KMH), irr, x0=x0)
    best = None
    for _ in range(5):
        t0 = time.perf_counter()
        res = simulate(model, kmh(SPEED_KMH), irr, x0=x0)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, res.metadata["timing_s"]["integration"],
                    res.metadata["timing_s"]["inputs"], res.metadata["n_steps"])
    tasks = plan_sweep(definition(16, 1)).tasks
    run_task(tasks[0])
    t_task = min(run_task(t)["values"]["task_seconds"] for t in tasks[1:])
    return {"simulate_s": best[0], "kernel_s": best[1], "inputs_s": best[2],
            "n_steps": best[3], "task_s": t_task, "loop_s": _bare_loop(model, res, irr)}


RSS_CHILD = r"""
import json, resource, sys
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate
from hldesign.study.clearance import make_irregularity
ps = load_parameter_set("kisilowski2020", {"guideway.span_count": 400})
model = build_capsule_model(ps)
irr = make_irregularity("german-low", 1)
simulate(model, kmh(2000.0), irr, distance=100.0)      # compile / load outside the peak
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = __import__("time").perf_counter()
res = simulate(model, kmh(2000.0), irr, distance=10000.0)
wall = __import__("time").perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_kib": base, "peak_kib": peak, "n_steps": res.metadata["n_steps"],
                  "wall_s": wall}))
"""


def peak_rss() -> dict:
    out = subprocess.run([sys.executable, "-c", RSS_CHILD], capture_output=True, text=True,
                         env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1]}
    r = json.loads(out.stdout.strip().splitlines()[-1])
    d = SweepDefinition(speeds_kmh=(2000.0,), overrides={"guideway.span_count": 400},
                        distance=10000.0).validated()
    r["estimate_bytes"] = plan_sweep(d).task_bytes
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--crossings", type=int, default=200, help="crossings per rate row")
    ap.add_argument("--quick", action="store_true", help="40 crossings per row")
    ap.add_argument("--targets", type=float, nargs="*", default=(), metavar="S",
                    help="also time batches sized to these target task durations [s]")
    ap.add_argument("--no-rss", action="store_true", help="skip the 10 km peak-RSS row")
    args = ap.parse_args(argv)
    n = 40 if args.quick else args.crossings
    print(f"bench_sweep: {os.cpu_count()} cores; {uptime()}")
    single = single_crossing()
    print(f"one crossing ({single['n_steps']} steps): simulate() {single['simulate_s'] * 1e3:.1f}"
          f" ms = kernel {single['kernel_s'] * 1e3:.1f} ms (inputs + steps + outputs) + "
          f"samplers {single['inputs_s'] * 1e3:.1f} ms + rest; bare loop on a ready schedule "
          f"{single['loop_s'] * 1e3:.1f} ms; simulate/loop = "
          f"{single['simulate_s'] / single['loop_s']:.1f}, simulate/kernel = "
          f"{single['simulate_s'] / single['kernel_s']:.1f}; whole sweep task (new track) "
          f"{single['task_s'] * 1e3:.1f} ms")
    with tempfile.TemporaryDirectory() as tmp:
        # first use of the sweep path imports xarray, zarr, control (~1 s): not in a row
        run_sweep(definition(2, 1), Path(tmp) / "warm.zarr")
        serial = rate(make_executor("serial"), n, 10_000, Path(tmp))
        dask = {w: dask_rates(w, n, Path(tmp), args.targets) for w in (1, 2)}
    print(f"{'serial':>16}: {serial:6.2f} crossings/s ({n} crossings per row, end to end)")
    for label in [k for k in dask[1] if k != "auto_batch"]:
        r1, r2 = dask[1][label], dask[2][label]
        extra = (f"; mean batch {dask[1]['auto_batch']:.1f} / {dask[2]['auto_batch']:.1f}"
                 if label == "auto" else "")
        print(f"{'dask ' + label:>16}: 1 worker {r1:6.2f}/s ({r1 / serial:.2f} x serial), "
              f"2 workers {r2:6.2f}/s ({r2 / serial:.2f} x serial); scaling efficiency "
              f"{100 * r2 / (2 * r1):.0f} %{extra}")
    if args.no_rss:
        print(f"bench_sweep: done; {uptime()}")
        return 0
    rss = peak_rss()
    if "error" in rss:
        print(f"peak RSS: failed ({rss['error']})")
    else:
        print(f"10 km at 2000 km/h ({rss['n_steps']} steps, {rss['wall_s']:.1f} s): peak RSS "
              f"{rss['peak_kib'] / 1024:.0f} MiB (before the crossing {rss['base_kib'] / 1024:.0f}"
              f" MiB); sweep estimate {rss['estimate_bytes'] / 2**20:.0f} MiB")
    print(f"bench_sweep: done; {uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
