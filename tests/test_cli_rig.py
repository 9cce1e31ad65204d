"""``hldesign rig``: scaling, synthetic logs, platform checks; profile scaling."""

import json
import math

import numpy as np
import pytest
from _shared import LOGS

from hldesign.cli.main import main
from hldesign.irregularity import SineProfile
from hldesign.parameters import load_parameter_set
from hldesign.parameters.scaling import UNSCALABLE_FIELDS, ScaledProfile, scale_time_series
from hldesign.rig.logs import read_rig_log, write_rig_log


def test_rig_scale_writes_the_reduced_set(tmp_path, capsys):
    out = tmp_path / "reduced.toml"
    assert main(["rig", "scale", "--parameters", "krri2021_full", "--factor", "0.1",
                 "--out", str(out)]) == 0
    scaled = load_parameter_set(out)
    reduced = load_parameter_set("krri2021_reduced")
    for key, value in reduced.flat().items():
        if key in UNSCALABLE_FIELDS:  # the rig's voice-coil data: not scaled
            assert key not in scaled
            continue
        assert scaled[key] == pytest.approx(value, rel=1e-9), key
    assert main(["rig", "scale", "--out", str(out)]) == 2  # refuses to overwrite
    assert "refusing to overwrite" in capsys.readouterr().err


def test_rig_simulate_then_check(tmp_path, capsys):
    log_path = tmp_path / "run.csv"
    assert main(["rig", "simulate", "--direction", "lateral", "--duration", "2", "--seed", "3",
                 "--set", "c_secondary=35", "--out", str(log_path)]) == 0
    log = read_rig_log(log_path)
    assert log.direction == "lateral" and log.n_samples == 2000
    assert main(["rig", "check", str(log_path), "--json", str(tmp_path / "c.json")]) == 0
    report = json.loads((tmp_path / "c.json").read_text())
    assert set(report["reports"]) == {"platform1", "platform2"}
    assert main(["rig", "simulate", "--out", str(log_path)]) == 2  # exists


def test_rig_check_reports_a_stroke_violation(tmp_path, capsys):
    log = read_rig_log(LOGS / "example_vertical_1.csv")
    # a platform motion of 12 mm amplitude: outside the +-5 mm workspace and the stroke
    log.zb1 = 0.012 * np.sin(2 * math.pi * 1.0 * log.t)
    bad = write_rig_log(log, tmp_path / "bad.csv")
    assert main(["rig", "check", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "stroke" in out and "displacement 12 mm exceeds ±5 mm" in out
    # first workspace violation: 12 sin(2 pi t) = 5 mm at t = asin(5/12) / (2 pi) = 0.0684 s,
    # i.e. at the first 1 ms sample after it
    t_first = math.ceil(1000 * math.asin(5 / 12) / (2 * math.pi)) / 1000
    assert f"exceeds ±5 mm first at t = {t_first:.3g} s" in out


def test_rig_bad_input_exit_2(tmp_path, capsys):
    assert main(["rig", "check", str(tmp_path / "missing.csv")]) == 2
    assert main(["rig", "simulate", "--out", str(tmp_path / "x.csv"), "--set", "k=abc"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "Traceback" not in err


def test_scaled_profile_and_time_follow_the_similarity_law():
    phi = 0.1
    full = SineProfile(0.004, 50.0)
    model = ScaledProfile(full, phi)
    x = np.linspace(0, 20, 1001)
    np.testing.assert_allclose(model(x), phi * 0.004 * np.sin(2 * math.pi * x / (phi * 50.0)),
                               atol=1e-15)
    # at the scaled speed the temporal frequency rises by 1/sqrt(phi)
    v_full = 1000 / 3.6
    v_model = v_full * math.sqrt(phi)
    f_full, f_model = v_full / 50.0, v_model / (phi * 50.0)
    assert f_model / f_full == pytest.approx(1 / math.sqrt(phi))
    t, a = scale_time_series([0.0, 1.0], [2.0, 3.0], "m/s^2", phi)
    np.testing.assert_allclose(t, [0.0, math.sqrt(phi)])
    np.testing.assert_allclose(a, [2.0, 3.0])  # accelerations are identical


def test_rig_check_refuses_non_physical_numbers(capsys):
    log = str(LOGS / "example_vertical_1.csv")
    for opt, val in (("--carbody-mass", "0"), ("--workspace", "-1"), ("--stroke", "nan"),
                     ("--moving-mass", "-2")):
        assert main(["rig", "check", log, opt, val]) == 2
        err = capsys.readouterr().err
        assert opt in err and "must be finite" in err and "Traceback" not in err


def test_rig_simulate_never_writes_a_log_its_own_check_refuses(tmp_path, capsys):
    out = tmp_path / "big.csv"
    assert main(["rig", "simulate", "--irregularity-gain", "1e6", "--out", str(out)]) == 2
    assert main(["rig", "simulate", "--irregularity-gain", "500", "--duration", "1",
                 "--out", str(out)]) == 2
    assert "not plausible at rig scale" in capsys.readouterr().err
    assert not out.exists()
    # what it does write passes `rig check`'s reader
    assert main(["rig", "simulate", "--irregularity-gain", "1", "--duration", "1",
                 "--out", str(out)]) == 0
    read_rig_log(out)


def test_rig_scale_refuses_an_absurd_factor(capsys):
    for f in ("1e300", "0", "-0.1", "inf"):
        assert main(["rig", "scale", "--factor", f]) == 2
        err = capsys.readouterr().err
        assert "--factor" in err and "Traceback" not in err
