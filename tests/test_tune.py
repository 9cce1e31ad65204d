"""Tuning: known answers on a quarter car, constraints honoured on re-simulation, filters."""

import numpy as np
import pytest
from _models import quarter_car

from hldesign.analysis import iso2631_weighted_rms, weighting_magnitude
from hldesign.design import DesignVariable, TuningProblem, WeightingFilter, save_result, tune
from hldesign.design.tune import case_irregularity
from hldesign.errors import OutputExistsError
from hldesign.simulation import simulate

DT = 2e-3
SPEED_KMH = 100.0




def problem(variables, limit, seeds=(3,)):
    return TuningProblem(variables=variables, speeds_kmh=(SPEED_KMH,), seeds=seeds, dt=DT,
                         distance=300.0, limits={"gap_vertical_front": limit},
                         comfort={"acc_carbody_vertical": "Wk"}, level="high", max_iter=80,
                         constraint="path")


def brute_force(model, pr, name, values):
    """Objective and peak gap by independent re-simulation (simulate + analysis)."""
    irr = case_irregularity(pr, pr.cases()[0], model=model)
    obj, peak = [], []
    for v in values:
        r = simulate(model, SPEED_KMH / 3.6, irr, dt=DT, distance=300.0, parameters={name: v})
        obj.append(iso2631_weighted_rms(r["acc_carbody_vertical"], DT, "Wk", method="bilinear"))
        peak.append(np.max(np.abs(r["gap_vertical_front"])))
    return np.array(obj), np.array(peak)


def test_unconstrained_damping_matches_grid_minimum():
    m = quarter_car()
    var = DesignVariable("secondary.vertical_damping", 200.0, 2e4)
    pr = problem([var], limit=1.0)
    res = tune(pr, model=m, ipopt_options={"tol": 1e-9})
    assert res.success and res.feasible
    grid = np.geomspace(200.0, 2e4, 61)
    obj, _ = brute_force(m, pr, var.name, grid)
    k = int(np.argmin(obj))
    assert 0 < k < grid.size - 1  # an interior optimum: the test is meaningful
    c_opt = res.optimum[var.name]
    assert grid[k - 1] <= c_opt <= grid[k + 1]
    # the optimiser's objective is no worse than the best grid point, re-simulated
    obj_opt, _ = brute_force(m, pr, var.name, [c_opt])
    assert obj_opt[0] <= obj[k] * (1 + 1e-6)
    assert res.objective_optimum == pytest.approx(obj_opt[0], rel=1e-6)


def test_active_clearance_constraint_is_honoured_and_optimal():
    m = quarter_car()
    var = DesignVariable("primary.vertical_stiffness", 3e4, 6e5)
    _, peak_ref = brute_force(m, problem([var], 1.0), var.name, [1.2e5])
    limit = float(peak_ref[0])
    pr = problem([var], limit)
    res = tune(pr, model=m)
    assert res.feasible
    k_opt = res.optimum[var.name]
    obj_opt, peak_opt = brute_force(m, pr, var.name, [k_opt])
    assert peak_opt[0] <= limit * (1 + 1e-6)  # honoured when re-simulated independently
    assert res.active_constraints and res.limit_multipliers["vertical"] < 0
    grid = np.geomspace(3e4, 6e5, 41)
    obj, peak = brute_force(m, pr, var.name, grid)
    feasible = peak <= limit
    assert feasible.any() and not feasible.all()  # the limit really cuts the design space
    assert obj_opt[0] <= obj[feasible].min() * (1 + 1e-6)


def test_multiplier_predicts_change_of_optimum_with_limit():
    m = quarter_car()
    var = DesignVariable("primary.vertical_stiffness", 3e4, 6e5)
    _, peak_ref = brute_force(m, problem([var], 1.0), var.name, [1.2e5])
    L = float(peak_ref[0])
    r0 = tune(problem([var], L), model=m, ipopt_options={"tol": 1e-10})
    dL = 0.01 * L
    rp = tune(problem([var], L + dL), model=m, ipopt_options={"tol": 1e-10})
    rm = tune(problem([var], L - dL), model=m, ipopt_options={"tol": 1e-10})
    fd = (rp.objective_optimum - rm.objective_optimum) / (2 * dL)  # (m/s^2) / m
    assert r0.limit_multipliers["vertical"] * 1e3 == pytest.approx(fd, rel=0.05)


