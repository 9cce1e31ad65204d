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
import math
import sys
import time
from pathlib import Path

import numpy as np

from hldesign.analysis.comfort import iso2631_weighted_rms, sperling_wz
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import simulate
from hldesign.simulation.speed_profile import G, SpeedProfile

KEEP_PREFIXES = ("gap_vertical_", "gap_lateral_", "force_vertical_", "force_lateral_",
                 "force_secondary_vertical_", "disp_carbody_pitch")


def bands(res, band_kmh: float):
    """Per speed band and phase: index ranges of the result's samples.

    Returns ``[(phase, lo_kmh, hi_kmh, index array), ...]``: phase ``"accelerating"``
    while ``a > 0`` (or before the speed peak), ``"braking"`` after it.
    """
    v_kmh = 3.6 * res["speed"]
    top = int(np.argmax(v_kmh))
    out = []
    n_band = int(math.ceil(v_kmh.max() / band_kmh - 1e-9))
    for phase, sl in (("accelerating", slice(0, top + 1)), ("braking", slice(top, None))):
        idx = np.arange(v_kmh.size)[sl]
        b = np.minimum((v_kmh[idx] / band_kmh).astype(int), n_band - 1)
        for k in range(n_band):
            sel = idx[b == k]
            if sel.size > 1:
                out.append((phase, k * band_kmh, (k + 1) * band_kmh, sel))
    return out


def band_table(res, model, band_kmh: float) -> list[dict]:
    ps = model.parameter_set
    lim_v, lim_l = ps["magnets.vertical_clearance"], ps["magnets.lateral_clearance"]
    g_v = [n for n in res.channels if n.startswith("gap_vertical_")]
    g_l = [n for n in res.channels if n.startswith("gap_lateral_")]
    f_v = [n for n in res.channels if n.startswith("force_vertical_")]
    f_l = [n for n in res.channels if n.startswith("force_lateral_")]
    f_s = [n for n in res.channels if n.startswith("force_secondary_vertical_")]
    n_sets = len(f_v)
    static = 9.80665 * (ps["vehicle.carbody_mass"] / 2 + ps["vehicle.frame_mass"]) / (n_sets / 2)
    dt = res.dt
    rows = []
    for phase, lo, hi, sel in bands(res, band_kmh):
        def peak(names, sel=sel):
            return max(float(np.max(np.abs(res[n][sel]))) for n in names)

        acc = res["acc_carbody_vertical_front"][sel]
        rows.append({
            "phase": phase, "band_kmh": [lo, hi],
            "t_s": [float(res.t[sel[0]]), float(res.t[sel[-1]])],
            "x_km": [float(res["distance"][sel[0]] / 1e3), float(res["distance"][sel[-1]] / 1e3)],
            "gap_vertical_mm": 1e3 * peak(g_v), "gap_vertical_usage": peak(g_v) / lim_v,
            "gap_lateral_mm": 1e3 * peak(g_l), "gap_lateral_usage": peak(g_l) / lim_l,
            # total vertical magnet force per set minus its static load
            "force_vertical_dyn_kN": 1e-3 * max(float(np.max(np.abs(res[n][sel] - static)))
                                                for n in f_v),
            "force_vertical_dyn_over_static": max(float(np.max(np.abs(res[n][sel] - static)))
                                                  for n in f_v) / static,
            "force_lateral_kN": 1e-3 * peak(f_l),
            "force_secondary_kN": 1e-3 * peak(f_s),
            "pitch_mrad": 1e3 * peak(["disp_carbody_pitch"]),
            "iso2631_wk_rms_m_s2": float(iso2631_weighted_rms(acc, dt, "Wk")),
            "sperling_wz": float(sperling_wz(acc, dt, "vertical")) if sel.size * dt > 4 else None,
        })
    return rows


