"""Interrupts stop every command (issue 23, item 2).

Convention: SIGINT or SIGTERM to the command's process alone (``kill``, ``timeout``,
a batch scheduler) ends it with exit code 130 within 2 s, one line on stderr, the
workers gone, and nothing complete-looking left behind.  Each case runs the real
command line in a subprocess and signals it at a chosen moment (a time, or a
progress line on stderr); the cases are few and small.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "rig-logs" / "example_vertical_1.csv"
LIMIT_S = 2.0

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals")


class Command:
    """``python -m hldesign ARGS`` with its stderr collected line by line."""

    def __init__(self, args, cwd: Path):
        env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-m", "hldesign", *args], cwd=cwd,
                                     env=env, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float = 240.0) -> None:
        t0 = time.monotonic()
        while not any(text in ln for ln in self.lines):
            assert self.proc.poll() is None, ("ended before", text, self.lines)
            assert time.monotonic() - t0 < timeout, ("no", text, self.lines)
            time.sleep(0.05)

    def interrupt(self, sig) -> tuple[int, float]:
        """Send ``sig`` to the command's process only; (exit code, seconds until it ended)."""
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            raise AssertionError(("still running 30 s after the signal", self.lines)) from None
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
        self._reader.join(timeout=5)
        return rc, time.monotonic() - t0


def _assert_interrupted(cmd: Command, rc: int, seconds: float) -> None:
    text = "\n".join(cmd.lines)
    assert rc == 130, (rc, text)
    assert seconds < LIMIT_S, (seconds, text)
    assert cmd.lines and cmd.lines[-1].endswith(": interrupted"), text
    assert "Traceback" not in text and "internal error" not in text, text
    assert "KeyboardInterruptException" not in text, text


SIM = ["simulate", "--speeds", "1000", "--set", "guideway.span_count=3"]


@pytest.mark.parametrize("sig,delay", [(signal.SIGTERM, 0.3), (signal.SIGINT, 1.0),
                                       (signal.SIGTERM, 2.5)])
def test_early_signal_during_imports_and_build_exits_130(tmp_path, sig, delay):
    """From the moment the interpreter has started (its handlers are the first thing
    ``python -m hldesign`` installs), a signal ends the command with 130."""
    cmd = Command(SIM + ["--out", str(tmp_path / "r.npz")], tmp_path)
    t0 = time.monotonic()
    while not _catches(cmd.proc.pid, sig):       # on a loaded machine start-up takes a while
        assert cmd.proc.poll() is None and time.monotonic() - t0 < 30
        time.sleep(0.005)
    time.sleep(max(0.0, delay - (time.monotonic() - t0)))
    if cmd.proc.poll() is not None:
        pytest.skip("the command ended before the signal")
    rc, seconds = cmd.interrupt(sig)
    if rc != 130 and (tmp_path / "r.npz").exists() and "wrote" in "\n".join(cmd.lines):
        pytest.skip("the command had finished its work when the signal arrived")
    _assert_interrupted(cmd, rc, seconds)
    assert not (tmp_path / "r.npz").exists()
    assert [p.name for p in tmp_path.iterdir()] == []


def test_study_interrupted_after_its_first_speed_leaves_only_a_marked_stage(tmp_path):
    out = tmp_path / "study"
    cmd = Command(["study", "clearance", "--speeds", "1000", "2000", "--set",
                   "guideway.span_count=3", "--no-figures", "--output-dir", str(out)], tmp_path)
    cmd.wait_for("[1/2]")
    rc, seconds = cmd.interrupt(signal.SIGINT)
    _assert_interrupted(cmd, rc, seconds)
    assert not out.exists()
    stages = list(tmp_path.glob(".study.partial-*"))
    assert len(stages) == 1 and (stages[0] / "INCOMPLETE").exists()


def test_identify_interrupted_leaves_no_json(tmp_path):
    out = tmp_path / "id.json"
    cmd = Command(["identify", str(LOG), "--json", str(out), "--plots", str(tmp_path / "p")],
                  tmp_path)
    time.sleep(2.0)
    if cmd.proc.poll() is not None:
        pytest.skip("identify ended before the signal")
    rc, seconds = cmd.interrupt(signal.SIGINT)
    _assert_interrupted(cmd, rc, seconds)
    assert not out.exists()
    assert not list(tmp_path.glob("p/*.png"))


