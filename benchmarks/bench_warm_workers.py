"""Warm workers: sweep throughput with and without start-up (issue 26, item 4).

Case: ``hldesign sweep`` of the default crossing (``kisilowski2020`` 3d capsule, 625 m
at 2000 km/h, German low, a new seed per crossing) into a Zarr store, on 2 local
workers (``"processes"`` and a Dask LocalCluster).  Per executor two runs on fresh
workers, one after the other:

* ``cold``: ``run_sweep(..., warm=False)``: every worker pays its imports, the model
  build and the compile-cache read on its first task;
* ``warm``: :meth:`~hldesign.execution.Executor.warm` with the first crossing
  (:func:`hldesign.sweep.task.warm_worker`) before the sweep (``run_sweep``'s default).

Columns: executor start (``make_executor``), warm-up, time from the start of the clock
(before ``make_executor``) to the first finished record, the whole run, and crossings
per second with the start-up (from before ``make_executor``) and without it (from the
moment the executor, warmed or not, is ready).  Same machine, same process, runs one
after another (the machine is shared: ``uptime`` before and after).

Run ``python benchmarks/bench_warm_workers.py [--crossings 60] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def one(kind, workers, n, seed, folder, warm):
    from hldesign.execution import make_executor
    from hldesign.sweep import SweepDefinition, plan_sweep, run_sweep
    from hldesign.sweep.task import warm_worker

    d = SweepDefinition(speeds_kmh=(2000.0,), tracks=("german-low",), realisations=n,
                        seed=seed, name="warm-bench").validated()
    plan = plan_sweep(d)
    first = []
    t0 = time.perf_counter()
    ex = make_executor(kind, workers=workers)
    t_start = time.perf_counter() - t0
    t_warm = ex.warm(warm_worker, plan.tasks[0]) if warm else 0.0
    ready = time.perf_counter()
    try:
        out = run_sweep(d, Path(folder) / f"{kind}-{seed}.zarr", executor=ex, plan=plan,
                        warm=False,
                        on_record=lambda r: first or first.append(time.perf_counter()))
    finally:
        ex.close()
    end = time.perf_counter()
    assert out.n_run == n, out
    return {"start": t_start, "warm": t_warm, "first": first[0] - t0, "total": end - t0,
            "rate_with": n / (end - t0), "rate_without": n / (end - ready)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crossings", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    print(uptime())
    print(f"{args.crossings} crossings, {args.workers} workers")
    print(f"{'executor':<10} {'run':<5} {'start [s]':>9} {'warm [s]':>9} {'1st rec [s]':>12} "
          f"{'total [s]':>10} {'/s with start':>14} {'/s without':>11}")
    with tempfile.TemporaryDirectory() as folder:
        seed = 1000
        for kind in ("processes", "dask"):
            for warm in (False, True):
                seed += 1
                r = one(kind, args.workers, args.crossings, seed, folder, warm)
                print(f"{kind:<10} {'warm' if warm else 'cold':<5} {r['start']:>9.2f} "
                      f"{r['warm']:>9.2f} {r['first']:>12.2f} {r['total']:>10.2f} "
                      f"{r['rate_with']:>14.1f} {r['rate_without']:>11.1f}")
    print(uptime())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