def markdown(rows) -> str:
    head = ("| phase | band [km/h] | x [km] | gap v [mm] | gap l [mm] | F_v dyn / static | "
            "F_l [kN] | F_sec [kN] | pitch [mrad] | Wk r.m.s. [m/s^2] | Wz |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        wz = "-" if r["sperling_wz"] is None else f"{r['sperling_wz']:.2f}"
        lines.append(
            f"| {r['phase']} | {r['band_kmh'][0]:g}-{r['band_kmh'][1]:g} | "
            f"{r['x_km'][0]:.2f}-{r['x_km'][1]:.2f} | {r['gap_vertical_mm']:.3f} | "
            f"{r['gap_lateral_mm']:.3f} | {r['force_vertical_dyn_over_static']:.3f} | "
            f"{r['force_lateral_kN']:.1f} | {r['force_secondary_kN']:.2f} | "
            f"{r['pitch_mrad']:.3f} | {r['iso2631_wk_rms_m_s2']:.4f} | {wz} |")
    return "\n".join(lines)


def figure(res, model, path: Path, bin_m: float = 50.0) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ps = model.parameter_set
    x = res["distance"]
    edges = np.arange(0.0, x[-1] + bin_m, bin_m)
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)

    def envelope(prefix):
        names = [n for n in res.channels if n.startswith(prefix)]
        m = np.max(np.abs(np.vstack([res[n] for n in names])), axis=0)
        out = np.zeros(edges.size - 1)
        np.maximum.at(out, which, m)
        return out

    mid = 0.5 * (edges[1:] + edges[:-1]) / 1e3
    fig, ax = plt.subplots(figsize=(10, 4.5))
    ax.plot(mid, 1e3 * envelope("gap_vertical_"), label="vertical gap (max of 4 sets)")
    ax.plot(mid, 1e3 * envelope("gap_lateral_"), label="lateral gap (max of 4 sets)")
    ax.axhline(1e3 * ps["magnets.lateral_clearance"], color="C1", ls=":", lw=1,
               label="lateral clearance")
    ax.set_xlabel("distance [km]")
    ax.set_ylabel(f"peak |gap excursion| per {bin_m:g} m [mm]")
    ax.grid(alpha=0.3)
    tw = ax.twinx()
    step = max(1, x.size // 5000)
    tw.plot(x[::step] / 1e3, 3.6 * res["speed"][::step], color="k", lw=1, label="speed")
    tw.set_ylabel("speed [km/h]")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = tw.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    ax.set_title(f"{res.metadata['model']}: 0 -> {3.6 * res['speed'].max():.0f} km/h -> 0")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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
    prof = SpeedProfile.trapezoid(0.0, args.v_max_kmh / 3.6, args.accel, args.accel)
    span = 25.0
    ps = load_parameter_set("kisilowski2020", {
        "guideway.span_length": span,
        "guideway.span_count": int(math.ceil(prof.total_distance / span)) + 4})
    model = build_capsule_model(ps, layout="3d", guideway="flexible", magnets=args.magnets)
    irr = TrackIrregularity.from_psd("low", seed=1)
    keep = [n for n in model.output_names if n.startswith(KEEP_PREFIXES)]
    t_sim = time.perf_counter()
    res = simulate(model, prof, irr, dt=args.dt, record="peaks", keep_channels=keep, seed=1,
                   chunk_steps=50000)
    t_sim = time.perf_counter() - t_sim
    rows = band_table(res, model, args.band_kmh)
    figure(res, model, args.out / "gaps_vs_distance.png")
    md = res.metadata
    summary = {
        "model": md["model"], "profile": prof.to_dict()["spec"],
        "duration_s": prof.duration, "distance_m": prof.total_distance,
        "spans": ps["guideway.span_count"], "dt_s": md["dt_s"], "n_steps": md["n_steps"],
        "timing_s": {**md["timing_s"], "simulate_wall": t_sim,
                     "study_wall": time.perf_counter() - t_wall},
        "peak_span_deflection_mm": (None if res.span_peak_deflection is None
                                    else 1e3 * float(np.max(res.span_peak_deflection))),
        "bands": rows,
    }
    (args.out / "bands.json").write_text(json.dumps(summary, indent=1))
    table = markdown(rows)
    (args.out / "bands.md").write_text(table + "\n")
    print(f"{md['model']}: 0 -> {args.v_max_kmh:g} -> 0 km/h at {args.accel:.4g} m/s^2, "
          f"{prof.duration:.1f} s, {prof.total_distance / 1e3:.2f} km, {md['n_steps']} steps "
          f"of {md['dt_s']:g} s ({md['backend']})")
    print(table)
    print(f"simulate {t_sim:.1f} s (inputs {md['timing_s']['inputs']:.1f} s, integration "
          f"{md['timing_s']['integration']:.1f} s); study wall time "
          f"{summary['timing_s']['study_wall']:.1f} s; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
