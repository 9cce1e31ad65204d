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

__all__ = ["interruptible", "interrupted", "check_interrupt", "clear", "request_interrupt"]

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
