"""``hldesign study clearance``: the capsule's clearance study at the design speeds
(``hldesign study guideway``: :mod:`hldesign.cli.study_guideway`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from hldesign.cli import progress as cli_progress
from hldesign.cli.common import (
    add_dt_option,
    add_fail_on_contact_option,
    add_figure_options,
    add_modes_option,
    add_output_dir_option,
    add_parameters_option,
    add_quiet_option,
    add_seed_option,
    add_set_option,
    add_speeds_option,
    add_transverse_modes_option,
    check_output_dir,
    parse_assignments,
    parse_speed_list,
    staged_output_dir,
    violation_exit_code,
)

DEFAULT_OUTPUT = Path("hldesign-out/clearance")

IRREGULARITY_CHOICES = ("german-low", "german-high", "fra-1", "fra-2", "fra-3", "fra-4",
                        "fra-5", "fra-6", "none")


def parse_speeds(text: str) -> list[float]:
    """``"1000,2000"`` or ``"1000 2000"`` -> speeds [km/h] (kept for older callers)."""
    return parse_speed_list(text)


def _irregularity(text: str) -> str:
    key = str(text).strip().lower()
    if key not in IRREGULARITY_CHOICES:
        raise argparse.ArgumentTypeError(
            f"unknown irregularity {text!r}; choose from {', '.join(IRREGULARITY_CHOICES)}")
    return key


def add_model_options(p) -> None:
    """Options shared by ``study clearance`` and ``simulate``: the model and the track."""
    add_parameters_option(p)
    add_set_option(p)
    p.add_argument("--guideway", choices=("flexible", "rigid"), default="flexible",
                   help="flexible simply supported spans (modal) or a rigid guideway "
                        "(default: flexible)")
    p.add_argument("--magnets", choices=("linear", "ems", "eds"), default="linear",
                   help="equivalent linear primary (Table 1), EMS electromagnets with gap "
                        "control, or SC-EDS (induced-current circuit, needs an [eds] section) "
                        "(default: linear)")
    p.add_argument("--irregularity", type=_irregularity, default="german-low", metavar="NAME",
                   help="guideway irregularity (vertical profile and lateral alignment), one of "
                        f"{', '.join(IRREGULARITY_CHOICES)} (default: german-low, the German "
                        "high-speed low-interference spectra, wavelengths 1-300 m; fra-N is "
                        "FRA track class N; none is an ideal guideway)")
    add_seed_option(p)
    add_modes_option(p)
    add_transverse_modes_option(p)
    add_dt_option(p)
    p.add_argument("--integrator", choices=("rk4", "cvodes"), default="rk4",
                   help="fixed-step RK4 (fast) or CVODES (reference) (default: rk4)")


def register(subparsers) -> None:
    """Add ``study`` (with its ``clearance`` subcommand) to ``subparsers``."""
    p = subparsers.add_parser("study", help="design studies (clearance at 1000/2000 km/h)",
                              description="Design studies composed from the library.")
    sub = p.add_subparsers(dest="study", metavar="STUDY")
    c = sub.add_parser(
        "clearance", help="air-gap clearance, accelerations, ride comfort, spectra",
        description="Simulate the capsule crossing the guideway once per speed and evaluate "
                    "the air-gap excursions of every magnet against the clearance limits "
                    "(magnets.vertical_clearance, magnets.lateral_clearance: 8 mm / 2 mm for "
                    "kisilowski2020), car-body and frame accelerations, ride comfort (Sperling "
                    "Wz, ISO 2631-1), guideway deflection and spectra.  Writes summary.json "
                    "(byte-reproducible), provenance.json (date, timings, commit), report.md, "
                    "PNG figures and one result_<v>kmh.npz per speed to the output directory "
                    "and prints the clearance table and a one-line verdict.  The files are "
                    "written into a staging directory and moved into place only when the "
                    "study is complete.  Progress goes to stderr.  Exit code: 0 clearance "
                    "holds, 1 contact (0 with --no-fail-on-contact), 2 bad input, "
                    "130 interrupted.",
    )
    add_speeds_option(c)
    add_model_options(c)
    add_output_dir_option(c, default=DEFAULT_OUTPUT, what="study's files")
    c.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_figure_options(c)
    add_fail_on_contact_option(c)
    add_quiet_option(c)
    c.set_defaults(func=run_clearance)
    from hldesign.cli.study_guideway import register_guideway

    register_guideway(sub)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run_clearance(args) -> int:
    """Run the clearance study, write its outputs, print the table and the verdict.

    Returns 0 when the clearance holds, 1 on contact (unless ``--no-fail-on-contact``).
    """
    from hldesign.interrupts import check_interrupt
    from hldesign.parameters import load_parameter_set
    from hldesign.study.clearance import make_irregularity, run_clearance_study
    from hldesign.study.report import prepare_output_dir, verdict, write_study
    from hldesign.study.summary import clearance_table

    t0 = time.perf_counter()
    # every input is checked before the work: overrides, parameter set, track, output
    overrides = parse_assignments(args.set, form="SECTION.KEY=VALUE")
    ps = load_parameter_set(args.parameters, overrides)
    make_irregularity(args.irregularity, args.seed)
    out = Path(args.output_dir)
    check_output_dir(out, args.force)
    progress = cli_progress.counts(args.quiet, desc="clearance study", unit="step")
    with staged_output_dir(out) as stage:
        study = run_clearance_study(parameters=ps, speeds_kmh=args.speeds,
                                    guideway=args.guideway, magnets=args.magnets,
                                    irregularity=args.irregularity, seed=args.seed,
                                    modes_per_span=args.modes, progress=progress,
                                    transverse_modes_per_span=args.transverse_modes,
                                    integrator=args.integrator, dt=args.dt)
        study.summary["options"]["overrides"] = overrides
        t_run = time.perf_counter() - t0
        write_study(study, stage, force=True, figures=not args.no_figures,
                    progress=None if args.no_figures else progress,
                    timings={"study_s": t_run}, figure_format=args.figure_format,
                    dpi=args.dpi)
        check_interrupt()  # never move an interrupted study into place
        if args.force:
            prepare_output_dir(out, force=True)  # remove an earlier study's stale files
    print(clearance_table(study.summary))
    print(verdict(study.summary))
    print(f"report: {out / 'report.md'}")
    print(f"summary: {out / 'summary.json'}   ({time.perf_counter() - t0:.1f} s)")
    violated = study.any_contact or study.any_force_exceedance
    if violated and args.fail_on_contact:
        what = " and ".join(w for w, f in (("contact", study.any_contact), (
            "magnet force beyond capacity", study.any_force_exceedance)) if f)
        print(f"exit code 1: {what} (use --no-fail-on-contact to report it with exit code 0)",
              file=sys.stderr)
    return violation_exit_code(violated, args.fail_on_contact)
