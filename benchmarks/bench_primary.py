"""Crossing cost of each primary model: magnets="linear" vs "ems" vs "eds".

Cases (German low-interference track, seed 1, default time step of each model, warm
compile cache; minimum wall time of ``simulate`` over ``--repeats``):

* ``kisilowski2020`` 3d capsule on the flexible 24 x 25 m guideway: linear vs EMS (the
  set has no SC-EDS data: its Table 1 stiffness with an EDS law would need a coil pitch
  of 4 cm);
* ``krri2021_full`` (seed 001, SC-EDS capsule) vertical layout on the seed-000 flexible
  guideway (its [guideway] section added) and lateral layout on a rigid guideway, 600 m:
  linear vs EDS.

Also the time per step at a common dt (1e-4 s), which separates the cost of the right-hand
side from the step-size choice, and the peak force demand / capacity of each run.
Run ``python benchmarks/bench_primary.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import time

from hldesign.irregularity import make_irregularity
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate


def _krri_on_guideway():
    g = load_parameter_set("kisilowski2020")
    return load_parameter_set("krri2021_full", {
        f"guideway.{k}": g[f"guideway.{k}"] for k in (
            "span_length", "span_count", "mass_per_length", "youngs_modulus",
            "second_moment_of_area", "damping_ratio")})


def _time(model, speed, irr, repeats, **kw):
    simulate(model, kmh(speed), irr, **kw)  # compile / warm
    best, res = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        res = simulate(model, kmh(speed), irr, **kw)
        best = min(best, time.perf_counter() - t)
    return best, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    irr = make_irregularity("german-low", seed=1)
    krri = _krri_on_guideway()
    cases = [
        ("kisilowski2020 3d flexible", "kisilowski2020", "3d", "flexible", ("linear", "ems"),
         {}),
        ("krri2021_full vertical flexible", krri, "vertical", "flexible", ("linear", "eds"),
         {}),
        ("krri2021_full lateral rigid 600 m", "krri2021_full", "lateral", "rigid",
         ("linear", "eds"), {"distance": 600.0}),
    ]
    print(f"{'case':<34} {'speed':>6} {'magnets':>8} {'dt [s]':>9} {'steps':>7} {'wall [s]':>9} "
          f"{'ratio':>6} {'us/step@1e-4':>13} {'ratio':>6} {'force usage':>11}")
    for label, ps, layout, guideway, mags, kw in cases:
        for speed in (1000.0, 2000.0):
            base = base_step = None
            for mag in mags:
                m = build_capsule_model(ps, layout=layout, guideway=guideway, magnets=mag)
                wall, r = _time(m, speed, irr, args.repeats, **kw)
                wall_fixed, rf = _time(m, speed, irr, args.repeats, dt=1e-4, **kw)
                per_step = wall_fixed / rf.metadata["n_steps"] * 1e6
                base = base or wall
                base_step = base_step or per_step
                rep = r.force_demand()
                usage = max((d["usage"] for s in rep.sets.values() for d in s.values()),
                            default=float("nan"))
                print(f"{label:<34} {speed:>6g} {mag:>8} {r.metadata['dt_s']:>9.2e} "
                      f"{r.metadata['n_steps']:>7} {wall:>9.3f} {wall / base:>6.2f} "
                      f"{per_step:>13.2f} {per_step / base_step:>6.2f} {usage:>11.2f}")


if __name__ == "__main__":
    main()
