"""One progress convention (hldesign.cli.progress): stderr only, a tqdm bar on a terminal,
plain lines elsewhere, nothing with --quiet; an interrupt still ends a command at once."""

from __future__ import annotations

import io
import logging
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hldesign.cli import progress

ROOT = Path(__file__).resolve().parents[1]


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_quiet_means_no_progress_at_all():
    assert progress.counts(quiet=True) is None and progress.rates(quiet=True) is None
    say = progress.lines(quiet=True)
    assert say("anything") is None


def test_plain_lines_when_not_a_terminal(capsys):
    buf = io.StringIO()
    progress.counts(stream=buf, prefix="  ")(1, 2, "1000 km/h")
    progress.rates(stream=buf)(3, 4, 1.5, 2.0)
    progress.rates(stream=buf)(0, 4, 0.0, float("inf"))
    progress.lines(stream=buf)("verify: 3/4 crossings")
    assert buf.getvalue().splitlines() == [
        "  [1/2] 1000 km/h", "sweep: 3/4 tasks (75 %), 1.50 crossings/s, ETA 2 s",
        "sweep: 0/4 tasks (0 %), 0.00 crossings/s, ETA -", "verify: 3/4 crossings"]
    assert "\r" not in buf.getvalue()
    assert capsys.readouterr().out == ""           # never stdout
    # the default stream is stderr, looked up when the callable is made
    progress.counts()(1, 1, "done")
    out, err = capsys.readouterr()
    assert out == "" and err == "[1/1] done\n"


def test_bar_on_a_terminal_redraws_in_place_and_keeps_logs_above_it(capsys):
    pytest.importorskip("tqdm")
    term = FakeTerminal()
    show = progress.rates(stream=term)
    show(1, 4, 0.5, 6.0)
    assert len(progress._OPEN) == 1                # drawn, not finished
    handler = logging.StreamHandler(term)
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        logging.getLogger("hldesign.test").warning("a warning while the bar is shown")
    finally:
        root.removeHandler(handler)
    show(4, 4, 0.8, 0.0)
    assert progress._OPEN == []                    # closed at total
    text = term.getvalue()
    assert "\r" in text and "4/4" in text and "ETA 0 s" in text
    assert "a warning while the bar is shown" in text
    assert capsys.readouterr().out == ""


def test_close_all_clears_a_bar_an_interrupt_left():
    pytest.importorskip("tqdm")
    term = FakeTerminal()
    show = progress.counts(stream=term, desc="study")

    def work():
        show(1, 3, "first crossing")
        raise KeyboardInterrupt   # the library's loop is interrupted: propagates unchanged

    with pytest.raises(KeyboardInterrupt):
        work()
    assert len(progress._OPEN) == 1
    progress.close_all()
    assert progress._OPEN == []


def _read(fd) -> bytes:
    try:
        return os.read(fd, 4096)
    except OSError:   # EIO: the terminal's other end closed (the command ended)
        return b""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX pty and signals")
def test_sweep_bar_on_a_terminal_stdout_clean_and_interrupt_at_once(tmp_path):
    pytest.importorskip("tqdm")
    master, slave = os.openpty()
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    env = dict(os.environ, PYTHONPATH=path, PYTHONUNBUFFERED="1")
    args = ["sweep", "--speeds", "900", "1000", "1100", "1200", "--tracks", "none",
            "--realisations", "3", "--set", "guideway.span_count=4", "--modes", "1",
            "--components", "100", "--distance", "60", "--executor", "serial",
            "--store", str(tmp_path / "s.zarr")]
    proc = subprocess.Popen([sys.executable, "-m", "hldesign", *args], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    seen, t0 = b"", time.monotonic()
    try:
        while b"crossings/s" not in seen:   # the bar's postfix, drawn on the terminal
            assert proc.poll() is None, ("ended before the bar", seen)
            assert time.monotonic() - t0 < 240, ("no bar", seen)
            if select.select([master], [], [], 0.1)[0]:
                seen += _read(master)
        t_signal = time.monotonic()
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
        elapsed = time.monotonic() - t_signal
        while select.select([master], [], [], 0.2)[0]:
            chunk = _read(master)
            if not chunk:
                break
            seen += chunk
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    out = proc.stdout.read()
    assert rc == 130 and elapsed < 2.0, (rc, elapsed, seen[-400:])
    assert b"\r" in seen and b"/12" in seen        # a bar over 12 tasks, redrawn in place
    assert b"interrupted" in seen
    assert "crossings/s" not in out and "\r" not in out   # stdout: results only
