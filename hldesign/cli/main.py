"""The ``hldesign`` command: one entry point, one module per subcommand.

Each subcommand lives in its own module of :mod:`hldesign.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable
taking the parsed namespace and returning an exit code).  A subcommand module
that is not there (not built yet) is skipped.

Exit codes (docs/cli.md): 0 ran and within limits; 1 ran and a limit is
violated (contact, inadequate fit, no feasible design); 2 bad input or refused
(incl. the resource budget); 130 interrupted (SIGINT or SIGTERM); 3 an internal
error (a bug: please report it; ``HLDESIGN_DEBUG=1`` shows the traceback).
Errors raised as :class:`hldesign.errors.HLDesignError` are printed as one
line; nothing reaches the user as a bare traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys

# One BLAS/OpenMP thread per process, set before numpy is first imported (the subcommand
# modules load it): every linear-algebra workload here is small matrices, where OpenBLAS
# threads only contend (the prediction-error fit of a 10 s log took 19.5 s instead of
# 6.6 s on a busy 2-core machine); parallel work goes through hldesign.execution, whose
# workers are pinned the same way.  Set the variables to override.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from hldesign import __version__  # noqa: E402
from hldesign.errors import HLDesignError  # noqa: E402

#: Subcommand modules, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = ("simulate", "study", "linear", "tune", "rig", "identify", "sweep")

#: The one-line help of each subcommand, as its module registers it (``hldesign --help``
#: lists these without importing the modules, which pull numpy, CasADi, scipy ...).
COMMAND_HELP = {
    "simulate": "simulate one crossing per speed",
    "study": "design studies (clearance at 1000/2000 km/h)",
    "linear": "modes and frequency responses of the linearised model",
    "tune": "optimal suspension design against the clearance limits",
    "rig": "reduced-scale rig: scaling, synthetic logs, platform checks, real-time C",
    "identify": "identify rig parameters from rig logs",
    "sweep": "Monte Carlo / parameter sweeps of crossings (serial, processes, Dask)",
}

EXIT_INTERNAL_ERROR = 3


class UsageError(Exception):
    """A bad command line (unknown option, value of the wrong type or out of range)."""

    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog


class _HelpFormatter(argparse.HelpFormatter):
    """Wrap help text at spaces only (paths and names such as ``fra-6`` stay whole)."""

    def _split_lines(self, text, width):
        import textwrap

        text = self._whitespace_matcher.sub(" ", text).strip()
        return textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False)


class HLDesignArgumentParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``prog: error: ...``) and exit code 2.

    Subcommand parsers inherit the class, so every subcommand behaves the same.
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # noqa: D102 - argparse API
        raise UsageError(self.prog, f"{message} (see {self.prog} --help)")


def _memory_limit(text: str) -> int:
    from hldesign.resources import parse_bytes

    try:
        return parse_bytes(text, "--memory-limit")
    except HLDesignError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_MEMORY_HELP = ("memory one piece of work may allocate, e.g. 8G, 512M (default: "
                "HLDESIGN_MEMORY_LIMIT or half the available memory); work estimated above it "
                "is refused with exit code 2 before it allocates")


def _add_to_leaves(parser: argparse.ArgumentParser) -> None:
    """Accept ``--memory-limit`` after the subcommand too (``simulate --memory-limit 4G``)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for action in subs:
        for child in set(action.choices.values()):
            _add_to_leaves(child)
    if parser.prog != "hldesign":
        parser.set_defaults(prog_name=parser.prog)
    if parser.prog != "hldesign" and not any(
            "--memory-limit" in a.option_strings for a in parser._actions):
        parser.add_argument("--memory-limit", type=_memory_limit, default=argparse.SUPPRESS,
                            metavar="SIZE", help=_MEMORY_HELP)
    leaf = not subs and parser.prog != "hldesign"
    options = {o for a in parser._actions for o in a.option_strings}
    if leaf and "--quiet" not in options:
        parser.add_argument("--quiet", action="store_true",
                            help="no progress lines or warnings on stderr (errors still)")
    if leaf and "--verbose" not in options:
        parser.add_argument("--verbose", action="store_true",
                            help="more detail on stderr (what is built, compiled, cached)")


def _wanted_command(argv) -> str | None:
    """The subcommand named in ``argv`` (its first token that is one), or None."""
    for item in argv or ():
        if item in SUBCOMMAND_MODULES:
            return item
    return None


