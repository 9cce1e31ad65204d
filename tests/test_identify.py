"""Tests of rig-parameter identification with the hardware-in-the-loop model (``model="loop"``).

The loop model reproduces the example generator exactly, so these tests check the
estimator itself (gradients, coverage under its own assumptions, the two solvers).
The default physical car-body model is tested in ``test_ident_carbody.py``.
"""

import json

import numpy as np
import pytest
from _shared import LOGS

from hldesign.cli.main import main
from hldesign.errors import HLDesignError, LogFormatError, ParameterError
from hldesign.identification.identify import IdentifiabilityError, identify, objective_function
from hldesign.rig.hil import synthetic_log
from hldesign.rig.logs import read_rig_log, write_rig_log
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters

TRUE_V = RigParameters.design("vertical", c_secondary=200.0)


def _truth(direction):
    return json.loads((LOGS / "truth.json").read_text())[direction]


@pytest.fixture(scope="module")
def short_log():
    return synthetic_log(TRUE_V, "vertical", duration=2.0, seed=11, irregularity_gain=0.06,
                         feedback_noise=False)


def test_synthetic_fit_recovers_truth(short_log):
    res = identify([short_log], model="loop")
    assert res.success
    for n in res.names:
        lo, hi = res.ci95[n]
        assert lo < getattr(TRUE_V, n) < hi, (n, res.estimates[n], res.ci95[n])
    assert all(0.9 < v < 1.1 for v in res.residual_ratio.values())
    d = res.to_dict()
    assert set(d) >= {"estimates", "stderr", "ci95", "provenance"}
    assert np.allclose(np.diag(res.correlation), 1.0)


def test_gradient_matches_finite_differences(short_log):
    f, scale = objective_function([short_log], initial={"c_secondary": 180.0})
    q = np.array([1.0, 1.01, 0.99])
    val, grad = (np.array(v).ravel() for v in f(q))
    for i in range(3):
        h = 1e-6
        e = np.eye(3)[i] * h
        fd = (float(f(q + e)[0]) - float(f(q - e)[0])) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-4, abs=1e-6 * abs(val[0]))


def test_coverage_over_fresh_noise():
    """95 % intervals cover the truth in ~95 % of 40 short synthetic logs.

    With n = 40 and p = 0.95 the number covered is Binomial(40, 0.95) per
    parameter: P(X <= 33) ~ 0.014, so we require >= 34/40 (and <= 40).
    Logs are made with ``feedback_noise=False`` (the estimator's assumptions).
    """
    covered = {n: 0 for n in ("c_secondary", "k_secondary", "loadcell_gain")}
    n_logs = 40
    for seed in range(n_logs):
        log = synthetic_log(TRUE_V, "vertical", duration=1.2, seed=100 + seed,
                            irregularity_gain=0.06, feedback_noise=False)
        res = identify([log], tol=1e-8, model="loop")
        for n in covered:
            lo, hi = res.ci95[n]
            covered[n] += lo < getattr(TRUE_V, n) < hi
    for n, k in covered.items():
        assert k >= 34, (n, k, n_logs)


def test_bad_requests_raise(short_log):
    with pytest.raises(ParameterError, match="unknown parameter name.*k_tertiary"):
        identify([short_log], free=("k_tertiary",))
    with pytest.raises(IdentifiabilityError, match="cannot all be free"):
        identify([short_log], free=("m_carbody", "k_secondary", "c_secondary",
                                    "loadcell_gain"))
    lat = synthetic_log(RigParameters.design("lateral"), "lateral", duration=1.0, seed=1)
    with pytest.raises(ParameterError, match="mix directions"):
        identify([short_log, lat])
    with pytest.raises(ParameterError, match="no logs"):
        identify([])


def test_near_singular_request_raises(short_log):
    # all six: the mass/stiffness/gain scaling leaves the outputs unchanged
    with pytest.raises(IdentifiabilityError):
        identify([short_log], free=CANONICAL_NAMES, model="loop")


