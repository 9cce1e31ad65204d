"""``hldesign simulate``: one crossing per speed; prints peak gaps against the limits."""

from __future__ import annotations

import sys
from pathlib import Path

from hldesign.cli.common import (
    add_fail_on_contact_option,
    add_output_dir_option,
    add_speeds_option,
    parse_assignments,
    prepare_output_dir,
    refuse_existing_file,
    violation_exit_code,
)
from hldesign.cli.study import add_model_options
from hldesign.errors import ParameterError
from hldesign.simulation.speed_profile import SPEC_HELP


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "simulate", help="simulate one crossing per speed",
        description="Simulate the capsule crossing the whole guideway once at constant speed "
                    "(or once along a --speed-profile) "
                    "(3-D model, start at rest on the irregular track) and print the peak "
                    "gap excursion of every magnet against its clearance limit.  With --out "
                    "the result is saved as .npz (SimulationResult.load) or .csv (one speed "
                    "only); with --output-dir one .npz per speed.  It also prints the magnet "
                    "force demand of every set against its "
                    "capacity.  Exit code: 0 no contact, 1 contact or a magnet force beyond "
                    "capacity (0 with --no-fail-on-contact), 2 bad input, 130 interrupted.",
    )
    add_speeds_option(p, default=None, required=True, alias=True)
    p.add_argument("--speed-profile", default=None, metavar="SPEC",
                   help="instead of --speeds: one run at varying speed (start, accelerate, "
                        "cruise, brake) over its whole profile, recording the gaps, peaks "
                        "and statistics (record='peaks').  SPEC: " + SPEC_HELP.replace("%", "%%")
                        + "  Make the guideway long enough (--set guideway.span_count=N); "
                          "past its last span the track is rigid.")
    add_model_options(p)
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="write the result to FILE (.npz, or .csv for the channels; one speed); "
                        "checked before the simulation")
    add_output_dir_option(p, what="results, one result_<v>kmh.npz per speed "
                                  "(result_profile.npz with --speed-profile)", force=False)
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing --out file, write into a non-empty --output-dir")
    add_fail_on_contact_option(p)
    p.set_defaults(func=run)


def _save(res, path: Path, force: bool) -> Path:
    """Save atomically; if the target cannot be written, keep the result next to the working dir.

    A failed write leaves nothing at ``path`` (:mod:`hldesign.atomic`); the message is
    one line saying where the result went, or that it could not be kept anywhere.
    """
    from hldesign.atomic import write_error
    from hldesign.errors import OutputWriteError

    def write(target, overwrite):
        if target.suffix == ".npz":
            return res.save(target, overwrite=overwrite)
        return res.to_csv(target, overwrite=overwrite)

    try:
        return write(path, force)
    except OSError as exc:
        first = exc if isinstance(exc, OutputWriteError) else write_error(path, exc)
        rescue = Path.cwd() / f"hldesign-rescued-{path.name}"
        if rescue.resolve() != path.resolve():
            try:
                write(rescue, True)
            except OSError:
                pass
            else:
                raise ParameterError(f"--out {first}; the result was saved to {rescue} "
                                     "instead") from None
        raise ParameterError(f"--out {first}") from None


def _check_outputs(args) -> None:
    """``--out`` / ``--output-dir`` checked before the work (one of them at most)."""
    if args.out is not None:
        if args.output_dir is not None:
            raise ParameterError(f"give --out {args.out} or --output-dir {args.output_dir}, "
                                 "not both")
        if args.out.suffix not in (".npz", ".csv"):
            raise ParameterError(f"--out {args.out}: use a .npz or .csv file name")
        if len(args.speeds) > 1:
            raise ParameterError(f"--out {args.out}: give one speed with --out (got "
                                 f"{len(args.speeds)}; --output-dir DIR takes several)")
        refuse_existing_file(args.out, args.force)
    if args.output_dir is not None:
        prepare_output_dir(args.output_dir, args.force)


def _speed_profile(args):
    """The ``--speed-profile`` (its top speed put into ``args.speeds``), or None."""
    if args.speed_profile is None:
        return None
    from hldesign.simulation.speed_profile import SpeedProfile

    if args.speeds:
        raise ParameterError("give either --speeds or --speed-profile, not both")
    profile = SpeedProfile.from_spec(args.speed_profile)
    args.speeds = [profile.max_speed * 3.6]
    return profile