TUNE = ["tune", "--parameters", "kisilowski2020", "--track-gain", "1", "--layout", "vertical",
        "--guideway", "rigid",
        "--constraint", "path", "--executor", "processes", "--workers", "2", "--speeds",
        "1000", "--seeds", "0", "1", "--level", "high", "--distance", "300", "--variables",
        "primary.vertical_stiffness", "secondary.vertical_damping", "--vertical-limit", "3",
        "--no-figures"]


def _catches(pid: int, sig) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (``SigCgt`` of /proc/PID/status)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (int(sig) - 1) & 1)
    except OSError:
        pass
    return False


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True,
                         text=True).stdout
    return [int(x) for x in out.split()]


def _workers(pid: int) -> list[int]:
    """The process-pool workers among the children of ``pid`` (not the resource tracker)."""
    out = []
    for child in _children(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                out.append(child)
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_tune_terminated_inside_ipopt_exits_130_and_stops_its_workers(tmp_path):
    out = tmp_path / "tune"
    cmd = Command(TUNE + ["--output-dir", str(out)], tmp_path)
    cmd.wait_for("built in")         # the NLP is built: IPOPT starts, the workers simulate
    time.sleep(1.0)
    workers = _children(cmd.proc.pid)
    rc, seconds = cmd.interrupt(signal.SIGTERM)
    _assert_interrupted(cmd, rc, seconds)
    assert not (out / "tuning_result.json").exists()
    time.sleep(0.5)
    assert not [p for p in workers if _alive(p)]


def test_workers_die_with_a_killed_driver(tmp_path):
    """``kill -9`` of the sweep driver: its process-pool workers follow it (PDEATHSIG)."""
    # enough crossings (3 x 40 on random track, one per task, each committed) that the sweep
    # is still running when it is killed: with warm workers, 6 crossings on ideal track took
    # 2.3 s on an idle machine, done before the first progress line
    cmd = Command(["sweep", "--speeds", "1000", "1100", "1200", "--tracks", "german-low",
                   "--realisations", "40", "--set", "guideway.span_count=6", "--executor",
                   "processes", "--workers", "2", "--batch", "1", "--commit-every", "1",
                   "--store", str(tmp_path / "s.zarr")], tmp_path)
    t0 = time.monotonic()
    while len(workers := _workers(cmd.proc.pid)) < 2:
        assert cmd.proc.poll() is None and time.monotonic() - t0 < 120, cmd.lines
        time.sleep(0.1)
    cmd.wait_for(" tasks (")      # a progress line: the workers are computing
    os.kill(cmd.proc.pid, signal.SIGKILL)
    cmd.proc.wait(timeout=10)
    t0 = time.monotonic()
    while [p for p in workers if _alive(p)] and time.monotonic() - t0 < 5:
        time.sleep(0.1)
    left = [p for p in workers if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, left


# A signal after the command finished: the program ends with the command's exit code
# (its output is complete), neither -15 nor 130 (docs/cli.md, "Interrupts and outputs").
# The child is the ``hldesign`` console script's entry() with a slow exit hook standing
# for a slow interpreter exit (pool shutdowns, library teardown).
_SLOW_EXIT = """
import atexit, sys, time
import hldesign.cli.main as cli_main

def slow_exit():
    print("exiting", file=sys.stderr, flush=True)
    time.sleep(2.0)

atexit.register(slow_exit)
sys.argv = ["hldesign", "rig", "scale", "--out", sys.argv[1]]
sys.exit(cli_main.entry())
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_after_the_output_is_written_keeps_the_commands_exit_code(tmp_path, sig):
    out = tmp_path / "scaled.toml"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_EXIT, str(out)], cwd=tmp_path,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    lines = []
    for line in proc.stderr:   # "exiting": main() returned, the output is written
        lines.append(line.rstrip("\n"))
        if line.startswith("exiting"):
            break
    assert lines and lines[-1] == "exiting", (proc.poll(), lines)
    proc.send_signal(sig)
    rc = proc.wait(timeout=30)
    rest = proc.stderr.read()
    assert rc == 0, (rc, lines, rest)
    assert "Traceback" not in rest and "interrupted" not in rest, rest
    from hldesign.parameters import load_parameter_set

    assert load_parameter_set(out)["vehicle.carbody_mass"] > 0   # complete and valid
