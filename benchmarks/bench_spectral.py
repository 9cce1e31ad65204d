"""Spectral clearance prediction against Monte Carlo of the time-domain model (issue 10).

Run (2 worker processes; ~10-20 min on the shared 2-core machine with the defaults)::

    python benchmarks/bench_spectral.py                   # 200 rigid + 60 flexible per speed
    python benchmarks/bench_spectral.py --quick           # 40 + 12, a few minutes
    python benchmarks/bench_spectral.py --output out.json

What is measured
----------------
1. Timing: one evaluation and one Jacobian of ``spectral_peak_function`` (3-D capsule,
   5 design variables) against one time-domain crossing of the same case, same process.
2. Rigid guideway, 3-D capsule, German low interference 1-300 m, 1000 and 2000 km/h:
   M realisations (seeds 1000+i, 2000 cosines), the first 2 s of each run discarded
   (start transient of ``simulate``), then the crossing of the route (625 m, the
   default run).  Gap sigma (ensemble x time mean square) vs the spectral sigma, and
   the empirical ``P(max |gap| > b)`` over the route vs the Poisson / Vanmarcke
   predictions.
3. Flexible guideway (24 x 25 m): the same spectrum faded in over 50 m from 1 m ahead
   of the front magnet (half-cosine ramp; this script's own fade), the smooth-track
   run subtracted (linear magnets: exact superposition), so the random part is
   compared with the rigid-guideway spectral sigma; and the total peak (random + span
   passing) vs the conservative prediction.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hldesign.execution import make_executor, worker_cache  # noqa: E402
from hldesign.irregularity import ScaledProfile, TrackIrregularity  # noqa: E402

SETTLE = 2.0  # s discarded at the start of rigid runs
FADE = 50.0  # m fade-in on the flexible guideway
CHANNELS = ["gap_vertical_front_left", "gap_vertical_rear_left", "gap_lateral_front_left",
            "gap_lateral_rear_left"]
NAMES = ["primary.vertical_stiffness", "primary.vertical_damping",
         "secondary.vertical_damping", "secondary.lateral_stiffness", "primary.lateral_damping"]


class Faded(ScaledProfile):
    """``w(x) z(x)`` with a half-cosine ramp ``w`` from ``x0`` over ``length`` (smooth sampling)."""

    def __init__(self, profile, x0, length):
        super().__init__(profile, 1.0)
        self.x0, self.length = float(x0), float(length)

    def _w(self, x):
        s = np.clip((np.asarray(x, dtype=float) - self.x0) / self.length, 0.0, 1.0)
        dw = np.where((s > 0) & (s < 1), 0.5 * np.pi / self.length * np.sin(np.pi * s), 0.0)
        return 0.5 * (1.0 - np.cos(np.pi * s)), dw

    def __call__(self, x):
        return self._w(x)[0] * self.base(x)

    def derivative(self, x):
        w, dw = self._w(x)
        return dw * self.base(x) + w * self.base.derivative(x)


def _model(guideway):
    from hldesign.model import build_capsule_model

    return worker_cache(("bench_spectral", guideway),
                        lambda: build_capsule_model("kisilowski2020", layout="3d",
                                                    guideway=guideway))


def rigid_run(item):
    """One rigid crossing: time mean squares and route peaks of the channels."""
    from hldesign.simulation import default_run, simulate

    speed_kmh, seed = item
    m = _model("rigid")
    v = speed_kmh / 3.6
    route = default_run(m)[1]
    irr = TrackIrregularity.from_psd("low", seed=seed)
    res = simulate(m, v, irr, duration=SETTLE + route / v, start_position=0.0)
    sel = res.t >= SETTLE
    return {c: (float(np.mean(res[c][sel] ** 2)), float(np.max(np.abs(res[c][sel]))))
            for c in CHANNELS}


def _fade_start(m):
    from hldesign.simulation import default_run

    start = default_run(m)[0]
    return start + max(c.offset + 0.5 * c.length for c in m.magnets) + 1.0


def flexible_run(item):
    """One flexible crossing: random part (track run minus smooth run) and total peaks."""
    from hldesign.simulation import simulate

    speed_kmh, seed = item
    m = _model("flexible")
    v = speed_kmh / 3.6
    base = TrackIrregularity.from_psd("low", seed=seed)
    x0 = _fade_start(m)
    irr = TrackIrregularity(Faded(base.vertical, x0, FADE), Faded(base.lateral, x0, FADE))
    dt = 1e-4 if speed_kmh > 1500 else 2e-4
    smooth = worker_cache(("bench_spectral", "smooth", speed_kmh),
                          lambda: simulate(m, v, None, dt=dt))
    res = simulate(m, v, irr, dt=dt)
    # after the fade has reached the rearmost magnet (car-body length behind)
    sel = res.t * v >= FADE + 25.0
    out = {}
    for c in CHANNELS:
        rnd = res[c][sel] - smooth[c][sel]
        out[c] = (float(np.mean(rnd**2)), float(np.max(np.abs(res[c][sel]))),
                  float(np.max(np.abs(rnd))))
    out["window_s"] = float(np.count_nonzero(sel) * res.dt)
    return out


def clopper_pearson(k, n, conf=0.95):
    from scipy.stats import beta

    a = 0.5 * (1 - conf)
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a, k + 1, n - k))
    return lo, hi


def _progress(label):
    def cb(done, total):
        print(f"\r{label}: {done}/{total}", end="" if done < total else "\n", file=sys.stderr,
              flush=True)
    return cb


def timing(out):
    import casadi as ca

    from hldesign.design.spectral import SpectralCase, spectral_peak_function
    from hldesign.model import build_capsule_model
    from hldesign.simulation import default_run, simulate

    m = build_capsule_model("kisilowski2020", layout="3d", guideway="rigid")
    p0 = np.array([m.parameter_values[m.parameter_index(n)] for n in NAMES])
    f, _ = spectral_peak_function(m, SpectralCase(1000.0), NAMES)
    p = ca.MX.sym("p", len(NAMES))
    J = ca.Function("J", [p], [ca.jacobian(f(p), p)])
    f(p0), J(p0)

    def best(fn, n):
        ts = []
        for _ in range(n):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        return min(ts)

    irr = TrackIrregularity.from_psd("low", seed=5)
    route = default_run(m)[1]
    simulate(m, 1000 / 3.6, irr, duration=route / (1000 / 3.6))
    out["timing_s"] = {
        "spectral_eval": best(lambda: f(p0), 20),
        "spectral_jacobian": best(lambda: J(p0), 10),
        "simulate_route_rigid_1000kmh": best(
            lambda: simulate(m, 1000 / 3.6, irr, duration=route / (1000 / 3.6)), 5),
        "uptime": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
    }
    print(json.dumps(out["timing_s"], indent=1))


def exceedance_table(peaks, det, levels, T):
    """Empirical vs predicted P(peak > b) for one channel."""
    from hldesign.design.extreme import exceedance_probability

    rows = []
    n = len(peaks)
    for b in levels:
        k = int(np.sum(np.asarray(peaks) > b))
        lo, hi = clopper_pearson(k, n)
        br = b - det["span_passing_peak"]
        pred = {meth: float(exceedance_probability(br, det["sigma"], det["nu0"], T,
                                                   det["bandwidth"], meth))
                if br > 0 else 1.0 for meth in ("poisson", "vanmarcke")}
        rows.append({"level_mm": 1e3 * b, "mc": k / n, "mc_ci95": [lo, hi], **pred})
    return rows


def rigid_study(out, n, speeds, executor):
    from hldesign.design.spectral import SpectralCase, spectral_details
    from hldesign.simulation import default_run

    m = _model("rigid")
    route = default_run(m)[1]
    out["rigid"] = {}
    for s in speeds:
        items = [(s, 1000 + i) for i in range(n)]
        runs = executor.map(rigid_run, items, progress=_progress(f"rigid {s:g} km/h"))
        d = spectral_details(m, SpectralCase(s), {})
        T = route / (s / 3.6)
        res = {}
        for c in CHANNELS:
            ms = np.array([r[c][0] for r in runs])
            pk = np.array([r[c][1] for r in runs])
            sig = math.sqrt(ms.mean())
            se = 0.5 * ms.std(ddof=1) / math.sqrt(n) / ms.mean()
            levels = np.quantile(pk, [0.5, 0.8, 0.9, 0.95, 0.98])
            res[c] = {"sigma_mc_mm": 1e3 * sig, "sigma_mc_rel_se": se,
                      "sigma_spectral_mm": 1e3 * d[c]["sigma"],
                      "rel_diff": d[c]["sigma"] / sig - 1,
                      "nu0_hz": d[c]["nu0"], "bandwidth": d[c]["bandwidth"],
                      "predicted_peak_p1e-3_mm": 1e3 * d[c]["peak"],
                      "mc_max_peak_mm": 1e3 * pk.max(), "peaks_mm": (1e3 * pk).tolist(),
                      "mean_squares_mm2": (1e6 * ms).tolist(),
                      "exceedance": exceedance_table(pk, d[c], levels, T)}
            print(f"rigid {s:g} {c}: sigma MC {1e3 * sig:.4f} mm (+-{100 * se:.1f} %), spectral "
                  f"{1e3 * d[c]['sigma']:.4f} mm ({100 * res[c]['rel_diff']:+.2f} %); "
                  f"max peak {1e3 * pk.max():.3f} mm, predicted (p=1e-3) "
                  f"{1e3 * d[c]['peak']:.3f} mm")
            for r in res[c]["exceedance"]:
                print(f"   b={r['level_mm']:.3f} mm  MC {r['mc']:.3f} "
                      f"[{r['mc_ci95'][0]:.3f},{r['mc_ci95'][1]:.3f}]  Poisson {r['poisson']:.3f}"
                      f"  Vanmarcke {r['vanmarcke']:.3f}")
        out["rigid"][f"{s:g}"] = res


def flexible_study(out, n, speeds, executor):
    from hldesign.design.spectral import SpectralCase, spectral_details

    m = _model("flexible")
    out["flexible"] = {}
    for s in speeds:
        items = [(s, 5000 + i) for i in range(n)]
        runs = executor.map(flexible_run, items, progress=_progress(f"flexible {s:g} km/h"))
        T = runs[0]["window_s"]
        case = SpectralCase(s, route_length=T * s / 3.6)
        d = spectral_details(m, case, {})
        res = {"window_s": T}
        for c in CHANNELS:
            ms = np.array([r[c][0] for r in runs])
            pk = np.array([r[c][1] for r in runs])
            sig = math.sqrt(ms.mean())
            levels = np.quantile(pk, [0.5, 0.8, 0.9, 0.95])
            res[c] = {"sigma_random_mc_mm": 1e3 * sig,
                      "sigma_spectral_mm": 1e3 * d[c]["sigma"],
                      "rel_diff": d[c]["sigma"] / sig - 1,
                      "span_passing_peak_mm": 1e3 * d[c]["span_passing_peak"],
                      "predicted_peak_p1e-3_mm": 1e3 * d[c]["peak"],
                      "mc_max_peak_mm": 1e3 * pk.max(), "peaks_mm": (1e3 * pk).tolist(),
                      "random_peaks_mm": [1e3 * r[c][2] for r in runs],
                      "mean_squares_mm2": (1e6 * ms).tolist(),
                      "exceedance": exceedance_table(pk, d[c], levels, T)}
            print(f"flexible {s:g} {c}: random sigma MC {1e3 * sig:.4f} mm, spectral "
                  f"{1e3 * d[c]['sigma']:.4f} mm ({100 * res[c]['rel_diff']:+.2f} %); "
                  f"det {1e3 * d[c]['span_passing_peak']:.3f} mm; max total peak "
                  f"{1e3 * pk.max():.3f} mm, predicted (p=1e-3) {1e3 * d[c]['peak']:.3f} mm")
            for r in res[c]["exceedance"]:
                print(f"   b={r['level_mm']:.3f} mm  MC {r['mc']:.3f} "
                      f"[{r['mc_ci95'][0]:.3f},{r['mc_ci95'][1]:.3f}]  Poisson {r['poisson']:.3f}"
                      f"  Vanmarcke {r['vanmarcke']:.3f}")
        out["flexible"][f"{s:g}"] = res


def reanalyse(path):
    """Exceedance of the saved flexible peaks against both combinations ("sum", "rice")."""
    from hldesign.design.spectral import SpectralCase, predicted_exceedance

    data = json.loads(Path(path).read_text())
    m = _model("flexible")
    for s, res in data.get("flexible", {}).items():
        case = SpectralCase(float(s), route_length=res["window_s"] * float(s) / 3.6)
        for c in CHANNELS:
            pk = np.array(res[c]["peaks_mm"]) * 1e-3
            levels = np.quantile(pk, [0.5, 0.8, 0.9, 0.95])
            rows = {comb: predicted_exceedance(m, case, {}, c, levels, combination=comb)
                    for comb in ("sum", "rice")}
            from hldesign.design.spectral import spectral_details

            sig = math.sqrt(np.mean(res[c]["mean_squares_mm2"]))
            d0 = spectral_details(m, case, {})[c]
            print(f"flexible {s} {c}: random sigma MC {sig:.4f} mm, spectral (coupled) "
                  f"{1e3 * d0['sigma']:.4f} mm ({100 * (1e3 * d0['sigma'] / sig - 1):+.2f} %)")
            for j, b in enumerate(levels):
                k = int(np.sum(pk > b))
                lo, hi = clopper_pearson(k, pk.size)
                print(f"   b={1e3 * b:.3f} mm  MC {k / pk.size:.3f} [{lo:.3f},{hi:.3f}]  "
                      f"sum {rows['sum'][j]:.3f}  rice {rows['rice'][j]:.3f}")
            for comb in ("sum", "rice"):
                d = spectral_details(m, case, {}, combination=comb)[c]
                print(f"   predicted peak (p=1e-3, {comb}): {1e3 * d['peak']:.3f} mm; "
                      f"MC max of {pk.size}: {1e3 * pk.max():.3f} mm")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rigid", type=int, default=None, help="realisations per speed (rigid)")
    ap.add_argument("--flexible", type=int, default=None, help="realisations per speed (flex)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[1000.0, 2000.0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--output", type=Path, default=None)
    ap.add_argument("--reanalyse", type=Path, default=None,
                    help="recompute the flexible exceedance tables from a saved --output")
    a = ap.parse_args(argv)
    if a.reanalyse is not None:
        reanalyse(a.reanalyse)
        return
    if a.output is not None and a.output.exists():
        ap.error(f"{a.output} exists; not overwriting")
    n_r = a.rigid if a.rigid is not None else (40 if a.quick else 200)
    n_f = a.flexible if a.flexible is not None else (12 if a.quick else 60)
    out = {"realisations": {"rigid": n_r, "flexible": n_f}, "speeds_kmh": a.speeds}
    timing(out)
    with make_executor("processes", workers=a.workers) as ex:
        if n_r:
            rigid_study(out, n_r, a.speeds, ex)
        if n_f:
            flexible_study(out, n_f, a.speeds, ex)
    out["uptime_end"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    if a.output is not None:
        a.output.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
