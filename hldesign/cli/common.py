"""Pieces every subcommand shares: option builders, value checks, output handling, exit codes.

Option builders (use them so that every command spells its options the same way)
------------------------------------------------------------------------------
``add_parameters_option(p)``   ``--parameters NAME|FILE.toml``
``add_set_option(p)``          ``--set SECTION.KEY=VALUE`` (repeatable)
``add_speeds_option(p)``       ``--speeds 1000 2000`` (km/h, a list; ``1000,2000`` also read;
                               ``--speed`` kept as a hidden alias where it existed)
``add_modes_option(p)``        ``--modes N`` (bending modes per span, 1..MAX_MODES_PER_SPAN)
``add_transverse_modes_option(p)``  ``--transverse-modes N`` (lateral / torsion modes, 0 = rigid)
``add_seed_option(p)``         ``--seed N`` (non-negative integer)
``add_dt_option(p)``           ``--dt S`` (time step, s)
``add_output_dir_option(p)``   ``--output-dir DIR`` and ``--force``
``add_fail_on_contact_option(p)``  ``--fail-on-contact`` / ``--no-fail-on-contact``
``add_quiet_option(p)``        ``--quiet`` (no progress on stderr)
``executor_choices()``         the ``--executor`` choices: the registered executor kinds

The global ``--memory-limit`` lives in :mod:`hldesign.cli.main`.

Exit codes (:data:`EXIT_OK` ...): 0 ran and within limits, 1 ran and a limit is
violated, 2 bad input or refused, 130 interrupted.

Progress convention: a callable ``progress(done, total, message)`` with ``done``
and ``total`` integers (work units finished / in all) and a one-line message;
:func:`stderr_progress` builds the CLI's (it prints ``[done/total] message`` on
stderr).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import tempfile
from pathlib import Path

from hldesign.errors import OutputExistsError, ParameterError

__all__ = [
    "DEFAULT_SEED", "EXIT_OK", "EXIT_VIOLATION", "EXIT_BAD_INPUT", "EXIT_INTERRUPTED",
    "MAX_MODES_PER_SPAN", "SPEED_RANGE_KMH",
    "add_dt_option", "add_fail_on_contact_option", "add_figure_options", "add_modes_option",
    "add_transverse_modes_option",
    "add_output_dir_option", "add_parameters_option", "add_quiet_option", "add_seed_option",
    "add_set_option", "add_speeds_option", "check_modes", "check_output_dir",
    "check_writable_dir", "fmt", "parse_assignments", "parse_speed_list", "prepare_output_dir",
    "refuse_dangling_link", "refuse_existing_file", "seed_value", "staged_output_dir",
    "stderr_progress", "violation_exit_code",
]

EXIT_OK = 0
EXIT_VIOLATION = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

#: Speeds a crossing is simulated at [km/h].  Below 1 km/h the crossing is quasi-static
#: (use ``linear`` or the static equilibrium); above 4000 km/h no hyperloop or maglev
#: design exists and the time step would be chosen from speeds the model was never meant for.
SPEED_RANGE_KMH = (1.0, 4000.0)

#: Bending modes per span.  Mode n of a span bends at n^2 f1 (f1 about 4-6 Hz for the built-in
#: guideways): mode 20 is above 1.6 kHz, beyond what the 5 m magnets' averaging passes; more
#: modes only shrink the stable time step and grow the state (``--modes 200`` is 135 GiB).
MAX_MODES_PER_SPAN = 20


def fmt(value) -> str:
    """A number for a message: ``np.float64(0.1)`` -> ``0.1`` (never a numpy repr).

    Whole numbers below 1e15 are written out (``4294967295``), larger ones and
    floats with ``%g`` (``1e+170``, never 170 digits).
    """
    import numbers

    if isinstance(value, numbers.Integral) and not isinstance(value, bool) \
            and abs(int(value)) < 10**15:
        return str(int(value))
    try:
        return f"{float(value):g}"
    except OverflowError:
        return "a number beyond 1e308"
    except (TypeError, ValueError):
        return str(value)


# --------------------------------------------------------------------------
# value types and checks
# --------------------------------------------------------------------------
def _speed_value(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"speed must be a number in km/h, got {text!r}") from None
    lo, hi = SPEED_RANGE_KMH
    if not (lo <= v <= hi):
        raise argparse.ArgumentTypeError(
            f"speed {text} km/h is outside {lo:g}..{hi:g} km/h (below {lo:g} km/h a crossing "
            f"is quasi-static: use 'hldesign linear'; above {hi:g} km/h no hyperloop design "
            "exists)")
    return v


def parse_speed_list(text: str) -> list[float]:
    """``"1000,2000"`` or ``"1000 2000"`` -> ``[1000.0, 2000.0]`` [km/h], each range-checked."""
    items = [s for s in str(text).replace(",", " ").split() if s]
    if not items:
        raise argparse.ArgumentTypeError("give at least one speed in km/h")
    return [_speed_value(s) for s in items]


class _SpeedsAction(argparse.Action):
    """``--speeds 1000 2000`` and ``--speeds 1000,2000``: one flat list of km/h."""

    def __call__(self, parser, namespace, values, option_string=None):
        out: list[float] = []
        for v in values if isinstance(values, list) else [values]:
            out += v
        if len(set(out)) != len(out):
            parser.error(f"argument {option_string}: repeated speed in {' '.join(map(fmt, out))}")
        setattr(namespace, self.dest, out)


class _SingleSpeedAlias(argparse.Action):
    """Hidden ``--speed V``: same as ``--speeds V``."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, list(values))


