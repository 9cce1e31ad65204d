"""TuningProblem as four frozen parts, RunPlan / RunOutput / SolveState (issue 24, item 5).

* every flat keyword of the one-record problem lands in exactly one part, and
  ``to_dict()`` is the flat record (same keys, same order) that rebuilds an equal problem;
* unknown keywords are refused by name; problems and parts are frozen;
  ``dataclasses.replace`` with a flat keyword changes that one field of that part;
* the package reads the parts, not the flat aliases;
* the simulation's run plan and run output are frozen dataclasses.

The numbers are unchanged: ``tests/test_design_formulations.py`` (small tunes of every
formulation bit for bit) and the simulate / batch / sweep tests hold them.
"""

from __future__ import annotations

import dataclasses
import pathlib
import pickle
import re

import numpy as np
import pytest

from hldesign.design import TuningProblem
from hldesign.design.problem import (
    _FLAT,
    _FLAT_ORDER,
    DesignQuestion,
    DesignVariable,
    ExecutionSpec,
    FormulationSettings,
    SolverOptions,
)
from hldesign.errors import ParameterError

ROOT = pathlib.Path(__file__).resolve().parents[1]
PARTS = {"question": DesignQuestion, "formulation": FormulationSettings,
         "solver": SolverOptions, "execution": ExecutionSpec}


def test_every_flat_keyword_belongs_to_exactly_one_part():
    owners = {}
    for part, cls in PARTS.items():
        for f in dataclasses.fields(cls):
            owners.setdefault(f.name, []).append(part)
    assert all(len(v) == 1 for v in owners.values()), owners
    renamed = {"constraint": "name", "executor": "kind"}
    assert len(owners) == len(_FLAT_ORDER)
    for flat in _FLAT_ORDER:
        assert owners[renamed.get(flat, flat)] == [_FLAT[flat][0]]


def test_to_dict_is_the_flat_record_and_rebuilds_an_equal_problem():
    pr = TuningProblem(constraint="path", seeds=(3, 4), margin=0.1, max_iter=7,
                       executor="processes", workers=2, realisations=5,
                       variables=[DesignVariable("primary.vertical_stiffness", 1e5, 1e7)],
                       limits={"gap_vertical_front_left": 0.007}, comfort="sperling")
    d = pr.to_dict()
    assert list(d) == list(_FLAT_ORDER)
    assert d["constraint"] == "path" and d["executor"] == "processes"
    assert d["objective"] == "sperling" and d["comfort"] is None  # the shorthand
    flat = dict(d, variables=[DesignVariable(**v) for v in d["variables"]])
    assert TuningProblem(**flat) == pr
    # the parts hold the values where the package reads them
    assert pr.formulation.name == "path" and pr.execution.kind == "processes"
    assert pr.solver.max_iter == 7 and pr.question.seeds == (3, 4)
    assert pr.formulation.realisations == 5 and not pr.statistical


def test_unknown_keywords_are_refused_by_name():
    with pytest.raises(ParameterError, match="unknown field 'realisation'"):
        TuningProblem(realisation=10)


def test_parts_validate_their_own_fields():
    with pytest.raises(ParameterError, match="probability"):
        DesignQuestion(probability=0.7)
    with pytest.raises(ParameterError, match="hessian"):
        SolverOptions(hessian="newton")
    with pytest.raises(ParameterError, match="not one of"):
        FormulationSettings(name="no-such-formulation")
    with pytest.raises(ParameterError, match="realisations"):
        TuningProblem(realisations=2)
    with pytest.raises(ParameterError, match="objective"):
        TuningProblem(objective="smooth")


def test_problems_and_parts_are_frozen():
    pr = TuningProblem()
    with pytest.raises(dataclasses.FrozenInstanceError):
        pr.max_iter = 5
    with pytest.raises(dataclasses.FrozenInstanceError):
        pr.solver.max_iter = 5
    with pytest.raises(dataclasses.FrozenInstanceError):
        pr.question = DesignQuestion()


