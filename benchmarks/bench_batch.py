"""Batched crossings against one at a time (issue 26, item 1), side by side in one process.

Case: the seed-000 capsule (``kisilowski2020``, 3d, 24 x 25 m flexible spans, 3 modes,
linear magnets) over the guideway (the default run, 625 m) at 2000 km/h, dt = 1e-4 s
(11 250 steps), German low-interference track, a new realisation per crossing
(``TrackIrregularity.from_psd("low", seed=...)``, synthesis included).  Rows, each the
minimum over ``--repeats`` rounds, one-at-a-time and batched alternating in every round:

* ``kernel``: the compiled loop alone on ready plans -- ``crossing.run_crossing`` once
  per track against one ``BatchKernel.run`` of all lanes (same tracks); the achieved
  GFLOP/s counts the step-and-output Function's operations (``batch.flops_per_step``)
  times steps times lanes, against a measured single-core peak (numpy dgemm, 2000 x 2000,
  BLAS pinned to one thread);
* ``simulate``: ``simulate()`` per new track against ``simulate_batch`` of the same
  number of new tracks (each round new seeds: no sampler reuse), crossings per second
  of wall clock and of the process's CPU time (the machine is shared);
* ``--verify N``: ``design.verify.monte_carlo`` of the nominal design (default problem,
  sample constraint, serial executor), ``N`` crossings per speed, tasks of one crossing
  against tasks of ``--lanes`` (results checked identical).

Both paths' results are checked bit-identical first.  Run
``python benchmarks/bench_batch.py [--repeats 7] [--lanes 8]`` (prints ``uptime``; the
machine is shared: only the ratios of one run mean something).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: one core
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import functools  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def dgemm_peak(n: int = 2000, repeats: int = 5) -> float:
    """Single-thread dgemm rate [GFLOP/s] (minimum time of ``repeats``)."""
    a, b = np.random.default_rng(0).standard_normal((2, n, n))
    a @ b
    best = min(_timed(lambda: a @ b) for _ in range(repeats))
    return 2.0 * n**3 / best / 1e9


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def verify_rows(n: int, repeats: int, lanes: int) -> None:
    """``monte_carlo`` of the nominal design (default problem, sample constraint, serial),
    ``n`` unseen crossings per speed: tasks of one crossing (``batch.LANES = 1``, the code
    before) against tasks of ``lanes``; the per-crossing results are checked equal."""
    from hldesign.design import TuningProblem
    from hldesign.design.verify import monte_carlo
    from hldesign.simulation import batch

    pr = TuningProblem(constraint="sample")
    t = {1: [], lanes: []}
    out = {}
    for _ in range(repeats):
        for k in (1, lanes):
            batch.LANES = k
            t0 = time.perf_counter()
            out[k] = monte_carlo({}, pr, n=n, dt=1e-4, executor="serial")
            t[k].append(time.perf_counter() - t0)
    batch.LANES = lanes
    same = all(a["worst_ratio"] == b["worst_ratio"] and a["comfort_mean"] == b["comfort_mean"]
               for a, b in zip(out[1]["speeds"], out[lanes]["speeds"]))
    m = n * len(out[1]["speeds"])
    a, b = min(t[1]), min(t[lanes])
    print(f"{'verify monte_carlo [crossings/s]':<34}{m / a:>15.1f}{m / b:>12.1f}{a / b:>8.2f}"
          f"   ({m} crossings, {', '.join(s['label'] for s in out[1]['speeds'])}; "
          f"results {'identical' if same else 'DIFFER'})")


def _timed_cpu(fn) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of ``fn()`` (the process's CPU time: less sensitive to the
    other engineers' load than the wall clock)."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def identity_row(model, v, dt, tracks, R):
    """Both paths on the same tracks: the largest relative difference of every channel."""
    from hldesign.simulation import batch, simulate

    one = [simulate(model, v, t, dt=dt) for t in tracks]
    many = batch.simulate_batch(model, v, tracks, dt=dt, lanes=R)
    worst = 0.0
    for a, b in zip(one, many):
        assert b.metadata["batch_lanes"] == R, b.metadata["batch_lanes"]
        for ch in a.channels:
            if not np.array_equal(a[ch], b[ch]):
                worst = max(worst, float(np.max(np.abs(a[ch] - b[ch]))
                                         / max(float(np.max(np.abs(a[ch]))), 1e-300)))
    print(f"{R} crossings, batched vs one at a time: largest relative difference {worst:.1e}"
          f" ({'bit-identical' if worst == 0 else 'differs'})")
    return one[0].metadata


def _ready_plans(model, v, dt, tracks, md):
    """Crossing plans, samplers and parameters of the tracks (the kernels' inputs)."""
    from hldesign.simulation import batch, crossing
    from hldesign.simulation.schedule import grid_step, make_samplers, track_range

    n, x0pos = md["n_steps"], md["start_position_m"]
    sm = batch._simulate_module()
    sim = sm._simulator(model, "rk4", dt, None)
    lo, hi = track_range(model, x0pos, x0pos + v * dt * n)
    smp = [make_samplers(sm.faded_irregularity(model, t, x0pos)[0], lo, hi, grid_step(t))
           for t in tracks]
    plans = [crossing.plan_for(sim, model, v, dt, x0pos, s) for s in smp]
    return sim, smp, plans, model.parameter_vector(None)


def kernel_rows(model, v, dt, tracks, md, R, repeats):
    """The compiled loops alone on ready plans, and their achieved GFLOP/s."""
    from hldesign.simulation import batch, crossing

    n = md["n_steps"]
    sim, smp, plans, p = _ready_plans(model, v, dt, tracks, md)
    bufs = (np.empty((model.nx, n)), np.empty((max(sim.nd, 1), n)),
            np.empty(n + 1, dtype=np.int64), np.empty((sim.ny, n + 1)))
    kern = batch.kernel(model, dt, R)
    coefs, keep = batch.interleaved_coefficients(smp, R)
    P = np.ascontiguousarray(np.repeat(p[:, None], R, axis=1))
    D = np.empty((R, max(kern.nd, 1), n))
    Y = np.empty((R, kern.ny, n + 1))
    n0 = np.empty(n + 1, dtype=np.int64)

    def scalar_kernels():
        for pl in plans:
            crossing.run_crossing(sim, pl, np.zeros(model.nx), p, 0, *bufs)

    def batch_kernel():
        kern.run(plans[0], coefs, np.zeros((model.nx, R)), P, n, D, Y, n0)

    ts, tb = [], []
    for _ in range(repeats):
        ts.append(_timed(scalar_kernels))
        tb.append(_timed(batch_kernel))
    ks, kb = min(ts), min(tb)
    peak = dgemm_peak()
    gf = lambda t: kern.flops * n * R / t / 1e9  # noqa: E731
    print(f"flops per step and lane (step + outputs): {kern.flops}; "
          f"vectorised lane loop: {kern.vectorised}; flags {' '.join(kern.flags)}")
    print(f"single-core dgemm peak: {peak:.1f} GFLOP/s")
    print(f"{'row':<34}{'one at a time':>15}{'batched':>12}{'ratio':>8}")
    print(f"{'kernel, ' + str(R) + ' crossings [ms]':<34}{1e3 * ks:>15.1f}{1e3 * kb:>12.1f}"
          f"{ks / kb:>8.2f}")
    print(f"{'  per crossing [ms]':<34}{1e3 * ks / R:>15.2f}{1e3 * kb / R:>12.2f}")
    print(f"{'  achieved GFLOP/s':<34}{gf(ks):>15.2f}{gf(kb):>12.2f}"
          f"   ({100 * gf(ks) / peak:.0f} % / {100 * gf(kb) / peak:.0f} % of dgemm)")
    del keep


def _one_at_a_time(model, v, tracks, dt):
    from hldesign.simulation import simulate

    return [simulate(model, v, x, dt=dt) for x in tracks]


def simulate_rows(model, v, dt, R, repeats):
    """``simulate()`` per new track against ``simulate_batch`` of as many new tracks
    (new seeds every round: no sampler reuse), wall clock and process CPU time."""
    from hldesign.irregularity import TrackIrregularity
    from hldesign.simulation import batch

    seed = 1000
    t = {"one": [], "batch": []}
    for _ in range(repeats):
        new = [TrackIrregularity.from_psd("low", seed=seed + i) for i in range(R)]
        t["one"].append(_timed_cpu(functools.partial(_one_at_a_time, model, v, new, dt)))
        new = [TrackIrregularity.from_psd("low", seed=seed + R + i) for i in range(R)]
        t["batch"].append(_timed_cpu(functools.partial(batch.simulate_batch, model, v, new,
                                                       dt=dt, lanes=R)))
        seed += 2 * R
    for k, label in ((0, "wall"), (1, "CPU")):
        ss, sb = min(x[k] for x in t["one"]), min(x[k] for x in t["batch"])
        print(f"{'simulate, new track [1/s, ' + label + ']':<34}{R / ss:>15.1f}{R / sb:>12.1f}"
              f"{ss / sb:>8.2f}")
        print(f"{'  per crossing [ms]':<34}{1e3 * ss / R:>15.2f}{1e3 * sb / R:>12.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--lanes", type=int, default=8)
    ap.add_argument("--verify", type=int, default=0,
                    help="also time monte_carlo with this many crossings per speed")
    ap.add_argument("--repeats-verify", type=int, default=2)
    args = ap.parse_args(argv)
    R = args.lanes

    from hldesign.irregularity import TrackIrregularity
    from hldesign.model import build_capsule_model
    from hldesign.simulation import kmh

    print(uptime())
    model = build_capsule_model("kisilowski2020")
    v, dt = kmh(2000.0), 1e-4
    tracks = [TrackIrregularity.from_psd("low", seed=10 + i) for i in range(R)]
    md = identity_row(model, v, dt, tracks, R)  # warm-up and the bit-identity check
    kernel_rows(model, v, dt, tracks, md, R, args.repeats)
    simulate_rows(model, v, dt, R, args.repeats)
    if args.verify:
        verify_rows(args.verify, args.repeats_verify, R)
    print(uptime())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