def test_infeasible_problem_returns_least_violating_design(tmp_path):
    m = quarter_car()
    var = DesignVariable("primary.vertical_stiffness", 3e4, 6e5)
    res = tune(problem([var], limit=1e-3), model=m)
    assert not res.feasible and "no feasible design" in res.message
    assert np.isfinite(res.optimum[var.name])
    _, peak = brute_force(m, problem([var], 1.0), var.name, [res.optimum[var.name], 2e5])
    assert peak[0] < peak[1]  # less violation than the starting (nominal) design
    save_result(res, tmp_path, figures=True)
    assert (tmp_path / "tuning_result.json").exists()
    with pytest.raises(OutputExistsError):
        save_result(res, tmp_path)
    save_result(res, tmp_path, force=True, figures=False)


@pytest.mark.parametrize("name", ["Wk", "Wd"])
def test_discrete_weighting_matches_analogue(name):
    filt = WeightingFilter(name, 5e-4)
    f = np.geomspace(0.1, 80.0, 60)
    np.testing.assert_allclose(filt.magnitude(f), weighting_magnitude(name, f), rtol=1e-2)
    if name == "Wk":  # ISO 2631-1 Table 3
        np.testing.assert_allclose(filt.magnitude([1, 4, 8, 16]), [0.482, 0.967, 1.036, 0.769],
                                   atol=2e-3)


def test_casadi_filter_equals_numpy_and_sine_rms():
    dt = 1e-3
    filt = WeightingFilter("Wk", dt)
    t = np.arange(20000) * dt
    a = np.sin(2 * np.pi * 4.0 * t)
    y_ca = np.asarray(filt.casadi_filter(t.size)(a[None, :])).ravel()
    np.testing.assert_allclose(y_ca, filt.apply(a), atol=1e-10)
    # long sine: r.m.s. -> |W(4 Hz)| / sqrt(2)
    rms = np.sqrt(np.mean(y_ca[5000:] ** 2))
    assert rms == pytest.approx(weighting_magnitude("Wk", 4.0) / np.sqrt(2), rel=2e-3)


def test_pareto_looser_limit_never_rides_worse(tmp_path):
    from hldesign.design.pareto import pareto_sweep, plot_pareto

    m = quarter_car()
    var = DesignVariable("primary.vertical_stiffness", 3e4, 6e5)
    _, peak_ref = brute_force(m, problem([var], 1.0), var.name, [1.2e5])
    pr = problem([var], float(peak_ref[0]))
    factors = (0.9, 1.0, 1.1, 1.3)
    sw = pareto_sweep(pr, factors=factors, which="vertical", model=m)
    assert sw["factors"] == list(factors) and all(sw["feasible"])
    obj = np.array(sw["objective"])
    assert np.all(np.diff(obj) <= 1e-9 * obj[:-1])  # a looser limit never gives worse comfort
    assert obj[-1] < obj[0]  # and the limit does bind over this range
    for lim, opt in zip(sw["limits_m"], sw["optimum"]):  # each point honours its limit
        _, peak = brute_force(m, pr, var.name, [opt[var.name]])
        assert peak[0] <= lim * (1 + 1e-6)
    files = plot_pareto(sw, tmp_path)
    assert all(f.exists() for f in files)


def test_report_says_what_sets_each_variable():
    """An active clearance sets the primary; a damper on a model-trust bound is a warning."""
    m = quarter_car()
    c = DesignVariable("secondary.vertical_damping", 1e3, 2e3)  # ride optimum: 2540 N s/m
    res = tune(problem([c], 1.0), model=m)
    e = res.explanations[0]
    assert res.active_bounds == {c.name: "upper"}
    assert e["set_by"] == "upper bound" and e["physical"] is None
    assert e["multiplier"] == pytest.approx(res.bound_multipliers[c.name])
    assert any(c.name in w and "without a stated physical reason" in w for w in res.warnings)
    k = DesignVariable("primary.vertical_stiffness", 3e4, 6e5)
    _, peak_ref = brute_force(m, problem([k], 1.0), k.name, [1.2e5])
    res = tune(problem([k], float(peak_ref[0])), model=m)
    e = res.explanations[0]
    assert not res.warnings and e["set_by"] == "constraint"
    assert [x["channel"] for x in e["constraints"]] == ["gap_vertical_front"]
    # KKT stationarity: the clearance's multiplier-weighted gradient balances the objective's
    assert e["constraints"][0]["share"] == pytest.approx(1.0, abs=1e-3)
    assert e["constraints"][0]["contribution"] == pytest.approx(-e["objective_gradient"],
                                                                rel=2e-2)
