"""A 0 -> 2000 km/h -> 0 run of the seed-000 capsule (issue 19, item 4; seed 000:
"when starting, driving and braking").

Case: ``kisilowski2020`` 3-D capsule, linear primary (``--magnets ems`` for the
EMS magnets: both levitate at standstill, so the run starts at v = 0), flexible
guideway of 25 m spans long enough for the whole run, German low-interference
irregularity (seed 1, wavelengths 1-300 m, faded in over the first 50 m).
Speed profile: :meth:`SpeedProfile.trapezoid` from rest to 2000 km/h at
``accel`` = 0.5 g = 4.903 m/s^2 (a seated-passenger comfort limit often quoted
for maglev; stated, not from the seeds), no cruise, braking at the same rate to
rest: 226.6 s, 62.9 km.  The run is recorded with ``record="peaks"`` plus the
histories of the gaps, magnet and secondary forces (the car-body accelerations
are kept anyway), ~0.6 GB at dt = 1e-4 s.

Reports per speed band (every 250 km/h, accelerating and braking separately):
peak vertical and lateral gap excursion (over the four magnet sets) against
the 8 / 2 mm clearances, peak dynamic magnet force (vertical, lateral) per
magnet set, peak secondary force change, the car body's pitch, and the ride
(ISO 2631-1 Wk r.m.s. and Sperling Wz of the vertical car-body acceleration
above the front frame, over the band).  Writes ``bands.json``, ``bands.md``
and ``gaps_vs_distance.png`` (peak gaps per 50 m vs distance, speed on a twin
axis) to the output directory, and prints the wall time.

Usage::

    .venv/bin/python studies/speed_profile_run.py [OUTPUT_DIR] [--magnets ems]
        [--v-max-kmh 2000] [--accel 4.903] [--band-kmh 250] [--force]

(default ``hldesign-out/speed_profile``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from hldesign.simulation.speed_profile import G
from hldesign.study.speed_profile import figure, markdown, run_speed_profile_study


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", type=Path, default=Path("hldesign-out/speed_profile"))
    ap.add_argument("--magnets", choices=("linear", "ems"), default="linear")
    ap.add_argument("--v-max-kmh", type=float, default=2000.0)
    ap.add_argument("--accel", type=float, default=0.5 * G, help="m/s^2 (default 0.5 g)")
    ap.add_argument("--band-kmh", type=float, default=250.0)
    ap.add_argument("--dt", type=float, default=None)
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args(argv)
    if args.out.exists() and any(args.out.iterdir()) and not args.force:
        print(f"{args.out} exists and is not empty; use --force", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    t_wall = time.perf_counter()
    res, model, rows, summary = run_speed_profile_study(
        args.v_max_kmh, args.accel, magnets=args.magnets, dt=args.dt, band_kmh=args.band_kmh)
    figure(res, model, args.out / "gaps_vs_distance.png")
    summary["timing_s"]["study_wall"] = time.perf_counter() - t_wall
    (args.out / "bands.json").write_text(json.dumps(summary, indent=1))
    table = markdown(rows)
    (args.out / "bands.md").write_text(table + "\n")
    tm = summary["timing_s"]
    print(f"{summary['model']}: 0 -> {args.v_max_kmh:g} -> 0 km/h at {args.accel:.4g} m/s^2, "
          f"{summary['duration_s']:.1f} s, {summary['distance_m'] / 1e3:.2f} km, "
          f"{summary['n_steps']} steps of {summary['dt_s']:g} s ({summary['backend']})")
    print(table)
    print(f"simulate {tm['simulate_wall']:.1f} s (inputs {tm['inputs']:.1f} s, integration "
          f"{tm['integration']:.1f} s); study wall time {tm['study_wall']:.1f} s; "
          f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