def add_speeds_option(p, default=(1000.0, 2000.0), required: bool = False,
                      alias: bool = False, help_extra: str = "") -> None:
    """``--speeds KMH [KMH ...]`` -> ``args.speeds`` (list of km/h).

    ``alias=True`` also accepts the older single-value ``--speed`` (hidden from ``--help``).
    """
    lo, hi = SPEED_RANGE_KMH
    d = "" if default is None else f"; default: {' '.join(fmt(v) for v in default)}"
    p.add_argument("--speeds", type=parse_speed_list, nargs="+", action=_SpeedsAction,
                   default=None if default is None else list(default),
                   required=required and not alias, metavar="KMH",
                   help=f"vehicle speeds in km/h, {lo:g}..{hi:g}, a list (--speeds 1000 2000)"
                        f"{help_extra}{d}")
    if alias:
        p.add_argument("--speed", dest="speeds", type=parse_speed_list,
                       action=_SingleSpeedAlias, help=argparse.SUPPRESS)


def check_modes(n: int, option: str = "--modes") -> int:
    """Refuse a mode count outside 1..:data:`MAX_MODES_PER_SPAN` with the reason."""
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ParameterError(f"{option} {n}: need a whole number of at least 1 mode per span")
    if n > MAX_MODES_PER_SPAN:
        raise ParameterError(
            f"{option} {n}: at most {MAX_MODES_PER_SPAN} bending modes per span (mode n bends "
            f"at n^2 f1, mode {MAX_MODES_PER_SPAN} already above 1.6 kHz where the magnets "
            "average the deflection out; more modes only add states and shrink the time step)")
    return int(n)


def _modes_value(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"modes must be a whole number, got {text!r}") from None
    try:
        return check_modes(n)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--modes {n}: ")) from None


def add_modes_option(p, default: int = 3, alias: str | None = None) -> None:
    """``--modes N`` -> ``args.modes``; ``alias`` (e.g. ``"--modes-per-span"``) kept hidden."""
    p.add_argument("--modes", type=_modes_value, default=default, metavar="N",
                   help=f"bending modes per span of the flexible guideway, "
                        f"1..{MAX_MODES_PER_SPAN} (default: {default})")
    if alias:
        p.add_argument(alias, dest="modes", type=_modes_value, help=argparse.SUPPRESS)


