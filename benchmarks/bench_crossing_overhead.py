"""Per-crossing overhead of simulate() with and without reuse (issue 26, item 3).

Case: the seed-000 capsule (``kisilowski2020``, 3d, 24 x 25 m flexible spans) crossing
the guideway (625 m) at 2000 km/h on German low-interference track (seed 1, faded in),
at the tuning step dt = 5e-4 s and at the default 1e-4 s.  Two call patterns:

* ``same design``: the same crossing again (a dt study, a re-run);
* ``new design``: one realisation with a new parameter vector per call (the tuning's
  and the verification's repeated crossings of one track with new parameters).

Each row is timed in one process, ``before`` and ``after`` calls alternating:
``before`` emulates the code before the reuse (the samplers built anew, the package
versions read again, the spectral-radius probe's inputs rebuilt), ``after`` is the
code as it is.  Figures: CPU time per call (``time.process_time``, min and median of
``--repeats``), the fused kernel's share (``timing_s["integration"]``) and the ratio.
The results of ``before`` and ``after`` calls are checked bit-identical.

Run ``python benchmarks/bench_crossing_overhead.py [--repeats 15]`` (prints ``uptime``).
"""

from __future__ import annotations

import argparse
import functools
import statistics
import subprocess
import sys
import time

import numpy as np


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)

    from hldesign.irregularity import TrackIrregularity
    from hldesign.model import build_capsule_model
    from hldesign.simulation import kmh, simulate
    from hldesign.simulation import schedule as S

    sm = sys.modules["hldesign.simulation.simulate"]
    print(uptime())
    model = build_capsule_model("kisilowski2020")
    v = kmh(2000.0)
    irr = TrackIrregularity.from_psd("low", seed=1)
    name = "primary.vertical_stiffness"
    k0 = model.parameter_values[model.parameter_index(name)]
    points = S.SAMPLER_CACHE_POINTS

    def before_state():
        S.SAMPLER_CACHE_POINTS = -1
        sm._VERSIONS_CACHE.clear()
        for entry in sm._RADIUS_CACHE.values():
            for key in [k for k in entry[1] if k[0] == "inputs"]:
                del entry[1][key]

    def after_state():
        S.SAMPLER_CACHE_POINTS = points

    def new_design(pattern, dt, j):
        """The parameters of call ``j``: new for every call with a new design."""
        if pattern != "new design":
            return None
        return {name: k0 * (1.0 + 1e-4 * j + (dt == 1e-4) * 0.05)}

    def call(dt, design):
        t0 = time.process_time()
        r = simulate(model, v, irr, dt=dt, parameters=design)
        return time.process_time() - t0, r

    print(f"{'dt [s]':>8} {'pattern':<12} {'before [ms]':>12} {'after [ms]':>11} "
          f"{'kernel wall':>12} {'before/after':>13}   (CPU per call: min / median)")
    for dt in (5e-4, 1e-4):
        for pattern in ("same design", "new design"):
            tb, ta, tk = [], [], []
            for i in range(args.repeats + 1):
                design = functools.partial(new_design, pattern, dt)
                before_state()
                b, rb = call(dt, design(2 * i))
                after_state()
                a, ra = call(dt, design(2 * i + 1))
                if i == 0:  # the first round builds and compiles; check bit-identity
                    before_state()
                    rb = simulate(model, v, irr, dt=dt, parameters=design(2 * i + 1))
                    after_state()
                    for ch in ra.channels:
                        assert np.array_equal(rb[ch], ra[ch]), ch
                    assert np.array_equal(rb.span_peak_deflection, ra.span_peak_deflection)
                    continue
                tb.append(b)
                ta.append(a)
                tk.append(ra.metadata["timing_s"]["integration"])
            mb, ma = min(tb), min(ta)
            print(f"{dt:>8.0e} {pattern:<12} {1e3 * mb:>5.1f} / {1e3 * statistics.median(tb):>5.1f}"
                  f" {1e3 * ma:>4.1f} / {1e3 * statistics.median(ta):>4.1f}"
                  f" {1e3 * min(tk):>12.2f} {mb / ma:>13.2f}")
    print(uptime())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
