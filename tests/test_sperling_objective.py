"""Sperling Wz as a tuning objective: the B(f) filter, in-graph Wz vs the library, grid optimum."""

import casadi as ca
import numpy as np
import pytest
from _models import quarter_car

from hldesign.analysis import sperling_weighting, sperling_wz
from hldesign.design import DesignVariable, TuningProblem, WeightingFilter, tune
from hldesign.design.tune import case_irregularity
from hldesign.errors import ParameterError
from hldesign.simulation import simulate

DT = 2e-3
SPEED_KMH = 100.0
VAR = "secondary.vertical_damping"




def problem(variables, limit=1.0):
    return TuningProblem(variables=variables, speeds_kmh=(SPEED_KMH,), seeds=(3,), dt=DT,
                         constraint="path", distance=300.0, limits={"gap_vertical_front": limit},
                         comfort="sperling", level="high", max_iter=80)


def accelerations(model, pr, values):
    irr = case_irregularity(pr, pr.cases()[0], model=model)
    return [simulate(model, SPEED_KMH / 3.6, irr, dt=DT, distance=300.0,
                     parameters={VAR: v})["acc_carbody_vertical"] for v in values]


def wz_filter(acc, dt=DT, name="Bs"):
    """Wz of the tuner's definition, evaluated with the numpy twin of its filter."""
    return (np.sqrt(2.0) * 100.0 * WeightingFilter(name, dt).weighted_rms(acc)) ** 0.3


@pytest.mark.parametrize("name,direction", [("Bs", "vertical"), ("Bw", "lateral")])
def test_sperling_filter_magnitude_equals_B(name, direction):
    f = np.geomspace(0.5, 30.0, 200)
    b = sperling_weighting(f, direction)
    filt = WeightingFilter(name, 5e-4)  # the tuning step
    # analogue prototype: exact (the factorisation of B^2)
    np.testing.assert_allclose(np.abs(filt.analogue_response(f)), b, rtol=1e-12)
    # discrete (bilinear, pre-warped sections) at 2 kHz
    np.testing.assert_allclose(filt.magnitude(f), b, rtol=1e-2)
    assert np.max(np.abs(filt.magnitude(f) / b - 1)) < 1e-3
    assert np.all(np.abs(np.linalg.eigvals(filt.A)) < 1.0)  # stable


def test_sperling_filter_casadi_equals_numpy():
    filt = WeightingFilter("Bw", 1e-3)
    a = np.random.default_rng(0).standard_normal(3000)
    y_ca = np.asarray(filt.casadi_filter(a.size)(a[None, :])).ravel()
    np.testing.assert_allclose(y_ca, filt.apply(a), atol=1e-10)


@pytest.mark.parametrize("name,direction", [("Bs", "vertical"), ("Bw", "lateral")])
def test_in_graph_wz_equals_library_on_simulated_acceleration(name, direction):
    m = quarter_car()
    acc = accelerations(m, problem([DesignVariable(VAR, 200.0, 2e4)]), [2e3])[0]
    a = ca.MX.sym("a", 1, acc.size)
    rms = WeightingFilter(name, DT).weighted_rms_expr(a)
    wz_graph = float(ca.Function("wz", [a], [(2e4 * rms**2) ** 0.15])(acc[None, :]))
    wz_lib = sperling_wz(acc, DT, direction, method="rms")
    assert wz_graph == pytest.approx(wz_lib, rel=1e-2)


def test_tuner_finds_sperling_grid_minimum():
    m = quarter_car()
    var = DesignVariable(VAR, 200.0, 2e4)
    pr = problem([var])
    assert pr.objective == "sperling" and pr.comfort is None
    res = tune(pr, model=m, ipopt_options={"tol": 1e-9})
    assert res.success and res.feasible
    grid = np.geomspace(200.0, 2e4, 41)
    accs = accelerations(m, pr, list(grid) + [res.optimum[VAR], res.initial[VAR]])
    obj = np.array([wz_filter(a) for a in accs[:-2]])
    k = int(np.argmin(obj))
    assert 0 < k < grid.size - 1  # an interior optimum: the test is meaningful
    assert grid[k - 1] <= res.optimum[VAR] <= grid[k + 1]
    wz_opt = wz_filter(accs[-2])
    assert wz_opt <= obj[k] * (1 + 1e-6)
    assert res.objective_optimum == pytest.approx(wz_opt, rel=1e-6)
    # the tuner's Wz is the library's r.m.s.-form Wz (independent spectrum code)
    for a, key in ((accs[-2], "optimum"), (accs[-1], "initial")):
        lib = sperling_wz(a, DT, "vertical", method="rms")
        assert res.case_comfort[pr.cases()[0].label][key] == pytest.approx(lib, rel=1e-2)
    assert "Sperling Wz" in res.summary()


def test_sperling_option_validation():
    with pytest.raises(ParameterError):
        TuningProblem(comfort="vdv")
    with pytest.raises(ParameterError):
        TuningProblem(objective="wz")
    assert TuningProblem(objective="sperling").objective == "sperling"
