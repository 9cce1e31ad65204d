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
loop; with ``--per-set`` every case with transverse modes also as ``<case>/perset``: the
3-D guideway's magnet forces and track rates assembled set by set through each gap, as
before the per-frame assembly (``FlexibleGuideway.assembles_loads`` off while the model is
built; the same equations, other rounding); ``--base`` names the row the ratios are taken
to (default: the first).  ``--alone`` also times every row in a fresh process of
its own (one model crossing again and again, as a tuning or a sweep does: one
unmeasured crossing, then ``--repeats``) and reports the page faults per crossing: glibc
returns freed heap to the system when more than twice the largest freed block is free,
and a crossing that frees more than that each time pays fresh pages on the next (in the
interleaved loop the rows share one heap, whose history hides this).

BLAS and OpenMP run one thread, as in the command line and the executors' workers
(``hldesign.cli.main``, ``executors.worker.SINGLE_THREAD_ENV``), unless the variables are set.

Per row: states, the step chosen (from the spectral radius), steps, wall and CPU time of
``simulate`` (minimum over ``--repeats``, the cases interleaved so the machine's load hits
them alike), the ratio to ``plain``, and the peak Python heap of one run (``tracemalloc``,
numpy arrays included).  The process's peak RSS is printed at the end (it is monotonic, so
it is the largest case's, plus the compiled kernels).

Run ``python benchmarks/bench_components.py [--repeats N] [--speed KMH] [--cases a,b]
[--reference] [--per-set] [--alone] [--base ROW]``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import resource
import subprocess
import sys
import time
import tracemalloc

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy: as hldesign.cli.main does

from hldesign.irregularity import TrackIrregularity  # noqa: E402
from hldesign.model import build_capsule_model  # noqa: E402
from hldesign.parameters import load_parameter_set  # noqa: E402
from hldesign.simulation import kmh, simulate  # noqa: E402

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


@contextlib.contextmanager
def _per_set_assembly():
    """Models built inside assemble the 3-D guideway's loads set by set (as before)."""
    from hldesign.model.components.track import FlexibleGuideway

    saved = FlexibleGuideway.assembles_loads
    FlexibleGuideway.assembles_loads = property(lambda self: False)
    try:
        yield
    finally:
        FlexibleGuideway.assembles_loads = saved


def _setup(name: str, speed_kmh: float):
    case, _, variant = name.partition("/")
    n_t, magnets, over = CASES[case]
    ps = load_parameter_set("kisilowski2020", over)
    with _per_set_assembly() if variant == "perset" else contextlib.nullcontext():
        model = build_capsule_model(ps, layout="3d", magnets=magnets,
                                    transverse_modes_per_span=n_t)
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


def _timed(model, irr, speed_kmh: float, best: list) -> None:
    """One crossing; ``best`` = [wall, CPU, kernel] minima [s] updated."""
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(model, kmh(speed_kmh), irr)
    best[0] = min(best[0], time.perf_counter() - t0)
    best[1] = min(best[1], time.process_time() - c0)
    best[2] = min(best[2], r.metadata.get("timing_s", {}).get("integration", math.nan))


def _one(name: str, speed_kmh: float, repeats: int) -> None:
    """Print ``wall cpu faults``: minima [s] and page faults per crossing of ``repeats``
    crossings of row ``name`` in a row (this process: after one unmeasured)."""
    model, irr, _ = _setup(name, speed_kmh)
    simulate(model, kmh(speed_kmh), irr)
    best = [math.inf, math.inf, math.inf]
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(repeats):
        _timed(model, irr, speed_kmh, best)
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / repeats
    print(best[0], best[1], faults)


def run_alone(names, speed_kmh: float, repeats: int, keep_heap: bool = False) -> list:
    """Per row, ``(wall, CPU [s] minima, page faults per crossing)`` of :func:`_one` in a
    fresh process; ``keep_heap``: with glibc's thresholds set as the command line and the
    workers set them (:func:`hldesign._malloc._tune_malloc`)."""
    out = []
    for name in names:
        proc = subprocess.run([sys.executable, __file__, "--one", name, "--repeats",
                               str(repeats), "--speed", str(speed_kmh)]
                              + (["--keep-heap"] if keep_heap else []),
                              capture_output=True, text=True, check=True)
        out.append(tuple(float(v) for v in proc.stdout.split()[-3:]))
    return out


