"""``hldesign sweep``: many crossings (speed x track x parameter x realisation) into a Zarr store.

Exit codes: 0 ran, no crossing in contact; 1 ran, some crossing in contact
(unless ``--no-fail-on-contact``) or failed; 2 bad input / refused (bad sweep
file, unknown name, unreachable scheduler, budget); 130 interrupted (the
store keeps every finished record; rerun the same command to resume).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from hldesign.cli import progress as cli_progress
from hldesign.cli.common import (
    DEFAULT_SEED,
    add_output_dir_option,
    add_speeds_option,
    add_transverse_modes_option,
    executor_choices,
    parse_assignments,
    refuse_existing_file,
    seed_value,
)
from hldesign.errors import ParameterError

DEFAULT_STORE = Path("hldesign-out/sweep.zarr")


def _floats(items, option: str) -> tuple[float, ...]:
    out = []
    for item in items:
        for s in str(item).replace(",", " ").split():
            try:
                out.append(float(s))
            except ValueError:
                raise ParameterError(f"{option} {item!r}: {s!r} is not a number") from None
    return tuple(out)


def _vary(text: str) -> tuple[str, tuple[float, ...]]:
    name, sep, values = str(text).partition("=")
    if not sep or not name.strip() or not values.strip():
        raise ParameterError(f"--vary {text!r}: expected NAME=V1,V2,... "
                             "(e.g. guideway.span_length=20,25,30)")
    return name.strip(), _floats([values], f"--vary {name.strip()}")


def register(subparsers) -> None:
    """Add the ``sweep`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "sweep", help="Monte Carlo / parameter sweeps of crossings (serial, processes, Dask)",
        description="Run one crossing per point of the grid speed x track x parameter x "
                    "realisation and store peak gaps per magnet, margins, ride comfort "
                    "(Sperling Wz, ISO 2631-1 a_w) and contact flags in a Zarr store, one "
                    "record per crossing.  Rerunning the same sweep resumes it.  The grid "
                    "comes from a TOML sweep file, a --preset or the options (options win).  "
                    "Exit 1 if any crossing is in contact.  See docs/sweep.md.")
    p.add_argument("file", nargs="?", type=Path, metavar="SWEEP.toml",
                   help="sweep file (keys: speeds, tracks, realisations, seed, parameters, "
                        "modes, magnets, guideway, distance, dt, start, components, [vary], "
                        "[set])")
    p.add_argument("--preset", choices=("envelope",),
                   help="envelope: kisilowski2020, 300-2000 km/h every 100, german-low/high "
                        "and fra-3..6 (use --realisations for its size)")
    g = p.add_argument_group("grid")
    add_speeds_option(g, default=None)
    g.add_argument("--tracks", nargs="+", metavar="NAME",
                   help="german-low | german-high | fra-1..fra-6 | none")
    g.add_argument("--vary", action="append", metavar="NAME=V1,V2,...",
                   help="the parameter axis, e.g. guideway.span_length=20,25,30 (SI; default: "
                        "the span length at its set value)")
    g.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="fixed parameter change in SI units, e.g. guideway.span_count=12; "
                        "repeatable")
    g.add_argument("--realisations", type=int, metavar="N",
                   help="track realisations per grid point (seeds SEED..SEED+N-1)")
    g.add_argument("--seed", type=seed_value, metavar="N",
                   help=f"first irregularity seed (default: {DEFAULT_SEED})")
    m = p.add_argument_group("model and run")
    m.add_argument("--parameters", metavar="NAME|FILE.toml",
                   help="parameter set (default kisilowski2020)")
    m.add_argument("--modes", type=int, metavar="N", help="bending modes per span (default 3)")
    add_transverse_modes_option(m)
    m.add_argument("--magnets", choices=("linear", "ems", "eds"))
    m.add_argument("--guideway", choices=("flexible", "rigid"))
    m.add_argument("--distance", type=float, metavar="M",
                   help="run length in m (default: the guideway plus the car body)")
    m.add_argument("--dt", type=float, metavar="S", help="time step in s (default: chosen)")
    m.add_argument("--components", type=int, metavar="N",
                   help="cosines per synthesised track profile (default 2000)")
    e = p.add_argument_group("execution and output")
    e.add_argument("--executor", choices=executor_choices(),
                   help="where crossings run (default: dask LocalCluster, local processes "
                        "without the [distributed] extra; serial with --workers 1; dask "
                        "with --scheduler)")
    e.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: one per core)")
    e.add_argument("--batch", default="auto", metavar="N|auto",
                   help="crossings per worker task with processes / dask (default auto: "
                        "tasks of about 0.3 s, sized from the measured crossing time; a "
                        "Dask round trip costs a few ms per task)")
    e.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask scheduler (e.g. tcp://host:8786)")
    e.add_argument("--store", type=Path, default=None, metavar="DIR.zarr",
                   help=f"Zarr store, resumed if it holds this sweep (default {DEFAULT_STORE})")
    add_output_dir_option(e, what="sweep: the store DIR/sweep.zarr (same as --store "
                                  "DIR/sweep.zarr)", force=False,
                          note="created and checked to be writable before the work; an earlier "
                               "store of the same sweep there is resumed, of another sweep "
                               "refused unless --force")
    e.add_argument("--netcdf", type=Path, metavar="FILE.nc",
                   help="also export the store to a netCDF file")
    e.add_argument("--force", action="store_true",
                   help="replace a store (--store, --output-dir) holding another sweep; "
                        "overwrite --netcdf")
    e.add_argument("--no-fail-on-contact", action="store_true",
                   help="exit 0 even if some crossing is in contact")
    e.add_argument("--commit-every", type=int, default=64, metavar="N",
                   help="commit finished records to the store every N crossings (and at "
                        "least every 2 s; default 64)")
    e.add_argument("--p-max", type=float, default=0.1, metavar="P",
                   help="envelope: admissible P(contact per crossing) (default 0.1)")
    e.add_argument("--dry-run", action="store_true",
                   help="print the plan (tasks, store size, memory per crossing) and stop")
    e.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def _base_definition(args):
    """The definition before the command-line options: the file, the preset or ``--speeds``."""
    from hldesign.sweep import SweepDefinition, load_sweep_file
    from hldesign.sweep.presets import preset

    if args.file is not None and args.preset is not None:
        raise ParameterError("give a sweep file or --preset, not both")
    if args.file is not None:
        return load_sweep_file(args.file)
    if args.preset is not None:
        return preset(args.preset, realisations=args.realisations or 20)
    if not args.speeds:
        raise ParameterError("give --speeds (km/h), a sweep file or --preset")
    return SweepDefinition(speeds_kmh=_floats(args.speeds, "--speeds"))


#: command-line options copied into the definition as they are (option, field)
_PLAIN_OPTIONS = (("realisations", "realisations"), ("seed", "seed"),
                  ("parameters", "parameters"), ("modes", "modes"),
                  ("transverse_modes", "transverse_modes"), ("magnets", "magnets"),
                  ("guideway", "guideway"), ("distance", "distance"), ("dt", "dt"),
                  ("components", "components"))


def _option_changes(args, base) -> dict:
    """The definition's fields the command-line options set."""
    changes: dict = {}
    if args.speeds:
        changes["speeds_kmh"] = _floats(args.speeds, "--speeds")
    if args.tracks:
        changes["tracks"] = tuple(args.tracks)
    if args.vary:
        if len(args.vary) > 1:   # a second --vary must not silently replace the first
            raise ParameterError(f"--vary given {len(args.vary)} times ({'; '.join(args.vary)}): "
                                 "a sweep has one parameter axis; run one sweep per parameter")
        changes["vary"], changes["values"] = _vary(args.vary[0])
    if args.set:
        changes["overrides"] = dict(base.overrides) | parse_assignments(args.set, "--set")
    for opt, attr in _PLAIN_OPTIONS:
        if getattr(args, opt) is not None:
            changes[attr] = getattr(args, opt)
    return changes


def definition_from_args(args):
    """The sweep definition from the file / preset and the command-line options."""
    base = _base_definition(args)
    changes = _option_changes(args, base)
    if changes:
        where = "command line" if base.source == "command line" else \
            f"{base.source} + command line"
        base = dataclasses.replace(base, source=where, **changes)
    return base.validated()


def _batch(text: str):
    """``--batch`` as a positive integer or ``"auto"``."""
    if str(text).strip().lower() == "auto":
        return "auto"
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ParameterError(f"--batch {text}: must be a positive integer or 'auto'")
    return n


def _store(args) -> Path:
    """The store: ``--store``, ``--output-dir DIR`` -> ``DIR/sweep.zarr``, or the default."""
    if args.store is not None and args.output_dir is not None:
        raise ParameterError(f"give --store {args.store} or --output-dir {args.output_dir}, "
                             "not both")
    from hldesign.cli.common import check_writable_dir, refuse_dangling_link

    if args.store is not None:
        refuse_dangling_link(args.store, "--store")
    if args.output_dir is not None:
        refuse_dangling_link(args.output_dir, "--output-dir")
        if args.output_dir.exists() and not args.output_dir.is_dir():
            raise ParameterError(f"--output-dir {args.output_dir} exists and is not a "
                                 "directory")
        return check_writable_dir(args.output_dir) / "sweep.zarr"
    return args.store or DEFAULT_STORE


def _executor(args):
    """``--executor``; by default Dask, or local processes where the ``[distributed]`` extra
    is not installed (same records: the executors give bit-identical crossings)."""
    if args.scheduler:
        return "dask"
    if args.executor:
        return args.executor
    if args.workers == 1:
        return "serial"
    import importlib.util

    return "dask" if importlib.util.find_spec("distributed") is not None else "processes"


def _summary(ds) -> str:
    """Contacts k/n per track and varied value (rows) and speed (columns)."""
    import numpy as np

    from hldesign.sweep.task import STATUS

    done = ds["status"].values == STATUS["done"]
    contact = ds["contact"].values & done
    vary = ds["status"].dims[2]
    speeds = ds["speed"].values
    lines = [f"contacts / done crossings ({vary} in SI units; speeds in km/h)",
             f"{'track':<12} {vary:>12} " + " ".join(f"{v:>8g}" for v in speeds)]
    for j, t in enumerate(ds["track"].values):
        for k, val in enumerate(ds[vary].values):
            cells = [f"{int(np.sum(contact[i, j, k])):>3}/{int(np.sum(done[i, j, k])):<4}"
                     for i in range(len(speeds))]
            lines.append(f"{str(t):<12} {val:>12g} " + " ".join(f"{c:>8}" for c in cells))
    return "\n".join(lines)


def _check_run_options(args):
    """Refuse bad run options before any work; returns the ``--batch`` size."""
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers {args.workers}: must be >= 1")
    if args.scheduler is not None:   # a bad address is refused before the plan is printed
        from hldesign.execution import check_scheduler_address

        check_scheduler_address(args.scheduler)
    if args.workers is not None and args.scheduler is None:
        from hldesign.execution import check_local_workers

        check_local_workers(args.workers, "--workers")
    batch = _batch(args.batch)
    if args.commit_every < 1:
        raise ParameterError(f"--commit-every {args.commit_every}: must be >= 1")
    if not 0 < args.p_max < 1:
        raise ParameterError(f"--p-max {args.p_max}: must lie in (0, 1)")
    return batch


def _print_plan(plan) -> None:
    from hldesign.resources import format_bytes

    d = plan.definition
    print(f"sweep '{d.name}': {d.n_tasks} crossings ({' x '.join(map(str, d.shape))} "
          f"speed x track x {d.vary_dim} x realisation); store "
          f"~{format_bytes(plan.store_bytes)}; up to {plan.steps} steps, "
          f"~{format_bytes(plan.task_bytes)} per crossing", file=sys.stderr)


def _made_store(args) -> Path:
    """The store's path, its folder created."""
    store = _store(args)
    try:
        store.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--store {store}: cannot create folder {store.parent} "
                             f"({exc.strerror})") from None
    return store


def _report(args, d, out) -> int:
    """The outcome on stderr, the tables on stdout, the netCDF; returns the exit code."""
    from hldesign.sweep.envelope import envelope_table

    print(f"sweep '{d.name}': {out.n_run} crossings run, {out.n_skipped} already in "
          f"{out.store}; {out.n_contact} in contact, {out.n_failed} failed "
          f"({out.seconds:.1f} s)", file=sys.stderr)
    for msg in out.errors[:3]:
        print(f"sweep: failed crossing: {msg}", file=sys.stderr)
    print(_summary(out.dataset))
    if args.preset == "envelope":
        print(envelope_table(out.dataset, p_max=args.p_max))
    if args.netcdf is not None:
        from hldesign.sweep.store import export_netcdf

        export_netcdf(out.dataset, args.netcdf)
        print(f"sweep: wrote {args.netcdf}", file=sys.stderr)
    if out.n_failed or (out.n_contact and not args.no_fail_on_contact):
        return 1
    return 0


def run(args) -> int:
    """Run ``hldesign sweep``; returns the exit code."""
    from hldesign.sweep import plan_sweep, run_sweep

    batch = _check_run_options(args)
    definition = definition_from_args(args)
    if args.netcdf is not None:
        refuse_existing_file(args.netcdf, args.force)
    plan = plan_sweep(definition)
    d = plan.definition
    if args.dry_run or not args.quiet:
        _print_plan(plan)
    if args.dry_run:
        return 0
    store = _made_store(args)
    out = run_sweep(d, store, executor=_executor(args), workers=args.workers,
                    scheduler=args.scheduler, progress=cli_progress.rates(args.quiet, desc="sweep"),
                    force=args.force, plan=plan, flush_every=args.commit_every,
                    batch_size=batch)
    return _report(args, d, out)
