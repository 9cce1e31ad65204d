"""``hldesign linear``: modal table and Bode figures of a linearised capsule model."""

from __future__ import annotations

import argparse
import json
import math
import sys

from hldesign.atomic import write_atomic
from hldesign.cli.common import (
    add_figure_options,
    add_modes_option,
    add_output_dir_option,
    add_parameters_option,
    add_set_option,
    add_speeds_option,
    add_transverse_modes_option,
    check_output_dir,
    check_writable_dir,
    parse_assignments,
)
from hldesign.errors import ParameterError, SolverError

#: Largest car-body position ``--position`` accepts [m] (the parameter reader's length bound).
MAX_POSITION_M = 1e5


def _position(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"position must be a number in m, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"position must be finite, got {text!r}")
    if abs(v) > MAX_POSITION_M:
        raise argparse.ArgumentTypeError(
            f"position {v:g} m is beyond +-{MAX_POSITION_M:g} m (no guideway is that long)")
    return v


def register(subparsers) -> None:
    """Add the ``linear`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "linear", help="modes and frequency responses of the linearised model",
        description="Linearise a capsule model at its static equilibrium, print its modal "
        "table (natural frequency, damping ratio, dominant DOF) and, with --output-dir, write "
        "Bode figures of the track transmissibility to the gaps and car-body accelerations at "
        "each of --speeds, and linear.json.  Exit code: 0 every mode stable, 1 an unstable "
        "mode (negative damping ratio), 2 bad input, 130 interrupted.")
    add_parameters_option(p)
    p.add_argument("--layout", choices=("3d", "vertical", "lateral"), default="3d",
                   help="model layout (default: 3d)")
    p.add_argument("--guideway", choices=("flexible", "rigid"), default="flexible",
                   help="flexible simply supported spans (modal, frozen at --position) or a "
                        "rigid guideway (default: flexible, as in every command)")
    p.add_argument("--magnets", choices=("linear", "ems", "eds"), default="linear",
                   help="equivalent linear primary, EMS magnets or SC-EDS (needs an [eds] "
                        "section; its modes are those at the first of --speeds, each "
                        "transmissibility is linearised at its own speed) (default: linear)")
    add_modes_option(p, alias="--modes-per-span")
    add_transverse_modes_option(p)
    p.add_argument("--position", type=_position, default=None, metavar="X_M",
                   help="car-body position [m] the flexible guideway is frozen at "
                        "(default: mid-guideway)")
    add_speeds_option(p, default=(1000.0,),
                      help_extra=" for the track transmissibility (one figure per speed)")
    p.add_argument("--speed-kmh", dest="speeds", type=lambda t: [float(t)],
                   help=argparse.SUPPRESS)  # the old spelling, range-checked in run()
    add_set_option(p)
    add_output_dir_option(p, what="Bode figures and modes/frequency data (linear.json)")
    add_figure_options(p)
    p.set_defaults(func=run)


def _check_modes_physical(modes) -> None:
    """Refuse a modal result that is not physics (non-finite, or every mode at 0 Hz)."""
    bad = [m for m in modes if not (math.isfinite(m.frequency_hz)
                                    and math.isfinite(m.damping_ratio))]
    if bad:
        raise SolverError(f"the linearised model has {len(bad)} non-finite eigenvalue(s) "
                          f"(mode {bad[0].index}, {bad[0].dominant}); check the parameter "
                          "values for extreme magnitudes")
    if modes and max(m.frequency_hz for m in modes) <= 0.0:
        raise SolverError("every mode of the linearised model is at 0 Hz: the stiffness or mass "
                          "values are degenerate")


def run(args) -> int:
    """Print the modal table; write figures and data; return 0, or 1 with an unstable mode."""
    import numpy as np

    from hldesign.cli.common import SPEED_RANGE_KMH, fmt
    from hldesign.linear import (
        bode_figure,
        linearize,
        modal_analysis,
        modal_table,
        track_frequency_response,
    )
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set

    lo, hi = SPEED_RANGE_KMH
    for v in args.speeds:
        if not (lo <= v <= hi):
            raise ParameterError(f"speed {fmt(v)} km/h is outside {lo:g}..{hi:g} km/h")
    out = args.output_dir
    if out is not None:
        check_output_dir(out, args.force)
        check_writable_dir(out)  # before the work
    ps = load_parameter_set(args.parameters, parse_assignments(args.set))
    model = build_capsule_model(ps, layout=args.layout, guideway=args.guideway,
                                magnets=args.magnets, modes_per_span=args.modes,
                                transverse_modes_per_span=args.transverse_modes)
    from hldesign.model.eds import RUN_SPEED

    eds = RUN_SPEED in model.parameter_names  # SC-EDS: the modes depend on the speed
    sys_ = linearize(model, position=args.position,
                     speed=args.speeds[0] / 3.6 if eds else None)
    modes = modal_analysis(sys_)
    _check_modes_physical(modes)
    title = (f"modes of {model.name}"
             + (f" at {fmt(args.speeds[0])} km/h" if eds else "")
             + (f" frozen at x = {sys_.operating_point.position:g} m" if model.beam else ""))
    print(modal_table(modes, title))
    unstable = [m for m in modes if m.damping_ratio < 0]
    if unstable:
        print(f"warning: {len(unstable)} unstable mode(s): "
              + ", ".join(f"{m.frequency_hz:.3g} Hz ({m.dominant})" for m in unstable),
              file=sys.stderr)
    if out is not None:
        _write_outputs(model, sys_, modes, args.speeds, out, bode_figure,
                       track_frequency_response, np, fmt=getattr(args, "figure_format", "png"),
                       dpi=getattr(args, "dpi", None))
    return 1 if unstable else 0


def _write_outputs(model, sys_, modes, speeds, out, bode_figure, track_frequency_response, np,
                   fmt: str = "png", dpi: float | None = None):
    from hldesign.model.eds import RUN_SPEED
    from hldesign.plotting.style import save_figure

    f = np.geomspace(0.1, 100.0, 500)
    data = {"model": model.name, "speeds_kmh": list(speeds),
            "modes": [m.to_dict() for m in modes], "frequency_responses": {}}
    written = []
    eds = RUN_SPEED in model.parameter_names  # SC-EDS: linearised anew at each speed
    for v in speeds:
        speed = v / 3.6
        per_speed = data["frequency_responses"].setdefault(f"{v:g}", {})
        for direction in ("vertical", "lateral"):
            if not any(getattr(c, f"{direction}_input") for c in model.magnets):
                continue
            gaps = [n for n in sys_.output_labels if n.startswith(f"gap_{direction}_")]
            accs = [n for n in sys_.output_labels if n.startswith(f"acc_carbody_{direction}")]
            tr = track_frequency_response(model, speed, f, gaps + accs, direction,
                                          position=sys_.operating_point.position,
                                          sys=None if eds else sys_)
            per_speed[direction] = tr.to_dict()
            for kind, names in (("gap", gaps), ("carbody_acc", accs)):
                if not names:
                    continue
                fig = bode_figure(tr, names, modes=modes,
                                  title=f"{model.name}: track {direction} profile -> "
                                  f"{kind.replace('_', ' ')} at {v:g} km/h")
                path = save_figure(fig, out / f"bode_{direction}_{kind}_{v:g}kmh.{fmt}", dpi)
                written.append(path)
    path = out / "linear.json"
    write_atomic(path, json.dumps(data, indent=1) + "\n")
    written.append(path)
    for pth in written:
        print(f"wrote {pth}")