def run_cases(names, speed_kmh: float, repeats: int, alone: bool = False,
              keep_heap: bool = False) -> list:
    """Time and memory of one default crossing per case name (:data:`CASES`; ``<case>/ref``:
    the reference kernel without hoisting; ``<case>/perset``: the per-set assembly).

    Returns one dict per case: states, ``dt_s``, steps, ``wall_s`` / ``cpu_s`` (minimum over
    the repeats), ``integration_s`` (the fused kernel, minimum), ``peak_mb`` (tracemalloc) and the
    peak gaps [m] (so a case that blew up or touched is visible); with ``alone`` also
    ``alone_wall_s``, ``alone_cpu_s`` and ``faults`` (:func:`run_alone`).
    """
    setups = [_setup(n, speed_kmh) for n in names]
    best = [[math.inf, math.inf, math.inf] for _ in names]
    for _ in range(repeats):
        for j, (model, irr, _) in enumerate(setups):
            _timed(model, irr, speed_kmh, best[j])
    blocks = (run_alone(names, speed_kmh, repeats, keep_heap) if alone
              else [None] * len(names))
    rows = []
    for n, (model, irr, res), (wall, cpu, kernel), block in zip(names, setups, best, blocks):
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
        if block is not None:
            rows[-1].update(alone_wall_s=block[0], alone_cpu_s=block[1], faults=block[2])
    return rows


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--speed", type=float, default=2000.0, help="speed [km/h]")
    ap.add_argument("--cases", default=",".join(CASES),
                    help=f"cases to time, comma-separated (first is the base; {', '.join(CASES)})")
    ap.add_argument("--reference", action="store_true",
                    help="also time every case with the reference kernel (no hoisting)")
    ap.add_argument("--per-set", action="store_true",
                    help="also time the 3-D cases with the per-set load assembly")
    ap.add_argument("--alone", action="store_true",
                    help="also time every row in a block of its own (page faults)")
    ap.add_argument("--base", default=None, help="row the ratios are taken to (default: first)")
    ap.add_argument("--keep-heap", action="store_true",
                    help="--alone processes keep freed heap as `hldesign` and its workers do")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # run_alone's child
    a = ap.parse_args(argv)
    if a.one:
        return a, [a.one], a.one
    names = [n.strip() for n in a.cases.split(",")]
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"--cases: unknown case {unknown[0]!r}; one of {', '.join(CASES)}")
    names = [v for n in names
             for v in ([f"{n}/perset"] if a.per_set and CASES[n][0] else [])
             + ([f"{n}/ref"] if a.reference else []) + [n]]
    base = a.base or names[0]
    if base not in names:
        ap.error(f"--base: {base!r} is not one of the rows {', '.join(names)}")
    return a, names, base


def _print(rows, base_row, alone: bool) -> None:
    base_w, base_c = base_row["wall_s"], base_row["cpu_s"]
    print(f"{'case':>18} {'states':>6} {'dt [s]':>9} {'steps':>6} {'wall ms':>8} "
          f"{'cpu ms':>7} {'kernel':>7} {'x wall':>7} {'x cpu':>6} {'heap MB':>8} "
          f"{'gap v mm':>8} {'gap l mm':>8}" + ("  alone: wall ms, cpu ms, x cpu, faults"
                                               if alone else ""))
    for r in rows:
        line = (f"{r['case']:>18} {r['states']:>6} {r['dt_s']:>9.3g} {r['steps']:>6} "
                f"{1e3 * r['wall_s']:>8.2f} {1e3 * r['cpu_s']:>7.2f} "
                f"{1e3 * r['integration_s']:>7.2f} {r['wall_s'] / base_w:>7.2f} "
                f"{r['cpu_s'] / base_c:>6.2f} {r['peak_mb']:>8.1f} "
                f"{r['gap_v_mm']:>8.3f} {r['gap_l_mm']:>8.3f}")
        if alone:
            line += (f"  {1e3 * r['alone_wall_s']:>7.2f} {1e3 * r['alone_cpu_s']:>7.2f} "
                     f"{r['alone_cpu_s'] / base_row['alone_cpu_s']:>5.2f} {r['faults']:>6.0f}")
        print(line)


def main(argv=None) -> int:
    a, names, base = _parse(argv)
    if a.one:
        if a.keep_heap:
            from hldesign._malloc import _tune_malloc

            _tune_malloc(always=True)
        _one(a.one, a.speed, a.repeats)
        return 0
    load0 = _load()
    rows = run_cases(names, a.speed, a.repeats, a.alone, a.keep_heap)
    print(f"ratios to {base}; load average before / after: {load0} / {_load()}")
    _print(rows, rows[names.index(base)], a.alone)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of the process: {rss:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
