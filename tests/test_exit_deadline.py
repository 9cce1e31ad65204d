"""The exit deadline: an interrupted command ends within its grace time even when the
orderly exit hangs (issue 23: a SIGTERM'd ``tune`` once hung for more than 30 s in CI)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals")

HANG_AFTER_SIGNAL = textwrap.dedent("""
    import os, signal, sys, threading, time
    from hldesign.cli.exit_deadline import ExitDeadline

    signal.signal(signal.SIGTERM, lambda *a: None)   # a handler that does not stop the work
    deadline = ExitDeadline(lambda: "prog: interrupted", grace_s={grace}).start()
    print("ready", flush=True)
    {body}
""")


def _run(body: str, grace: float = 0.5, timeout: float = 30.0):
    code = HANG_AFTER_SIGNAL.format(grace=grace, body=body)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)
    return proc, time.monotonic() - t0


def test_a_main_thread_stuck_after_sigterm_is_ended_with_130_after_the_grace_time():
    # the lock is never released: after the handler ran, the main thread waits for ever
    proc, seconds = _run("os.kill(os.getpid(), signal.SIGTERM)\n"
                         "lock = threading.Lock(); lock.acquire(); lock.acquire()\n"
                         "print('not reached')", grace=0.5)
    assert proc.returncode == 130, proc
    assert proc.stderr.strip().splitlines() == ["prog: interrupted"]
    assert "not reached" not in proc.stdout
    assert seconds < 10


def test_a_signal_from_outside_reaches_the_deadline_while_the_main_thread_sleeps():
    code = HANG_AFTER_SIGNAL.format(grace=0.3, body="time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    assert proc.stdout.readline().strip() == "ready"
    t0 = time.monotonic()
    proc.send_signal(15)
    rc = proc.wait(timeout=30)
    assert rc == 130
    assert time.monotonic() - t0 < 5         # not the 60 s of the sleep
    assert proc.stderr.read().strip() == "prog: interrupted"


def test_the_line_printed_by_the_orderly_exit_is_not_printed_twice():
    proc, _ = _run("os.kill(os.getpid(), signal.SIGTERM)\n"
                   "assert deadline.announced()\n"
                   "print('prog: interrupted', file=sys.stderr, flush=True)\n"
                   "time.sleep(30)", grace=0.3)
    assert proc.returncode == 130
    assert proc.stderr.strip().splitlines() == ["prog: interrupted"]


def test_no_signal_no_deadline_and_stop_gives_the_wakeup_fd_back():
    proc, _ = _run("time.sleep(0.8)\n"          # longer than the grace time: nothing fires
                   "deadline.stop()\n"
                   "assert signal.set_wakeup_fd(-1) == -1\n"
                   "os.kill(os.getpid(), signal.SIGTERM)\n"  # after stop: the handler only
                   "time.sleep(0.8)\n"
                   "print('finished')", grace=0.3)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["ready", "finished"]


def test_the_program_entry_arms_the_deadline_and_main_alone_does_not():
    from hldesign.cli import main as cli_main

    assert cli_main._deadline is None
    assert cli_main.main(["no-such-command"]) == 2
    assert cli_main._deadline is None
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["hldesign"] == "hldesign.cli.main:entry"
