"""Cost of a crossing with forward sensitivities against a plain crossing (issue 26, item 2).

Case: the seed-000 capsule (``kisilowski2020``, 3d, 24 x 25 m flexible spans) over the
guideway (625 m) at 2000 km/h, German low-interference track (seed 1, unfaded), at the
tuning step dt = 5e-4 s, the tuning's outputs (the clearance and comfort channels of
``default_channels``), with respect to the first ``n`` of eight suspension parameters
(n = 0, 1, 2, 4, 8).  Timed in one process, the rows alternating, CPU time
(``time.process_time``), minimum of ``--repeats``:

* ``plain``: the plain crossing's compiled loop on the same track and step -- the fused
  kernel ``crossing.run_crossing`` with every output (what ``simulate()`` integrates),
  and, where it is cheaper, the bare step loop on a ready schedule (``Simulator.run``);
* ``SensitivityRun(n).run(p)``: outputs and their exact derivatives.

Printed: milliseconds, the ratio to the plain crossing and the issue's target
``1.5 (1 + n)``; the flops per step of the generated functions (``batch.flops_per_step``).
Runs against any tree that has ``SensitivityRun`` (``PYTHONPATH=/work/main`` for the
code before; n = 0 is skipped where it fails).  The first run compiles (minutes under
load); ``python benchmarks/bench_sensitivity.py [--repeats 9]``.
"""

from __future__ import annotations

import argparse
import subprocess
import time

import numpy as np

PARAMETERS = ["primary.vertical_stiffness", "primary.vertical_damping",
              "secondary.vertical_stiffness", "secondary.vertical_damping",
              "primary.lateral_stiffness", "primary.lateral_damping",
              "secondary.lateral_stiffness", "secondary.lateral_damping"]


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _flops(fn) -> int | None:
    import casadi as ca

    if not fn.is_a("SXFunction"):
        return None
    free = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER, ca.OP_ASSIGN}
    return sum(fn.instruction_id(k) not in free for k in range(fn.n_instructions()))


def _plain_rows(model, v, dt, irr, p):
    """The plain crossing, as the fused kernel and as the step loop on a schedule:
    ``({row: callable}, steps)``."""
    import importlib

    from hldesign.simulation import crossing
    from hldesign.simulation.schedule import build_schedule, grid_step, make_samplers, track_range

    sm = importlib.import_module("hldesign.simulation.simulate")
    start, dist = sm.default_run(model)
    n = int(np.ceil(dist / (v * dt) - 1e-9))
    sim = sm._simulator(model, "rk4", dt, None)
    lo, hi = track_range(model, start, start + v * dt * n)
    plan = crossing.plan_for(sim, model, v, dt, start, make_samplers(irr, lo, hi, grid_step(irr)))
    bufs = (np.empty((model.nx, n)), np.empty((max(sim.nd, 1), n)),
            np.empty(n + 1, dtype=np.int64), np.empty((sim.ny, n + 1)))
    U = np.array(build_schedule(model, v, dt, n, start, irr).packed())
    timed = {"plain kernel": lambda: crossing.run_crossing(sim, plan, np.zeros(model.nx), p,
                                                           0, *bufs),
             "plain step loop": lambda: sim.run(np.zeros(model.nx), U, p)}
    return timed, n


def _sensitivity_row(model, v, irr, dt, k, outs, p, fused: bool):
    """A :class:`SensitivityRun` with ``k`` parameters, built and run once (printed), or
    ``None`` if it cannot be built."""
    from hldesign.design import SensitivityRun

    t0 = time.perf_counter()
    run = SensitivityRun(model, v, irr, dt, PARAMETERS[:k], outs,
                         **({"fused": True} if fused else {}))
    try:
        run.run(p)
    except ValueError as exc:
        print(f"n = {k}: skipped ({exc})")
        return None
    build = time.perf_counter() - t0
    s = run._sim
    so = (_flops(s.step), _flops(s.outputs_fn))
    path = "fused kernel" if getattr(run, "_plan", None) is not None \
        else "schedule + loop + outputs"
    print(f"n = {k}: built and first run in {build:.1f} s; flops per step {so[0]}, "
          f"per output time {so[1]}; path {path}", flush=True)
    return run


def _best_cpu(timed: dict, repeats: int) -> dict:
    """Minimum CPU time of each row over ``repeats`` rounds (the rows alternate)."""
    best = dict.fromkeys(timed, float("inf"))
    for _ in range(repeats):
        for name, fn in timed.items():
            t0 = time.process_time()
            fn()
            best[name] = min(best[name], time.process_time() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--n", default="0,1,2,4,8", help="numbers of parameters")
    ap.add_argument("--fused", action="store_true",
                    help="SensitivityRun(fused=True): the fused crossing kernel")
    args = ap.parse_args(argv)

    from hldesign.design.channels import default_channels
    from hldesign.irregularity import TrackIrregularity
    from hldesign.model import build_capsule_model
    from hldesign.simulation import kmh

    print(uptime())
    model = build_capsule_model("kisilowski2020")
    v, dt = kmh(2000.0), 5e-4
    irr = TrackIrregularity.from_psd("low", seed=1)
    lim, com = default_channels(model, None, None)
    outs = list(lim) + list(com)
    p = np.array(model.parameter_values, dtype=float)
    timed, n = _plain_rows(model, v, dt, irr, p)
    for k in (int(x) for x in args.n.split(",")):
        run = _sensitivity_row(model, v, irr, dt, k, outs, p, args.fused)
        if run is not None:
            timed[f"n = {k}"] = (lambda r=run: r.run(p))
    best = _best_cpu(timed, args.repeats)
    base = best["plain kernel"]
    print(f"{n} steps of {dt:g} s, {len(outs)} outputs; CPU time, min of {args.repeats}")
    print(f"{'row':<18}{'ms':>9}{'/ plain':>9}{'target':>8}")
    for name, b in best.items():
        target = (f"{1.5 * (1 + int(name.split('=')[1])):>8.1f}" if name.startswith("n =")
                  else f"{'':>8}")
        print(f"{name:<18}{1e3 * b:>9.2f}{b / base:>9.2f}{target}")
    print(uptime())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
