"""Rare-event (peaks-over-threshold) estimate against brute force where P ~ 1e-2.

The per-crossing worst peak / clearance ``R`` of a tuned design on unseen track comes
either from a saved ``tuning_result.json`` of ``hldesign tune OUT --verify`` (``--from``)
or from a new Monte Carlo run of the tuned design (``--design tuned_parameters.toml``
is not needed: ``--from`` carries the optimum).  Procedure, per speed:

1. pilot: the first ``--pilot`` crossings fix a tighter clearance ``c`` (their empirical
   99th percentile of ``R``), so that about 1 % of crossings reach it: the P ~ 1e-2 case
   ("tighter clearance", equivalent to scaling every limit by ``c``);
2. brute force: the other crossings, ``k`` of ``n`` with ``R >= c``, and their exact
   95 % Clopper-Pearson interval;
3. rare-event estimate: :func:`hldesign.design.tail.tail_probability` of ``R / c`` on
   disjoint subsets of ``--subset`` crossings of those (each a verification the size
   of a quick run): how often its 95 % interval holds the brute-force estimate;
4. at the real clearance (``c = 1``): the tail estimate from all crossings beside the
   brute-force bound.

Usage::

    python studies/verification_tail.py --from OUT/tuning_result.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main(argv=None):
    from hldesign.design.tail import tail_probability, upper_bound
    from hldesign.design.verify import clopper_pearson

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", required=True, help="tuning_result.json with "
                    "a --verify Monte Carlo")
    ap.add_argument("--pilot", type=int, default=300)
    ap.add_argument("--subset", type=int, default=300)
    args = ap.parse_args(argv)
    mc = json.load(open(args.source))["verification"]["monte_carlo"]
    for sp in mc["speeds"]:
        r = np.asarray(sp["worst_ratio"], dtype=float)
        pilot, rest = r[:args.pilot], r[args.pilot:]
        c = float(np.quantile(pilot, 0.99))
        k, n = int(np.sum(rest >= c)), rest.size
        lo, hi = clopper_pearson(k, n)
        print(f"{sp['label']}: {r.size} crossings; pilot clearance c = {c:.4f} of the real "
              f"one; brute force P(R >= c) = {k}/{n} = {k / n:.4f} (95 % CI [{lo:.4f}, "
              f"{hi:.4f}])")
        hits, rows = 0, []
        t0 = time.perf_counter()
        for i in range(n // args.subset):
            sub = rest[i * args.subset:(i + 1) * args.subset]
            e = tail_probability(sub / c)
            inside = e["ci"][0] <= k / n <= e["ci"][1]
            hits += inside
            rows.append((e["p"], e["ci"][0], e["ci"][1], inside))
        dt = (time.perf_counter() - t0) / max(1, len(rows))
        for j, (p, a, b, ok) in enumerate(rows):
            print(f"  subset {j}: tail P = {p:.4f}, 95 % CI [{a:.4f}, {b:.4f}] "
                  f"{'holds' if ok else 'MISSES'} the brute-force estimate")
        print(f"  {hits} of {len(rows)} subset intervals hold it; {dt * 1e3:.0f} ms per fit "
              "(1000 bootstrap resamples)")
        e = tail_probability(rest / c)
        print(f"  all {n}: tail P = {e['p']:.4f}, 95 % CI [{e['ci'][0]:.4f}, "
              f"{e['ci'][1]:.4f}] vs brute force {k / n:.4f}")
        e = tail_probability(r)
        kk = int(np.sum(r >= 1.0))
        print(f"  real clearance: brute force {kk}/{r.size} (P <= {upper_bound(kk, r.size):.2g}"
              f" at 95 %); tail P = {e['p']:.2g}, 95 % CI [{e['ci'][0]:.2g}, "
              f"{e['ci'][1]:.2g}], xi = {e['xi']:.3f}")


if __name__ == "__main__":
    main()
