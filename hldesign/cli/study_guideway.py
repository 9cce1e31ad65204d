"""``hldesign study guideway``: which guideway makes the capsule buildable.

Scans a bending-stiffness factor on the spans (and optionally their length) and
reports per variant and speed the deck acceleration (EN 1990 A2.4.4.2.1), the
deflection, the untuned design's gaps and magnet force usage; ``--tune-check``
tunes the variants whose deck holds until one is feasible
(:mod:`hldesign.study.guideway_sizing`).  Writes ``guideway_sizing.json`` and
``guideway_sizing.md``.  Exit code 0: a variant meets the deck criterion (with
``--tune-check``: and tunes feasible); 1: none does; 2 bad input; 130 interrupted.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from hldesign.cli import progress as cli_progress
from hldesign.cli.common import (
    EXIT_OK,
    EXIT_VIOLATION,
    add_output_dir_option,
    add_parameters_option,
    add_quiet_option,
    add_speeds_option,
    check_output_dir,
    executor_choices,
)

DEFAULT_OUTPUT = Path("hldesign-out/guideway")


def register_guideway(sub) -> None:
    """Add ``guideway`` to the ``study`` subcommands."""
    g = sub.add_parser(
        "guideway", help="guideway sizing: deck acceleration, deflection, gaps, force usage",
        description=__doc__.split("\n\n", 1)[1])
    add_speeds_option(g)
    add_parameters_option(g)
    g.add_argument("--factors", type=float, nargs="+", default=[1, 2, 4, 6, 8, 16],
                   metavar="F", help="multipliers on the vertical and lateral second moments "
                                     "of area, mass per length unchanged (default: 1 2 4 6 8 16)")
    g.add_argument("--span-lengths", type=float, nargs="+", default=None, metavar="M",
                   help="span lengths in m (the span count keeps the route length; "
                        "default: the parameter set's)")
    g.add_argument("--irregularity", default="german-low", metavar="NAME",
                   help="track of the untuned design's crossings (default: german-low)")
    g.add_argument("--seeds", type=int, nargs="+", default=[1], metavar="SEED",
                   help="irregularity seeds; each entry is the worst over them (default: 1)")
    g.add_argument("--track-gain", type=float, default=1.0, metavar="G",
                   help="amplitude factor on the German spectrum (PSD x G^2), the guideway's "
                        "geometric quality, for the crossings and the tunes (default: 1)")
    g.add_argument("--tune-check", action="store_true",
                   help="tune (force capacity on) the variants whose deck holds, least "
                        "change first, until one is feasible")
    g.add_argument("--tune-realisations", type=int, default=4, metavar="N",
                   help="--tune-check: track realisations per speed (default: 4)")
    g.add_argument("--tune-max-seconds", type=float, default=240.0, metavar="S",
                   help="--tune-check: no new IPOPT round after S s per variant (default: 240)")
    g.add_argument("--executor", choices=executor_choices(), default="processes",
                   help="where the crossings run (default: processes)")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: cores)")
    add_output_dir_option(g, default=DEFAULT_OUTPUT, what="sizing table")
    add_quiet_option(g)
    g.set_defaults(func=run_guideway)


def run_guideway(args) -> int:
    """Run the sizing study, write its table and JSON, print the table."""
    from hldesign.atomic import atomic_file
    from hldesign.errors import ParameterError
    from hldesign.execution import check_local_workers
    from hldesign.irregularity import make_irregularity
    from hldesign.parameters import load_parameter_set
    from hldesign.study.guideway_sizing import (
        GuidewayVariant,
        run_guideway_sizing,
        variant_overrides,
    )

    t0 = time.perf_counter()
    ps = load_parameter_set(args.parameters)
    # every input is checked before the work
    if not (0.0 < args.track_gain <= 10.0):
        raise ParameterError(f"--track-gain {args.track_gain:g} must be in (0, 10]")
    if any(s < 0 for s in args.seeds):
        raise ParameterError(f"--seeds {args.seeds}: seeds must be >= 0")
    if args.tune_check and args.tune_realisations < 3:
        raise ParameterError(f"--tune-realisations {args.tune_realisations}: need >= 3")
    for f in args.factors:
        for L in args.span_lengths or [None]:
            variant_overrides(ps, GuidewayVariant(f, L))
    make_irregularity(args.irregularity, args.seeds[0])
    if args.workers is not None:
        check_local_workers(args.workers, "--workers")
    out = check_output_dir(Path(args.output_dir), args.force)
    out.mkdir(parents=True, exist_ok=True)

    say = cli_progress.lines(args.quiet)

    tune_options = {"realisations": args.tune_realisations, "max_seconds": args.tune_max_seconds,
                    "executor": args.executor, "workers": args.workers}
    res = run_guideway_sizing(ps, speeds_kmh=args.speeds, stiffness_factors=args.factors,
                              span_lengths=args.span_lengths or [None],
                              irregularity=args.irregularity, seeds=args.seeds,
                              track_gain=args.track_gain,
                              executor=args.executor, workers=args.workers,
                              tune_check=args.tune_check, tune_options=tune_options,
                              progress=say)
    table = res.table()
    deck, best = res.smallest_deck_ok, res.smallest_buildable
    verdict = ("deck criterion (ideal track, EN 1990 A2.4.4.2.1): "
               + (f"holds from {deck.label()}" if deck else "holds on no variant scanned"))
    if args.tune_check:
        verdict += "; tuned with force capacity: " + (
            f"feasible on {best.label()}" if best else "feasible on no variant tried")
    with atomic_file(out / "guideway_sizing.json", "w") as fh:
        json.dump(res.to_dict(), fh, indent=1, sort_keys=True, default=str)
    with atomic_file(out / "guideway_sizing.md", "w") as fh:
        fh.write(f"# Guideway sizing ({ps.name})\n\n{table}\n\n{verdict}\n")
    print(table)
    print(verdict)
    print(f"wrote {out / 'guideway_sizing.md'} ({time.perf_counter() - t0:.0f} s)")
    ok = deck is not None and (best is not None or not args.tune_check)
    return EXIT_OK if ok else EXIT_VIOLATION
