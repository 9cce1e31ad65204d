"""Coverage study of ``hldesign identify`` on logs of the independent rig generator.

Draws ``--logs`` rigs at random over the acceptance ranges of issue 12
(platform 10-40 Hz, damping 0.4-1.0, load-cell and command delays 0-3 ms,
fed-back force noise 9.8-50 mN, half of the logs decimated 2x from a 1 kHz
controller, true k, c and gain drawn around the design values), simulates one
10 s log each with :mod:`hldesign.rig.generator`, identifies it with the
default model and prints per-log errors and a summary table: largest error
and the fraction of logs whose reported (robust) and Fisher 95 % intervals
contain the truth.

Run:  python studies/rig_ident_coverage.py --logs 40 [--workers 2] [--lateral]
      [--seed-offset 40] [--friction 1.0] [--free c_secondary,k_secondary,loadcell_gain,
      friction_secondary]

``--seed-offset N`` draws rigs ``N .. N + logs - 1`` (a block never used for tuning:
the default block is 0-39).  With friction the table also counts the parameters
reported as not identified (interval = the rig's physical bounds) and the logs
whose friction-included refit was accepted.
"""

from __future__ import annotations

import argparse
import os

# one BLAS thread (before numpy loads), as the CLI and the executor's workers have: the
# small matrices of the identification only contend for threads (docs/identification.md)
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
import functools  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from hldesign.execution import make_executor  # noqa: E402
from hldesign.identification.identify import identify  # noqa: E402
from hldesign.rig.generator import RigTruth, generate_log  # noqa: E402
from hldesign.rig.parameters import RigParameters  # noqa: E402

PARAMS = ("c_secondary", "k_secondary", "loadcell_gain")
#: Accuracy limits of the acceptance [relative].
LIMITS = {"c_secondary": 0.05, "k_secondary": 0.02, "loadcell_gain": 0.02}


def draw_case(i: int, direction: str = "vertical", friction: float = 0.0) -> dict:
    """Random rig ``i`` (reproducible: seeded by ``i``)."""
    rng = np.random.default_rng(1000 + i)
    d = RigParameters.design(direction)
    k = d.k_secondary * rng.uniform(0.8, 1.2)
    zeta_sec = rng.uniform(0.15, 0.5)  # secondary damping ratio of the bounce mode
    c = zeta_sec * math.sqrt(2 * k * d.m_carbody)
    return {
        "seed": i, "direction": direction,
        "k_secondary": k, "c_secondary": c, "loadcell_gain": rng.uniform(0.95, 1.05),
        "platform": [[rng.uniform(10, 40), rng.uniform(0.4, 1.0)]],
        "force_delay": rng.uniform(0, 3e-3), "command_delay": rng.uniform(0, 3e-3),
        "noise_F": rng.uniform(9.8e-3, 50e-3), "decimation": int(1 + (i % 2)),
        "friction": friction,
    }


def run_case(case: dict, free=None) -> dict:
    """Generate the log of ``case``, identify it, return errors and interval checks."""
    d = RigParameters.design(case["direction"])
    truth = RigTruth(
        m_carbody=d.m_carbody, m_bogie=d.m_bogie, k_primary=d.k_primary,
        k_secondary=case["k_secondary"], c_secondary=case["c_secondary"],
        loadcell_gain=case["loadcell_gain"],
        platform=tuple(tuple(s) for s in case["platform"]),
        force_delay=case["force_delay"], command_delay=case["command_delay"],
        decimation=case["decimation"], friction=case["friction"],
        noise={"zb": 1e-6, "F": case["noise_F"], "ac": 2e-3})
    log = generate_log(truth, case["direction"], duration=10.0, seed=case["seed"])
    t0 = time.perf_counter()
    res = identify([log]) if free is None else identify([log], free=free)
    dt = time.perf_counter() - t0
    ff = res.diagnostics.get("friction_fit") or {}
    out = {"case": case, "time_s": dt, "adequate": res.adequate, "model": res.model,
           "params": {}, "kind": dict(res.interval_kind),
           "friction_fit_accepted": (bool(ff.get("estimates")) and "rejected" not in ff
                                  and "negligible" not in ff),
           "friction_fit": ff.get("estimates")}
    names = PARAMS + (("friction_secondary",) if "friction_secondary" in res.names else ())
    pe = res.diagnostics.get("prediction_error") or {}
    out["prediction_error_used"] = "ci95" in pe and "rejected" not in pe
    for n in names:
        tv = truth.friction if n == "friction_secondary" else getattr(truth, n)
        lo, hi = res.ci95[n]
        flo, fhi = res.ci95_fisher[n]
        out["params"][n] = {"truth": tv, "estimate": res.estimates[n],
                            "rel_error": (res.estimates[n] - tv) / tv if tv else float("nan"),
                            "z": (res.estimates[n] - tv) / res.stderr[n],
                            "covered": bool(lo <= tv <= hi),
                            "covered_fisher": bool(flo <= tv <= fhi)}
        if n in pe.get("output_error_estimates", {}):  # the fit before the refinement
            olo, ohi = pe["output_error_ci95_robust"][n] if out["prediction_error_used"] \
                else (lo, hi)
            oe = pe["output_error_estimates"][n]
            out["params"][n].update(rel_error_output_error=(oe - tv) / tv,
                                    covered_output_error=bool(olo <= tv <= ohi))
    return out