def test_replace_with_a_flat_keyword_changes_one_field_of_one_part():
    pr = TuningProblem(constraint="ks", speeds_kmh=(1500.0,))
    lb = dataclasses.replace(pr, hessian="limited-memory")
    assert lb.solver.hessian == "limited-memory" and pr.solver.hessian == "gauss-newton"
    assert lb.question is pr.question and lb.formulation is pr.formulation
    assert lb.solver == dataclasses.replace(pr.solver, hessian="limited-memory")
    # parts given whole, with a flat keyword on top
    whole = TuningProblem(question=pr.question, solver=SolverOptions(max_iter=3),
                          constraint="path", max_rounds=2)
    assert whole.question is pr.question
    assert (whole.solver.max_iter, whole.solver.max_rounds) == (3, 2)
    assert whole.formulation.name == "path" and whole.execution == ExecutionSpec()


def test_flat_reads_are_aliases_and_the_problem_pickles():
    pr = TuningProblem(constraint="path", feasibility_tol=1e-5, workers=3)
    for flat, (part, name) in _FLAT.items():
        assert getattr(pr, flat) is getattr(getattr(pr, part), name)
    with pytest.raises(AttributeError):
        pr.no_such_field  # noqa: B018
    back = pickle.loads(pickle.dumps(pr))  # the crossings' tasks carry it to workers
    assert back == pr and back.feasibility_tol == 1e-5


def test_the_package_reads_the_parts_not_the_flat_aliases():
    names = "|".join(sorted(_FLAT, key=len, reverse=True))
    pat = re.compile(r"\b(?:self\.|nlp\.)?(?:problem|pr|stat)\.(" + names + r")\b(?!\s*\()")
    files = sorted((ROOT / "hldesign" / "design").glob("*.py")) + [
        ROOT / "hldesign" / "cli" / "tune.py"]
    hits = []
    for f in files:
        for i, line in enumerate(f.read_text().splitlines(), 1):
            code = line.split("#")[0]
            if pat.search(code) and "``" not in code:
                hits.append(f"{f.name}:{i}: {line.strip()}")
    assert not hits, hits


# ---- the simulation's run plan and output -----------------------------------------------
def test_run_plan_and_output_are_frozen_dataclasses():
    from hldesign.model import build_capsule_model
    from hldesign.simulation.simulate import RunOutput, RunPlan, _prepare, _run_full

    m = build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid")
    p, plan, x, track, sim = _prepare(
        m, 100.0, None, distance=20.0, duration=None, start_position=None, dt=1e-3,
        integrator="rk4", compile=None, parameters=None, x0=None, keep_states=False,
        fade_in=None, record="full", chunk_steps=20000, keep_channels=(), histories=True)
    assert isinstance(plan, RunPlan)
    assert plan.n_steps == 200 and plan.duration == pytest.approx(0.2)
    assert plan["X0"] == plan.start_position and plan["rho"] == plan.spectral_radius
    assert plan["dt"] == plan.dt == 1e-3
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.dt = 2e-3
    run = _run_full(m, sim, p, plan, track, x, None)
    assert isinstance(run, RunOutput) and run.t.size == plan.n_steps + 1
    assert np.all(np.diff(run.t) > 0) and run.t[-1] == pytest.approx(plan.duration)
    as_dict = {f.name: getattr(run, f.name) for f in dataclasses.fields(run)}
    again = RunOutput.of(as_dict)   # the dict form simulation.batch builds
    assert isinstance(again, RunOutput) and again.t is run.t and RunOutput.of(run) is run


def test_solve_state_is_frozen():
    from hldesign.design.tune import SolveState

    st = SolveState(z=np.zeros(2), status="x", success=False, lam_g=np.zeros(0),
                    lam_x=np.zeros(2), feasible=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.feasible = True
    assert dataclasses.replace(st, feasible=True).feasible and not st.feasible
