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
      python studies/rig_ident_coverage.py --ranges issue22 --logs 24 --seed-offset 500
      [--mismatch]

``--ranges issue22`` draws over the ranges of the blind set of issue 22 instead
(:func:`draw_blind_case`): vertical and lateral rigs, platform 10-40 Hz / damping
0.4-1.0, load-cell and command delays 0-3 *log samples*, fed-back force noise 0-50 mN,
every second log decimated 2x from a 1 kHz controller, linear drift of the force and
acceleration readings on half of the rigs, delayed rear input on half, bounce damping
ratio 0.15-0.6 (one rig in seven 0.9-1.2, overdamped), and every sixth rig with
Coulomb friction 0.1-1 N at a velocity scale 1e-4-1e-3 m/s.  ``--mismatch`` adds the
six fixed mismatch logs (:func:`mismatch_logs`: kN forces, acceleration in g, flipped
forces, a flipped acceleration, one flipped force, one force in kN); each must be
refused naming its column or flagged inadequate.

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


def draw_blind_case(i: int) -> dict:
    """Random rig ``i`` over the ranges of issue 22's blind set (seeded by ``i``).

    Delays are drawn in log samples (0-3), i.e. up to 6 ms on a 2x decimated log.
    """
    rng = np.random.default_rng(5000 + i)
    direction = "lateral" if rng.uniform() < 1 / 3 else "vertical"
    d = RigParameters.design(direction)
    k = d.k_secondary * rng.uniform(0.8, 1.2)
    zeta_sec = rng.uniform(0.9, 1.2) if i % 7 == 3 else rng.uniform(0.15, 0.6)
    c = zeta_sec * math.sqrt(2 * k * d.m_carbody)
    dec = int(1 + (i % 2))
    ts = dec / 1000.0  # log sample interval [s]
    drift = ((rng.uniform(-5e-3, 5e-3), rng.uniform(-5e-3, 5e-3), rng.uniform(-1e-3, 1e-3))
             if rng.uniform() < 0.5 else (0.0, 0.0, 0.0))
    friction = rng.uniform(0.1, 1.0) if i % 6 == 5 else 0.0
    return {
        "seed": i, "direction": direction, "zeta_secondary": zeta_sec,
        "k_secondary": k, "c_secondary": c, "loadcell_gain": rng.uniform(0.95, 1.05),
        "platform": [[rng.uniform(10, 40), rng.uniform(0.4, 1.0)]],
        "force_delay": rng.uniform(0, 3) * ts, "command_delay": rng.uniform(0, 3) * ts,
        "noise_F": rng.uniform(0.0, 50e-3), "decimation": dec,
        "friction": friction,
        "friction_velocity": float(10 ** rng.uniform(-4, -3)) if friction else 1e-4,
        "drift": drift, "delayed": bool(rng.uniform() < 0.5),
    }


def case_truth(case: dict) -> RigTruth:
    """The generator's rig of ``case``."""
    d = RigParameters.design(case["direction"])
    return RigTruth(
        m_carbody=d.m_carbody, m_bogie=d.m_bogie, k_primary=d.k_primary,
        k_secondary=case["k_secondary"], c_secondary=case["c_secondary"],
        loadcell_gain=case["loadcell_gain"],
        platform=tuple(tuple(s) for s in case["platform"]),
        force_delay=case["force_delay"], command_delay=case["command_delay"],
        decimation=case["decimation"], friction=case["friction"],
        friction_velocity=case.get("friction_velocity", 1e-4),
        drift=tuple(case.get("drift", (0.0, 0.0, 0.0))),
        noise={"zb": 1e-6, "F": case["noise_F"], "ac": 2e-3})


def mismatch_logs(seed: int = 900) -> list:
    """The six fixed mismatch logs: ``(name, column(s) at fault, log)``."""
    import dataclasses

    base = generate_log(RigTruth(platform=((25.0, 0.6),), force_delay=1e-3,
                                 noise={"zb": 1e-6, "F": 0.02, "ac": 2e-3}),
                        "vertical", duration=10.0, seed=seed)
    lat = RigParameters.design("lateral")
    base_lat = generate_log(RigTruth(k_secondary=lat.k_secondary, c_secondary=lat.c_secondary,
                                     k_primary=lat.k_primary, m_bogie=lat.m_bogie,
                                     m_carbody=lat.m_carbody, platform=((30.0, 0.5),)),
                            "lateral", duration=10.0, seed=seed + 1, delayed=True)

    def mod(lg, **f):
        return dataclasses.replace(lg, **{c: v * lg.column(c) for c, v in f.items()})

    return [("forces in kN", ("F1", "F2"), mod(base, F1=1e-3, F2=1e-3)),
            ("acceleration in g", ("ac",), mod(base, ac=1 / 9.80665)),
            ("flipped forces", ("F1", "F2"), mod(base, F1=-1.0, F2=-1.0)),
            ("flipped acceleration (lateral)", ("ac",), mod(base_lat, ac=-1.0)),
            ("one flipped force (lateral)", ("F2",), mod(base_lat, F2=-1.0)),
            ("one force in kN", ("F1",), mod(base, F1=1e-3))]


