"""``hldesign sweep`` on the command line: exit codes, one-line errors, resume after kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from hldesign.cli import main as cli_main
from hldesign.sweep import SweepDefinition, open_sweep, run_sweep
from hldesign.sweep.task import STATUS, VARIABLES

SMALL = ["--set", "guideway.span_count=4", "--modes", "1", "--components", "100",
         "--distance", "60"]
REPRODUCIBLE = [v for v in VARIABLES if v != "task_seconds"] + ["status"]

#: Runs the CLI with ``sweep`` registered (until cli/main.py lists it itself).
RUNNER = textwrap.dedent("""
    import sys
    from hldesign.cli import main as m
    if __name__ == "__main__":
        if "sweep" not in m.SUBCOMMAND_MODULES:
            m.SUBCOMMAND_MODULES = tuple(m.SUBCOMMAND_MODULES) + ("sweep",)
        sys.exit(m.main(sys.argv[1:]))
""")


@pytest.fixture
def hl(monkeypatch, capsys):
    from hldesign import resources

    monkeypatch.setattr(resources, "_override", None)   # restored after the test
    if "sweep" not in cli_main.SUBCOMMAND_MODULES:
        monkeypatch.setattr(cli_main, "SUBCOMMAND_MODULES",
                            tuple(cli_main.SUBCOMMAND_MODULES) + ("sweep",))

    def run(*argv):
        code = cli_main.main(["sweep", *map(str, argv)])
        out, err = capsys.readouterr()
        return code, out, err

    return run


def one_line_error(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("hldesign sweep: error")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("text, words", [
    ("speeds = [1000]\nspeed_unit = 'mph'\n", ["bad.toml", "unknown key 'speed_unit'"]),
    ("speeds = [1000]\ntracks = ['fra-0']\n", ["bad.toml", "tracks", "'fra-0'"]),
    ("speeds = 'fast'\n", ["bad.toml", "speeds"]),
    ("speeds = [1000]\nseed = -1\n", ["bad.toml", "seed = -1"]),
    ("speeds = [1000]\n[set]\n'guideway.colour' = 3\n", ["guideway.colour"]),
    ("speeds = [1000]]\n", ["bad.toml", "not valid TOML"]),
])
def test_bad_sweep_files_exit_2_with_one_line(hl, tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, out, err = hl(f, "--store", tmp_path / "s.zarr")
    assert code == 2
    line = one_line_error(err)
    assert all(w in line for w in words), line
    assert not (tmp_path / "s.zarr").exists()


def test_missing_sweep_file_and_unknown_names(hl, tmp_path):
    code, _, err = hl(tmp_path / "nope.toml")
    assert code == 2 and "nope.toml does not exist" in one_line_error(err)
    code, _, err = hl("--speeds", "1000", "--tracks", "cobblestone")
    assert code == 2 and "'cobblestone'" in one_line_error(err)
    code, _, err = hl("--speeds", "1000", "--vary", "guideway.span_length")
    assert code == 2 and "NAME=V1,V2" in one_line_error(err)
    code, _, err = hl("--speeds", "fast")   # the message every command gives (docs/cli.md)
    line = one_line_error(err)
    assert code == 2 and "--speeds" in line and "'fast'" in line and "km/h" in line


def test_unreachable_scheduler_exits_2_with_one_line(hl, tmp_path, monkeypatch):
    monkeypatch.setattr("hldesign.execution.CONNECT_TIMEOUT_S", 1.0)
    code, _, err = hl("--speeds", "1000", "--tracks", "none", *SMALL,
                      "--scheduler", "tcp://127.0.0.1:9", "--store", tmp_path / "s.zarr")
    assert code == 2
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'" in one_line_error(err)
    assert not (tmp_path / "s.zarr").exists()


@pytest.mark.parametrize("scheduler", [[], ["--scheduler", "tcp://127.0.0.1:9"]])
def test_dask_without_the_distributed_extra_names_the_extra(hl, tmp_path, monkeypatch,
                                                             scheduler):
    # a None entry in sys.modules makes ``import distributed`` raise ImportError, as on an
    # install without the [distributed] extra
    for name in [m for m in sys.modules if m == "distributed" or m.startswith("distributed.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "distributed", None)
    code, out, err = hl("--speeds", "1000", "--tracks", "none", *SMALL, "--executor", "dask",
                        *scheduler, "--store", tmp_path / "s.zarr")
    assert code == 2 and out == ""
    line = one_line_error(err)
    assert "install hldesign[distributed]" in line and "executor = 'dask'" in line, line
    assert not (tmp_path / "s.zarr").exists()


def test_default_executor_without_the_distributed_extra_is_processes(monkeypatch):
    import argparse
    import importlib.util

    from hldesign.cli import sweep as cli_sweep

    args = argparse.Namespace(scheduler=None, executor=None, workers=None)
    real = importlib.util.find_spec
    assert cli_sweep._executor(args) == ("dask" if real("distributed") else "processes")
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "distributed" else real(name, *a))
    assert cli_sweep._executor(args) == "processes"
    args.workers = 1
    assert cli_sweep._executor(args) == "serial"
    args.scheduler = "tcp://127.0.0.1:8786"
    assert cli_sweep._executor(args) == "dask"   # then refused naming the extra


def test_contact_exit_codes_resume_and_netcdf(hl, tmp_path):
    store, nc = tmp_path / "s.zarr", tmp_path / "s.nc"
    args = ["--speeds", "900", "2000", "--tracks", "none", "fra-5", "--realisations", "2",
            *SMALL, "--store", store, "--executor", "serial"]
    code, out, err = hl(*args, "--netcdf", nc)
    ds = open_sweep(store)
    n_contact = int(ds["contact"].sum())
    assert 0 < n_contact < 8          # fra-5 at 2000 km/h touches, the ideal track does not
    assert code == 1
    assert "8 crossings run, 0 already" in err and "crossings/s" in err and "ETA" in err
    assert f"{n_contact} in contact" in err
    back = xr.open_dataset(nc).load()
    for name in REPRODUCIBLE:
        np.testing.assert_array_equal(back[name].values, ds[name].values)
    # rerun: nothing to do, same exit code; --no-fail-on-contact: 0; the netCDF is kept
    code, out, err = hl(*args, "--no-fail-on-contact")
    assert code == 0 and "0 crossings run, 8 already" in err
    code, _, err = hl(*args, "--netcdf", nc)
    assert code == 2 and "exists" in one_line_error(err)


@pytest.mark.parametrize("value", ["0", "-3", "many", "2.5"])
def test_bad_batch_exits_2_with_one_line(hl, tmp_path, value):
    code, _, err = hl("--speeds", "500", "--tracks", "none", *SMALL, "--batch", value,
                      "--store", tmp_path / "b.zarr")
    assert code == 2
    assert f"--batch {value}" in one_line_error(err)
    assert not (tmp_path / "b.zarr").exists()


def test_batched_processes_sweep_equals_serial(hl, tmp_path):
    args = ["--speeds", "700", "1400", "--tracks", "fra-5", "--realisations", "3", *SMALL,
            "--quiet", "--no-fail-on-contact"]
    assert hl(*args, "--executor", "serial", "--store", tmp_path / "s.zarr")[0] == 0
    assert hl(*args, "--executor", "processes", "--workers", "2", "--batch", "2",
              "--store", tmp_path / "p.zarr")[0] == 0
    a, b = open_sweep(tmp_path / "s.zarr"), open_sweep(tmp_path / "p.zarr")
    assert np.all(b["status"].values == STATUS["done"])
    for name in REPRODUCIBLE:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_clean_sweep_exits_0_and_dry_run_writes_nothing(hl, tmp_path):
    code, _, err = hl("--speeds", "500", "--tracks", "none", *SMALL,
                      "--store", tmp_path / "dry.zarr", "--dry-run")
    assert code == 0 and "1 crossings" in err and not (tmp_path / "dry.zarr").exists()
    code, out, _ = hl("--speeds", "500", "--tracks", "none", *SMALL,
                      "--store", tmp_path / "ok.zarr", "--workers", "1")
    assert code == 0 and "none" in out


def test_memory_budget_refusal_exits_2(hl, tmp_path):
    code, _, err = hl("--speeds", "500", "--tracks", "none", *SMALL, "--store",
                      tmp_path / "m.zarr", "--memory-limit", "1K")
    assert code == 2 and "memory limit" in one_line_error(err)


def _status(store: Path) -> np.ndarray:
    import zarr

    try:
        return np.asarray(zarr.open_group(str(store), mode="r")["status"][...])
    except Exception:  # noqa: BLE001 - not created yet
        return np.zeros(1)


def test_kill_9_of_the_driver_then_rerun_equals_an_uninterrupted_run(tmp_path):
    """The real interrupt: SIGKILL of the driver while it commits; rerun completes."""
    runner = tmp_path / "hl.py"
    runner.write_text(RUNNER)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]))
    args = [sys.executable, str(runner), "sweep", "--speeds", "800", "1200", "1600", "2000",
            "--tracks", "german-low", "fra-5", "--realisations", "4", *SMALL,
            "--executor", "serial", "--quiet", "--no-fail-on-contact", "--commit-every", "1"]
    killed = tmp_path / "killed.zarr"
    proc = subprocess.Popen(args + ["--store", str(killed)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (_status(killed) == STATUS["done"]).sum() > 0:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = int((_status(killed) == STATUS["done"]).sum())
    assert 0 < done_before < 32, "the kill should land mid-sweep"
    subprocess.run(args + ["--store", str(killed)], env=env, check=True,
                   capture_output=True)
    whole = tmp_path / "whole.zarr"
    same = SweepDefinition(speeds_kmh=(800, 1200, 1600, 2000), tracks=("german-low", "fra-5"),
                           realisations=4, overrides={"guideway.span_count": 4}, modes=1,
                           components=100, distance=60.0)
    run_sweep(same, whole, executor="serial")
    a, b = open_sweep(killed), open_sweep(whole)
    assert a.attrs["fingerprint"] == b.attrs["fingerprint"]
    assert np.all(a["status"].values == STATUS["done"])
    for name in REPRODUCIBLE:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
