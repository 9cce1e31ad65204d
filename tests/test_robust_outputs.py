"""No data lost (issue 23, item 1): atomic writes on a full disk, sweep stores, the compile cache.

A full disk is simulated by a file object whose writes fail with ``ENOSPC`` after
a few hundred bytes (the hook :func:`hldesign.atomic._open`): every writer must
leave nothing at its target (an earlier file there untouched), no temporary
file, and say so in one line.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hldesign import atomic
from hldesign.cli.main import main
from hldesign.errors import HLDesignError, OutputExistsError, OutputWriteError
from hldesign.simulation.result import SimulationResult

ROOT = Path(__file__).resolve().parents[1]


class _FullDisk(io.RawIOBase):
    """Wraps a file: accepts ``room`` bytes, then every write fails with ENOSPC."""

    def __init__(self, fh, room: int):
        self._fh, self._room = fh, room

    def write(self, data):
        n = len(data.encode() if isinstance(data, str) else bytes(data))
        if n > self._room:
            self._fh.write(data[: self._room])
            self._fh.flush()
            self._room = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._room -= n
        return self._fh.write(data)

    def __getattr__(self, name):
        return getattr(self._fh, name)

    def writable(self):
        return True

    def seekable(self):
        return self._fh.seekable()

    def close(self):
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@pytest.fixture
def full_disk(monkeypatch):
    """Every atomic write fails with ENOSPC after 300 bytes."""
    real = atomic._open

    def opener(fd, mode, encoding, newline):
        return _FullDisk(real(fd, mode, encoding, newline), 300)

    monkeypatch.setattr(atomic, "_open", opener)


def _small_result(n=2000):
    t = np.linspace(0.0, 1.0, n)
    rng = np.random.default_rng(0)
    return SimulationResult(t=t, channels={"gap": rng.normal(size=n)}, units={"gap": "m"},
                            metadata={"model": "test"})


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _one_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text and "internal error" not in text, text
    return lines[0]


def run_cli(argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


# --------------------------------------------------------------------------
# the atomic writer
# --------------------------------------------------------------------------
def test_atomic_write_replaces_whole_and_keeps_the_mode(tmp_path):
    target = tmp_path / "a.json"
    atomic.write_atomic(target, "one")
    atomic.write_atomic(target, b"two")
    assert target.read_bytes() == b"two"
    assert _leftovers(tmp_path) == ["a.json"]
    assert target.stat().st_mode & 0o777 == 0o666 & ~_umask()
    with pytest.raises(OutputExistsError, match="exists"):
        atomic.write_atomic(target, "three", overwrite=False)


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


@pytest.mark.parametrize("writer", ["npz", "csv", "text", "figure", "rig-log"])
def test_full_disk_leaves_nothing_and_says_so_in_one_line(tmp_path, full_disk, writer):
    target = tmp_path / ("out.png" if writer == "figure" else f"out.{writer}")
    with pytest.raises(OutputWriteError) as info:
        if writer == "npz":
            _small_result().save(target)
        elif writer == "csv":
            _small_result().to_csv(target)
        elif writer == "text":
            atomic.write_atomic(target, "x" * 10_000)
        elif writer == "figure":
            from matplotlib.figure import Figure

            fig = Figure()
            fig.subplots().plot([0, 1], [1, 0])
            atomic.save_figure_atomic(fig, target)
        else:
            from hldesign.rig.hil import synthetic_log
            from hldesign.rig.logs import write_rig_log
            from hldesign.rig.parameters import RigParameters

            log = synthetic_log(RigParameters.design("vertical"), "vertical", duration=0.2,
                                seed=0)
            write_rig_log(log, target)
    msg = str(info.value)
    assert "\n" not in msg and str(target) in msg and "disk is full" in msg
    assert "nothing was written" in msg
    assert _leftovers(tmp_path) == []          # no target, no temporary file


def test_full_disk_keeps_an_earlier_file_untouched(tmp_path, full_disk):
    target = tmp_path / "r.csv"
    target.write_text("earlier result\n")
    with pytest.raises(OutputWriteError):
        _small_result().to_csv(target, overwrite=True)
    assert target.read_text() == "earlier result\n"
    assert _leftovers(tmp_path) == ["r.csv"]


SIM = ["simulate", "--speeds", "1000", "--set", "guideway.span_count=3", "--guideway", "rigid",
       "--irregularity", "none"]


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_simulate_out_on_a_full_disk(tmp_path, full_disk, monkeypatch, suffix):
    monkeypatch.chdir(tmp_path)                 # where a rescued copy would go
    (tmp_path / "out").mkdir()
    target = tmp_path / "out" / f"r{suffix}"
    rc, _, err = run_cli(SIM + ["--out", str(target)])
    line = _one_line(err)
    assert rc == 2 and "No space left on device" in line and str(target) in line
    assert _leftovers(tmp_path / "out") == []
    assert not any(p.name.startswith("hldesign-rescued") for p in tmp_path.iterdir())


def test_rig_simulate_out_on_a_full_disk(tmp_path, full_disk):
    target = tmp_path / "log.csv"
    rc, _, err = run_cli(["rig", "simulate", "--duration", "0.5", "--out", str(target)])
    line = _one_line(err)
    assert rc == 2 and "No space left on device" in line
    assert _leftovers(tmp_path) == []


def test_garbage_npz_names_the_file(tmp_path):
    bad = tmp_path / "garbage.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(HLDesignError, match="garbage.npz: not an hldesign result"):
        SimulationResult.load(bad)
    good = tmp_path / "good.npz"
    _small_result().save(good)
    good.write_bytes(good.read_bytes()[: good.stat().st_size // 2])   # truncated
    with pytest.raises(HLDesignError, match="good.npz: not an hldesign result"):
        SimulationResult.load(good)


# --------------------------------------------------------------------------
# sweep stores: --force replaces only hldesign's own folders; one driver at a time
# --------------------------------------------------------------------------
def test_sweep_force_never_replaces_a_foreign_directory(tmp_path):
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "thesis.tex").write_text("\\documentclass{book}")
    rc, _, err = run_cli(["sweep", "--speeds", "1000", "--tracks", "none", "--realisations",
                          "1", "--workers", "1", "--store", str(thesis), "--force",
                          "--quiet"])
    line = _one_line(err)
    assert rc == 2 and "not a sweep store hldesign wrote" in line and "--force" in line
    assert (thesis / "thesis.tex").read_text() == "\\documentclass{book}"
    assert _leftovers(thesis) == ["thesis.tex"]


def test_a_second_sweep_on_a_new_store_is_refused_by_the_lock(tmp_path):
    from filelock import FileLock

    from hldesign.errors import ParameterError
    from hldesign.sweep import SweepDefinition, plan_sweep
    from hldesign.sweep.store import MARKER_NAME, SweepStore

    d = plan_sweep(SweepDefinition(speeds_kmh=(1000.0,), tracks=("none",), realisations=1,
                                   overrides={"guideway.span_count": 3.0}))
    store = tmp_path / "new.zarr"
    with FileLock(str(tmp_path / ".new.zarr.lock")):   # a first driver, still creating it
        with pytest.raises(ParameterError, match="another hldesign sweep is writing"):
            SweepStore.create_or_resume(store, d.definition, d.magnets, {})
    assert not store.exists()
    with SweepStore.create_or_resume(store, d.definition, d.magnets, {}):
        assert (store / MARKER_NAME).is_file()
        with pytest.raises(ParameterError, match="another hldesign sweep is writing"):
            SweepStore.create_or_resume(store, d.definition, d.magnets, {})


# --------------------------------------------------------------------------
# the compile cache: a damaged library is rebuilt, never mapped
# --------------------------------------------------------------------------
_PROBE = textwrap.dedent("""
    import ctypes
    from hldesign.simulation import compiled
    lib = compiled.compile_cached("double hl_probe(double x) { return 3.0 * x + 1.0; }\\n",
                                  "hltest", symbols=("hl_probe",))
    f = ctypes.CDLL(str(lib)).hl_probe
    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
    print(lib, f(2.0))
