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


class _Crossing:
    """The benchmark's crossing and the cache states of ``before`` and ``after``."""

    def __init__(self) -> None:
        from hldesign.irregularity import TrackIrregularity
        from hldesign.model import build_capsule_model
        from hldesign.simulation import kmh, schedule, simulate

        self.simulate, self.schedule = simulate, schedule
        self.sm = sys.modules["hldesign.simulation.simulate"]
        self.model = build_capsule_model("kisilowski2020")
        self.v = kmh(2000.0)
        self.irr = TrackIrregularity.from_psd("low", seed=1)
        self.name = "primary.vertical_stiffness"
        self.k0 = self.model.parameter_values[self.model.parameter_index(self.name)]
        self.points = schedule.SAMPLER_CACHE_POINTS

    def before_state(self) -> None:
        """The code before the reuse: samplers anew, versions read again, probe inputs
        rebuilt."""
        self.schedule.SAMPLER_CACHE_POINTS = -1
        self.sm._VERSIONS_CACHE.clear()
        for entry in self.sm._RADIUS_CACHE.values():
            for key in [k for k in entry[1] if k[0] == "inputs"]:
                del entry[1][key]

    def after_state(self) -> None:
        """The code as it is."""
        self.schedule.SAMPLER_CACHE_POINTS = self.points

    def design(self, pattern: str, dt: float, j: int):
        """The parameters of call ``j``: new for every call with a new design."""
        if pattern != "new design":
            return None
        return {self.name: self.k0 * (1.0 + 1e-4 * j + (dt == 1e-4) * 0.05)}

    def call(self, dt: float, design):
        """CPU time [s] and result of one crossing."""
        t0 = time.process_time()
        r = self.simulate(self.model, self.v, self.irr, dt=dt, parameters=design)
        return time.process_time() - t0, r

    def pair(self, dt: float, design_b, design_a):
        """One ``before`` and one ``after`` call: their CPU times [s] and results."""
        self.before_state()
        b, rb = self.call(dt, design_b)
        self.after_state()
        a, ra = self.call(dt, design_a)
        return b, a, rb, ra

    def check_identical(self, dt: float, design, ra) -> None:
        """``before`` gives the ``after`` result ``ra`` of ``design`` bit for bit."""
        self.before_state()
        rb = self.simulate(self.model, self.v, self.irr, dt=dt, parameters=design)
        self.after_state()
        for ch in ra.channels:
            assert np.array_equal(rb[ch], ra[ch]), ch
        assert np.array_equal(rb.span_peak_deflection, ra.span_peak_deflection)


def _row(case: _Crossing, dt: float, pattern: str, repeats: int) -> str:
    """The printed row of one step and call pattern (the first round, which builds and
    compiles, only checks bit-identity)."""
    design = functools.partial(case.design, pattern, dt)
    _, _, _, ra = case.pair(dt, design(0), design(1))
    case.check_identical(dt, design(1), ra)
    tb, ta, tk = [], [], []
    for i in range(1, repeats + 1):
        b, a, _, ra = case.pair(dt, design(2 * i), design(2 * i + 1))
        tb.append(b)
        ta.append(a)
        tk.append(ra.metadata["timing_s"]["integration"])
    mb, ma = min(tb), min(ta)
    return (f"{dt:>8.0e} {pattern:<12} {1e3 * mb:>5.1f} / {1e3 * statistics.median(tb):>5.1f}"
            f" {1e3 * ma:>4.1f} / {1e3 * statistics.median(ta):>4.1f}"
            f" {1e3 * min(tk):>12.2f} {mb / ma:>13.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    print(uptime())
    case = _Crossing()
    print(f"{'dt [s]':>8} {'pattern':<12} {'before [ms]':>12} {'after [ms]':>11} "
          f"{'kernel wall':>12} {'before/after':>13}   (CPU per call: min / median)")
    for dt in (5e-4, 1e-4):
        for pattern in ("same design", "new design"):
            print(_row(case, dt, pattern, args.repeats))
    print(uptime())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
