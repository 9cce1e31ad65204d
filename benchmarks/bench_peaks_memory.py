"""Peak RSS of ``record="peaks"`` runs against their length (issue 26, item 5).

Case: the seed-000 capsule (``kisilowski2020``, 3d, flexible spans) at 2000 km/h on
German low-interference track (seed 1), the automatic step (1e-4 s), ``record="peaks"``
with the default ``chunk_steps`` (20 000), over 625 m (the guideway), 10 km and 40 km.  Each row
is one fresh process (peak RSS is a process's high-water mark): the model is built, a
30 m run compiles and warms everything, then the measured run.  Columns: RSS before the
measured run and its peak (``ru_maxrss``), the traced Python/numpy peak of the run
(tracemalloc) and the run's CPU time.  Variants:

* ``whole-range samplers``: the track sampled over the whole run at once (the code
  before the block samplers, emulated by patching ``_BlockSamplers`` in the process);
* ``block samplers``: the default (kept histories: the car-body accelerations, the
  time axis and the motion channels, 8 bytes per step each);
* ``histories=False``: statistics and span peaks only (and with ``chunk_steps=11250``,
  the 625 m run's steps: the same block buffers at every length).

The block-sampler runs' statistics are checked against the whole-range run's (1e-12 of
each channel's peak).  A run longer than one chunk holds chunk-sized buffers (20 000
steps: 1.1 km of track) where the 625 m run holds 11 250 steps: the flat level from
10 km on is what does not depend on the distance.

Run ``python benchmarks/bench_peaks_memory.py`` (prints ``uptime``; ~1-2 min).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

RUN = r"""
import json, resource, sys, time, tracemalloc
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate
sm = sys.modules["hldesign.simulation.simulate"]
variant, distance = sys.argv[1], float(sys.argv[2])
if variant == "whole":
    sm._BlockSamplers.__call__ = lambda self, a, b: sm._samplers(self.model, self.plan,
                                                                 self.irregularity)
kw = {"histories": False} if variant.startswith("bare") else {}
if variant == "bare-chunk":  # blocks of the 625 m run's 11 250 steps
    kw["chunk_steps"] = 11250
model = build_capsule_model("kisilowski2020")
irr = TrackIrregularity.from_psd("low", seed=1)
simulate(model, kmh(2000.0), irr, distance=30.0, record="peaks", **kw)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
trace = len(sys.argv) > 3
if trace:
    tracemalloc.start()
t0 = time.process_time()
r = simulate(model, kmh(2000.0), irr, distance=distance, record="peaks", **kw)
cpu = time.process_time() - t0
traced = tracemalloc.get_traced_memory()[1] / 2**20 if trace else None
print(json.dumps({"rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "before_mib": base, "traced_mib": traced, "cpu_s": cpu,
                  "steps": r.metadata["n_steps"], "statistics": r.statistics}))
"""


def run(variant, distance, trace=False):
    env = dict(os.environ)
    args = [sys.executable, "-c", RUN, variant, str(distance)] + (["trace"] if trace else [])
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _worst(a, b) -> float:
    """Largest difference of two runs' statistics relative to each channel's peak
    (``mean`` of a zero-mean channel has no relative accuracy of its own)."""
    worst = 0.0
    for name, st in b.items():
        scale = max(abs(st["abs_max"]), 1e-300)
        for key in ("max", "min", "abs_max", "mean", "rms"):
            worst = max(worst, abs(a[name][key] - st[key]) / scale)
    return worst


def main() -> int:
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(f"{'variant':<22} {'distance':>9} {'steps':>8} {'RSS before':>11} {'RSS peak':>9} "
          f"{'run adds':>9} {'traced':>8} {'CPU [s]':>8}   [MiB]")
    rows = {}
    for variant, label in (("whole", "whole-range samplers"), ("blocks", "block samplers"),
                           ("bare", "histories=False"),
                           ("bare-chunk", "  and chunk_steps 11250")):
        for distance in (625.0, 10000.0, 40000.0):
            if variant == "whole" and distance == 10000.0:
                continue
            r = run(variant, distance)
            t = run(variant, distance, trace=True)
            rows[variant, distance] = r
            print(f"{label:<22} {distance:>7.0f} m {r['steps']:>8} {r['before_mib']:>11.1f} "
                  f"{r['rss_mib']:>9.1f} {r['rss_mib'] - r['before_mib']:>9.1f} "
                  f"{t['traced_mib']:>8.1f} {r['cpu_s']:>8.2f}")
    for variant in ("blocks", "bare", "bare-chunk"):
        worst = _worst(rows[variant, 40000.0]["statistics"], rows["whole", 40000.0]["statistics"])
        a, b = rows[variant, 625.0]["rss_mib"], rows[variant, 40000.0]["rss_mib"]
        c = rows[variant, 10000.0]["rss_mib"]
        print(f"{variant}: RSS 40 km / 625 m = {b / a:.3f}, 40 km / 10 km = {b / c:.3f}; "
              f"statistics vs whole-range samplers at 40 km: {worst:.1e} of the peaks")
        assert worst <= 1e-12, worst
    print(subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
