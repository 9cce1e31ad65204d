"""The command line's one progress convention: stderr only, a tqdm bar on a terminal.

The library never prints progress; it calls a ``progress`` callable it is given, in one
of three shapes.  This module builds each for the commands, so that every command shows
progress the same way:

* ``progress(done, total, message)`` (study: crossings, figures): :func:`counts`;
* ``progress(done, total, rate, eta)`` (the sweep runner: throughput and ETA):
  :func:`rates`;
* ``progress(line)`` (tune, verify, co-design, guideway sizing, identify: free-form
  lines, the ETA in the text): :func:`lines`.

Where the output goes:

* ``--quiet``: nothing (``counts`` and ``rates`` return ``None``, so the library skips
  the bookkeeping; ``lines`` returns a no-op);
* stderr is a terminal: a ``tqdm`` bar that redraws in place for counts and rates, the
  free-form lines written above it (:func:`tqdm.tqdm.write`), and while a bar is shown
  the log records of the root logger's console handlers go above it too
  (:func:`tqdm.contrib.logging.logging_redirect_tqdm`), so a warning never tears the bar;
* stderr is not a terminal (a pipe, a log file, CI, the tests): no bar and no carriage
  returns; one plain line per update, the lines scripts and the tests read
  (``[3/4] 2000 km/h ...``, ``sweep: 8/8 tasks (100 %), 3.1 crossings/s, ETA 0 s``).

stdout is never written here: it carries the commands' results (tables, JSON).

Why tqdm and not rich: both are small, pure-Python, widely packaged; tqdm has no
dependencies (rich brings pygments and markdown-it-py) and imports in about the same
time (``python -X importtime``, load average ~2 on 2 cores: ``import tqdm`` 84-123 ms
cumulative, ``import rich.progress`` 95-131 ms; ``hldesign.cli.main`` itself ~25 ms).
Either cost is paid only when a bar is first drawn on a terminal: this module imports
tqdm lazily, so a command in a pipe or with ``--quiet`` never imports it.

An interrupt is never swallowed: the callables do no blocking work, a ``KeyboardInterrupt``
raised while one runs propagates, and :func:`close_all` (called by the CLI when a command
ends, normally or not) removes any bar left on the terminal.
"""

from __future__ import annotations

import sys

__all__ = ["counts", "rates", "lines", "close_all", "is_terminal"]

#: tqdm's layout without its own rate and ETA: the counts are set, not stepped, so the
#: library's figures (in the postfix) are the ones to show
_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"

#: the bars drawn and not yet closed (at most one at a time in practice)
_OPEN: list = []


def is_terminal(stream=None) -> bool:
    """Whether ``stream`` (default: ``sys.stderr``) is an interactive terminal.

    Parameters
    ----------
    stream : file-like, optional
        The stream to test; ``sys.stderr`` at call time when omitted.

    Returns
    -------
    bool
        ``stream.isatty()``, False when the stream has no ``isatty`` or it fails.
    """
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # closed or not a real stream
        return False


def _screen(stream) -> tuple[int, int]:
    """The terminal's (columns, rows); 80 x 24 where it reports none.

    A terminal without a size (a fresh pty, some CI consoles) says 0 x 0, and tqdm given
    0 rows draws nothing at all: both are passed explicitly.
    """
    import os

    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, ValueError, OSError):
        return 80, 24
    return size.columns or 80, size.lines or 24