def _transverse_value(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--transverse-modes {text!r}: need a whole number") from None
    if not 0 <= n <= MAX_MODES_PER_SPAN:
        raise argparse.ArgumentTypeError(
            f"--transverse-modes {n}: need 0 (laterally rigid spans) .. {MAX_MODES_PER_SPAN}")
    return n


def add_transverse_modes_option(p) -> None:
    """``--transverse-modes N`` -> ``args.transverse_modes`` (``None``: as many as ``--modes``)."""
    p.add_argument("--transverse-modes", type=_transverse_value, default=None, metavar="N",
                   help="lateral-bending and torsion modes per span of the flexible guideway "
                        "(default: as many as --modes when the parameter set has the "
                        "transverse [guideway] fields; 0: laterally rigid spans)")


def _seed_value(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be a whole number, got {text!r}") from None
    if not 0 <= n < 2**32:
        raise argparse.ArgumentTypeError(f"seed must be in 0..{2**32 - 1}, got {text}")
    return n


#: The default ``--seed`` of every command (simulate, study, sweep, tune, rig simulate).
DEFAULT_SEED = 1


def seed_value(text: str) -> int:
    """An argparse type: a seed 0 <= N < 2^32 from ``text`` (one-line error otherwise)."""
    return _seed_value(text)


def add_seed_option(p, default: int | None = DEFAULT_SEED,
                    what: str = "the synthesised irregularity") -> None:
    """``--seed N`` -> ``args.seed`` (0 <= N < 2^32; default :data:`DEFAULT_SEED`).

    ``default=None`` leaves the seed to the command's other source (a sweep file); the
    help still names :data:`DEFAULT_SEED`, the value used when neither gives one.
    """
    p.add_argument("--seed", type=_seed_value, default=default, metavar="N",
                   help=f"random seed of {what} (non-negative integer; default: "
                        f"{DEFAULT_SEED if default is None else default})")


def _dt_value(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"dt must be a number in s, got {text!r}") from None
    if not (math.isfinite(v) and 1e-7 <= v <= 0.1):
        raise argparse.ArgumentTypeError(
            f"dt {text} s is outside 1e-07..0.1 s (the model's modes need steps well below "
            "0.1 s; below 1e-7 s a crossing takes billions of steps)")
    return v


def add_dt_option(p) -> None:
    """``--dt S`` -> ``args.dt`` (None: chosen from the model's fastest mode)."""
    p.add_argument("--dt", type=_dt_value, default=None, metavar="S",
                   help="time step in s, 1e-7..0.1 (default: chosen from the model's fastest "
                        "mode)")


def add_parameters_option(p, default: str = "kisilowski2020") -> None:
    """``--parameters NAME|FILE.toml``."""
    from hldesign.parameters import builtin_parameter_sets

    p.add_argument("--parameters", default=default, metavar="NAME|FILE.toml",
                   help=f"built-in parameter set ({', '.join(builtin_parameter_sets())}) or a "
                        f"TOML file in SI units (default: {default})")


def add_set_option(p) -> None:
    """``--set SECTION.KEY=VALUE`` (repeatable) -> ``args.set`` (list of str)."""
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one parameter in SI units, e.g. guideway.span_count=3 or "
                        "primary.lateral_damping=2e6; repeatable")


#: Help text every ``--output-dir`` ends with (the test of the shared options checks it).
OUTPUT_DIR_HELP = ("created and checked to be writable before the work starts; a non-empty "
                   "one is refused unless --force")


def add_output_dir_option(p, default=None, what: str = "outputs", force: bool = True,
                          note: str = OUTPUT_DIR_HELP) -> None:
    """``--output-dir DIR`` -> ``args.output_dir`` (a Path or ``default``) and ``--force``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    default : path-like, optional
        The directory used without the option (None: the command writes no files then,
        or takes them from its other output options).
    what : str
        What goes there, for the help text.
    force : bool
        Also add ``--force`` (False when the command defines its own).
    note : str
        The rest of the help text (:data:`OUTPUT_DIR_HELP`; ``sweep`` explains resuming).
    """
    d = f" (default: {default})" if default is not None else ""
    p.add_argument("--output-dir", type=Path, default=default, metavar="DIR",
                   help=f"directory for the {what}{d}; {note}")
    if force:
        p.add_argument("--force", action="store_true",
                       help="replace an earlier run's files in a non-empty --output-dir")


def prepare_output_dir(path, force: bool) -> Path:
    """:func:`check_output_dir` and :func:`check_writable_dir`: the ``--output-dir`` checks."""
    return check_writable_dir(check_output_dir(path, force))


def add_fail_on_contact_option(p, default: bool = True) -> None:
    """``--fail-on-contact`` / ``--no-fail-on-contact`` -> ``args.fail_on_contact``."""
    p.add_argument("--fail-on-contact", action=argparse.BooleanOptionalAction, default=default,
                   help="exit with code 1 when a gap reaches its clearance (contact) "
                        f"(default: {'on' if default else 'off: contact is a finding, exit 0'})")


def figure_dpi(text: str) -> float:
    """``--dpi``: a resolution between 30 and 1200 dots per inch."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 30.0 <= value <= 1200.0:
        raise argparse.ArgumentTypeError(f"{text} dpi is outside 30..1200")
    return value


def add_figure_options(p) -> None:
    """``--format png|svg|pdf`` (``args.figure_format``) and ``--dpi`` (``args.dpi``) of a
    command that writes figures (:mod:`hldesign.plotting.style`)."""
    p.add_argument("--format", dest="figure_format", choices=("png", "svg", "pdf"),
                   default="png", help="file format of the figures (default: png)")
    p.add_argument("--dpi", type=figure_dpi, default=100.0, metavar="DPI",
                   help="resolution of PNG figures in dots per inch (default: 100)")


def add_quiet_option(p) -> None:
    """``--quiet``: no progress lines on stderr."""
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def executor_choices() -> tuple:
    """The choices of every ``--executor`` option: the registered executor kinds
    (:func:`hldesign.executors.registry.executor_kinds`; imports only the standard library)."""
    from hldesign.executors.registry import executor_kinds

    return executor_kinds()


def violation_exit_code(violated: bool, fail: bool) -> int:
    """:data:`EXIT_VIOLATION` when a limit is violated and the command gates on it, else 0."""
    return EXIT_VIOLATION if (violated and fail) else EXIT_OK


def stderr_progress(quiet: bool = False, prefix: str = ""):
    """The CLI's ``progress(done, total, message)`` (:func:`hldesign.cli.progress.counts`)."""
    from hldesign.cli.progress import counts

    return counts(quiet, prefix)


# --------------------------------------------------------------------------
# NAME=VALUE
# --------------------------------------------------------------------------
def parse_assignments(items, option: str = "--set", form: str = "NAME=VALUE") -> dict:
    """``["name=value", ...]`` -> ``{"name": float(value)}``, one clear error per bad item.

    ``form`` is how the expected syntax is shown in the error message.  A name given
    twice is refused (the second value would silently replace the first).
    """
    out = {}
    for item in items or []:
        name, sep, value = str(item).partition("=")
        if not sep or not name.strip():
            raise ParameterError(f"{option} {item!r}: expected {form}")
        if name.strip() in out:   # the second would silently replace the first
            raise ParameterError(f"{option} {name.strip()} given twice ({fmt(out[name.strip()])} "
                                 f"and {value.strip()}); give each name once")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ParameterError(f"{option} {item!r}: {value!r} is not a number") from None
        if not math.isfinite(out[name.strip()]):
            raise ParameterError(f"{option} {item!r}: the value must be finite")
    return out


# --------------------------------------------------------------------------
# outputs: checked before the work, staged, never lost
# --------------------------------------------------------------------------
def refuse_dangling_link(path, option: str = "") -> Path:
    """Refuse a symbolic link that leads nowhere (a loop, or a missing target) as an output.

    ``Path.exists`` is False for such a link, so without this check the output would
    replace the user's link (a file) or fail only after the work (a directory).
    """
    path = Path(path)
    if os.path.islink(path) and not os.path.exists(path):
        what = f"{option} {path}" if option else str(path)
        raise OutputExistsError(f"{what} is a symbolic link that leads nowhere (a loop or a "
                                "missing target); refusing to write through or over it")
    return path


def refuse_existing_file(path, force: bool) -> Path:
    """Check an output file before any work is done.

    Raises :class:`OutputExistsError` if ``path`` exists and ``force`` is false (or is
    a symbolic link that leads nowhere), and :class:`ParameterError` if its folder
    does not exist or is not writable.
    """
    path = refuse_dangling_link(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; refusing to overwrite it (use --force)")
    if path.is_dir():
        raise OutputExistsError(f"{path} is a directory, not a file")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ParameterError(f"{path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ParameterError(f"{path}: folder {parent} is not writable")
    return path


#: Name of the marker an unfinished run leaves in its staging directory.
INCOMPLETE_MARKER = "INCOMPLETE"


def _partial_dirs(final: Path) -> list[Path]:
    parent = final.parent if str(final.parent) else Path(".")
    if not parent.is_dir():
        return []
    return sorted(d for d in parent.glob(f".{final.name}.partial-*")
                  if (d / INCOMPLETE_MARKER).exists())


def check_output_dir(path, force: bool) -> Path:
    """Refuse a file, or a non-empty directory unless ``force``; does not create it.

    What an interrupted run left behind (a ``.<name>.partial-*`` staging directory
    holding :data:`INCOMPLETE_MARKER`, see :func:`staged_output_dir`) is named in
    the message; with ``force`` it is removed.
    """
    path = refuse_dangling_link(path, "--output-dir")
    partial = _partial_dirs(path)
    if partial and not force:
        raise OutputExistsError(
            f"an interrupted run left {partial[0]} (incomplete, not a result) for {path}; use "
            "--force to remove it and run again, or choose another --output-dir")
    if path.exists():
        if not path.is_dir():
            raise OutputExistsError(f"{path} exists and is not a directory")
        if any(path.iterdir()) and not force:
            raise OutputExistsError(f"{path} exists and is not empty; use --force to write "
                                    "into it")
    for d in partial:
        shutil.rmtree(d, ignore_errors=True)
    return path


def check_writable_dir(path, option: str = "--output-dir") -> Path:
    """Create ``path`` (with parents) and prove it writable by writing a probe file.

    Raises
    ------
    ParameterError
        The directory cannot be created or written to (names the path and the reason).
    """
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".hldesign-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ParameterError(f"{option} {path}: cannot write there "
                             f"({exc.strerror or exc})") from None
    return path


@contextlib.contextmanager
def staged_output_dir(final):
    """Write into a temporary sibling of ``final``; move the files into ``final`` on success.

    The staging directory ``.<name>.partial-XXXX`` (next to ``final``, so the move
    is a rename on the same file system) holds :data:`INCOMPLETE_MARKER` until the
    block ends normally.  On an exception or an interrupt it stays, with the
    marker: an interrupted output is never mistaken for a result, nothing written
    is lost, and the next run names it (:func:`check_output_dir`).  On success
    each file is renamed into ``final`` (created; files of the same name are
    replaced) and the staging directory is removed.  If the move fails the
    files stay in the staging directory and the error says so.

    Yields
    ------
    pathlib.Path
        The staging directory to write into.
    """
    final = Path(final)
    parent = final.parent if str(final.parent) else Path(".")
    check_writable_dir(parent)
    stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=parent))
    marker = stage / INCOMPLETE_MARKER
    marker.write_text(f"hldesign run in progress or interrupted; destination {final}\n",
                      encoding="utf-8")
    yield stage
    try:
        final.mkdir(parents=True, exist_ok=True)
        for child in sorted(stage.iterdir()):
            if child.name != INCOMPLETE_MARKER:
                os.replace(child, final / child.name)
    except OSError as exc:
        raise ParameterError(f"cannot move the result into {final} ({exc.strerror or exc}); "
                             f"it is kept in {stage}") from None
    marker.unlink()
    shutil.rmtree(stage, ignore_errors=True)
