"""Cost of the 3-D guideway (issue 19 item 1): one crossing with lateral bending and torsion on/off.

Case: ``kisilowski2020`` 3d capsule, linear magnets, 24 x 25 m spans with 3
vertical modes per span, German low-interference irregularity (seed 1), the
default run at 2000 km/h (625 m, ``simulate()`` on the fused compiled path,
default step).  Rows: ``transverse_modes_per_span`` = 0 (laterally rigid spans,
the model before issue 19), 1, 2 and 3 (the default: as many lateral and
torsion modes as vertical ones).  Per row: states, the step chosen (from the
spectral radius), wall and CPU time of ``simulate`` with a warm compile cache
(minimum over ``--repeats``, the cases interleaved so the machine's load hits
them alike), and the peak Python heap of the run (``tracemalloc``: numpy arrays
included).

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


def _setup(n_transverse: int, speed_kmh: float):
    model = build_capsule_model("kisilowski2020", layout="3d",
                                transverse_modes_per_span=n_transverse)
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    res = simulate(model, kmh(speed_kmh), irr)  # compile / load the cached kernel
    return model, irr, res


def run_cases(modes, speed_kmh: float, repeats: int) -> list:
    """Time and memory of one default crossing per entry of ``modes`` (transverse modes).

    The cases are interleaved within each repeat (the machine's load then affects them
    alike); the minimum wall and CPU (``time.process_time``) times are kept.
    """
    setups = [_setup(n, speed_kmh) for n in modes]
    best = [[math.inf, math.inf] for _ in modes]
    for _ in range(repeats):
        for j, (model, irr, _) in enumerate(setups):
            t0, c0 = time.perf_counter(), time.process_time()
            simulate(model, kmh(speed_kmh), irr)
            best[j][0] = min(best[j][0], time.perf_counter() - t0)
            best[j][1] = min(best[j][1], time.process_time() - c0)
    rows = []
    for n, (model, irr, res), (wall, cpu) in zip(modes, setups, best):
        tracemalloc.start()
        simulate(model, kmh(speed_kmh), irr)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        rows.append({"transverse_modes": n, "states": model.nx,
                     "dt_s": res.metadata.get("dt_s", float(res.t[1] - res.t[0])),
                     "steps": res.t.size - 1, "wall_s": wall, "cpu_s": cpu,
                     "integration_s": res.metadata.get("timing_s", {}).get("integration",
                                                                           float("nan")),
                     "peak_mb": peak / 1e6})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--speed", type=float, default=2000.0, help="speed [km/h]")
    ap.add_argument("--modes", default="0,1,2,3",
                    help="transverse modes per span to time, comma-separated")
    a = ap.parse_args(argv)
    rows = run_cases([int(n) for n in a.modes.split(",")], a.speed, a.repeats)
    base_w, base_c = rows[0]["wall_s"], rows[0]["cpu_s"]
    print(f"{'transverse':>10} {'states':>6} {'dt [s]':>9} {'steps':>6} {'wall [s]':>9} "
          f"{'cpu [s]':>8} {'x wall':>7} {'x cpu':>6} {'peak MB':>8}")
    for r in rows:
        print(f"{r['transverse_modes']:>10} {r['states']:>6} {r['dt_s']:>9.3g} {r['steps']:>6} "
              f"{r['wall_s']:>9.3f} {r['cpu_s']:>8.3f} {r['wall_s'] / base_w:>7.2f} "
              f"{r['cpu_s'] / base_c:>6.2f} {r['peak_mb']:>8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