def _simulate_one(args, model, irr, x0, speed: float, profile):
    """One crossing at ``speed`` [km/h] (or along ``profile``): (result, what in words)."""
    from hldesign.simulation import kmh, simulate
    from hldesign.study.clearance import initial_state

    if profile is None:
        if "run.speed" in model.parameter_names:  # SC-EDS: the start at this speed
            x0 = initial_state(model, irr, speed=kmh(speed))
        res = simulate(model, kmh(speed), irr, dt=args.dt, integrator=args.integrator,
                       seed=args.seed, x0=x0)
        return res, f"{speed:g} km/h"
    gaps = [n for n in model.output_names if n.startswith(("gap_vertical_",
                                                            "gap_lateral_"))]
    res = simulate(model, profile, irr, dt=args.dt, integrator=args.integrator,
                   seed=args.seed, x0=x0, record="peaks", keep_channels=gaps)
    what = (f"speed profile {args.speed_profile} (up to {speed:.4g} km/h, "
            f"{res['distance'][-1]:.6g} m in {res.t[-1]:.4g} s)")
    return res, what


def _print_guideway(res) -> None:
    """The guideway's peak deflections and deck acceleration (reported, not gated)."""
    if res.span_peak_deflection is not None:
        print(f"peak guideway deflection {res.span_peak_deflection.max() * 1e3:.3f} mm")
    if res.span_peak_lateral is not None:
        print(f"peak guideway lateral deflection {res.span_peak_lateral.max() * 1e3:.3f} mm, "
              f"twist {res.span_peak_twist.max() * 1e3:.4f} mrad")
    if res.span_peak_acceleration is not None:
        print(res.deck_acceleration().line())  # reported; the exit code is the vehicle's


def _report_one(args, res, what: str) -> bool:
    """Print one crossing's clearance, guideway and force tables; True on a violation."""
    from hldesign.study.summary import clearance_report

    rep = clearance_report(res)
    md = res.metadata
    print(f"{md['model']}: {what}, {md['n_steps']} steps of {md['dt_s']:.3g} s "
          f"({md['integrator']}, {md['backend']}), irregularity {args.irregularity} "
          f"(seed {args.seed})")
    print(rep.table())
    w = rep.worst
    print(f"{'CONTACT' if rep.any_contact else 'no contact'}; worst {w.name} "
          f"{w.peak * 1e3:.3f} mm of {w.limit * 1e3:g} mm (margin {w.margin_percent:.1f} %)")
    _print_guideway(res)
    forces = res.force_demand()
    print(forces.table())
    if forces.capacity is not None:
        print("MAGNET FORCE BEYOND CAPACITY" if forces.any_exceedance else
              "magnet forces within capacity")
    return bool(rep.any_contact) or forces.any_exceedance


def _save_one(args, res, speed: float, profile) -> None:
    """``--out`` / ``--output-dir``: the result's file(s), named on stderr."""
    if args.out is not None:
        print(f"wrote {_save(res, args.out, args.force)}", file=sys.stderr)
    if args.output_dir is not None:
        name = "result_profile.npz" if profile is not None else f"result_{speed:g}kmh.npz"
        print(f"wrote {_save(res, args.output_dir / name, True)}", file=sys.stderr)


def run(args) -> int:
    """Simulate, print the clearance table, optionally save.

    Returns 0 without contact, 1 with contact or a magnet force beyond capacity (unless
    ``--no-fail-on-contact``).
    """
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set
    from hldesign.study.clearance import initial_state, make_irregularity

    profile = _speed_profile(args)
    if not args.speeds:
        raise ParameterError("give the speed(s) in km/h: --speeds KMH [KMH ...] "
                             "(or --speed-profile SPEC)")
    _check_outputs(args)
    ps = load_parameter_set(args.parameters, parse_assignments(args.set, form="SECTION.KEY=VALUE"))
    irr = make_irregularity(args.irregularity, args.seed)
    model = build_capsule_model(ps, layout="3d", guideway=args.guideway, magnets=args.magnets,
                                modes_per_span=args.modes,
                                transverse_modes_per_span=getattr(args, "transverse_modes", None))
    x0 = initial_state(model, irr)
    contact = False
    for i, speed in enumerate(args.speeds):
        res, what = _simulate_one(args, model, irr, x0, speed, profile)
        if i:
            print()
        contact |= _report_one(args, res, what)
        _save_one(args, res, speed, profile)
    return violation_exit_code(contact, args.fail_on_contact)
