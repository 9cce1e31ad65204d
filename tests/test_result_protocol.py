"""One result protocol (issue 24, item 6): tuning and identification results answer
``x``, ``success``, ``status``, ``message``, ``nit`` and ``nfev`` like scipy's
``OptimizeResult`` (:class:`hldesign.result_protocol.SolverResult`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hldesign.design.result import TuningResult
from hldesign.identification.identify import IdentificationResult
from hldesign.result_protocol import SolverResult

PROTOCOL = ("x", "success", "status", "message", "nit", "nfev")


def _result(**kw) -> TuningResult:
    base = dict(success=True, feasible=True, status="Solve_Succeeded", message="ok",
                variables=["b", "a"], initial={"a": 1.0, "b": 2.0},
                optimum={"a": 3.0, "b": 4.0}, objective_initial=1.0, objective_optimum=0.5,
                case_comfort={}, constraints=[], limit_multipliers={}, bound_multipliers={},
                iterations={"obj": [], "inf_pr": [], "inf_du": [], "round": []},
                timing={"n_evaluations": 12})
    return TuningResult(**(base | kw))


def test_both_result_classes_answer_the_protocol():
    for cls in (TuningResult, IdentificationResult):
        fields = {f.name for f in dataclasses.fields(cls)}
        assert all(a in fields or isinstance(getattr(cls, a, None), property)
                   for a in PROTOCOL), cls
    assert isinstance(_result(), SolverResult)
    assert not isinstance(object(), SolverResult)


def test_tuning_x_follows_the_variable_order_and_nit_counts_iterations():
    # two rounds: 4 objective values (start + 3 iterations), then 3 (start + 2)
    hist = {"obj": [9, 8, 7, 6, 6, 5, 4], "inf_pr": [0] * 7, "inf_du": [0] * 7,
            "round": [0, 0, 0, 0, 1, 1, 1]}
    r = _result(iterations=hist)
    np.testing.assert_array_equal(r.x, [4.0, 3.0])      # "b" first, as in variables
    assert r.nit == 5 and r.nfev == 12
    assert r.success is True and r.status == "Solve_Succeeded"
    assert _result().nit == 0 and _result(timing={}).nfev == 0


@pytest.mark.slow
def test_a_real_tune_counts_the_iterations_of_its_rounds():
    from hldesign.design import TuningProblem, tune

    r = tune(TuningProblem(layout="vertical", guideway="rigid", constraint="path",
                           speeds_kmh=(1000.0,), seeds=(0,), distance=300.0,
                           executor="serial", max_rounds=1, max_iter=5))
    rounds = r.timing["rounds"]
    assert r.nit == sum(rd["iterations"] for rd in rounds) > 0
    # max_iter bounds the design rounds (a phase-1 feasibility restoration has its own limit)
    assert all(0 < rd["iterations"] <= 5 for rd in rounds if rd["kind"] == "round")
    assert r.nfev == r.timing["n_evaluations"] > 0
    np.testing.assert_array_equal(r.x, [r.optimum[n] for n in r.variables])
    assert isinstance(r, SolverResult)