def run_mismatch(item) -> dict:
    """Identify one mismatch log: refused naming its column, or flagged?"""
    from hldesign.errors import LogFormatError

    name, cols, log = item
    t0 = time.perf_counter()
    try:
        res = identify([log])
    except LogFormatError as exc:
        msg = str(exc)
        return {"name": name, "outcome": "refused", "message": msg,
                "handled": all(f"'{c}'" in msg for c in cols),
                "time_s": time.perf_counter() - t0}
    return {"name": name, "outcome": "fitted", "adequate": bool(res.adequate),
            "handled": not res.adequate, "estimates": dict(res.estimates),
            "time_s": time.perf_counter() - t0}


def run_case(case: dict, free=None) -> dict:
    """Generate the log of ``case``, identify it, return errors and interval checks."""
    truth = case_truth(case)
    log = generate_log(truth, case["direction"], duration=10.0, seed=case["seed"],
                       delayed=bool(case.get("delayed", False)))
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
                            # issue 22's rule: an estimate within a quarter of its
                            # tolerance counts as covered
                            "covered_rule": bool(lo <= tv <= hi) or (
                                n in LIMITS
                                and abs(res.estimates[n] - tv) <= 0.25 * LIMITS[n] * tv),
                            "not_identified": res.interval_kind.get(n, "").startswith(
                                "physical"),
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
    rule = {n: sum(r["params"][n]["covered_rule"] for r in results) for n in PARAMS}
    lines.append("covered by issue 22's rule (or within a quarter of the tolerance): " + ", ".join(
        f"{n.split('_')[0]} {v}/{len(results)}" for n, v in rule.items()))
    allin = sum(all(abs(r["params"][n]["rel_error"]) <= LIMITS[n] for n in PARAMS)
                for r in results)
    lines.append(f"rigs with c, k and gain all within the limits: {allin}/{len(results)}")
    fric = [r for r in results if r["case"].get("friction")]
    if fric:
        ok = 0
        for r in fric:
            p = r["params"]
            cov = all(p[n]["covered_rule"] for n in PARAMS)
            ok += bool(cov and (not r["adequate"] or all(
                abs(p[n]["rel_error"]) <= LIMITS[n] for n in PARAMS)))
        lines.append(f"friction rigs flagged with covering intervals or identified: "
                     f"{ok}/{len(fric)}")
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
    ap.add_argument("--ranges", choices=("issue12", "issue22"), default="issue12",
                    help="the draw: issue 12's ranges (default) or issue 22's blind set")
    ap.add_argument("--mismatch", action="store_true",
                    help="also identify the six fixed mismatch logs")
    args = ap.parse_args(argv)
    blocks = range(args.seed_offset, args.seed_offset + args.logs)
    if args.ranges == "issue22":
        cases = [draw_blind_case(i) for i in blocks]
    else:
        cases = [draw_case(i, "lateral" if args.lateral else "vertical", args.friction)
                 for i in blocks]
    free = tuple(args.free.split(",")) if args.free else None
    ex = make_executor("serial" if args.workers <= 1 else "processes", workers=args.workers)
    results = []
    for r in ex.map(functools.partial(run_case, free=free), cases):
        results.append(r)
        p = r["params"]
        print(f"log {r['case']['seed']:3d}: " + "  ".join(
            f"{n.split('_')[0]} {100 * p[n]['rel_error']:+.2f}% z={p[n]['z']:+.1f}"
            + ("" if p[n]["covered_rule"] else "!")
            for n in PARAMS) + f"  [{r['case']['direction'][:3]} "
            f"{r['case']['platform'][0][0]:.0f}Hz/{r['case']['platform'][0][1]:.2f} "
            f"zeta {r['case'].get('zeta_secondary', float('nan')):.2f} "
            f"fr {r['case']['friction']:.2f}]" + "".join(
            f" [{n.split('_')[0]}: {k}]" for n, k in r["kind"].items()
            if k not in ("robust", "robust, prediction error",
                         "robust, prediction error, envelope with the output-error fit"))
            + (" pe" if r.get("prediction_error_used") else "")
            + f"  adequate={r['adequate']}  {r['model']}  {r['time_s']:.1f}s",
            file=sys.stderr)
    print(summarise(results))
    if args.mismatch:
        mm = [run_mismatch(it) for it in mismatch_logs()]
        for m in mm:
            print(f"mismatch {m['name']:<32} {m['outcome']:<8} handled={m['handled']}  "
                  + (m.get("message", "") or f"adequate={m.get('adequate')}")[:150])
        print(f"mismatch logs handled: {sum(m['handled'] for m in mm)}/{len(mm)}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
