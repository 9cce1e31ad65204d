"""Tune the seed-000 capsule for 1000 and 2000 km/h robustly, verify on unseen track.

Usage: ``.venv/bin/python studies/seed000_tuning.py OUTDIR [--n 200] [--nominal] [--force]`` -
tunes the default robust problem (P(any gap reaches its clearance) <= 1e-3 per crossing,
German low interference 1-300 m; ``--nominal``: the first release's two-seed problem),
verifies the optimum by Monte Carlo on ``--n`` unseen realisations per speed (dt 1e-4 s,
parallel workers) and writes ``tuning_result.json``, ``provenance.json``,
``tuned_parameters.toml``, gap figures and ``verification_peaks.png``.  Progress goes to
stderr.
"""

import argparse
import sys

from hldesign.cli.tune import table
from hldesign.design import TuningProblem, save_result, tune, verify
from hldesign.design.plots import peak_distribution_figure
from hldesign.execution import make_executor


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("outdir")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--nominal", action="store_true")
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args()
    pr = TuningProblem(constraint="path") if args.nominal else TuningProblem()

    def say(line):
        print(line, file=sys.stderr, flush=True)

    with make_executor("processes") as ex:
        res = tune(pr, progress=say, executor=ex)
        verify(res, pr, progress=say, monte_carlo_n=args.n, executor=ex)
    print(table(res))
    files = save_result(res, args.outdir, force=args.force)
    fig = peak_distribution_figure(res.verification["monte_carlo"])
    fig.savefig(f"{args.outdir}/verification_peaks.png", dpi=100)
    for f in files:
        print("wrote", f)


if __name__ == "__main__":
    main()
