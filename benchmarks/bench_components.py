"""Cost of issue 19's model components: each on and off, same process, same track.

Case: ``kisilowski2020`` 3d capsule, 24 x 25 m spans with 3 vertical modes per span,
German low-interference irregularity (seed 1), the default run at 2000 km/h (625 m,
``simulate()`` on the fused compiled path, default step, warm compile cache).  Rows:

* ``plain``      - linear magnets, laterally rigid simply supported spans (the model
  before issue 19: ``transverse_modes_per_span=0``);
* ``3d``         - the 3-D guideway (3 lateral-bending and 3 torsion modes per span);
* ``eds``        - the SC-EDS primary (``magnets="eds"``; the seed-000 set with the ``[eds]``
  section of the EDS tests: design speed 1000 km/h, characteristic speed 10 m/s, wheel gap
  2 mm, wheels 5e9 N/m / 4e6 N s/m) on laterally rigid spans;
* ``3d+eds``     - both (the issue's requirement: within 2x the plain crossing);
* ``3d+bearings`` - the 3-D guideway on elastic vertical (6e8 N/m, 1e6 N s/m) and lateral
  (5e8 N/m, 1e6 N s/m) bearings;
* ``all``        - 3-D guideway, EDS and both bearings;
* ``eds-pitch``, ``3d+eds-pitch``, ``all-pitch`` - the same with the EDS lift decay of
  krri2021_full's 3.23 m coil pitch (:data:`EDS_PITCH`): with Table 1's stiff primary the
  EDS circuits ring at 9e4 rad/s at 2000 km/h and the stable step is 20x shorter.

With ``--reference`` every case is also built with the kernel of the reference formulation
(``<case>/ref``: ``HLDESIGN_NO_HOIST=1``, the parameter-only subexpressions evaluated at every
step, as before the hoisting; the same numbers bit for bit), timed in the same interleaved
loop; ``--base`` names the row the ratios are taken to (default: the first).

Per row: states, the step chosen (from the spectral radius), steps, wall and CPU time of
``simulate`` (minimum over ``--repeats``, the cases interleaved so the machine's load hits
them alike), the ratio to ``plain``, and the peak Python heap of one run (``tracemalloc``,
numpy arrays included).  The process's peak RSS is printed at the end (it is monotonic, so
it is the largest case's, plus the compiled kernels).

Run ``python benchmarks/bench_components.py [--repeats N] [--speed KMH] [--cases a,b]
[--reference] [--base ROW]``.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import time
import tracemalloc

from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate

#: The ``[eds]`` section the EDS tests add to the seed-000 set (tests/test_eds_speed_profile.py).
EDS = {"eds.design_speed": 1000 / 3.6, "eds.characteristic_speed": 10.0, "eds.wheel_gap": 0.002,
       "eds.wheel_stiffness": 5.0e9, "eds.wheel_damping": 4.0e6}
#: The EDS lift decays as exp(-2 k u) with k = k_set / (2 F0) (docs/model.md "SC-EDS primary"),
#: and its circuits ring at omega = k v: with Table 1's primary stiffness (2.95e7 N/m per
#: set, F0 = 90.7 kN) k = 162 1/m, a 3.9 cm coil pitch, and omega = 9e4 rad/s at 2000 km/h,
#: which sets the step.  ``*-pitch`` cases use krri2021_full's k = 1.944 1/m (3.23 m pitch,
#: seed 001): primary.vertical_stiffness = 2 sides x 2 F0 k per frame.
F0_KISILOWSKI = 9.81 * (15000.0 / 2 + 11000.0) / 2  # N per magnet set, 3d (m_c/2 + m_f) g / 2
EDS_PITCH = {**EDS, "primary.vertical_stiffness": 2 * 2 * F0_KISILOWSKI * 1.944}
BEARINGS = {"guideway.bearing_stiffness": 6e8, "guideway.bearing_damping": 1e6,
            "guideway.lateral_bearing_stiffness": 5e8, "guideway.lateral_bearing_damping": 1e6}

#: name -> (transverse modes per span, magnets, parameter overrides)
CASES = {
    "plain": (0, "linear", {}),
    "3d": (3, "linear", {}),
    "eds": (0, "eds", EDS),
    "3d+eds": (3, "eds", EDS),
    "3d+bearings": (3, "linear", BEARINGS),
    "all": (3, "eds", {**EDS, **BEARINGS}),
    "eds-pitch": (0, "eds", EDS_PITCH),
    "3d+eds-pitch": (3, "eds", EDS_PITCH),
    "all-pitch": (3, "eds", {**EDS_PITCH, **BEARINGS}),
}


def _setup(name: str, speed_kmh: float):
    case, _, variant = name.partition("/")
    n_t, magnets, over = CASES[case]
    ps = load_parameter_set("kisilowski2020", over)
    model = build_capsule_model(ps, layout="3d", magnets=magnets, transverse_modes_per_span=n_t)
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    before = os.environ.get("HLDESIGN_NO_HOIST")
    if variant == "ref":  # this model's simulator: the kernel without hoisting
        os.environ["HLDESIGN_NO_HOIST"] = "1"
    try:
        res = simulate(model, kmh(speed_kmh), irr)  # compile / load the cached kernel
    finally:
        if before is None:
            os.environ.pop("HLDESIGN_NO_HOIST", None)
        else:
            os.environ["HLDESIGN_NO_HOIST"] = before
    return model, irr, res


def run_cases(names, speed_kmh: float, repeats: int) -> list:
    """Time and memory of one default crossing per case name (:data:`CASES`; ``<case>/ref``:
    the reference kernel without hoisting).

    Returns one dict per case: states, ``dt_s``, steps, ``wall_s`` / ``cpu_s`` (minimum over
    the repeats), ``integration_s`` (the fused kernel, minimum), ``peak_mb`` (tracemalloc) and the
    peak gaps [m] (so a case that blew up or touched is visible).
    """
    setups = [_setup(n, speed_kmh) for n in names]
    best = [[math.inf, math.inf, math.inf] for _ in names]
    for _ in range(repeats):
        for j, (model, irr, _) in enumerate(setups):
            t0, c0 = time.perf_counter(), time.process_time()
            r = simulate(model, kmh(speed_kmh), irr)
            best[j][0] = min(best[j][0], time.perf_counter() - t0)
            best[j][1] = min(best[j][1], time.process_time() - c0)
            best[j][2] = min(best[j][2], r.metadata.get("timing_s", {}).get("integration",
                                                                            math.nan))
    rows = []
    for n, (model, irr, res), (wall, cpu, kernel) in zip(names, setups, best):
        tracemalloc.start()
        simulate(model, kmh(speed_kmh), irr)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        gaps = {d: max(float(abs(res[c]).max()) for c in res.channels
                       if c.startswith(f"gap_{d}_")) for d in ("vertical", "lateral")}
        rows.append({"case": n, "states": model.nx, "dt_s": float(res.metadata["dt_s"]),
                     "steps": int(res.metadata["n_steps"]), "wall_s": wall, "cpu_s": cpu,
                     "integration_s": kernel, "peak_mb": peak / 1e6,
                     "gap_v_mm": 1e3 * gaps["vertical"], "gap_l_mm": 1e3 * gaps["lateral"]})
    return rows


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--speed", type=float, default=2000.0, help="speed [km/h]")
    ap.add_argument("--cases", default=",".join(CASES),
                    help=f"cases to time, comma-separated (first is the base; {', '.join(CASES)})")
    ap.add_argument("--reference", action="store_true",
                    help="also time every case with the reference kernel (no hoisting)")
    ap.add_argument("--base", default=None, help="row the ratios are taken to (default: first)")
    a = ap.parse_args(argv)
    names = [n.strip() for n in a.cases.split(",")]
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"--cases: unknown case {unknown[0]!r}; one of {', '.join(CASES)}")
    if a.reference:
        names = [v for n in names for v in (f"{n}/ref", n)]
    base = a.base or names[0]
    if base not in names:
        ap.error(f"--base: {base!r} is not one of the rows {', '.join(names)}")
    load0 = _load()
    rows = run_cases(names, a.speed, a.repeats)
    b = rows[names.index(base)]
    base_w, base_c = b["wall_s"], b["cpu_s"]
    print(f"ratios to {base}; load average before / after: {load0} / {_load()}")
    print(f"{'case':>16} {'states':>6} {'dt [s]':>9} {'steps':>6} {'wall [s]':>9} "
          f"{'cpu [s]':>8} {'kernel':>7} {'x wall':>7} {'x cpu':>6} {'heap MB':>8} "
          f"{'gap v mm':>8} {'gap l mm':>8}")
    for r in rows:
        print(f"{r['case']:>16} {r['states']:>6} {r['dt_s']:>9.3g} {r['steps']:>6} "
              f"{r['wall_s']:>9.3f} {r['cpu_s']:>8.3f} {r['integration_s']:>7.3f} "
              f"{r['wall_s'] / base_w:>7.2f} {r['cpu_s'] / base_c:>6.2f} {r['peak_mb']:>8.1f} "
              f"{r['gap_v_mm']:>8.3f} {r['gap_l_mm']:>8.3f}")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of the process: {rss:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
