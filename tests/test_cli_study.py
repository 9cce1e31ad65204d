"""``hldesign study clearance`` and ``hldesign simulate`` end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hldesign.cli.main import main
from hldesign.simulation.result import SimulationResult


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("clr") / "out"
    # the default design's linear magnets are asked for more than their capacity (a
    # finding, exit code 1 by default: tests/test_force_capacity.py); these tests read files
    rc = main(["study", "clearance", "--speeds", "1000", "--set", "guideway.span_count=3",
               "--output-dir", str(out), "--quiet", "--no-fail-on-contact"])
    assert rc == 0
    return out


def test_study_writes_all_outputs(study_dir):
    names = {p.name for p in study_dir.iterdir()}
    assert {"summary.json", "report.md", "result_1000kmh.npz"} <= names
    for stem in ("gap_levitation", "gap_guidance", "capsule_displacement",
                 "capsule_displacement_spectra", "frame_acceleration",
                 "frame_acceleration_spectra", "gap_spectra", "guideway"):
        assert f"{stem}_1000kmh.png" in names
    report = (study_dir / "report.md").read_text()
    assert "1000 km/h" in report and "![" in report


def test_summary_json_matches_reloaded_result(study_dir):
    s = json.loads((study_dir / "summary.json").read_text())
    res = SimulationResult.load(study_dir / "result_1000kmh.npz")
    sp = s["speeds"]["1000"]
    assert sp["file"] == "result_1000kmh.npz"
    assert s["options"]["irregularity"] == "german-low" and s["options"]["seed"] == 1
    assert sp["metadata"]["irregularity"] == res.metadata["irregularity"]
    assert sp["metadata"]["versions"] == res.metadata["versions"]
    lim_l = res.metadata["structural"].get("magnets.lateral_clearance",
                                           res.metadata["parameters"].get(
                                               "magnets.lateral_clearance"))
    for mset in ("front_left", "front_right", "rear_left", "rear_right"):
        peak = float(np.max(np.abs(res[f"gap_lateral_{mset}"])))
        g = sp["clearance"]["magnets"][mset]["lateral"]
        assert g["peak_mm"] == pytest.approx(peak * 1e3, rel=1e-12)
        assert g["limit_mm"] == pytest.approx(lim_l * 1e3)
        assert g["margin_percent"] == pytest.approx(100 * (1 - peak / lim_l), rel=1e-9)
        assert g["contact"] is bool(peak >= lim_l)
    acc = res["acc_frame_vertical_front"]
    assert sp["accelerations"]["acc_frame_vertical_front"]["peak"] == pytest.approx(
        np.max(np.abs(acc)))
    assert sp["guideway"]["peak_deflection_m"] == pytest.approx(
        float(np.max(res.span_peak_deflection)))
    assert len(sp["guideway"]["span_peak_deflection_m"]) == 3


def test_table_and_report_path_printed(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["study", "clearance", "--speeds", "1000", "--set", "guideway.span_count=3",
               "--guideway", "rigid", "--irregularity", "none", "--output-dir", str(out),
               "--no-figures"])
    assert rc == 0
    cap = capsys.readouterr()
    assert "margin [%]" in cap.out and "front_left" in cap.out
    assert f"report: {out / 'report.md'}" in cap.out
    assert "clearance holds" in cap.out
    lines = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("[1/1] 1000 km/h")  # one progress line


def test_refuses_non_empty_output_dir_without_force(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    args = ["study", "clearance", "--speeds", "1000", "--set", "guideway.span_count=3",
            "--guideway", "rigid", "--output-dir", str(out), "--no-figures", "--quiet",
            "--no-fail-on-contact"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty" in err[0] and "--force" in err[0]
    assert (out / "summary.json").read_text() == "{}"
    assert main(args + ["--force"]) == 0
    assert json.loads((out / "summary.json").read_text())["study"] == "clearance"


@pytest.mark.parametrize("argv, word", [
    (["--irregularity", "german-medium"], "irregularity"),
    (["--parameters", "/no/such/file.toml"], "file.toml"),
    (["--set", "guideway.span_count"], "SECTION.KEY=VALUE"),
    (["--set", "nosuch.key=1"], "nosuch.key"),
    (["--modes", "0"], "--modes"),
])
def test_bad_options_give_one_line_and_exit_2(tmp_path, capsys, argv, word):
    rc = main(["study", "clearance", "--speeds", "1000", "--output-dir",
               str(tmp_path / "x"), "--quiet", *argv])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0]
    assert err[0].startswith("hldesign study clearance: error:")


def test_bad_parameter_file_gives_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\ncarbody_mass = -1\n")
    rc = main(["study", "clearance", "--parameters", str(bad), "--output-dir",
               str(tmp_path / "x"), "--quiet"])
    assert rc == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_argparse_errors_exit_2_with_one_line(capsys):
    for argv in (["study", "clearance", "--guideway", "soft"],
                 ["study", "clearance", "--speeds", "fast"],
                 ["study", "clearance", "--speeds", "1e9"],
                 ["simulate"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "error:" in err[0], err


def test_help_states_units_and_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["study", "clearance", "--help"])
    out = capsys.readouterr().out
    for text in ("km/h", "german-low", "default: 1", "hldesign-out/clearance", "--force",
                 "flexible", "ems", "--modes", "SI units", "fra-6", "kisilowski2020",
                 "--no-fail-on-contact", "--memory-limit"):
        assert text in out, text


def test_simulate_prints_gaps_and_saves(tmp_path, capsys):
    out = tmp_path / "r.npz"
    rc = main(["simulate", "--speed", "1000", "--set", "guideway.span_count=3",
               "--irregularity", "none", "--guideway", "rigid", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "limit[mm]" in text and "no contact" in text
    assert "magnet forces within capacity" in text  # at rest on ideal track: F0 per set
    res = SimulationResult.load(out)
    assert res.metadata["speed_kmh"] == pytest.approx(1000.0)
    assert np.max(np.abs(res["gap_vertical_front_left"])) < 1e-12
    assert main(["simulate", "--speed", "1000", "--set", "guideway.span_count=3",
                 "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


# --- exit codes, staging, reproducibility, interrupts ----------------------------------
GATED = ["study", "clearance", "--speeds", "1000", "--set", "guideway.span_count=3",
         "--guideway", "rigid", "--no-figures", "--quiet"]
# the default design exceeds its magnet force capacity (exit 1 when gated); the staging,
# reproducibility and interrupt tests below are about files and exit codes 0 / 130
FAST = GATED + ["--no-fail-on-contact"]


def _tight_lateral(args):
    # a 0.05 mm lateral clearance is below the peak lateral gap of the default track
    return args + ["--set", "magnets.lateral_clearance=5e-5"]


def test_contact_exits_1_unless_no_fail_on_contact(tmp_path, capsys):
    rc = main(_tight_lateral(GATED) + ["--output-dir", str(tmp_path / "a")])
    cap = capsys.readouterr()
    assert rc == 1
    assert "CONTACT at 1000 km/h" in cap.out and "--no-fail-on-contact" in cap.err
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["any_contact"] is True  # the result is written although the exit code is 1
    rc = main(_tight_lateral(GATED) + ["--output-dir", str(tmp_path / "b"),
                                       "--no-fail-on-contact"])
    assert rc == 0 and "CONTACT" in capsys.readouterr().out


def test_two_identical_runs_write_identical_summaries(tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    for name in ("a", "b"):
        assert main(FAST + ["--output-dir", str(tmp_path / name)]) == 0
    a, b = tmp_path / "a", tmp_path / "b"
    assert (a / "summary.json").read_bytes() == (b / "summary.json").read_bytes()
    assert (a / "report.md").read_bytes() == (b / "report.md").read_bytes()
    prov = json.loads((a / "provenance.json").read_text())
    assert prov["date"].startswith("2023-11-14T22:13:20")  # SOURCE_DATE_EPOCH, in UTC
    assert "crossing_runtime_s" in prov
    assert "created" not in (a / "summary.json").read_text()
    report = (a / "report.md").read_text()
    assert "2023-11-14" in report and "**Verdict: clearance holds" in report
    assert "rk4" in report and "time step" in report


def test_report_lists_the_parameter_set_assumptions(tmp_path):
    from hldesign.parameters import load_parameter_set

    assert main(FAST + ["--output-dir", str(tmp_path / "o")]) == 0
    report = (tmp_path / "o" / "report.md").read_text()
    ps = load_parameter_set("kisilowski2020")
    assert ps.assumptions, "the built-in set states its assumptions"
    assert "## Assumptions" in report
    for key in ps.assumptions:
        assert f"`{key}`" in report
    # verdict and results first, the assumptions last (they are the fine print)
    order = [report.index(h) for h in ("**Verdict", "## Peak gap excursions", "## Flags",
                                       "## Results per speed", "## Assumptions")]
    assert order == sorted(order)


def test_report_flags_small_margins_poor_ride_and_forces_near_capacity():
    from hldesign.study.report import report_flags

    speed = {"speed_kmh": 2000.0,
             "clearance": {"magnets": {"rear_left": {
                 "vertical": {"contact": False, "margin_percent": 40.0, "peak_mm": 4.8,
                              "limit_mm": 8.0},
                 "lateral": {"contact": False, "margin_percent": 3.0, "peak_mm": 1.94,
                             "limit_mm": 2.0}}}},
             "comfort": {"centre": {"iso2631_wk_vertical_m_s2": 0.2,
                                    "iso2631_wd_lateral_m_s2": 0.4,
                                    "sperling_wz_vertical": 2.0, "sperling_wz_lateral": 2.7}},
             "accelerations": {"acc_frame_vertical_rear": {"peak": 70.0, "rms": 10.0},
                               "acc_carbody_vertical": {"peak": 60.0, "rms": 1.0}},
             "forces": {"sets": {"rear_left": {"vertical": {"usage": 0.97},
                                               "lateral": {"usage": 0.5}}}}}
    flags = report_flags({"speeds": {"2000": speed}})
    text = "\n".join(flags)
    assert "rear_left lateral: margin only 3.0 %" in text
    assert "rear_left vertical: margin" not in text
    assert "centre lateral 0.400" in text and "centre vertical 0.2" not in text
    assert "centre lateral 2.70" in text and "centre vertical 2.00" not in text
    assert "70.0 m/s² (7.1 g, acc_frame_vertical_rear)" in text
    assert "rear_left vertical: magnet force usage 0.97" in text
    assert len(flags) == 5


def test_interrupted_study_leaves_a_marked_partial_dir_and_the_next_run_says_so(
        tmp_path, monkeypatch, capsys):
    import hldesign.study.report as report

    out = tmp_path / "o"

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_study", interrupted)
    assert main(FAST + ["--output-dir", str(out)]) == 130
    assert capsys.readouterr().err.strip().endswith("interrupted")
    assert not out.exists()  # nothing that looks like a result
    partial = [d for d in tmp_path.iterdir() if d.name.startswith(".o.partial-")]
    assert len(partial) == 1 and (partial[0] / "INCOMPLETE").exists()
    monkeypatch.undo()
    assert main(FAST + ["--output-dir", str(out)]) == 2
    err = capsys.readouterr().err
    assert "interrupted run left" in err and "--force" in err
    assert main(FAST + ["--output-dir", str(out), "--force"]) == 0
    assert (out / "summary.json").exists() and not (out / "INCOMPLETE").exists()
    assert not [d for d in tmp_path.iterdir() if d.name.startswith(".o.partial-")]


def test_sigterm_stops_with_exit_130(tmp_path, monkeypatch, capsys):
    import os
    import signal
    import time

    import hldesign.study.clearance as clearance

    def killed(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler interrupts the sleep
        raise AssertionError("SIGTERM did not stop the work")

    monkeypatch.setattr(clearance, "run_clearance_study", killed)
    t0 = time.monotonic()
    assert main(FAST + ["--output-dir", str(tmp_path / "o")]) == 130
    assert time.monotonic() - t0 < 4
    assert "interrupted" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored


def test_output_dir_that_cannot_be_created_is_refused_before_the_work(tmp_path, capsys,
                                                                     monkeypatch):
    import hldesign.study.clearance as clearance

    monkeypatch.setattr(clearance, "run_clearance_study", lambda *a, **k: 1 / 0)
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert main(FAST + ["--output-dir", str(blocker / "sub" / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0] and "file.txt" in err[0]


def test_speeds_list_syntax_and_range(tmp_path, capsys):
    from hldesign.cli.main import build_parser

    p = build_parser()
    for argv in (["--speeds", "1000", "2000"], ["--speeds", "1000,2000"],
                 ["--speeds", "1000, 2000"]):
        assert p.parse_args(["study", "clearance", *argv]).speeds == [1000.0, 2000.0]
    for bad in ("0", "-5", "1e9", "nan", "inf", "1000,1000"):
        assert main(["study", "clearance", "--speeds", bad, "--output-dir",
                     str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "speed" in err[0] and "Traceback" not in err[0]


def test_modes_above_the_bound_are_refused_with_the_reason(capsys):
    assert main(["study", "clearance", "--modes", "200"]) == 2
    err = capsys.readouterr().err
    assert "at most 20" in err and "n^2 f1" in err


def test_memory_limit_option_is_parsed_and_restored(capsys):
    from hldesign import resources

    assert main(["--memory-limit", "12Q", "study", "clearance"]) == 2
    assert "--memory-limit" in capsys.readouterr().err
    assert main(["linear", "--memory-limit", "12Q"]) == 2
    assert main(["linear", "--layout", "vertical", "--memory-limit", "2G"]) == 0
    assert resources._override is None  # the process-wide limit is restored after main()
    capsys.readouterr()


def test_an_interrupt_swallowed_by_native_code_still_stops_with_130(tmp_path, monkeypatch,
                                                                    capsys):
    # CasADi turns an interrupt inside a native solve into a status; the flag remains
    import signal

    import hldesign.study.report as report
    from hldesign import interrupts

    def swallowed(*a, **k):
        interrupts._flag.set()  # what the signal handler did; the exception was swallowed

    monkeypatch.setattr(report, "write_study", swallowed)
    out = tmp_path / "o"
    # the handler the process had before (Python's default, or SIG_IGN where the suite was
    # started in the background of a non-interactive shell) is the one restored
    before = signal.getsignal(signal.SIGINT)
    assert main(FAST + ["--output-dir", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()  # never moved into place
    assert signal.getsignal(signal.SIGINT) is before
    monkeypatch.undo()
    assert main(FAST + ["--output-dir", str(tmp_path / "p")]) == 0  # the flag was cleared


def test_summary_and_report_state_the_magnet_force_demand(study_dir):
    s = json.loads((study_dir / "summary.json").read_text())
    res = SimulationResult.load(study_dir / "result_1000kmh.npz")
    f = s["speeds"]["1000"]["forces"]
    assert f["law"] == "ems" and set(f["sets"]) == {"front_left", "front_right", "rear_left",
                                                    "rear_right"}
    for mset, d in f["sets"].items():
        x = res[f"force_vertical_{mset}"]
        assert d["vertical"]["min_N"] == pytest.approx(float(np.min(x)))
        assert d["vertical"]["peak_over_capacity"] == pytest.approx(
            float(np.max(x)) / d["vertical"]["high_N"])
    assert s["any_force_exceedance"] == any(
        d[k]["exceeded"] for d in f["sets"].values() for k in d)
    text = (study_dir / "report.md").read_text()
    assert "## Magnet force demand" in text and "magnet force" in text.split("\n")[2]
