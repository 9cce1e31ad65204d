"""Cost of the 3-D guideway (issue 19 item 1): one crossing with lateral bending and torsion on/off.

Case: ``kisilowski2020`` 3d capsule, linear magnets, 24 x 25 m spans with 3
vertical modes per span, German low-interference irregularity (seed 1), the
default run at 2000 km/h (625 m, ``simulate()`` on the fused compiled path,
default step).  Rows: ``transverse_modes_per_span`` = 0 (laterally rigid spans,
the model before issue 19), 1, 2 and 3 (the default: as many lateral and
torsion modes as vertical ones).  Per row: states, the step chosen (from the
spectral radius), wall time of ``simulate`` with a warm compile cache (minimum
over ``--repeats``), the fused kernel's integration time, and the peak Python
heap of the run (``tracemalloc``: numpy arrays included).

Run ``python benchmarks/bench_guideway3d.py [--repeats N] [--speed KMH]``.
"""

from __future__ import annotations

import argparse
import math
import time
import tracemalloc

from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate


def run_case(n_transverse: int, speed_kmh: float, repeats: int) -> dict:
    """Time and memory of one default crossing with ``n_transverse`` lateral/torsion modes."""
    model = build_capsule_model("kisilowski2020", layout="3d",
                                transverse_modes_per_span=n_transverse)
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    res = simulate(model, kmh(speed_kmh), irr)  # compile / load the cached kernel
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = simulate(model, kmh(speed_kmh), irr)
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    simulate(model, kmh(speed_kmh), irr)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"transverse_modes": n_transverse, "states": model.nx,
            "dt_s": res.metadata.get("dt_s", float(res.t[1] - res.t[0])),
            "steps": res.t.size - 1, "wall_s": best,
            "integration_s": res.metadata.get("timing_s", {}).get("integration", float("nan")),
            "peak_mb": peak / 1e6}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--speed", type=float, default=2000.0, help="speed [km/h]")
    ap.add_argument("--modes", default="0,1,2,3",
                    help="transverse modes per span to time, comma-separated")
    a = ap.parse_args(argv)
    rows = [run_case(int(n), a.speed, a.repeats) for n in a.modes.split(",")]
    base = rows[0]["wall_s"]
    print(f"{'transverse':>10} {'states':>6} {'dt [s]':>9} {'steps':>6} {'wall [s]':>9} "
          f"{'kernel [s]':>10} {'x base':>7} {'peak MB':>8}")
    for r in rows:
        print(f"{r['transverse_modes']:>10} {r['states']:>6} {r['dt_s']:>9.3g} {r['steps']:>6} "
              f"{r['wall_s']:>9.3f} {r['integration_s']:>10.3f} {r['wall_s'] / base:>7.2f} "
              f"{r['peak_mb']:>8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
