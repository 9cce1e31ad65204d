"""Constraint formulations as one registry (issue 24, items 1 and 2).

* the registry is the only place a formulation is named: the problem's choices, its
  validation and its load cases, the NLP's bounds and progress derive from the class;
* a formulation defined in this file alone (plus its registration call) tunes a problem;
* no import cycle in :mod:`hldesign.design` (every import statement, also the ones inside
  functions);
* small tunes of every built-in formulation and the spectral prediction on a flexible
  guideway give the numbers of the code before the change, bit for bit
  (``tests/data/design_regression_84a7ad8.json``: recorded by :func:`_numbers` at commit
  84a7ad8, the start of branch h24, on the development machine); the small tunes'
  numbers re-recorded (``tests/data/design_regression_h20.json``, :func:`_tune_numbers`,
  branch h20) when the car-body damping limit became the modal damping of the linearised
  model (issue 20: that change of the numbers is the point; the spectral prediction is
  unchanged).
"""

from __future__ import annotations

import ast
import json
import pathlib

import casadi as ca
import numpy as np
import pytest

import hldesign
from hldesign.design import TuningProblem, tune
from hldesign.design.formulation import ConstraintBlock, ConstraintFormulation
from hldesign.design.registry import (
    formulation_class,
    formulation_names,
    register_formulation,
    unregister_formulation,
)
from hldesign.errors import ParameterError

DATA = pathlib.Path(__file__).parent / "data" / "design_regression_84a7ad8.json"
DATA_TUNES = pathlib.Path(__file__).parent / "data" / "design_regression_h20.json"
DESIGN = pathlib.Path(hldesign.__file__).parent / "design"


def _small(constraint, **kw):
    return TuningProblem(layout="vertical", guideway="rigid", constraint=constraint,
                         speeds_kmh=(1000.0,), seeds=(0,), distance=300.0, executor="serial",
                         max_rounds=2, max_iter=5, realisations=3, comfort_realisations=1,
                         **kw)


# ---- the registry ----------------------------------------------------------------------
def test_the_registry_names_the_choices_and_says_what_is_statistical():
    from hldesign.design import problem

    assert formulation_names() == ("sample", "spectral", "path", "ks")
    assert problem.CONSTRAINTS == formulation_names()
    assert TuningProblem(constraint="ks").formulation_class is formulation_class("ks")
    assert [TuningProblem(constraint=n).statistical for n in formulation_names()] == \
        [True, True, False, False]
    with pytest.raises(ParameterError, match="constraint = 'nope' is not one of sample"):
        TuningProblem(constraint="nope")


def test_registration_refuses_a_class_without_its_own_name_or_a_taken_name():
    class Nameless(ConstraintFormulation):
        pass

    class Taken(ConstraintFormulation):
        name = "path"

    with pytest.raises(ParameterError, match="name"):
        register_formulation(Nameless)
    with pytest.raises(ParameterError, match="taken"):
        register_formulation(Taken)
    with pytest.raises(ParameterError, match="subclass"):
        register_formulation(object)
    assert formulation_names() == ("sample", "spectral", "path", "ks")


class WholeRunKS(ConstraintFormulation):
    """One KS aggregate over every clearance channel and sample of each crossing (this
    file's own formulation: it reads the NLP's crossings as :class:`RunInfo` only)."""

    name = "test-whole-run-ks"
    margin_in_bounds = True
    built = 0

    @classmethod
    def check_problem(cls, problem):
        if problem.margin > 0.5:
            raise ParameterError("test-whole-run-ks: margin <= 0.5")

    def build(self, nlp):
        type(self).built += 1
        rho, bound = nlp.problem.ks_rho, 1.0 - nlp.problem.margin
        g = [ca.logsumexp(rho * ca.vertcat(r.scaled, -r.scaled)) / rho for r in nlp.runs_info]
        rows = [{"case": r.label, "channel": "gap (all)", "kind": self.name,
                 "limit": float(min(r.limits)), "info": r.info} for r in nlp.runs_info]
        n = len(rows)
        return ConstraintBlock(ca.vertcat(*g), -np.inf * np.ones(n), bound * np.ones(n), rows)


def test_a_formulation_from_this_file_alone_tunes_a_problem():
    register_formulation(WholeRunKS)
    try:
        assert "test-whole-run-ks" in formulation_names()
        with pytest.raises(ParameterError, match="margin"):
            _small("test-whole-run-ks", margin=0.6)
        pr = _small("test-whole-run-ks", margin=0.05)
        assert not pr.statistical and len(pr.cases()) == 1  # the seeds' realisations
        res = tune(pr)
        assert WholeRunKS.built == 1
        assert res.objective_optimum < res.objective_initial
        rows = [c for c in res.constraints if c["kind"] == "test-whole-run-ks"]
        assert len(rows) == 1 and rows[0]["effective_limit"] == pytest.approx(0.95 * 0.008)
        assert rows[0]["peak"] <= rows[0]["effective_limit"] * (1 + 1e-6)
        assert res.feasible
    finally:
        unregister_formulation("test-whole-run-ks")
    assert formulation_names() == ("sample", "spectral", "path", "ks")
    with pytest.raises(ParameterError, match="not one of"):
        _small("test-whole-run-ks")


