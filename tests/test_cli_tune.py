"""``hldesign tune`` end to end on a small planar problem, checked by re-simulation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from hldesign.analysis import iso2631_weighted_rms
from hldesign.cli.main import main
from hldesign.design import TuningProblem
from hldesign.design.tune import case_irregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import simulate

LIMIT_MM = 3.0
# the seed's basis (parameter set and published spectrum) given explicitly: the command's
# default basis is kisilowski2020_stiff at track gain 0.25 (test_the_default_basis_...)
ARGS = ["--parameters", "kisilowski2020", "--track-gain", "1", "--layout", "vertical",
        "--guideway", "rigid",
        "--constraint", "path", "--executor", "serial",
        "--speeds", "1000", "--seeds", "0", "--level", "high", "--distance", "300",
        "--variables", "primary.vertical_stiffness", "secondary.vertical_damping",
        "--vertical-limit", str(LIMIT_MM), "--no-figures"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "out"
    rc = main(["tune", str(out), *ARGS, "--quiet"])
    return rc, out, json.loads((out / "tuning_result.json").read_text())


def test_cli_result_consistent_with_independent_resimulation(run):
    rc, _, d = run
    assert rc == 0 and d["feasible"]
    model = build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid")
    pr = TuningProblem(layout="vertical", guideway="rigid", speeds_kmh=(1000.0,), seeds=(0,),
                       constraint="path",
                       level="high", distance=300.0)
    irr = case_irregularity(pr, pr.cases()[0], model=model)
    r = simulate(model, 1000 / 3.6, irr, dt=pr.dt, distance=300.0, parameters=d["optimum"])
    gaps = [n for n in model.output_names if n.startswith("gap_vertical_")]
    peak = max(float(np.max(np.abs(r[n]))) for n in gaps)
    assert peak <= LIMIT_MM * 1e-3 * (1 - d["problem"]["margin"]) + 1e-9
    # the limit binds (the nominal design violates it), so the reported optimum is on it
    assert any(c["active"] for c in d["constraints"])
    assert peak == pytest.approx(LIMIT_MM * 1e-3, rel=1e-3)
    # objective recomputed with the analysis code's ISO 2631-1 weighting
    accs = [n for n in model.output_names if n.startswith("acc_carbody_vertical_")
            and n != "acc_carbody_vertical"] or ["acc_carbody_vertical"]
    c2 = np.mean([iso2631_weighted_rms(r[n], pr.dt, "Wk", method="bilinear") ** 2
                  for n in accs])
    assert d["objective_optimum"] == pytest.approx(np.sqrt(c2), rel=1e-3)
    assert d["limit_multipliers"]["vertical"] < 0  # a looser limit would ride better


def test_cli_refuses_non_empty_output(run, capsys):
    _, out, _ = run
    assert main(["tune", str(out), *ARGS, "--quiet"]) == 2
    assert "not empty" in capsys.readouterr().err


@pytest.mark.parametrize("bad", [["--margin", "1.5"], ["--dt", "-1"], ["--vertical-limit", "0"],
                                 ["--variables", "no.such_parameter"],
                                 ["--verify", "--verify-realisations", "0"],
                                 ["--verify", "--verify-level", "exhaustive"]])
def test_cli_bad_options_exit_2(tmp_path, capsys, bad):
    assert main(["tune", str(tmp_path / "o"), *ARGS, *bad, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_cli_result_is_byte_reproducible_and_a_parameter_set(run, tmp_path):
    _, out, d = run
    out2 = tmp_path / "again"
    assert main(["tune", str(out2), *ARGS, "--quiet"]) == 0
    # timings live in provenance.json: the result itself is identical byte for byte
    assert (out / "tuning_result.json").read_bytes() == (out2 / "tuning_result.json").read_bytes()
    assert "total" in json.loads((out / "provenance.json").read_text())["timing"]
    from hldesign.parameters import load_parameter_set

    ps = load_parameter_set(str(out / "tuned_parameters.toml"))
    for name, value in d["optimum"].items():
        assert ps[name] == pytest.approx(value, rel=1e-12)
    # the other commands accept it
    assert main(["simulate", "--parameters", str(out / "tuned_parameters.toml"),
                 "--speed", "1000", "--guideway", "rigid", "--irregularity", "none"]) in (0, 1)


def test_cli_refuses_huge_work_before_allocating(tmp_path, capsys):
    rc = main(["tune", str(tmp_path / "o"), *ARGS, "--dt", "1e-9", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    # below the 1e-7 s of docs/cli.md: refused by its range before the budget is estimated
    assert rc == 2 and len(err) == 1 and "--dt 1e-09" in err[0]
    rc = main(["tune", str(tmp_path / "o1"), *ARGS, "--dt", "1e-7", "--distance", "1e6",
               "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "steps" in err[0] and "--dt" in err[0]
    from hldesign.resources import set_memory_limit

    try:
        rc = main(["tune", str(tmp_path / "o2"), *ARGS, "--distance", "1e6", "--quiet",
                   "--memory-limit", "1G"])
    finally:
        set_memory_limit(None)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "--distance" in err[0]


def test_cli_checks_the_output_before_the_work(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    rc = main(["tune", str(f / "sub"), *ARGS, "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "cannot write" in err[0]


def test_cli_infeasible_limits_end_with_exit_1_and_the_least_violating_design(tmp_path,
                                                                               capsys):
    out = tmp_path / "inf"
    args = [a if a != str(LIMIT_MM) else "0.01" for a in ARGS]
    rc = main(["tune", str(out), *args, "--quiet", "--max-rounds", "2"])
    assert rc == 1
    d = json.loads((out / "tuning_result.json").read_text())
    assert not d["feasible"] and "no feasible design" in d["message"]
    assert "least violation" in d["message"]
    # on the seed's basis the message says so and names the basis that is buildable
    assert d["design_basis"]["basis"] == "seed"
    assert "Design basis: the seed's (kisilowski2020" in d["message"]
    assert "--parameters kisilowski2020_stiff --track-gain 0.25" in d["message"]


def test_cli_verify_states_the_level_it_shows(tmp_path, capsys):
    out = tmp_path / "v"
    with_figures = [a for a in ARGS if a != "--no-figures"]
    rc = main(["tune", str(out), *with_figures, "--verify", "--verify-realisations", "5",
               "--verify-other-tracks", "0", "--format", "svg"])
    cap = capsys.readouterr()
    # every figure in the chosen format (gap histories and the verification peaks)
    figures = sorted(out.glob("*.svg"))
    assert "verification_peaks.svg" in [f.name for f in figures]
    assert any(f.name.startswith("gaps_") for f in figures)
    assert all(f.read_bytes().startswith(b"<?xml") for f in figures)
    assert not list(out.glob("*.png"))
    d = json.loads((out / "tuning_result.json").read_text())
    mc = d["verification"]["monte_carlo"]
    k = mc["speeds"][0]["failures"]
    assert rc == (1 if k else 0)  # unseen tracks: the nominal (one-seed) design may fail
    # one-sided 95 % Clopper-Pearson bound of k failures in 5 (scipy, independently)
    ub = (1 - 0.05 ** (1 / 5) if k == 0 else 1.0 if k == 5
          else float(stats.beta.ppf(0.95, k + 1, 5 - k)))
    lo = float(stats.beta.ppf(0.05, k, 5 - k + 1)) if k else 0.0
    assert f"P ≤ {ub:.2g} shown ({k} of 5); 0.001 " in cap.out
    if lo > 1e-3:  # the failures alone show P above the specification
        assert f"0.001 NOT met: P > {lo:.2g} at 95 % confidence" in cap.out
    elif k == 0:
        assert "0.001 not demonstrated — run --verify-level spec" in cap.out
    assert "one crossing takes" in cap.err  # the work was estimated before it started
    assert mc["n"] == 5 and not mc["shown"]
    assert mc["speeds"][0]["p_upper95"] == pytest.approx(ub, rel=1e-9)
    assert {e["variable"] for e in d["explanations"]} == set(d["variables"])


def test_the_default_basis_is_the_buildable_one_and_is_stated(run, capsys):
    """``hldesign tune OUT --verify`` poses the default design basis (kisilowski2020_stiff,
    track gain 0.25) and verifies at the specification level; the CLI's spelled-out
    defaults agree with the library's; the output names the basis."""
    from hldesign.cli.main import build_parser
    from hldesign.cli.tune import DEFAULT_PARAMETERS, DEFAULT_TRACK_GAIN, _problem
    from hldesign.design.problem import DESIGN_BASIS, SEED_BASIS, design_basis
    from hldesign.irregularity.spectra import track_spectra

    assert {"parameters": DEFAULT_PARAMETERS, "track_gain": DEFAULT_TRACK_GAIN} == DESIGN_BASIS
    argv = ["tune", "out", "--verify"]
    args = build_parser(argv).parse_args(argv)
    assert args.verify_level == "spec" and args.verify_realisations is None
    pr = _problem(args)
    assert (pr.parameters, pr.track_gain) == ("kisilowski2020_stiff", 0.25)
    assert all(c.track_gain == 0.25 for c in pr.cases())
    b = design_basis(pr)
    assert b["basis"] == "default" and "kisilowski2020_stiff" in b["text"]
    # the tolerance it means: 0.25 x the German-low r.m.s. over 1-300 m (quadrature here)
    from scipy.integrate import quad

    for spec, key in zip(track_spectra("german-low"), ("rms_vertical_mm", "rms_alignment_mm")):
        var = quad(lambda w, s=spec: float(s(np.array([w]))[0]), 2 * np.pi / 300,
                   2 * np.pi, limit=200)[0]
        assert b[key] == pytest.approx(0.25e3 * np.sqrt(var), rel=1e-4)
    assert b["rms_vertical_mm"] == pytest.approx(0.95, abs=0.01)
    # the seed's basis stays reachable, and a run says which basis it used
    seed = _problem(build_parser(argv).parse_args(
        [*argv, "--parameters", "kisilowski2020", "--track-gain", "1"]))
    assert {"parameters": seed.parameters, "track_gain": seed.track_gain} == SEED_BASIS
    _, out, d = run
    assert d["design_basis"]["basis"] == "seed" and d["design_basis"]["track_gain"] == 1.0
    from hldesign.cli.tune import table
    from hldesign.design.result import TuningResult

    res = TuningResult(**{k: d[k] for k in TuningResult.__dataclass_fields__
                          if k in d and k != "histories"})
    assert "design basis (the seed's basis): parameter set kisilowski2020" in table(res)


def test_constraint_rows_are_printed_in_the_limits_units():
    """Gaps, strokes and deflections in mm, forces in kN, named units as named: the
    console's value, limit and dJ*/dlimit use the unit the limits are quoted in."""
    from hldesign.cli.tune import _constraint_lines, _constraint_unit

    assert _constraint_unit("gap_lateral_rear_left") == ("mm", 1e3)
    assert _constraint_unit("secondary static deflection") == ("mm", 1e3)
    assert _constraint_unit("force_vertical_front_left") == ("kN", 1e-3)
    assert _constraint_unit("magnet capacity lateral") == ("kN", 1e-3)
    assert _constraint_unit("car-body bounce <= max [Hz]") == ("Hz", 1.0)

    class Res:
        constraints = [{"case": "v1000", "channel": "gap_lateral_front_left", "kind": "sample",
                        "active": True, "peak": 1.9e-3, "effective_limit": 2e-3,
                        "margin_fraction": 0.05, "d_objective_d_limit": -30.0}]

    (line,) = _constraint_lines(Res, "m/s^2")
    assert "1.9 of          2 mm" in line and "-0.03 m/s^2/(mm)" in line