class _Bar:
    """One tqdm bar on ``stream``, updated to absolute counts; closes itself at the end."""

    def __init__(self, stream, desc: str, unit: str):
        from tqdm import tqdm
        from tqdm.contrib.logging import logging_redirect_tqdm

        self.stream, self.desc, self.unit = stream, desc, unit
        self._tqdm_cls = tqdm
        self._bar = None
        self._redirect = logging_redirect_tqdm(tqdm_class=tqdm)

    def show(self, done: int, total: int, postfix: str = "") -> None:
        """Draw ``done`` of ``total`` (a new bar when ``total`` changes), then ``postfix``."""
        if self._bar is not None and self._bar.total != total:
            self.close()
        if self._bar is None:
            cols, rows = _screen(self.stream)
            self._redirect.__enter__()
            self._bar = self._tqdm_cls(total=total, desc=self.desc, unit=self.unit,
                                       file=self.stream, leave=True,
                                       ncols=cols, nrows=rows, mininterval=0.2,
                                       bar_format=_FORMAT)
            _OPEN.append(self)
        self._bar.n = min(done, total)
        if postfix:
            self._bar.set_postfix_str(postfix, refresh=False)
        self._bar.refresh()
        if done >= total:
            self.close()

    def write(self, line: str) -> None:
        """``line`` above the bar (or on its own when no bar is drawn)."""
        self._tqdm_cls.write(line, file=self.stream)

    def close(self) -> None:
        """Leave the bar's last state on the terminal and stop redirecting the log."""
        if self._bar is None:
            return
        bar, self._bar = self._bar, None
        try:
            bar.close()
        finally:
            self._redirect.__exit__(None, None, None)
            if self in _OPEN:
                _OPEN.remove(self)


def _plain(stream):
    def write(line: str) -> None:
        print(line, file=stream, flush=True)

    return write


def counts(quiet: bool = False, prefix: str = "", *, desc: str = "", unit: str = "step",
           stream=None):
    """``progress(done, total, message)`` for the study commands.

    Parameters
    ----------
    quiet : bool
        ``--quiet``: return None (no progress at all).
    prefix : str
        Text before ``[done/total]`` in the plain lines.
    desc : str
        The bar's label on a terminal.
    unit : str
        The bar's unit on a terminal.
    stream : file-like, optional
        Where to write; ``sys.stderr`` at call time when omitted.

    Returns
    -------
    callable or None
        ``progress(done, total, message)``; None when ``quiet``.
    """
    if quiet:
        return None
    stream = sys.stderr if stream is None else stream
    if not is_terminal(stream):
        say = _plain(stream)
        return lambda done, total, message: say(f"{prefix}[{done}/{total}] {message}")
    bar = _Bar(stream, desc or prefix.strip(), unit)
    return lambda done, total, message: bar.show(done, total, message)


def _eta_text(eta: float) -> str:
    return "-" if eta == float("inf") else f"{eta:.0f} s"


def rates(quiet: bool = False, *, desc: str = "sweep", unit: str = "crossing", stream=None):
    """``progress(done, total, rate, eta)`` for :func:`hldesign.sweep.run_sweep`.

    Parameters
    ----------
    quiet : bool
        ``--quiet``: return None (no progress at all).
    desc : str
        The label (``"sweep"``), first word of each plain line and the bar's label.
    unit : str
        What is counted, on the bar.
    stream : file-like, optional
        Where to write; ``sys.stderr`` at call time when omitted.

    Returns
    -------
    callable or None
        ``progress(done, total, rate, eta)`` with ``rate`` in crossings/s and ``eta`` in s
        (``inf`` when unknown); None when ``quiet``.
    """
    if quiet:
        return None
    stream = sys.stderr if stream is None else stream
    if not is_terminal(stream):
        say = _plain(stream)

        def show(done, total, rate, eta):
            say(f"{desc}: {done}/{total} tasks ({100 * done / max(total, 1):.0f} %), "
                f"{rate:.2f} crossings/s, ETA {_eta_text(eta)}")

        return show
    bar = _Bar(stream, desc, unit)
    return lambda done, total, rate, eta: bar.show(
        done, total, f"{rate:.2f} crossings/s, ETA {_eta_text(eta)}")


def lines(quiet: bool = False, *, stream=None):
    """``progress(line)`` for the commands whose library reports free-form lines.

    Parameters
    ----------
    quiet : bool
        ``--quiet``: the callable does nothing.
    stream : file-like, optional
        Where to write; ``sys.stderr`` at call time when omitted.

    Returns
    -------
    callable
        ``say(line)``: the line on stderr (above any bar on a terminal).
    """
    if quiet:
        return lambda _line: None
    stream = sys.stderr if stream is None else stream
    if not is_terminal(stream):
        return _plain(stream)

    def say(line: str) -> None:
        from tqdm import tqdm

        tqdm.write(line, file=stream)
        stream.flush()

    return say


def close_all() -> None:
    """Close every bar still drawn (the command ended early: error or interrupt)."""
    for bar in list(_OPEN):
        bar.close()