def _available(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(f"hldesign.cli.{name}") is not None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """Return the top-level argument parser.

    Parameters
    ----------
    argv : list of str, optional
        The command line about to be parsed.  Only the subcommand it names is
        imported and registered in full; the others are listed by name and help
        (so ``hldesign --version`` and ``hldesign --help`` import none of the
        numerical libraries).  Without ``argv`` every subcommand is registered.
    """
    parser = HLDesignArgumentParser(
        prog="hldesign",
        description="Dynamics and design of Hyperloop / maglev capsules on flexible guideways. "
                    "Exit codes: 0 ran and within limits, 1 ran and a limit is violated, "
                    "2 bad input or refused, 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"hldesign {__version__}")
    parser.add_argument("--memory-limit", type=_memory_limit, default=None, metavar="SIZE",
                        help=_MEMORY_HELP)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = _wanted_command(argv) if argv is not None else None
    for name in SUBCOMMAND_MODULES:
        if argv is not None and name != wanted:
            if _available(name):   # listed, not imported
                subparsers.add_parser(name, help=COMMAND_HELP.get(name), add_help=False)
            continue
        try:
            module = importlib.import_module(f"hldesign.cli.{name}")
        except ModuleNotFoundError as exc:  # subcommand not built yet
            if exc.name == f"hldesign.cli.{name}":
                continue
            raise
        module.register(subparsers)
    _add_to_leaves(parser)
    return parser


def _on_signal(signum, frame):  # noqa: ARG001 - signal handler signature
    """SIGINT / SIGTERM: remember the interrupt (native code may swallow the exception) and stop."""
    from hldesign import interrupts

    interrupts.request_interrupt()
    raise KeyboardInterrupt


def _install_handlers() -> dict:
    """SIGINT and SIGTERM -> :func:`_on_signal`; returns the previous handlers (main thread)."""
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[sig] = signal.signal(sig, _on_signal)
        except ValueError:  # not the main thread (e.g. called from a test worker)
            pass
    return previous


def _guess_prog(argv) -> str:
    """``hldesign <command>`` from the raw arguments (the first subcommand name in them)."""
    for item in argv:
        if item in SUBCOMMAND_MODULES:
            return f"hldesign {item}"
    return "hldesign"


def _interrupted(prog: str) -> int:
    """One line and 130; a second signal meanwhile is ignored (no traceback on the way out)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass
    if _deadline is None or _deadline.announced():   # else the deadline printed it
        print(f"{prog}: interrupted", file=sys.stderr)
    _forget_unhandled_interrupt()
    return 130


def _forget_unhandled_interrupt() -> None:
    """Keep exit code 130 although a KeyboardInterrupt passed through embedded Python code.

    CPython (3.11) sets ``_Py_UnhandledKeyboardInterrupt`` when a KeyboardInterrupt
    leaves code run by ``PyRun_*`` (extension modules use it while they import),
    even if the interrupt is caught later; at exit it then kills itself with
    SIGINT (exit status -2) instead of returning 130.  The interrupt *was*
    handled here, so the flag is reset.
    """
    try:
        import ctypes

        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (ImportError, ValueError, AttributeError, OSError):
        pass


def _run(argv, state: dict) -> int:
    """Parse and run; ``state["prog"]`` / ``state["args"]`` are filled in on the way."""
    from hldesign import interrupts

    if interrupts.pop_early():   # arrived while ``python -m hldesign`` imported this
        raise KeyboardInterrupt
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"{exc.prog}: error: {plain_message(exc)}", file=sys.stderr)
        return 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    state["args"] = args
    state["prog"] = getattr(args, "prog_name", f"hldesign {args.command}")
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    _set_verbosity(args)
    from hldesign.resources import set_memory_limit

    if args.memory_limit is not None:
        set_memory_limit(args.memory_limit)
    with interrupts.quiet_native_interrupt_messages():
        code = int(args.func(args) or 0)
    interrupts.check_interrupt()  # an interrupt a native solver swallowed still stops
    if state["program"]:
        _ignore_signals()   # finished: its output is complete, a signal now changes nothing
    return code


def _ignore_signals() -> None:
    """SIGINT and SIGTERM ignored from now on (main thread; the command has finished)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass


def plain_message(exc) -> str:
    """An error message as one line of plain text.

    Only the first line is kept, ``np.float64(0.1)``-style reprs become ``0.1`` and a
    run of 16 or more digits (an integer typed with 170 digits) becomes ``1e+170``.
    """
    import re

    text = (str(exc).strip().splitlines() or [""])[0]
    text = re.sub(r"np\.(?:float|int|uint)\d*\(([^()]*)\)", r"\1", text)

    def short(m):
        digits = m.group(0)
        return f"{float(digits):.3g}" if len(digits) < 309 else "a number beyond 1e308"

    return re.sub(r"(?<![\w.])\d{16,}(?![\w.])", short, text)


def _set_verbosity(args) -> None:
    """``--verbose``: hldesign's INFO messages; ``--quiet``: only errors (every command)."""
    if getattr(args, "verbose", False) and getattr(args, "quiet", False):
        raise UsageError(getattr(args, "prog_name", "hldesign"),
                         "--quiet and --verbose exclude each other")
    level = (logging.INFO if getattr(args, "verbose", False) else
             logging.ERROR if getattr(args, "quiet", False) else None)
    if level is not None:
        logging.getLogger("hldesign").setLevel(level)


def _internal_error(prog: str, exc: Exception) -> int:
    first = (str(exc).strip().splitlines() or [""])[0][:300]
    print(f"{prog}: internal error: {type(exc).__name__}: {first} "
          "(a bug, please report it; HLDESIGN_DEBUG=1 shows the traceback)", file=sys.stderr)
    return EXIT_INTERNAL_ERROR


def main(argv: list[str] | None = None, *, program: bool = False) -> int:
    """Run the ``hldesign`` command line and return its exit code.

    SIGINT and SIGTERM are handled from the first moment (before the subcommands'
    heavy imports and model builds): either ends the command with exit code 130
    and one line ``interrupted``.  An error raised after an interrupt arrived
    (a native solver or a CasADi callback turning the interrupt into its own
    exception) is the interrupt, not an internal error.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).
    program : bool
        True when this is the ``hldesign`` program (:func:`entry`): once the command
        has finished (its outputs written, its exit code known; also after an error)
        SIGINT and SIGTERM are ignored until the process ends, so a signal during the interpreter's
        exit neither kills it (exit status -15) nor turns a complete run into 130.
        False (a call from Python): the previous handlers are restored.
    """
    from hldesign import interrupts

    previous = _install_handlers()
    interrupts.clear()
    argv = sys.argv[1:] if argv is None else list(argv)
    # prog: for an interrupt before parsing
    state = {"prog": _guess_prog(argv), "args": None, "program": program}
    try:
        return _run(argv, state)
    except BaseException as exc:
        code = _exit_code(exc, state)
        if code is None:
            raise
        return code
    finally:
        _after_command(state, previous)


def _exit_code(exc: BaseException, state: dict) -> int | None:
    """The exit code of a command that raised ``exc``, its one line printed; None: re-raise."""
    from hldesign import interrupts

    prog = state["prog"]
    if isinstance(exc, KeyboardInterrupt):
        return _interrupted(prog)
    if isinstance(exc, UsageError):
        print(f"{exc.prog}: error: {plain_message(exc)}", file=sys.stderr)
        return 2
    if isinstance(exc, HLDesignError):
        if interrupts.interrupted():  # e.g. "IPOPT stopped: User_Requested_Stop"
            return _interrupted(prog)
        print(f"{prog}: error: {plain_message(exc)}", file=sys.stderr)
        return 2
    if isinstance(exc, BrokenPipeError):  # output piped into head & co.
        return 0
    if isinstance(exc, MemoryError):
        print(f"{prog}: error: out of memory; lower the problem size or set "
              "--memory-limit so that the work is refused before it allocates", file=sys.stderr)
        return 2
    if not isinstance(exc, Exception):
        return None  # SystemExit & co.
    if interrupts.interrupted():  # RuntimeError: Error in Function::call ... (CasADi)
        return _interrupted(prog)
    if os.environ.get("HLDESIGN_DEBUG"):
        return None  # the traceback on request
    return _internal_error(prog, exc)  # a bug: one line


def _after_command(state: dict, previous: dict) -> None:
    """Undo the command's process-wide settings; the program then ignores signals."""
    from hldesign.cli.progress import close_all

    close_all()  # a bar an error or interrupt left on the terminal
    if getattr(state["args"], "memory_limit", None) is not None:
        from hldesign.resources import set_memory_limit

        set_memory_limit(None)
    logging.getLogger("hldesign").setLevel(logging.NOTSET)
    if state["program"]:   # the exit code is decided: the program ignores signals from now on
        _ignore_signals()
    else:
        for sig, old in previous.items():
            signal.signal(sig, old)


#: The :class:`~hldesign.cli.exit_deadline.ExitDeadline` of the running program (set by
#: :func:`entry`; None when :func:`main` is called from Python).
_deadline = None


def entry() -> int:
    """The ``hldesign`` program: :func:`main` with an exit deadline after SIGINT / SIGTERM.

    Whatever holds up the orderly exit after an interrupt (a native call that does
    not return, an exit hook that waits on a thread), the process ends with exit
    code 130 within :data:`~hldesign.cli.exit_deadline.GRACE_S` seconds.  The
    deadline stays armed through the interpreter's exit when the command was
    interrupted; it is for the program only, never for :func:`main` called in a
    Python session.

    A signal that arrives once the command has finished (``main(program=True)``)
    is ignored: the exit code is the command's own (0, 1 or 2), its outputs are
    complete.  docs/cli.md, "Interrupts and outputs".
    """
    global _deadline
    from hldesign.cli.exit_deadline import ExitDeadline

    _deadline = ExitDeadline(lambda: f"{_guess_prog(sys.argv[1:])}: interrupted").start()
    from hldesign._malloc import _tune_malloc

    _tune_malloc(always=True)     # a command crosses repeatedly: keep freed heap (glibc)
    code = main(program=True)
    if code != 130:
        _deadline.stop()
        _deadline = None
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(entry())