""")


@pytest.mark.skipif(__import__("hldesign.simulation.compiled", fromlist=["x"]).have_compiler()
                    is None, reason="no C compiler")
@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_a_damaged_cached_library_is_rebuilt(tmp_path, damage):
    env = dict(os.environ, HLDESIGN_CACHE=str(tmp_path / "cache"), PYTHONPATH=str(ROOT))

    def probe():
        return subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                              text=True, timeout=120, cwd=ROOT)

    first = probe()
    assert first.returncode == 0 and first.stdout.split()[1] == "7.0", first.stderr
    lib = Path(first.stdout.split()[0])
    data = bytearray(lib.read_bytes())
    if damage == "truncate":   # a half-written library: loading it is SIGBUS (rc 135)
        lib.write_bytes(bytes(data[: len(data) // 2]))
    else:                      # same size, one byte changed
        data[len(data) // 2] ^= 0xFF
        lib.write_bytes(bytes(data))
    second = probe()
    assert second.returncode == 0, (second.returncode, second.stderr)
    assert second.stdout.split()[1] == "7.0"
    assert "rebuilding cached library" in second.stderr
    assert lib.read_bytes() != bytes(data)     # replaced by a fresh build
    third = probe()   # the rebuilt entry is trusted again: no second rebuild
    assert third.returncode == 0 and "rebuilding" not in third.stderr
