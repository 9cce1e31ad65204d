"""``hldesign identify``: fit rig parameters to rig logs.

Exit codes: 0 fit adequate, 1 fit done but flagged inadequate (warnings on
stderr; robust intervals reported), 2 bad input / refused / no convergence,
130 interrupted.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from hldesign.cli.common import (
    add_figure_options,
    add_output_dir_option,
    parse_assignments,
    prepare_output_dir,
    refuse_dangling_link,
    refuse_existing_file,
)
from hldesign.errors import OutputExistsError, OutputWriteError, ParameterError

_LOOP_ONLY = ("m_bogie", "k_primary")


def _free_help() -> str:
    from hldesign.identification.identify import EXTRA_NAMES
    from hldesign.rig.parameters import CANONICAL_NAMES

    return ("comma-separated names to estimate (default: c_secondary,k_secondary,"
            "loadcell_gain); valid: " + ", ".join(CANONICAL_NAMES + EXTRA_NAMES)
            + f" ({', '.join(_LOOP_ONLY)} only with --model loop; friction_secondary "
            "[N] only with --model carbody)")


def register(subparsers) -> None:
    """Add the ``identify`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "identify", help="identify rig parameters from rig logs",
        description="Fit rig parameters to one or more rig logs of one direction. Default "
        "model 'auto': the 'loop' fit if it explains every channel to the spec sensor noise "
        "(a rig of the example generator's exact structure), otherwise 'carbody'. "
        "Model 'carbody': the physical car body and secondary, driven by the measured "
        "(smoothed) platform motion, so the platform dynamics, delays, controller rate and "
        "fed-back load-cell noise drop out; the fit is tested for adequacy (residual colour, "
        "friction signature, split halves) and robust (Newey-West) intervals are reported. "
        "Model 'loop': the whole hardware-in-the-loop rig as the example logs were generated "
        "(IPOPT or numpy Gauss-Newton). Exit 0 adequate, 1 inadequate, 2 bad input, "
        "130 interrupted.")
    p.add_argument("logs", nargs="+", metavar="LOG", help="rig log files (hldesign-rig-log 1)")
    p.add_argument("--free", default="c_secondary,k_secondary,loadcell_gain", metavar="NAMES",
                   help=_free_help())
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="fix a parameter (SI units); repeatable")
    from hldesign.identification.registry import model_names

    p.add_argument("--model", choices=model_names(), default="auto",
                   help="rig model (default: auto = loop if it fits to the sensor noise, "
                   "else carbody)")
    p.add_argument("--solver", choices=("ipopt", "gauss-newton"), default=None,
                   help="least-squares solver of --model loop (default: ipopt)")
    p.add_argument("--max-iter", type=int, default=100, metavar="N",
                   help="iteration limit of the solver (default: 100)")
    p.add_argument("--no-split-half", action="store_true",
                   help="skip the split-half adequacy check (halves the work)")
    p.add_argument("--no-prediction-error", action="store_true",
                   help="car-body model: report the output-error fit, without the "
                        "prediction-error refinement on a commanded platform")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the result as JSON")
    p.add_argument("--plots", type=Path, metavar="DIR", help="write fit plots to DIR")
    add_output_dir_option(p, what="result (identify.json) and the fit plots (<log>_fit.<format>); "
                                  "--json / --plots, if given, place their part elsewhere",
                          force=False)
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing --json file and plot files, write into a "
                        "non-empty --output-dir")
    add_figure_options(p)
    p.set_defaults(func=run)


def _check_outputs(args, log_names) -> None:
    """Every output is checked before the solve (never lost afterwards).

    ``--output-dir DIR`` is checked (created, writable, empty unless ``--force``) and
    gives the defaults ``--json DIR/identify.json`` and ``--plots DIR``.
    """
    if args.output_dir is not None:
        prepare_output_dir(args.output_dir, args.force)
        if args.json is None:
            args.json = args.output_dir / "identify.json"
        if args.plots is None:
            args.plots = args.output_dir
    if args.json is not None:
        if args.json.is_dir():
            raise OutputExistsError(f"--json {args.json}: is a directory; give a file name, "
                                    f"e.g. {args.json / 'fit.json'}")
        refuse_existing_file(args.json, args.force)
    if args.plots is not None:
        _check_plots(args, log_names)


def _check_plots(args, log_names) -> None:
    """``--plots DIR``: a directory (or to be made) that is writable and holds none of the
    plot files (unless ``--force``)."""
    refuse_dangling_link(args.plots, "--plots")
    if args.plots.exists() and not args.plots.is_dir():
        raise OutputExistsError(f"--plots {args.plots}: exists and is not a directory")
    for name in log_names:
        target = args.plots / f"{Path(name).stem}_fit.{_figure_format(args)}"
        if target.exists() and not args.force:
            raise OutputExistsError(f"--plots: {target} exists; refusing to overwrite "
                                    "it (use --force)")
    parent = args.plots if args.plots.exists() else args.plots.parent
    if not os.access(parent if str(parent) else ".", os.W_OK):
        raise ParameterError(f"--plots {args.plots}: {parent} is not writable")


def _check_excited(log) -> None:
    """Refuse a log whose responses do not move (all zero or constant): nothing to fit."""
    import numpy as np

    from hldesign.errors import LogFormatError

    moving = ("zb1", "zb2", "F1", "F2", "ac")
    data = np.column_stack([log.column(c) for c in moving])
    if data.size and np.all(np.ptp(data, axis=0) == 0):
        raise LogFormatError(f"{log.path or log.name}: the channels {', '.join(moving)} are "
                             "constant (e.g. all zero): the log holds no response to fit")


def _print_result(res, n_logs: int) -> None:
    kind = "robust (Newey-West)" if res.interval == "robust" else "Fisher"
    print(f"direction: {res.direction}   logs: {n_logs}   model: {res.model}   solver: "
          f"{res.solver} [{res.backend}] {res.status} ({res.iterations} iterations, "
          f"{res.fit_time_s:.1f} s)")
    print(f"{'parameter':<20}{'estimate':>14}{'stderr':>12}{'95 % CI (' + kind + ')':>40}")
    kinds = getattr(res, "interval_kind", {}) or {}
    for n in res.names:
        lo, hi = res.ci95[n]
        ci = "[" + format(lo, ".6g") + ", " + format(hi, ".6g") + "]"
        k = kinds.get(n, "")
        if k.startswith("physical"):  # the data do not determine it: say so, no stderr
            print(f"{n:<20}{'not identified':>26}{ci:>40}  physical bounds")
            continue
        note = ("  Newton's law on the car body" if k.startswith("newton") else
                "  prediction error" + (", envelope with output error" if "envelope" in k
                                        else "") if k.startswith("robust, prediction")
                else "")
        print(f"{n:<20}{res.estimates[n]:>14.6g}{res.stderr[n]:>12.3g}{ci:>40}{note}")
    pe = (res.diagnostics or {}).get("prediction_error") or {}
    if "output_error_estimates" in pe and "rejected" not in pe:
        print("output-error fit (before the prediction-error refinement): " + ", ".join(
            f"{n} {v:.6g}" for n, v in pe["output_error_estimates"].items())
            + f"; refinement {pe['status']}, {pe['iterations']} iterations, "
            f"{pe['time_s']:.1f} s")
    if res.ci95_fisher and res.interval != "fisher":
        print("Fisher 95 % CI: " + ", ".join(
            f"{n} [{res.ci95_fisher[n][0]:.6g}, {res.ci95_fisher[n][1]:.6g}]"
            for n in res.names))
    print("residual r.m.s. / spec noise: " + ", ".join(
        f"{c}={v:.3f}" for c, v in res.residual_ratio.items()))
    if res.adequate is not None:
        print(f"model adequate: {'yes' if res.adequate else 'NO'}")


def _figure_format(args) -> str:
    """``--format`` of the fit plots (png when the namespace has none)."""
    return getattr(args, "figure_format", "png")


def _write_outputs(args, res, logs, plot_fit) -> None:
    """Plots first, the JSON last (atomically): a JSON file means a complete run.

    An interrupt while the plots are written removes this run's plot files and
    writes no JSON, so nothing complete-looking is left behind.
    """
    from hldesign.interrupts import check_interrupt

    planned = []
    if args.plots is not None:
        planned = [args.plots / (f"{Path(lg.name).stem if lg.path else f'log{i}'}_fit."
                                 f"{_figure_format(args)}")
                   for i, lg in enumerate(logs)]
    try:
        check_interrupt()
        written = (plot_fit(res, logs, args.plots, fmt=_figure_format(args),
                            dpi=getattr(args, "dpi", None))
                   if args.plots is not None else [])
        check_interrupt()
    except KeyboardInterrupt:
        for path in planned:
            Path(path).unlink(missing_ok=True)
        raise
    if args.json is not None:
        try:
            res.to_json(args.json, overwrite=args.force)
            print(f"wrote {args.json}")
        except OSError as exc:  # never lose a finished fit
            import tempfile

            from hldesign.atomic import write_error

            msg = str(exc) if isinstance(exc, OutputWriteError) else str(write_error(args.json,
                                                                                     exc))
            fd, name = tempfile.mkstemp(prefix="hldesign-identify-", suffix=".json")
            os.close(fd)
            try:
                res.to_json(name, overwrite=True)
            except OSError:
                Path(name).unlink(missing_ok=True)
                raise ParameterError(f"--json {msg}") from None
            print(f"identify: --json {msg}; the result was saved to {name} instead",
                  file=sys.stderr)
    for path in written:
        print(f"wrote {path}")


def run(args) -> int:
    """Run the fit, print the table, write JSON/plots; return the exit code."""
    from hldesign.identification.identify import identify, plot_fit
    from hldesign.interrupts import interruptible
    from hldesign.rig.logs import read_rig_log
    from hldesign.rig.parameters import RigParameters

    if not 1 <= args.max_iter <= 100_000:
        from hldesign.cli.common import fmt

        raise ParameterError(f"--max-iter {fmt(args.max_iter)}: must lie in 1..100000")
    if args.solver is not None and args.model == "carbody":
        raise ParameterError("--solver applies to --model loop only")
    _check_outputs(args, [Path(p).name for p in args.logs])
    logs = [read_rig_log(p) for p in args.logs]
    for lg in logs:
        _check_excited(lg)
    free = tuple(n.strip() for n in args.free.split(",") if n.strip())
    fixed = RigParameters.design(logs[0].direction)
    fix = parse_assignments(args.fix, "--fix")
    both = sorted(set(fix) & set(free))
    if both:
        raise ParameterError(f"parameter(s) both free and fixed: {both}")
    if fix:
        fixed = fixed.replace(**fix)
    total = sum(lg.n_samples for lg in logs)
    if total > 200_000:
        from hldesign.cli.progress import lines

        lines(args.quiet)(f"identify: {len(logs)} log(s), {total} samples; this may take a "
                          "while")
    with interruptible():
        res = identify(logs, free=free, fixed=fixed, solver=args.solver, model=args.model,
                       max_iter=args.max_iter, split_half=not args.no_split_half,
                       prediction_error=not args.no_prediction_error)
    _print_result(res, len(logs))
    for w in res.diagnostics.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    if res.adequate is False:
        print("warning: the fit is flagged inadequate; the reported intervals are the "
              "misfit-robust ones; treat the estimates with care (exit code 1)",
              file=sys.stderr)
    _write_outputs(args, res, logs, plot_fit)
    return 1 if res.adequate is False else 0
