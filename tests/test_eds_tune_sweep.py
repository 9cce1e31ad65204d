"""The SC-EDS primary in tuning and sweeps, like the linear and EMS ones (issue 19).

* a small EDS tune (seed-001 full-scale set, vertical layout, rigid guideway, one speed
  away from ``eds.design_speed``, two variables, 300 m) converges with the clearance
  limit active, and its reported gaps are those of an independent ``simulate()`` of the
  optimum (which sets ``run.speed`` to the run's speed: the tuning's sensitivity runs must
  do the same, or the two would differ - checked by re-simulating at the design speed);
* ``hldesign tune --magnets eds`` does the same from the command line;
* a two-task EDS sweep (the seed-000 capsule with an ``[eds]`` section, 3-D, flexible
  spans) records per task what ``simulate()`` from the study's start state gives.
"""

from __future__ import annotations

import json
from importlib.resources import files

import numpy as np
import pytest

from hldesign.analysis import iso2631_weighted_rms
from hldesign.design import TuningProblem
from hldesign.design.problem import DesignVariable
from hldesign.design.tune import case_irregularity, tune
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate

SPEED = 1500.0  # km/h; eds.design_speed of krri2021_full is 1000 km/h
LIMIT = 0.01595  # m: between the soft design's 16.1 mm and the nominal's 15.9 mm peak
VARIABLES = [DesignVariable("primary.vertical_stiffness", 2.67e5, 1.2e6, 5.34e5),
             DesignVariable("secondary.vertical_damping", 5e3, 5e5, 5e4)]
GAPS = ("gap_vertical_front", "gap_vertical_rear")


def _problem(**kw):
    return TuningProblem(parameters="krri2021_full", layout="vertical", guideway="rigid",
                         magnets="eds", speeds_kmh=(SPEED,), seeds=(0,), constraint="path",
                         level="high", distance=300.0, variables=VARIABLES, **kw)


@pytest.fixture(scope="module")
def tuned():
    pr = _problem(limits={g: LIMIT for g in GAPS})
    return pr, tune(pr)


def _resimulate(pr, parameters):
    model = build_capsule_model("krri2021_full", layout="vertical", guideway="rigid",
                                magnets="eds")
    irr = case_irregularity(pr, pr.cases()[0], model=model)
    return simulate(model, kmh(SPEED), irr, dt=pr.dt, distance=300.0, parameters=parameters)


def test_eds_tune_converges_and_its_gaps_are_those_of_a_resimulation(tuned):
    pr, r = tuned
    assert r.success and r.feasible
    res = _resimulate(pr, r.optimum)
    assert res.metadata["parameters"]["run.speed"] == pytest.approx(kmh(SPEED))
    peaks = {c["channel"]: c["peak"] for c in r.constraints}
    for g in GAPS:
        assert peaks[g] == pytest.approx(float(np.max(np.abs(res[g]))), rel=1e-9)
    # the limit binds: the optimum sits on it (the softer, better-riding design violates it)
    assert max(peaks.values()) == pytest.approx(LIMIT, rel=1e-6)
    assert any(c["active"] for c in r.constraints)
    # objective recomputed with the analysis code's ISO 2631-1 weighting
    accs = [n for n in res.channels if n.startswith("acc_carbody_vertical_")]
    c2 = np.mean([iso2631_weighted_rms(res[n], pr.dt, "Wk", method="bilinear") ** 2
                  for n in accs])
    assert r.objective_optimum == pytest.approx(np.sqrt(c2), rel=1e-3)
    # run.speed matters: at the design speed's reference the same design's gaps differ
    other = _resimulate(pr, {**r.optimum, "run.speed": kmh(1000.0)})
    assert abs(np.max(np.abs(other[GAPS[1]])) - peaks[GAPS[1]]) > 1e-3 * LIMIT


def test_cli_tune_with_eds_magnets(tmp_path, tuned, capsys):
    from hldesign.cli.main import main

    pr, r = tuned
    toml = tmp_path / "eds.toml"  # the set with a start for the secondary damper
    text = (files("hldesign.parameters") / "data" / "krri2021_full.toml").read_text()
    toml.write_text(text.replace("vertical_damping = 0.0            # N s/m, unknown",
                                 "vertical_damping = 5.0e4          # N s/m, unknown", 1))
    out = tmp_path / "out"
    rc = main(["tune", str(out), "--parameters", str(toml), "--layout", "vertical",
               "--guideway", "rigid", "--magnets", "eds", "--constraint", "path",
               "--track-gain", "1",
               "--executor", "serial", "--speeds", str(SPEED), "--seeds", "0", "--level",
               "high", "--distance", "300", "--variables", "primary.vertical_stiffness",
               "secondary.vertical_damping", "--vertical-limit", str(LIMIT * 1e3),
               "--no-figures", "--quiet"])
    assert rc == 0, capsys.readouterr()
    d = json.loads((out / "tuning_result.json").read_text())
    assert d["feasible"] and d["problem"]["magnets"] == "eds"
    res = _resimulate(pr, d["optimum"])
    peak = max(float(np.max(np.abs(res[g]))) for g in GAPS)
    assert peak == pytest.approx(LIMIT, rel=1e-5)