# ---- no import cycle -------------------------------------------------------------------
def _design_import_graph() -> dict:
    """``{module: {design modules it imports}}`` over every import statement."""
    names = {p.stem for p in DESIGN.glob("*.py")}
    graph = {}
    for path in DESIGN.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                mods = [node.module]
                if node.module == "hldesign.design":
                    mods = [f"hldesign.design.{a.name}" if a.name in names else node.module
                            for a in node.names]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            for m in mods:
                parts = m.split(".")
                if parts[:2] == ["hldesign", "design"]:
                    deps.add(parts[2] if len(parts) > 2 else "__init__")
        assert not any(isinstance(n, ast.ImportFrom) and n.level
                       for n in ast.walk(ast.parse(path.read_text()))), path
        deps.discard(path.stem)
        graph[path.stem] = deps
    return graph


def _cycle(graph):
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (found := visit(d)):
                return found
        state[n] = 2
        stack.pop()
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_no_import_cycle_in_design():
    graph = _design_import_graph()
    assert {"formulation", "sample", "spectral_formulation", "registry"} <= set(graph)
    assert not graph["formulation"] & {"sample", "spectral_formulation", "registry"}
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]  # the check finds one


# ---- bit for bit as before -------------------------------------------------------------
def _tune_numbers(constraint):
    r = tune(_small(constraint))
    return {"optimum": {k: v.hex() for k, v in r.optimum.items()},
            "objective": r.objective_optimum.hex(),
            "g": [float(x["peak"]).hex() for x in r.constraints]}


@pytest.mark.parametrize("constraint", ["path", "ks", "sample", "spectral"])
def test_small_tunes_give_the_optimum_of_before_bit_for_bit(constraint):
    assert _tune_numbers(constraint) == json.loads(DATA_TUNES.read_text())[constraint]


def test_flexible_spectral_prediction_is_bit_for_bit_as_before():
    from hldesign.design.spectral import SpectralCase, spectral_details, spectral_peak_function
    from hldesign.model import build_capsule_model

    m = build_capsule_model("kisilowski2020", layout="vertical", guideway="flexible",
                            modes_per_span=2)
    names = ["secondary.vertical_damping", "primary.vertical_stiffness"]
    f, ch = spectral_peak_function(m, SpectralCase(1000.0), names)
    p0 = np.array([m.parameter_values[m.parameter_index(n)] for n in names])
    want = json.loads(DATA.read_text())
    assert [float(x).hex() for x in np.asarray(f(p0)).ravel()] == want["flex_peak"]
    d = spectral_details(m, SpectralCase(1000.0), {names[0]: 2 * p0[0]})
    assert {c: {k: float(v).hex() for k, v in d[c].items()} for c in ch} == \
        want["flex_details"]
    # the model stays as built: the rigid counterpart, span passing and Functions are the
    # spectral module's, kept per model and dropped with it
    from hldesign.design import spectral

    own = [k for k in m._functions if "spectral" in repr(k)]
    assert not own, own
    derived = spectral._MODEL_CACHE[id(m)][1]
    assert {"rigid", ("span_passing", round(1000.0 / 3.6, 9))} <= set(derived)
    assert any(k[0] == "peak" for k in derived if isinstance(k, tuple))
    key = id(m)
    del m, d, f
    import gc

    from hldesign._cache import _REGISTRY

    # the span-passing run's simulator is cached with a strong reference to its model
    # (issue 24, item 3); without it the model is collected and its entry goes with it
    _REGISTRY["simulation.simulate._SIMULATOR_CACHE"].clear()
    gc.collect()
    assert key not in spectral._MODEL_CACHE


def test_refresh_span_passing_replaces_the_modules_data_not_the_models():
    from hldesign.design import spectral
    from hldesign.design.spectral import SpectralCase
    from hldesign.model import build_capsule_model

    m = build_capsule_model("kisilowski2020", layout="vertical", guideway="flexible",
                            modes_per_span=2)
    case = SpectralCase(1500.0)
    f0, _ = spectral.spectral_peak_function(m, case, ["secondary.vertical_damping"])
    sp = spectral.refresh_span_passing(m, case, {"secondary.vertical_damping": 1e5})
    derived = spectral._MODEL_CACHE[id(m)][1]
    assert derived[("span_passing", round(1500.0 / 3.6, 9))] is sp
    assert not any(k[0] == "peak" for k in derived if isinstance(k, tuple))
    f1, _ = spectral.spectral_peak_function(m, case, ["secondary.vertical_damping"])
    assert f1 is not f0
    assert not any("spectral" in repr(k) for k in m._functions)
    hldesign.clear_caches()
    assert id(m) not in spectral._MODEL_CACHE
