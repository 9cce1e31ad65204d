"""Optimal experiment design for the secondary damping of the seed-001 rig.

Compares the predicted (Cramér–Rao) standard error of ``c_secondary`` (free
``c_secondary, k_secondary, loadcell_gain``, spec sensor noise, 10 s at 1 kHz,
design values of seed 001 Table 1 with c = 1 % k = 125 N s/m) for

(a) the seed's excitation: German low-interference spectrum, gain 1;
(b) the same spectrum at the largest gain the platform allows
    (:func:`hldesign.identification.experiment_design.largest_scale`, exact
    ``check_trajectory``);
(c) the A-optimal multisine (0.5–20 Hz, 0.25 Hz grid) of
    :func:`hldesign.identification.experiment_design.optimise_multisine`; also the
    D-optimal one;

and checks (c) by a Monte Carlo (fresh-noise logs fitted with ``identify``).

Usage::

    .venv/bin/python studies/seed001_experiment_design.py [OUTPUT_DIR] [--force] [--runs N]

(default ``./out/seed001_experiment_design``).  Prints the table; writes
``experiment_design.json`` and ``experiment_design.png`` (refuses a non-empty
directory without ``--force``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from hldesign.identification.experiment_design import (
    fisher_information,
    german_excitation,
    largest_scale,
    monte_carlo,
    optimise_multisine,
    platform_reports,
    standard_errors,
)
from hldesign.rig.parameters import RigParameters

FREE = ("c_secondary", "k_secondary", "loadcell_gain")


def _row(name, params, ex, F=None):
    F = fisher_information(params, ex, FREE) if F is None else F
    se = standard_errors(F, FREE)
    reps = platform_reports(params, ex)
    S = np.diag([getattr(params, n) for n in FREE])
    return {
        "name": name, "stderr": se, "logdet_normalised_fisher": float(
            np.linalg.slogdet(S @ F @ S)[1]),
        "max_zb_mm": float(max(r.max_abs_displacement[2] for r in reps) * 1e3),
        "max_stroke_mm": float(max(r.max_abs_extension.max() for r in reps) * 1e3),
        "max_leg_force_N": float(max(r.max_abs_force.max() for r in reps)),
        "max_rms_leg_force_N": float(max(r.rms_force.max() for r in reps)),
        "limits_ok": all(r.ok for r in reps),
        "max_zg_mm": float(np.max(np.abs(ex.zg1)) * 1e3),
    }


def _print_table(rows, res_a, t_opt) -> None:
    """The predicted standard errors of the four excitations and the A-optimal design."""
    base = rows[0]["stderr"]["c_secondary"]
    print("Predicted standard errors (Cramer-Rao), vertical rig, c = 125 N s/m, 10 s, "
          "free c, k, gain")
    hdr = (f"{'excitation':<34} {'se(c) Ns/m':>11} {'x better':>9} {'se(k) N/m':>10} "
           f"{'se(gain)':>9} {'zb mm':>6} {'leg N':>6} {'rms N':>6} {'ok':>3}")
    print(hdr)
    for r in rows:
        se = r["stderr"]
        print(f"{r['name']:<34} {se['c_secondary']:>11.3e} "
              f"{base / se['c_secondary']:>9.1f} {se['k_secondary']:>10.3e} "
              f"{se['loadcell_gain']:>9.2e} {r['max_zb_mm']:>6.3f} "
              f"{r['max_leg_force_N']:>6.1f} {r['max_rms_leg_force_N']:>6.1f} "
              f"{'yes' if r['limits_ok'] else 'NO':>3}")
    dom = int(np.argmax(res_a.platform_amplitudes))
    print(f"A-optimal: {res_a.frequencies[dom]:.2f} Hz carries "
          f"{res_a.platform_amplitudes[dom] * 1e3:.3f} mm of platform amplitude "
          f"(command {res_a.amplitudes[dom] * 1e3:.2f} mm); IPOPT {res_a.status}, "
          f"{res_a.rounds} cutting-plane rounds, scale-back {res_a.scale_back:.4f}; "
          f"design time {t_opt:.1f} s")


def _monte_carlo(params, res_a, n) -> dict:
    """Monte Carlo of the A-optimal design: ``n`` fresh-noise fits, sd of c vs predicted."""
    t1 = time.perf_counter()
    est = monte_carlo(params, res_a.excitation, n_runs=n, free=FREE, seed=1000)
    t_mc = time.perf_counter() - t1
    se_pred = res_a.stderr["c_secondary"]
    c = est[:, 0]
    s_emp = float(np.std(c, ddof=1))
    from scipy.stats import chi2

    lo, hi = (np.sqrt(chi2.ppf(q, n - 1) / (n - 1)) for q in (0.005, 0.995))
    print(f"Monte Carlo ({n} fresh-noise logs, identify gauss-newton, {t_mc:.1f} s): "
          f"mean c = {c.mean():.6f} (truth {params.c_secondary:g}), empirical sd "
          f"{s_emp:.3e} vs predicted {se_pred:.3e}: ratio {s_emp / se_pred:.3f} "
          f"(99 % band for n = {n}: [{lo:.2f}, {hi:.2f}])")
    return {"runs": n, "estimates": est.tolist(), "mean_c": float(c.mean()),
            "sd_c": s_emp, "predicted_se_c": se_pred,
            "ratio": s_emp / se_pred, "band99": [float(lo), float(hi)], "time_s": t_mc}


def _robustness(params, seed_ex, res_a) -> list:
    """The c = 125 design at other damping values against the German input at its max gain."""
    robust = []
    for cval in (60.0, 125.0, 200.0, 300.0):
        pc = params.replace(c_secondary=cval)
        g = largest_scale(pc, seed_ex)
        se_g = standard_errors(fisher_information(pc, seed_ex.scaled(g), FREE), FREE)
        s = min(1.0, largest_scale(pc, res_a.excitation))
        se_o = standard_errors(fisher_information(pc, res_a.excitation.scaled(s), FREE), FREE)
        robust.append({"c_true": cval, "german_gain_max": g,
                       "se_c_german_max": se_g["c_secondary"],
                       "optimised_scale_needed": s, "se_c_optimised": se_o["c_secondary"]})
    print("Robustness of the c = 125 design (German at its own max gain vs the design, "
          "scaled down if the limits need it):")
    for r in robust:
        print(f"  c = {r['c_true']:>5g}: German {r['se_c_german_max']:.3e}, design "
              f"{r['se_c_optimised']:.3e} (x{r['se_c_german_max'] / r['se_c_optimised']:.0f}), "
              f"scale {r['optimised_scale_needed']:.3f}")
    return robust


def _figure(params, excitations, rows, s_emp, png) -> None:
    """Platform spectra of the excitations and the predicted 95 % half-widths of c."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hldesign.rig.hil import simulate_hil

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    dt = params.controller_period
    for ex, lab in excitations:
        zb = simulate_hil(params, ex.t, ex.zg1, ex.zg2)["zb1"]
        f = np.fft.rfftfreq(zb.size, dt)
        A = 2 * np.abs(np.fft.rfft(zb * np.hanning(zb.size))) / (0.5 * zb.size)
        ax1.semilogy(f, A * 1e3, label=lab, lw=1)
    ax1.set_xlim(0, 30)
    ax1.set_ylim(1e-6, 10)
    ax1.axvline(20, color="k", ls=":", lw=0.8)
    ax1.set_xlabel("frequency [Hz]")
    ax1.set_ylabel("platform zb amplitude spectrum [mm]")
    ax1.set_title("excitations (simulated platform motion)")
    ax1.legend(fontsize=8)
    half = [1.96 * r["stderr"]["c_secondary"] for r in rows] + [1.96 * s_emp]
    ax2.bar(range(len(half)), half, color=["C0", "C1", "C2", "C3", "k"])
    for i, h in enumerate(half):
        ax2.annotate(f"±{h:.2g}", (i, h), textcoords="offset points", xytext=(-14, 3),
                     fontsize=8)
    ax2.set_xticks(range(len(half)))
    ax2.set_xticklabels(["(a) seed", "(b) German max", "(c) A-opt", "(c') D-opt",
                         "MC of (c)"])
    ax2.set_yscale("log")
    ax2.set_ylabel("half-width of the 95 % CI of c_secondary [N s/m]")
    ax2.set_title(f"c_secondary = {params.c_secondary:g} N s/m: predicted 95 % intervals")
    fig.tight_layout()
    fig.savefig(png, dpi=120)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir", nargs="?", default="out/seed001_experiment_design")
    ap.add_argument("--force", action="store_true", help="write into a non-empty directory")
    ap.add_argument("--runs", type=int, default=30, help="Monte Carlo runs (default 30)")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    if out.exists() and any(out.iterdir()) and not args.force:
        print(f"{out}: not empty; use --force", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)

    params = RigParameters.design("vertical")
    t0 = time.perf_counter()
    seed_ex = german_excitation(1.0, duration=10.0, seed=0)
    gmax = largest_scale(params, seed_ex)
    german_max = seed_ex.scaled(gmax, name=f"German low x{gmax:.3g} (largest allowed)")
    res_a = optimise_multisine(params, FREE, criterion="A", duration=10.0)
    res_d = optimise_multisine(params, FREE, criterion="D", duration=10.0)
    t_opt = time.perf_counter() - t0
    rows = [_row("(a) seed: German low, gain 1", params, seed_ex),
            _row(f"(b) German low, gain {gmax:.3g}", params, german_max),
            _row("(c) A-optimal multisine", params, res_a.excitation, res_a.fisher),
            _row("(c') D-optimal multisine", params, res_d.excitation, res_d.fisher)]
    _print_table(rows, res_a, t_opt)
    mc = _monte_carlo(params, res_a, args.runs)
    t_mc = mc.pop("time_s")
    robust = _robustness(params, seed_ex, res_a)
    png = out / "experiment_design.png"
    _figure(params, ((seed_ex, "(a) seed"), (german_max, "(b) German max gain"),
                     (res_a.excitation, "(c) A-optimal"), (res_d.excitation, "(c') D-optimal")),
            rows, mc["sd_c"], png)
    payload = {
        "parameters": params.canonical(), "free": list(FREE), "duration_s": 10.0,
        "rows": rows,
        "german_gain_max": gmax,
        "a_optimal": {"frequencies_hz": res_a.frequencies.tolist(),
                      "command_amplitudes_m": res_a.amplitudes.tolist(),
                      "platform_amplitudes_m": res_a.platform_amplitudes.tolist(),
                      "phases_rad": res_a.excitation.info["phases"],
                      "status": res_a.status, "rounds": res_a.rounds,
                      "scale_back": res_a.scale_back},
        "d_optimal": {"frequencies_hz": res_d.frequencies.tolist(),
                      "platform_amplitudes_m": res_d.platform_amplitudes.tolist()},
        "monte_carlo": mc,
        "robustness": robust,
        "timing_s": {"design": t_opt, "monte_carlo": t_mc},
    }
    js = out / "experiment_design.json"
    js.write_text(json.dumps(payload, indent=2, default=float) + "\n")
    print(f"wrote {js} and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