def summarise(results: list[dict]) -> str:
    """Table of the study."""
    lines = [f"{len(results)} logs, 10 s each; reported = robust (Newey-West) intervals",
             f"{'parameter':<15}{'max |err| %':>12}{'rms err %':>11}{'within limit':>14}"
             f"{'covered':>10}{'covered Fisher':>16}"]
    for n in PARAMS:
        e = np.array([r["params"][n]["rel_error"] for r in results])
        ok = np.sum(np.abs(e) <= LIMITS[n])
        cov = sum(r["params"][n]["covered"] for r in results)
        covf = sum(r["params"][n]["covered_fisher"] for r in results)
        lines.append(f"{n:<15}{100 * np.max(np.abs(e)):>12.3f}{100 * np.sqrt(np.mean(e**2)):>11.3f}"
                     f"{ok:>8d}/{len(results):<5d}{cov:>5d}/{len(results):<4d}"
                     f"{covf:>10d}/{len(results):<4d}")
    nid = {n: sum(r["kind"].get(n, "").startswith("physical") for r in results)
           for n in PARAMS + ("friction_secondary",)}
    if any(nid.values()):
        lines.append("reported as not identified (interval = physical bounds): " + ", ".join(
            f"{n} {v}/{len(results)}" for n, v in nid.items() if v))
    used = [r for r in results if r.get("prediction_error_used")]
    if used:
        lines.append(f"prediction-error refinement used: {len(used)}/{len(results)}; on those "
                     "logs the output-error fit it refined had:")
        for n in PARAMS:
            e = np.array([r["params"][n]["rel_error_output_error"] for r in used])
            cov = sum(r["params"][n]["covered_output_error"] for r in used)
            lines.append(f"  {n:<15}max |err| {100 * np.max(np.abs(e)):.3f} %, rms "
                         f"{100 * np.sqrt(np.mean(e**2)):.3f} %, within limit "
                         f"{np.sum(np.abs(e) <= LIMITS[n])}/{len(used)}, covered "
                         f"{cov}/{len(used)}")
    acc = sum(r.get("friction_fit_accepted", False) for r in results)
    if acc:
        lines.append(f"friction-included refit accepted (envelope reported): {acc}/{len(results)}")
    fr = [r["params"]["friction_secondary"] for r in results
          if "friction_secondary" in r["params"]]
    if fr:
        e = np.array([p["rel_error"] for p in fr])
        lines.append(f"friction_secondary: max |err| {100 * np.max(np.abs(e)):.2f} %, covered "
                     f"{sum(p['covered'] for p in fr)}/{len(fr)}")
    t = np.array([r["time_s"] for r in results])
    ad = sum(bool(r["adequate"]) for r in results)
    loop = sum(r.get("model") == "loop" for r in results)
    lines.append(f"model chosen by model='auto': carbody {len(results) - loop}, loop {loop}")
    lines.append(f"flagged adequate: {ad}/{len(results)};  fit time per log: median "
                 f"{np.median(t):.1f} s, max {np.max(t):.1f} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=40)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--lateral", action="store_true", help="lateral logs instead")
    ap.add_argument("--friction", type=float, default=0.0, help="secondary friction [N]")
    ap.add_argument("--seed-offset", type=int, default=0,
                    help="first rig of the block (default 0: rigs 0 .. logs-1)")
    ap.add_argument("--free", help="comma-separated free parameters (default identify's)")
    ap.add_argument("--json", help="write every result to this JSON file")
    args = ap.parse_args(argv)
    cases = [draw_case(i, "lateral" if args.lateral else "vertical", args.friction)
             for i in range(args.seed_offset, args.seed_offset + args.logs)]
    free = tuple(args.free.split(",")) if args.free else None
    ex = make_executor("serial" if args.workers <= 1 else "processes", workers=args.workers)
    results = []
    for r in ex.map(functools.partial(run_case, free=free), cases):
        results.append(r)
        p = r["params"]
        print(f"log {r['case']['seed']:3d}: " + "  ".join(
            f"{n.split('_')[0]} {100 * p[n]['rel_error']:+.2f}% z={p[n]['z']:+.1f}"
            for n in PARAMS) + "".join(
            f" [{n.split('_')[0]}: {k}]" for n, k in r["kind"].items()
            if k not in ("robust", "robust, prediction error",
                         "robust, prediction error, envelope with the output-error fit"))
            + (" pe" if r.get("prediction_error_used") else "")
            + f"  adequate={r['adequate']}  {r['model']}  {r['time_s']:.1f}s",
            file=sys.stderr)
    print(summarise(results))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
