"""The estimator registry (issue 22, item 2): an estimator added from this file alone
reaches ``identify(model=...)``, its validation, ``model="auto"`` and ``--model``."""

import math

import numpy as np
import pytest
from _shared import LOGS

from hldesign.errors import ParameterError
from hldesign.identification import registry
from hldesign.identification.estimator import Estimator
from hldesign.identification.identify import IdentificationResult, identify
from hldesign.identification.newton_gain import newton_gain
from hldesign.rig.logs import read_rig_log
from hldesign.rig.parameters import RigParameters

LOG = LOGS / "example_vertical_1.csv"


class NewtonGain(Estimator):
    """The load-cell gain alone, from Newton's law on the car body (no dynamics fitted)."""

    name = "newton-test"
    summary = "load-cell gain from F1 + F2 = gain * m * ac"
    solvers = ("regression",)

    def eligible(self, logs, free, fixed):
        if tuple(free) != ("loadcell_gain",):
            return False, f"{self.name}: estimates loadcell_gain only, not {list(free)}"
        return True, ""

    def fit(self, logs, free, fixed, options):
        ok, reason = self.eligible(logs, free, fixed)
        if not ok:
            raise ParameterError(reason)
        fixed = fixed or RigParameters.design(logs[0].direction)
        g = newton_gain(logs, fixed.m_carbody)
        se = g["stderr"]
        return IdentificationResult(
            names=("loadcell_gain",), estimates={"loadcell_gain": g["estimate"]},
            stderr={"loadcell_gain": se}, ci95={"loadcell_gain": g["ci95"]},
            correlation=np.eye(1), covariance=np.array([[se ** 2]]), residual_rms={},
            residual_ratio={}, sigma={}, fixed=fixed, chi2_reduced=float("nan"),
            status="regressed", iterations=1, direction=logs[0].direction,
            solver="regression", model=self.name, message="closed-form regression",
            converged=True)


@pytest.fixture
def newton():
    est = registry.register_estimator(NewtonGain())
    yield est
    registry.unregister_estimator(est.name)


def test_a_registered_estimator_runs_through_identify(newton):
    assert "newton-test" in registry.model_names()
    res = identify([read_rig_log(LOG)], free=("loadcell_gain",), model="newton-test")
    assert res.model == "newton-test" and res.success and res.status == "regressed"
    assert res.nit == 1 and res.message == "closed-form regression"
    assert res.x.shape == (1,) and res.x[0] == res.estimates["loadcell_gain"]
    assert math.isclose(res.estimates["loadcell_gain"], 1.0, rel_tol=0.05)


def test_an_ineligible_request_is_refused_with_the_estimators_reason(newton):
    with pytest.raises(ParameterError, match="loadcell_gain only"):
        identify([read_rig_log(LOG)], free=("k_secondary",), model="newton-test")


def test_unknown_model_names_the_registered_ones(newton):
    with pytest.raises(ParameterError, match="newton-test"):
        identify([read_rig_log(LOG)], model="no-such-model")


def test_names_are_checked_on_registration(newton):
    with pytest.raises(ParameterError, match="registered already"):
        registry.register_estimator(NewtonGain())
    with pytest.raises(ParameterError, match="invalid estimator name"):
        registry.register_estimator(type("Auto", (NewtonGain,), {"name": "auto"})())


def test_the_cli_model_choices_come_from_the_registry(newton, capsys):
    from hldesign.cli.main import build_parser, main

    args = build_parser().parse_args(["identify", str(LOG), "--model", "newton-test"])
    assert args.model == "newton-test"
    registry.unregister_estimator("newton-test")
    assert main(["identify", str(LOG), "--model", "newton-test"]) == 2
    assert "invalid choice: 'newton-test'" in capsys.readouterr().err


def test_auto_takes_the_first_accepted_estimator_in_auto_order(newton, monkeypatch):
    """With an ``auto_order`` before the loop model's, ``auto`` tries it first: refused
    (not eligible) it is recorded and passed over; eligible and accepted it is reported."""
    monkeypatch.setattr(newton, "auto_order", -1, raising=False)
    first = registry._candidates()[0]
    assert first is newton
    res = identify([read_rig_log(LOG)], free=("loadcell_gain",), model="auto")
    sel = res.diagnostics["model_selection"]
    assert res.model == "newton-test" and sel["chosen"] == "newton-test"
    assert sel["loop_residual_ratio"] is None       # the loop model was not needed


def test_the_builtin_estimators_keep_the_documented_auto_order():
    names = [e.name for e in registry._candidates()]
    assert names == ["loop", "carbody"]
    assert registry.model_names()[:3] == ("auto", "loop", "carbody")