def test_lateral_example_logs_close_to_truth():
    logs = [read_rig_log(LOGS / "example_lateral_1.csv"),
            read_rig_log(LOGS / "example_lateral_2_delayed.csv")]
    res = identify(logs, model="loop")
    tr = _truth("lateral")
    for n in res.names:
        assert res.estimates[n] == pytest.approx(tr[n], rel=5e-3)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example_vertical_1", "example_vertical_2_delayed",
                                  "example_lateral_1", "example_lateral_2_delayed"])
def test_example_logs_within_ci(name):
    log = read_rig_log(LOGS / f"{name}.csv")
    res = identify([log], model="loop")
    tr = _truth(log.direction)
    # 12 intervals over the four logs: each truth within 3 standard errors (all 12 pass
    # with probability 0.97; at 1.96 standard errors only 0.54)
    for n in res.names:
        assert abs(res.estimates[n] - tr[n]) <= 3 * res.stderr[n], (n, res.estimates[n],
                                                                    res.stderr[n], tr[n])


def test_cli_end_to_end(tmp_path, short_log, capsys):
    p = write_rig_log(short_log, tmp_path / "run.csv")
    out = tmp_path / "fit.json"
    assert main(["identify", str(p), "--model", "loop", "--free", "c_secondary,k_secondary",
                 "--fix", "loadcell_gain=1.0", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "c_secondary" in text and "95 % CI" in text
    d = json.loads(out.read_text())
    assert set(d["estimates"]) == {"c_secondary", "k_secondary"}
    assert d["ci95"]["k_secondary"][0] < 12500 < d["ci95"]["k_secondary"][1]
    assert main(["identify", str(p), "--json", str(out)]) == 2  # refuses to overwrite
    assert "exists" in capsys.readouterr().err
    assert main(["identify", str(p), "--free", "bogus"]) == 2
    assert main(["identify", str(tmp_path / "missing.csv")]) == 2
    assert "no such rig log" in capsys.readouterr().err
    assert main(["identify", str(p), "--fix", "c_secondary=abc",
                 "--free", "k_secondary"]) == 2


def test_errors_are_hldesign_errors():
    assert issubclass(IdentifiabilityError, HLDesignError)
    assert issubclass(LogFormatError, HLDesignError)


def test_ipopt_and_gauss_newton_agree(short_log):
    """Two independent implementations of the same estimator give the same answer.

    IPOPT on CasADi residuals (mapaccum + forward AD, compiled or VM) vs the numpy
    damped Gauss–Newton on hand-written sensitivity recursions: estimates and
    covariance agree to ~1e-6 relative.
    """
    a = identify([short_log], solver="ipopt", model="loop")
    b = identify([short_log], solver="gauss-newton", model="loop")
    assert a.solver == "ipopt" and b.solver == "gauss-newton"
    assert a.backend in ("compiled-c", "casadi-vm") and b.backend == "numpy"
    for n in a.names:
        assert a.estimates[n] == pytest.approx(b.estimates[n], rel=1e-6)
        assert a.stderr[n] == pytest.approx(b.stderr[n], rel=1e-6)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-6,
                               atol=1e-6 * np.abs(b.covariance).max())
    assert a.chi2_reduced == pytest.approx(b.chi2_reduced, rel=1e-8)
    d = a.to_dict()["solver"]
    assert d["name"] == "ipopt" and d["status"] == a.status and d["iterations"] == a.iterations
    assert b.to_dict()["solver"]["name"] == "gauss-newton"
    with pytest.raises(ParameterError, match="unknown solver"):
        identify([short_log], solver="lbfgs", model="loop")


def test_ipopt_virtual_machine_matches_compiled(short_log):
    """The uncompiled CasADi path gives the compiled path's estimates (two logs)."""
    other = synthetic_log(TRUE_V, "vertical", duration=0.7, seed=12, irregularity_gain=0.06)
    a = identify([short_log, other], compile=False, model="loop")
    assert a.backend == "casadi-vm"
    b = identify([short_log, other], solver="gauss-newton", model="loop")
    for n in a.names:
        assert a.estimates[n] == pytest.approx(b.estimates[n], rel=1e-6)
