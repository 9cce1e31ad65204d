"""``hldesign rig``: similarity scaling, synthetic rig logs, Stewart-platform checks,
generated real-time C of the platform controller."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from hldesign.atomic import write_atomic
from hldesign.cli.common import (
    DEFAULT_SEED,
    OUTPUT_DIR_HELP,
    add_output_dir_option,
    add_quiet_option,
    check_output_dir,
    parse_assignments,
    prepare_output_dir,
    refuse_existing_file,
    seed_value,
    staged_output_dir,
)
from hldesign.errors import LogFormatError, ParameterError

#: Accepted range of the similarity factor phi = model / original [-]: beyond it the
#: scaled masses (phi^3) and frequencies (phi^-0.5) leave every physical meaning
#: (a 1e-4 model of a 30 m capsule is 3 mm long) and overflow double precision.
FACTOR_RANGE = (1e-4, 1e4)
#: Upper bounds of the ``rig check`` limits: (bound, unit, why).  The KRRI platforms have
#: a 5 mm workspace, a 10 mm stroke and 70 / 210 N actuators; the bounds admit a full-scale
#: platform and refuse mm typed for m (``--workspace 5``).
CHECK_BOUNDS = {
    "workspace": (1.0, "m", "the workspace is in m (5 mm is 0.005)"),
    "stroke": (2.0, "m", "the stroke is in m (10 mm is 0.01)"),
    "continuous_force": (1e6, "N", "not an actuator force"),
    "peak_force": (1e6, "N", "not an actuator force"),
    "carbody_mass": (1e5, "kg", "heavier than a full-scale car body"),
    "moving_mass": (1e5, "kg", "heavier than a full-scale car body"),
    "static_load": (1e7, "N", "not a platform load"),
}
#: Fewest controller samples a ``rig simulate`` log has (a shorter one is not a run).
MIN_LOG_SAMPLES = 10
#: ``rig simulate --controller`` choices (:data:`hldesign.rig.active_control.RIG_CONTROLLERS`).
RIG_CONTROLLER_CHOICES = ("none", "skyhook", "lqg")
#: Largest irregularity gain ``rig simulate`` accepts before it checks the log [-].
MAX_IRREGULARITY_GAIN = 1e3


def _positive(value, option: str, allow_zero: bool = False) -> float:
    """A finite, positive (or non-negative) number, else a one-line ParameterError."""
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        what = "finite and >= 0" if allow_zero else "finite and > 0"
        raise ParameterError(f"{option} {value!r}: must be {what}")
    return float(value)


def _output_file(args, name: str | None, option: str = "--out") -> Path | None:
    """The file a rig subcommand writes: ``--out FILE`` or ``--output-dir DIR`` / ``name``.

    Both are checked before the work (the folder writable, an existing file or a non-empty
    directory refused unless ``--force``); giving both is refused.  ``name=None``: the
    name is chosen later (the directory is checked now).  None without either option.
    """
    given = getattr(args, option.lstrip("-").replace("-", "_"))
    if given and args.output_dir is not None:
        raise ParameterError(f"give {option} {given} or --output-dir {args.output_dir}, "
                             "not both")
    if given:
        return refuse_existing_file(Path(given), args.force)
    if args.output_dir is not None:
        prepare_output_dir(args.output_dir, args.force)
        return None if name is None else args.output_dir / name
    return None


#: ``rig simulate --set``: the parameter-set names (as every other command spells them)
#: of the rig parameters, per direction; ``{d}`` is the run's direction.
SET_NAMES = {
    "vehicle.carbody_mass": "m_carbody", "vehicle.frame_mass": "m_bogie",
    "secondary.{d}_stiffness": "k_secondary", "secondary.{d}_damping": "c_secondary",
    "primary.{d}_stiffness": "k_primary", "vehicle.frame_half_spacing": "unit_offset",
    "vehicle.carbody_length": "carbody_length", "rig.loadcell_gain": "loadcell_gain",
    "rig.platform_omega": "platform_omega", "rig.platform_zeta": "platform_zeta",
    "rig.controller_period": "controller_period",
}


def rig_overrides(items, direction: str) -> tuple[dict, dict]:
    """``--set`` items -> ``(parameter-set overrides, rig parameter overrides)``.

    Accepts the dotted parameter-set names of the other commands
    (``secondary.vertical_damping=200``, see :data:`SET_NAMES`), which go through the
    parameter set's validation (physical ranges, frames within the car body), the
    ``rig.*`` names of the rig's own parameters and the rig's canonical names
    (``c_secondary=200``, as ``identify --fix`` spells them).  A parameter given twice
    (in either spelling) is refused, as is the other direction's field.

    Returns
    -------
    set_overrides : dict
        ``{"section.key": value}`` for :func:`~hldesign.parameters.load_parameter_set`.
    rig : dict
        ``{canonical name: value}`` for the :class:`~hldesign.rig.RigParameters`.
    """
    names = {k.format(d=direction): v for k, v in SET_NAMES.items()}
    other = "lateral" if direction == "vertical" else "vertical"
    set_part: dict = {}
    rig_part: dict = {}
    seen: dict = {}
    for name, value in parse_assignments(items, "--set").items():
        if "." in name and name not in names:
            hint = (f"; this is a {direction} run (--direction)"
                    if name in {k.format(d=other) for k in SET_NAMES} else "")
            raise ParameterError(f"--set {name}: not a rig parameter{hint}; known: "
                                 + ", ".join(names))
        key = names.get(name, name)
        if key in seen:
            raise ParameterError(f"--set {name}: {key} already given as --set {seen[key]}; "
                                 "give it once")
        seen[key] = name
        if "." in name and not name.startswith("rig."):
            set_part[name] = value
        else:
            rig_part[key] = value
    return set_part, rig_part


def _scale(args) -> int:
    from hldesign.parameters import SCHEMA, load_parameter_set
    from hldesign.parameters.scaling import SCALE_EXPONENTS, scale_parameter_set

    lo, hi = FACTOR_RANGE
    if not (math.isfinite(args.factor) and lo <= args.factor <= hi):
        raise ParameterError(f"--factor {args.factor!r}: the similarity factor must lie in "
                             f"[{lo:g}, {hi:g}] (model / original length); masses scale by "
                             "phi^3 and would be meaningless or overflow beyond it")
    out = _output_file(args, None)
    ps = load_parameter_set(args.parameters)
    try:
        scaled = scale_parameter_set(ps, args.factor)
    except (OverflowError, ValueError) as exc:
        raise ParameterError(f"--factor {args.factor:g}: scaling {ps.name} failed "
                             f"({exc})") from None
    print(f"similarity scaling of {ps.name} by phi = {args.factor:g} "
          "(density and gravity kept; KRRI reduced-scale report, eqs. 1-2)")
    print(f"{'parameter':<36} {'unit':<7} {'exp':>5} {'original':>13} {'scaled':>13}")
    for key, value in scaled.flat().items():
        section, _, fld = key.partition(".")
        unit = SCHEMA[section][fld].unit
        print(f"{key:<36} {unit:<7} {SCALE_EXPONENTS[unit]:>5g} {ps[key]:>13.6g} {value:>13.6g}")
    print(f"frequencies scale by phi^-0.5 = {args.factor ** -0.5:.6g}, time by "
          f"{args.factor ** 0.5:.6g}, accelerations by 1")
    if out is not None or args.output_dir is not None:
        out = out or args.output_dir / f"{ps.name}_scaled.toml"
        write_atomic(out, scaled.to_toml())
        print(f"wrote {out}")
    return 0


def _split_actuator_items(items):
    """``--set`` items -> ``(actuator overrides {"actuator.<field>": value}, the rest)``."""
    items = list(items or [])
    act = [i for i in items if i.strip().startswith("actuator.")]
    return parse_assignments(act, "--set"), [i for i in items if i not in act]


def _simulate_setup(args):
    """Validated ``(out, rig parameters, actuator overrides)`` of ``rig simulate``."""
    from hldesign.resources import check_memory
    from hldesign.rig.from_set import rig_parameters_from_set

    out = _output_file(args, f"rig_{args.direction}_seed{args.seed}.csv")
    if out is None:
        raise ParameterError("give the log to write: --out FILE.csv or --output-dir DIR")
    gain = _positive(args.irregularity_gain, "--irregularity-gain", allow_zero=True)
    if gain > MAX_IRREGULARITY_GAIN:
        raise ParameterError(f"--irregularity-gain {gain:g}: at most "
                             f"{MAX_IRREGULARITY_GAIN:g} (the rig's platform stroke is +-5 mm)")
    acts, rest = _split_actuator_items(args.set)
    if acts and args.controller is None:
        raise ParameterError(f"--set {', '.join(acts)}: actuator parameters need "
                             "--controller none|skyhook|lqg")
    set_part, rig_part = rig_overrides(rest, args.direction)
    params = rig_parameters_from_set(args.parameters, args.direction, set_overrides=set_part,
                                     **rig_part)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ParameterError(f"--duration {args.duration!r} must be a finite number > 0 s")
    shortest = MIN_LOG_SAMPLES * params.controller_period
    if args.duration < shortest:
        raise ParameterError(f"--duration {args.duration:g} s is shorter than "
                             f"{MIN_LOG_SAMPLES} controller samples ({shortest:g} s at "
                             f"{1 / params.controller_period:g} Hz): no usable log")
    n_samples = args.duration / params.controller_period
    # ~40 float64 per controller sample: irregularities, plant history, channels, noise
    check_memory(40 * 8 * n_samples, f"a {args.duration:g} s rig run "
                 f"({n_samples:.3g} controller samples)", "use a shorter --duration")
    return out, params, acts


def _active_log(args, params, acts, note: str):
    """The log of a ``--controller`` run (:mod:`hldesign.rig.active_control`)."""
    from hldesign.rig.active_control import simulate_active_rig

    run = simulate_active_rig(args.controller, args.direction, duration=args.duration,
                              seed=args.seed, parameters=args.parameters, rig_params=params,
                              overrides=acts, irregularity_gain=args.irregularity_gain,
                              delayed=args.delayed)
    print(f"controller {args.controller}: car-body acceleration {run.rms('ac'):.4g} m/s^2 "
          f"r.m.s., coil force peak {np.max(np.abs(run.force)):.3g} N (limit "
          f"{run.coils.force_limit:g} N), current peak {np.max(np.abs(run.current)):.3g} A "
          f"(limit {run.coils.current_limit:g} A), {run.saturated} saturated ticks")
    return run.to_log(args.seed, note)


def _simulate(args) -> int:
    from hldesign.rig.hil import synthetic_log
    from hldesign.rig.logs import check_magnitudes, write_rig_log

    out, params, acts = _simulate_setup(args)
    note = f"hldesign rig simulate, seed {args.seed}, params " + json.dumps(params.canonical())
    if args.controller is None:
        log = synthetic_log(params, args.direction, duration=args.duration, seed=args.seed,
                            irregularity_gain=args.irregularity_gain, delayed=args.delayed,
                            note=note)
    else:
        log = _active_log(args, params, acts, note + f", controller {args.controller}")
    try:  # a log this command writes must pass its own `rig check` / read_rig_log
        check_magnitudes(log, what=str(out))
    except LogFormatError as exc:
        raise ParameterError(f"--irregularity-gain {args.irregularity_gain:g} makes a log "
                             f"that is not plausible at rig scale, not written: {exc}") from None
    write_rig_log(log, out, overwrite=args.force)
    print(f"wrote {out}: {log.n_samples} samples at {log.sample_rate_hz:g} Hz, "
          f"{args.direction}, seed {args.seed}")
    for name, value in params.canonical().items():
        print(f"  {name:<14} {value:.6g}")
    return 0


def _check(args) -> int:
    from hldesign.rig.logs import read_rig_log
    from hldesign.rig.parameters import gravity
    from hldesign.rig.stewart import (
        PlatformLimits,
        StewartGeometry,
        check_trajectory,
        following_error,
    )

    for opt in ("workspace", "stroke", "continuous_force", "peak_force", "carbody_mass"):
        _positive(getattr(args, opt), "--" + opt.replace("_", "-"))
    for opt, (hi, unit, hint) in CHECK_BOUNDS.items():
        value = getattr(args, opt)
        if value is not None and value > hi:
            raise ParameterError(f"--{opt.replace('_', '-')} {value:g} {unit} is above "
                                 f"{hi:g} {unit}: {hint}")
    _positive(args.moving_mass, "--moving-mass", allow_zero=True)
    if args.static_load is not None:
        _positive(args.static_load, "--static-load", allow_zero=True)
    json_out = _output_file(args, "check.json", option="--json")
    log = read_rig_log(args.log)
    limits = PlatformLimits(workspace=args.workspace, stroke=args.stroke,
                            force_continuous=args.continuous_force, force_peak=args.peak_force)
    geometry = StewartGeometry()
    static = (args.static_load if args.static_load is not None
              else 0.5 * gravity() * args.carbody_mass)
    axis = 2 if log.direction == "vertical" else 1
    reports = {}
    worst = 0
    for k, (zb, force) in enumerate(((log.zb1, log.F1), (log.zb2, log.F2)), start=1):
        poses = np.zeros((log.n_samples, 6))
        poses[:, axis] = zb
        acc = np.gradient(np.gradient(zb, log.dt), log.dt)
        wrench = np.zeros((log.n_samples, 6))
        # what the six actuators exert on the top plate: carry the static car-body share,
        # balance the suspension force (F pulls the plate toward the car body) and
        # accelerate the moving plate
        wrench[:, 2] = static
        wrench[:, axis] += -force + args.moving_mass * acc
        rep = check_trajectory(log.t, poses, geometry=geometry, wrench_trajectory=wrench,
                               limits=limits)
        entry = rep.to_dict()
        print(f"platform {k} ({log.direction}):")
        for line in rep.summary().splitlines():
            print(f"  {line}")
        if args.following:
            fe = following_error(getattr(log, f"zg{k}"), zb)
            entry["following_error"] = fe.to_dict()
            print(f"  following error vs commanded irregularity: max {fe.max_abs_error*1e3:.4g} "
                  f"mm, realised peak-to-peak {fe.realised_peak_to_peak*1e3:.4g} mm, ratio "
                  f"{100 * fe.error_ratio:.3g} %")
        reports[f"platform{k}"] = entry
        worst = max(worst, 0 if rep.ok else 1)
    if json_out is not None:
        out = json_out
        write_atomic(out, json.dumps({"log": str(args.log), "reports": reports}, indent=2,
                                     default=float))
        print(f"wrote {out}")
    print("all platform limits respected" if worst == 0 else
          "platform limits exceeded (exit code 1)", file=sys.stderr)
    return worst


def _codegen(args) -> int:
    from hldesign.rig.actuators import build_active_rig
    from hldesign.rig.codegen import generate
    from hldesign.rig.from_set import rig_parameters_from_set

    if args.out and args.output_dir and Path(args.out) != Path(args.output_dir):
        raise ParameterError(f"OUT {args.out!r} and --output-dir {args.output_dir!r}; give one")
    if not (args.out or args.output_dir):
        raise ParameterError("no output directory: give OUT or --output-dir DIR")
    out = Path(args.out or args.output_dir)
    check_output_dir(out, args.force)
    acts, rest = _split_actuator_items(args.set)
    set_part, rig_part = rig_overrides(rest, args.direction)
    params = rig_parameters_from_set(args.parameters, args.direction, set_overrides=set_part,
                                     **rig_part)
    steps = None
    if args.law == "lqg":
        from hldesign.rig.active_control import lqg_codegen_steps

        rig, steps = lqg_codegen_steps(params, args.direction, args.parameters, acts)
    else:
        rig = build_active_rig(args.parameters, args.direction, args.law, sampled=True,
                               rig_parameters=params, overrides=acts)
    provenance = f"parameter set {args.parameters}" + (
        f" with {', '.join(args.set)}" if args.set else "") + f", {args.law} law"
    with staged_output_dir(out) as stage:
        files = generate(rig, stage, provenance, steps)
    print(f"wrote {out}: " + ", ".join(f.name for f in files))
    print(f"  {args.direction}, {args.law}, controller period "
          f"{rig.controller_period:g} s; build with `make -C {out}`, see {out / 'README.md'}")
    return 0


def register(subparsers) -> None:
    """Add ``hldesign rig`` and its subcommands."""
    p = subparsers.add_parser(
        "rig", help="reduced-scale rig: scaling, synthetic logs, platform checks, real-time C",
        description="The KRRI 1/10 hardware-in-the-loop rig (the KRRI reduced-scale "
                    "vehicle report, README Sources; docs/rig.md).")
    sub = p.add_subparsers(dest="rig_command", metavar="SUBCOMMAND", required=True)

    s = sub.add_parser("scale", help="scale a parameter set by the similarity law",
                       description="Scale a parameter set by the seed-001 similarity law "
                       "(length phi, mass phi^3, time phi^0.5, stiffness phi^2, damping "
                       "phi^2.5).")
    s.add_argument("--parameters", default="krri2021_full", metavar="NAME|FILE.toml",
                   help="built-in set name or TOML file (default: krri2021_full)")
    s.add_argument("--factor", type=float, default=0.1, metavar="PHI",
                   help="length scale factor phi = model / original (default: 0.1)")
    s.add_argument("--out", metavar="FILE", help="write the scaled set to this TOML file")
    add_output_dir_option(s, what="scaled set (<name>_scaled.toml)", force=False)
    s.add_argument("--force", action="store_true",
                   help="overwrite --out if it exists, write into a non-empty --output-dir")
    s.set_defaults(func=_scale)

    m = sub.add_parser("simulate", help="write a synthetic rig log",
                       description="Simulate the hardware-in-the-loop rig (virtual bogies "
                       "integrated by RK4 at 1 kHz from the measured load-cell force, "
                       "platforms with a 20 Hz lag, physical car body) on the German "
                       "low-interference spectrum and write a rig log "
                       "(hldesign-rig-log 1: docs/rig.md, Logs); with --controller, with "
                       "the voice coils and an active controller at the rig's tick "
                       "(docs/active.md).")
    m.add_argument("--direction", choices=("vertical", "lateral"), default="vertical",
                   help="direction of the run (default: vertical)")
    m.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="run length [s] (default: 10)")
    m.add_argument("--seed", type=seed_value, default=DEFAULT_SEED, metavar="N",
                   help=f"irregularity and noise seed (default: {DEFAULT_SEED})")
    m.add_argument("--irregularity-gain", type=float, default=1.0, metavar="GAIN",
                   help="amplitude factor on the irregularity [-] (default: 1)")
    m.add_argument("--delayed", action="store_true",
                   help="rear bogie sees the front's irregularity delayed by the bogie spacing")
    m.add_argument("--parameters", default="krri2021_reduced", metavar="NAME|FILE.toml",
                   help="parameter set for the rig (default: krri2021_reduced)")
    m.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a rig parameter in SI units, by its parameter-set name as "
                        "in the other commands (secondary.vertical_damping=200, "
                        "vehicle.carbody_mass=12, rig.loadcell_gain=1.02) or its rig name "
                        "(c_secondary=200), with --controller also an actuator one "
                        "(actuator.current_limit=2); repeatable")
    m.add_argument("--controller", choices=RIG_CONTROLLER_CHOICES, default=None,
                   help="run the voice coils with this controller at the rig's tick: none "
                        "(coils off), skyhook (the set's sampled law) or lqg (the full-scale "
                        "design, similarity-scaled); coil current limited; the log gains "
                        "fa1, fa2, ia1, ia2 (default: the rig without voice coils)")
    m.add_argument("--out", metavar="FILE", help="rig log file to write (CSV)")
    add_output_dir_option(m, what="rig log (rig_<direction>_seed<N>.csv)", force=False)
    m.add_argument("--force", action="store_true",
                   help="overwrite --out if it exists, write into a non-empty --output-dir")
    m.set_defaults(func=_simulate)

    c = sub.add_parser("check", help="check a log's platform motion against the limits",
                       description="Check the platform (bogie) trajectories of a rig log "
                       "against the Stewart platform limits of the KRRI rig (report "
                       "Table 2; README Sources): "
                       "workspace, actuator stroke and force. Exit code 1 if a limit is "
                       "exceeded.")
    c.add_argument("log", metavar="LOG", help="rig log file")
    c.add_argument("--workspace", type=float, default=0.005, metavar="M",
                   help="platform workspace per axis [m] (default: 0.005)")
    c.add_argument("--stroke", type=float, default=0.010, metavar="M",
                   help="actuator stroke [m] (default: 0.010)")
    c.add_argument("--continuous-force", type=float, default=70.0, metavar="N",
                   help="actuator continuous (r.m.s.) force [N] (default: 70)")
    c.add_argument("--peak-force", type=float, default=210.0, metavar="N",
                   help="actuator peak force [N] (default: 210)")
    c.add_argument("--carbody-mass", type=float, default=10.0, metavar="KG",
                   help="car-body mass whose half each platform carries [kg] (default: 10)")
    c.add_argument("--static-load", type=float, default=None, metavar="N",
                   help="static vertical load on each platform [N] (default: g * mass / 2, "
                   "g of the krri2021_reduced parameter set)")
    c.add_argument("--moving-mass", type=float, default=0.0, metavar="KG",
                   help="moving mass of the platform top [kg] (default: 0)")
    c.add_argument("--following", action="store_true",
                   help="also report the following error against the commanded irregularity "
                   "(KRRI report Table 3; for irregularity-following runs)")
    c.add_argument("--json", metavar="FILE", help="write the report as JSON")
    add_output_dir_option(c, what="report (check.json)", force=False)
    c.add_argument("--force", action="store_true",
                   help="overwrite --json if it exists, write into a non-empty --output-dir")
    c.set_defaults(func=_check)

    g = sub.add_parser("codegen", help="write real-time C of the platform controller's steps",
                       description="Write C (CasADi code generation) of the rig controller's "
                       "virtual-bogie step (RK4 at the controller rate from the measured "
                       "load-cell forces, KRRI report section 2.3) and of the active controller "
                       "step (the voice coils' sampled law), with a header, static buffers (no "
                       "allocation), a CSV test harness (main.c), a Makefile and a README "
                       "giving the calling convention (docs/rig.md, Generated real-time code).")
    g.add_argument("out", nargs="?", default=None, metavar="OUT",
                   help="folder to write; the same as --output-dir")
    g.add_argument("--output-dir", default=None, metavar="DIR",
                   help="directory for the generated C (the same as the positional OUT); "
                        f"{OUTPUT_DIR_HELP}")
    g.add_argument("--direction", choices=("vertical", "lateral"), default="vertical",
                   help="direction of the rig (default: vertical)")
    g.add_argument("--law", choices=("skyhook", "groundhook", "lqg"), default="skyhook",
                   help="control law of the voice coils: the set's sampled skyhook or "
                        "groundhook, or lqg (the full-scale design of krri2021_full "
                        "similarity-scaled to the rig, discrete at its tick, coil current "
                        "limited in C; default: skyhook)")
    g.add_argument("--parameters", default="krri2021_reduced", metavar="NAME|FILE.toml",
                   help="parameter set with an [actuator] section (default: krri2021_reduced)")
    g.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a parameter as for rig simulate "
                   "(secondary.vertical_damping=200, or the rig name c_secondary=200) or an "
                   "actuator one (actuator.skyhook_vertical=200); SI units; repeatable")
    g.add_argument("--force", action="store_true", help="write into a non-empty "
                   "--output-dir (OUT); files of the same names are replaced")
    add_quiet_option(g)
    g.set_defaults(func=_codegen)


__all__ = ["register"]
