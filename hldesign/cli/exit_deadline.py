"""A deadline on the way out: a command that was told to stop ends within seconds.

The command line stops on SIGINT / SIGTERM by raising :class:`KeyboardInterrupt`
and cleaning up on its way out (pools shut down, stages marked).  That path runs
Python code, so it can be held up: a native call that does not return to the
interpreter (the handler runs only between bytecodes), a lock that a signal
left taken inside a library, an exit hook that joins a thread that waits on a
dead worker.  A hang there is rare and looks like a command that ignores
signals.

:class:`ExitDeadline` makes the convention hold anyway.  Python's C-level
signal handler writes the signal number to a *wakeup fd* at once, whatever the
main thread is doing; a daemon thread reads it and, if the process is still
alive ``grace_s`` seconds later, prints the one ``interrupted`` line (unless it
was printed) and ends the process with exit code 130 (``os._exit``).  Outputs
are written atomically and stages carry their ``INCOMPLETE`` marker from the
start, so skipping the rest of the clean-up leaves nothing that looks complete;
process-pool workers die with their driver (``PR_SET_PDEATHSIG``); file locks
are released by the kernel.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading

__all__ = ["ExitDeadline", "GRACE_S"]

#: Seconds the orderly exit may take after SIGINT / SIGTERM before the process ends
#: itself [s] (the command line promises an exit within 2 s).
GRACE_S = 1.0

_STOP = b"\x00"   # written by :meth:`ExitDeadline.stop`; signal numbers are >= 1


class ExitDeadline:
    """Ends the process with exit code 130 ``grace_s`` after SIGINT / SIGTERM.

    Parameters
    ----------
    message : callable
        Returns the line to print when the deadline fires (called then, so it can
        name the command parsed meanwhile).
    grace_s : float
        Time the orderly exit is given [s].

    Notes
    -----
    Only one wakeup fd exists per process; :meth:`start` takes it over (main
    thread only, else it does nothing) and :meth:`stop` restores the previous one.
    Call :meth:`announced` once the ``interrupted`` line is printed, so that it is
    not printed twice.
    """

    def __init__(self, message, grace_s: float = GRACE_S):
        self._message = message
        self.grace_s = float(grace_s)
        self._lock = threading.Lock()
        self._announced = False
        self._stopped = threading.Event()
        self._fds: tuple[int, int] | None = None
        self._previous_fd = -1
        self._thread: threading.Thread | None = None

    def start(self) -> ExitDeadline:
        """Watch for the signals (returns self; a no-op outside the main thread)."""
        if threading.current_thread() is not threading.main_thread() or self._fds:
            return self
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        try:
            self._previous_fd = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        except (ValueError, OSError):
            os.close(read_fd)
            os.close(write_fd)
            return self
        self._fds = (read_fd, write_fd)
        self._thread = threading.Thread(target=self._watch, name="hldesign-exit-deadline",
                                        daemon=True)
        self._thread.start()
        return self

    def announced(self) -> bool:
        """Record that the ``interrupted`` line is printed; False if the deadline did it."""
        with self._lock:
            first = not self._announced
            self._announced = True
        return first

    def stop(self) -> None:
        """Stop watching and give the wakeup fd back (the process goes on)."""
        if not self._fds:
            return
        self._stopped.set()
        read_fd, write_fd = self._fds
        with contextlib.suppress(ValueError, OSError):
            signal.set_wakeup_fd(self._previous_fd)
        with contextlib.suppress(OSError):
            os.write(write_fd, _STOP)
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        for fd in (read_fd, write_fd):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds = None

    def _watch(self) -> None:
        read_fd = self._fds[0]
        wanted = {int(signal.SIGINT), int(signal.SIGTERM)}
        while not self._stopped.is_set():
            try:
                data = os.read(read_fd, 64)
            except OSError:
                return
            if not data or self._stopped.is_set():
                return
            if wanted & set(data):
                break
        if self._stopped.wait(self.grace_s):
            return                   # the process finished its orderly exit meanwhile
        self._fire()

    def _fire(self) -> None:
        if self.announced():
            with contextlib.suppress(Exception):
                os.write(2, (self._message() + "\n").encode())
        os._exit(130)