def _eds_capsule_toml(tmp_path):
    base = (files("hldesign.parameters") / "data" / "kisilowski2020.toml").read_text()
    toml = tmp_path / "eds3d.toml"
    toml.write_text(base + "\n[eds]\ndesign_speed = 277.77777777777777\n"
                    "characteristic_speed = 10.0\nwheel_gap = 0.002\n"
                    "wheel_stiffness = 5.0e9\nwheel_damping = 4.0e6\n")
    return toml


def test_eds_sweep_records_equal_simulate_per_task(tmp_path):
    from hldesign.parameters import load_parameter_set
    from hldesign.study.clearance import initial_state, make_irregularity
    from hldesign.study.summary import clearance_report
    from hldesign.sweep import SweepDefinition, plan_sweep, run_sweep

    toml = _eds_capsule_toml(tmp_path)
    d = SweepDefinition(speeds_kmh=(900.0, 1800.0), tracks=("german-low",), realisations=1,
                        seed=3, parameters=str(toml), overrides={"guideway.span_count": 4},
                        modes=1, components=100, distance=60.0, magnets="eds").validated()
    plan = plan_sweep(d)
    assert len(plan.tasks) == 2
    out = run_sweep(d, tmp_path / "s.zarr", executor="serial")
    assert out.n_run == 2 and out.n_failed == 0
    ds = out.dataset
    ps = load_parameter_set(str(toml), {"guideway.span_count": 4})
    model = build_capsule_model(ps, modes_per_span=1, magnets="eds")
    irr = make_irregularity("german-low", 3, n_components=100)
    for i, v in enumerate((900.0, 1800.0)):
        res = simulate(model, kmh(v), irr, distance=60.0,
                       x0=initial_state(model, irr, speed=kmh(v)))
        assert res.metadata["parameters"]["run.speed"] == pytest.approx(kmh(v))
        rep = clearance_report(res)
        rec = ds.isel(speed=i).squeeze()
        for j, m in enumerate(plan.magnets):
            for dirn in ("vertical", "lateral"):
                got = float(rec[f"peak_gap_{dirn}"].values[j])
                assert got == rep.channels[f"gap_{dirn}_{m}"].peak, (v, m, dirn)


def test_sample_tune_takes_the_eds_capacity_at_each_case_speed():
    """The robust (default) formulation at two speeds: the force-capacity band of each case
    is the steady EDS lift at the wheel-touch gap at that case's speed, not at the design
    speed (``capacity_of_model(model, v)``, the law of docs/model.md)."""
    from hldesign.analysis.forces import capacity_of_model

    pr = TuningProblem(parameters="krri2021_full", layout="vertical", guideway="rigid",
                       magnets="eds", speeds_kmh=(600.0, SPEED), realisations=3,
                       comfort_realisations=1, level="low", distance=300.0,
                       variables=VARIABLES)
    r = tune(pr)
    assert r.success and r.feasible
    model = build_capsule_model("krri2021_full", layout="vertical", guideway="rigid",
                                magnets="eds")
    seen = 0
    for c in r.constraints:
        if c["channel"] == "magnet capacity vertical":
            low, high = capacity_of_model(model, kmh(c["speed_kmh"])).vertical
            assert c["limit"] == pytest.approx(0.5 * (high - low), rel=1e-12)
            seen += 1
    assert seen == 2
    lims = [c["limit"] for c in r.constraints if c["channel"] == "magnet capacity vertical"]
    assert lims[0] != pytest.approx(lims[1], rel=1e-4)  # the capacity follows the speed


def test_spectral_linearisation_of_an_eds_model_is_at_the_case_speed():
    """The spectral formulation linearises an SC-EDS model at each case's speed: its A, B
    equal those of the linear-analysis path's operating point at that speed
    (``hldesign.linear``, Newton on the equilibrium), not the design speed's."""
    import casadi as ca

    from hldesign.design.spectral import _core
    from hldesign.linear.linearize import linear_matrices, operating_point

    model = build_capsule_model("krri2021_full", layout="vertical", guideway="rigid",
                                magnets="eds")
    names = [v.name for v in VARIABLES]
    outs = list(GAPS)
    for v in (kmh(600.0), kmh(SPEED)):
        core = _core(model, names, outs, v)
        A, B = (np.asarray(ca.Function("m", [core.pv], [M])(
            [model.parameter_values[model.parameter_index(n)] for n in names]))
            for M in (core.A, core.B))
        ref_A, ref_B, _, _ = linear_matrices(model, operating_point(model, speed=v))
        np.testing.assert_allclose(A, ref_A, rtol=1e-9, atol=1e-9 * np.abs(ref_A).max())
        np.testing.assert_allclose(B, ref_B, rtol=1e-9, atol=1e-9 * np.abs(ref_B).max())
    A_d = np.asarray(ca.Function("m", [_core(model, names, outs, kmh(1000.0)).pv],
                                 [_core(model, names, outs, kmh(1000.0)).A])([5.34e5, 0.0]))
    assert np.max(np.abs(A_d - A)) > 1e-3 * np.abs(A).max()  # the speed matters
