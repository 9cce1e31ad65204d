"""Interrupts that stop: SIGINT / SIGTERM during long numerical work.

Native solvers (IPOPT, CVODES, compiled loops) run outside the Python
interpreter, so a Ctrl-C arriving there is seen by Python only when control
comes back, and CasADi may turn it into a solver status
(``NonIpopt_Exception_Thrown``, ``User_Requested_Stop``) instead of an
exception.  Wrap such work in :func:`interruptible` and the interrupt is
remembered and re-raised as :class:`KeyboardInterrupt` as soon as the solver
returns, whatever status it reported; callers never start another round.

The command line turns :class:`KeyboardInterrupt` into exit code 130 and the
word "interrupted".
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["interruptible", "interrupted", "check_interrupt", "clear", "request_interrupt",
           "quiet_native_interrupt_messages"]

_flag = threading.Event()


def interrupted() -> bool:
    """True once SIGINT or SIGTERM arrived inside :func:`interruptible`."""
    return _flag.is_set()


def request_interrupt() -> None:
    """Remember an interrupt (for signal handlers installed elsewhere, e.g. the CLI)."""
    _flag.set()


def clear() -> None:
    """Forget an earlier interrupt (for tests and long-lived sessions)."""
    _flag.clear()


def check_interrupt() -> None:
    """Raise :class:`KeyboardInterrupt` if an interrupt has arrived.

    Call after every native solve and between rounds of iterative work.
    """
    if _flag.is_set():
        raise KeyboardInterrupt


_early: list = []


def remember_early(signum, frame):  # noqa: ARG001 - signal handler signature
    """Signal handler for the first moments of a process (before the CLI's own handler).

    Only records the signal (raising while modules import would end in a
    traceback); :func:`pop_early` tells the command line, which then stops.
    """
    _early.append(signum)


def install_early_handlers() -> None:
    """SIGINT and SIGTERM -> :func:`remember_early` (main thread; first thing of ``__main__``)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, remember_early)
        except ValueError:  # not the main thread
            pass


def pop_early() -> bool:
    """Whether a signal arrived before the command line took over (and forget it)."""
    seen = bool(_early)
    _early.clear()
    return seen


def _handler(signum, frame):  # noqa: ARG001 - signal handler signature
    _flag.set()
    raise KeyboardInterrupt


@contextlib.contextmanager
def interruptible():
    """Context in which SIGINT and SIGTERM stop the work.

    Inside, both signals set a flag and raise :class:`KeyboardInterrupt`
    where Python code runs (callbacks, loops).  When the block ends normally
    but a signal arrived (a native solver swallowed it), the block raises
    :class:`KeyboardInterrupt`.  Nested use is allowed; outside the main
    thread it only checks the flag.
    """
    main = threading.current_thread() is threading.main_thread()
    previous = {}
    if main:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.getsignal(sig)
            signal.signal(sig, _handler)
    try:
        yield
        check_interrupt()
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class _DropInterruptWarnings:
    """A text stream that drops CasADi's ``WARNING("KeyboardInterruptException")`` lines.

    CasADi prints that line (through Python's ``sys.stderr``, in pieces) when an
    interrupt reaches it inside a solver; the command line reports the
    interrupt itself, in one line.  A line that starts with ``CasADi`` is held
    until it is complete, then written unless it is that warning.
    """

    def __init__(self, stream):
        self._stream = stream
        self._pending = ""

    def write(self, text):
        if not self._pending and not text.startswith("CasADi"):
            return self._stream.write(text)
        self._pending += text
        while "\n" in self._pending:
            line, _, rest = self._pending.partition("\n")
            if "KeyboardInterruptException" not in line:
                self._stream.write(line + "\n")
            self._pending = rest
            if rest and not rest.startswith("CasADi"):
                self._pending = ""
                self._stream.write(rest)
        return len(text)

    def release(self) -> None:
        """Write what is held (an incomplete line)."""
        if self._pending:
            self._stream.write(self._pending)
            self._pending = ""

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def quiet_native_interrupt_messages():
    """Inside, CasADi's own interrupt warnings are not printed (stdout and stderr)."""
    import sys

    old = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _DropInterruptWarnings(old[0]), _DropInterruptWarnings(old[1])
    try:
        yield
    finally:
        for stream in (sys.stdout, sys.stderr):
            if isinstance(stream, _DropInterruptWarnings):
                stream.release()
        sys.stdout, sys.stderr = old
