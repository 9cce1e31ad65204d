"""Absurd input is refused everywhere (issue 23, item 3).

Every refusal: exit code 2 (command line) or an :class:`~hldesign.errors.HLDesignError`
(Python API), one line naming the option or field and its value, numbers written
plainly (no ``np.float64(...)``, no 170-digit integers), before any work.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import time
from pathlib import Path

import pytest

from hldesign.cli.main import main
from hldesign.errors import HLDesignError, ParameterError

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "rig-logs" / "example_vertical_1.csv"
BIG = "1" + "0" * 170


def refused(argv, *needles, seconds: float = 30.0):
    """Run the CLI in-process; assert a one-line refusal (exit 2) naming ``needles``."""
    err, out = io.StringIO(), io.StringIO()
    t0 = time.monotonic()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main(argv)
    text = err.getvalue()
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert rc == 2, (argv, rc, text)
    assert len(lines) == 1 and "error:" in lines[0], (argv, text)
    assert "internal error" not in text and "np." not in text, text
    assert not re.search(r"\d{16,}", lines[0]), lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert time.monotonic() - t0 < seconds, "refused only after the work"
    return lines[0]


# --------------------------------------------------------------------------
# tune
# --------------------------------------------------------------------------
@pytest.mark.parametrize("extra,needles", [
    (["--vertical-limit", "8000"], ["--vertical-limit 8000", "mm"]),
    (["--vertical-limit", "1e300"], ["--vertical-limit 1e+300"]),
    (["--lateral-limit", "nan"], ["--lateral-limit nan"]),
    (["--probability", "1e-300"], ["--probability 1e-300"]),
    (["--workers", "100000"], ["100000", "at most"]),
    (["--variables", "primary.vertical_stiffness", "primary.vertical_stiffness"],
     ["primary.vertical_stiffness given twice"]),
    (["--verify", "--verify-realisations", "0"], ["--verify-realisations 0"]),
    (["--seed", BIG], ["--seed 1e+170"]),
    (["--realisations", BIG], ["--realisations 1e+170"]),
    (["--dt", "1e300"], ["--dt 1e+300"]),
])
def test_tune_refuses_absurd_options_before_any_work(tmp_path, monkeypatch, extra, needles):
    import hldesign.design.cases as cases

    def no_work(*a, **k):
        raise AssertionError("a model was built before the options were checked")

    monkeypatch.setattr(cases, "build_models", no_work)
    refused(["tune", str(tmp_path / "o"), *extra], *needles, seconds=120)
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


# --------------------------------------------------------------------------
# parameters through --set, on every command
# --------------------------------------------------------------------------
@pytest.mark.parametrize("cmd", [["simulate", "--speeds", "1000"], ["linear"],
                                 ["study", "clearance", "--speeds", "1000"]])
@pytest.mark.parametrize("setting,needles", [
    ("vehicle.frame_half_spacing=100",
     ["vehicle.frame_half_spacing = 100", "outside the car body"]),
    ("secondary.vertical_stiffness=1e-6", ["secondary.vertical_stiffness = 1e-06", "Hz"]),
    ("secondary.lateral_stiffness=1e-3", ["secondary.lateral_stiffness = 0.001"]),
])
def test_parameter_cross_checks_on_every_command(tmp_path, cmd, setting, needles):
    argv = cmd + ["--set", setting]
    if cmd[0] == "study":
        argv += ["--output-dir", str(tmp_path / "s")]
    refused(argv, *needles, seconds=10)


# --------------------------------------------------------------------------
# sweep
# --------------------------------------------------------------------------
@pytest.mark.parametrize("extra,needles", [
    (["--vary", "guideway.span_length=20,25", "--vary", "primary.vertical_damping=1,2"],
     ["--vary given 2 times"]),
    (["--realisations", BIG], ["realisations = 1e+170"]),
    (["--modes", BIG], ["modes = 1e+170"]),
    (["--components", BIG], ["components = 1e+170"]),
    (["--seed", "4294967295", "--realisations", "2"], ["seeds"]),
    (["--distance", "1e300"], ["distance = 1e+300"]),
    (["--dt", "1e300"], ["dt = 1e+300"]),
    (["--workers", "100000"], ["--workers = 100000"]),
    (["--scheduler", "notaurl"], ["'notaurl'"]),
])
def test_sweep_refuses_absurd_options(tmp_path, extra, needles):
    refused(["sweep", "--speeds", "1000", "--store", str(tmp_path / "s.zarr"), *extra],
            *needles, seconds=20)
    assert not (tmp_path / "s.zarr").exists()


# --------------------------------------------------------------------------
# rig and identify
# --------------------------------------------------------------------------
def _zero_log(path: Path) -> Path:
    out, header = [], False
    for line in LOG.read_text().splitlines():
        if line.startswith("#") or not header:
            header = header or not line.startswith("#")
            out.append(line)
            continue
        first, *rest = line.split(",")
        out.append(",".join([first] + ["0"] * len(rest)))
    path.write_text("\n".join(out) + "\n")
    return path


def test_rig_and_identify_refuse_unusable_inputs(tmp_path):
    refused(["rig", "check", str(LOG), "--workspace", "5"], "--workspace 5 m", "0.005")
    refused(["rig", "simulate", "--duration", "0.0005", "--out", str(tmp_path / "r.csv")],
            "--duration 0.0005 s")
    assert not (tmp_path / "r.csv").exists()
    zero = _zero_log(tmp_path / "zero.csv")
    refused(["identify", str(zero)], "zero.csv", "constant")
    loop_a, loop_b = tmp_path / "a.csv", tmp_path / "b.csv"
    loop_a.symlink_to(loop_b)
    loop_b.symlink_to(loop_a)
    refused(["rig", "check", str(loop_a)], "a.csv", "symbolic links")
    refused(["identify", str(loop_a)], "a.csv", "symbolic links")


# --------------------------------------------------------------------------
# the Python API
# --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rigid():
    from hldesign.model import build_capsule_model

    return build_capsule_model("kisilowski2020", guideway="rigid")


def _one_line(exc) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and "np." not in msg, msg
    return msg


def test_simulate_refuses_km_h_passed_as_m_s(rigid):
    from hldesign.simulation import simulate

    with pytest.raises(ParameterError) as info:
        simulate(rigid, 2000, None)
    assert "kmh(2000)" in _one_line(info)


@pytest.mark.parametrize("call,needle", [
    (lambda m, s: s(None, 100.0), "model = None"),
    (lambda m, s: s(m, 100.0, 5), "irregularity = 5"),
    (lambda m, s: s(m, 100.0, "german-low"), "irregularity = 'german-low'"),
    (lambda m, s: s(m, 100.0, None, start_position=math.nan), "start_position = nan"),
])
def test_simulate_refuses_nonsense_arguments(rigid, call, needle):
    from hldesign.simulation import simulate

    with pytest.raises(HLDesignError) as info:
        call(rigid, simulate)
    assert needle in _one_line(info)


def test_api_bounds_of_kmh_and_the_model_size():
    from hldesign.model import build_capsule_model
    from hldesign.simulation import kmh

    for bad in (math.nan, math.inf, "1000"):
        with pytest.raises(ParameterError, match="kmh"):
            kmh(bad)
    t0 = time.monotonic()
    with pytest.raises(ParameterError, match="modes_per_span = 10000: at most 20"):
        build_capsule_model(modes_per_span=10000)
    assert time.monotonic() - t0 < 5


def test_messages_have_plain_numbers():
    import numpy as np

    from hldesign.cli.common import fmt
    from hldesign.cli.main import plain_message

    assert fmt(np.float64(0.001)) == "0.001" and fmt(2**32 - 1) == "4294967295"
    assert fmt(10**170) == "1e+170" and fmt(10**400) == "a number beyond 1e308"
    assert plain_message(ValueError(f"x = np.float64(0.5), n = {10**170}\nmore")) \
        == "x = 0.5, n = 1e+170"


# --------------------------------------------------------------------------
# found by benchmarks/hostile_corpus.py
# --------------------------------------------------------------------------
@pytest.mark.parametrize("argv,needles", [
    (["simulate", "--speeds", "1000", "--set", "guideway.span_length=25000"],
     ["guideway.span_length = 25000", "sane bound"]),
    (["linear", "--set", "guideway.span_length=25000"], ["guideway.span_length"]),
    (["rig", "simulate", "--duration", "1", "--out", "r.csv", "--set", "unit_offset=900"],
     ["unit_offset = 900 m", "outside the car body"]),
    (["rig", "simulate", "--duration", "1", "--out", "r.csv", "--set",
      "vehicle.frame_half_spacing=900"], ["frame_half_spacing"]),
])
def test_mm_typed_for_m_is_refused(tmp_path, monkeypatch, argv, needles):
    monkeypatch.chdir(tmp_path)
    refused(argv, *needles)
    assert not list(tmp_path.iterdir())


@pytest.fixture
def loop(tmp_path):
    """A symbolic link loop ``loop-a -> loop-b -> loop-a``."""
    a, b = tmp_path / "loop-a", tmp_path / "loop-b"
    a.symlink_to(b)
    b.symlink_to(a)
    return a


@pytest.mark.parametrize("argv", [
    ["identify", str(LOG), "--no-split-half", "--json", "{loop}"],
    ["identify", str(LOG), "--plots", "{loop}"],
    ["rig", "scale", "--out", "{loop}"],
    ["rig", "simulate", "--duration", "1", "--out", "{loop}"],
    ["simulate", "--speeds", "1000", "--set", "guideway.span_count=3", "--out", "{loop}.npz"],
    ["study", "clearance", "--set", "guideway.span_count=3", "--output-dir", "{loop}"],
    ["linear", "--output-dir", "{loop}"],
    ["sweep", "--speeds", "1000", "--tracks", "none", "--realisations", "1", "--workers", "1",
     "--quiet", "--store", "{loop}"],
    ["sweep", "--speeds", "1000", "--tracks", "none", "--realisations", "1", "--workers", "1",
     "--quiet", "--output-dir", "{loop}"],
])
def test_an_output_that_is_a_symlink_loop_is_refused_before_the_work(loop, argv):
    if argv[-1] == "{loop}.npz":   # a link named like a result file
        target = loop.with_name("loop-c.npz")
        target.symlink_to(loop)
        argv = argv[:-1] + [str(target)]
    argv = [str(loop) if a == "{loop}" else a for a in argv]
    refused(argv, "symbolic link that leads nowhere", seconds=20.0)
    assert loop.is_symlink() and (loop.parent / "loop-b").is_symlink()   # links untouched
    assert not list(loop.parent.glob(".loop-a.partial-*"))
