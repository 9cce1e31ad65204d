"""Secondary friction in the car-body identification: stuck joints, friction fits, honest
intervals, Newton's-law gain, and the shared Levenberg-Marquardt solver.

Logs come from :mod:`hldesign.rig.generator`, an implementation of the rig independent
of the identifier's car-body model.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import least_squares

from hldesign.cli.main import main
from hldesign.identification.carbody import CarBodyInput, simulate, simulate_friction_sensitivity
from hldesign.identification.identify import identify
from hldesign.identification.lm import levenberg_marquardt
from hldesign.identification.newton_gain import newton_gain
from hldesign.identification.status import CONVERGED
from hldesign.rig.generator import RigTruth, generate_log
from hldesign.rig.logs import write_rig_log
from hldesign.rig.parameters import RigParameters

FREE_FRICTION = ("c_secondary", "k_secondary", "loadcell_gain", "friction_secondary")


def test_friction_sensitivities_match_central_differences():
    """The forward sensitivities of the friction model (RK4 of the tangent system) are the
    derivatives of the simulated forces: compare with central differences of ``simulate``."""
    rng = np.random.default_rng(3)
    n, dt = 400, 1e-3
    t = np.arange(n) * dt
    z1 = 4e-5 * np.sin(2 * np.pi * 3.1 * t) + 1e-6 * np.cumsum(rng.normal(size=n)) * 0.1
    z2 = 3e-5 * np.sin(2 * np.pi * 4.3 * t + 0.4)
    inp = CarBodyInput(z1, np.gradient(z1, dt), z2, np.gradient(z2, dt), dt, 0.9)
    p = np.array([12500.0, 180.0, 0.15])
    x0 = np.array([2e-5, 1e-4, -1e-5, 3e-5])
    F, S = simulate_friction_sensitivity(inp, 10.0, 5.63, *p, x0=x0)
    np.testing.assert_allclose(F, simulate(inp, 10.0, 5.63, *p, x0=x0), rtol=0, atol=1e-14)
    for j in range(7):
        h = 1e-6 * (p[j] if j < 3 else 1e-3)
        cols = []
        for sgn in (1.0, -1.0):
            pp, xx = p.copy(), x0.copy()
            if j < 3:
                pp[j] += sgn * h
            else:
                xx[j - 3] += sgn * h
            cols.append(simulate(inp, 10.0, 5.63, *pp, x0=xx))
        fd = (cols[0] - cols[1]) / (2 * h)
        assert np.max(np.abs(S[:, :, j] - fd)) < 1e-5 * np.max(np.abs(fd)), j


def test_levenberg_marquardt_agrees_with_scipy_and_respects_bounds():
    """Exponential-decay fit: the shared LM reaches scipy's least-squares optimum; with an
    upper bound below it, the solution sits on the bound."""
    t = np.linspace(0, 3, 60)
    rng = np.random.default_rng(0)
    y = 2.0 * np.exp(-1.3 * t) + 0.01 * rng.normal(size=t.size)

    def fun(q, jac):
        e = np.exp(-q[1] * t)
        r = q[0] * e - y
        return r, (np.column_stack([e, -q[0] * t * e]) if jac else None)

    def conv(q, qn, step, dec):
        return float(np.max(np.abs(step))) < 1e-12 or dec < 1e-15

    q, r, J, status, _ = levenberg_marquardt(fun, [1.0, 0.5], max_iter=200, converged=conv)
    ref = least_squares(lambda q: fun(q, False)[0], [1.0, 0.5], xtol=1e-14, ftol=1e-14).x
    assert status == CONVERGED
    np.testing.assert_allclose(q, ref, rtol=1e-8)
    qb, *_ = levenberg_marquardt(fun, [1.0, 0.5], max_iter=200, converged=conv,
                                 upper=np.array([np.inf, 1.0]))
    assert qb[1] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("friction", [0.0, 1.0])
def test_newton_gain_needs_no_model_of_the_secondary(friction):
    """F1 + F2 = -gain m_carbody ac whatever the units do: the estimate is within 0.5 %
    and 3 standard errors of the truth, free or stuck units alike."""
    truth = RigTruth(friction=friction, loadcell_gain=0.97)
    log = generate_log(truth, "vertical", duration=5.0, seed=11)
    g = newton_gain([log], truth.m_carbody)
    assert abs(g["estimate"] - 0.97) < 0.005 * 0.97
    assert abs(g["estimate"] - 0.97) < 3 * g["stderr"]


def test_stuck_secondary_is_flagged_and_reported_to_physical_bounds(tmp_path, capsys):
    """1 N of friction per unit against ~0.1 N of dynamic force: the units never slip.
    The fit is never adequate, c and k are reported as not identified with the rig's
    physical bounds (which hold the truth), and the gain (from Newton's law) is covered."""
    truth = RigTruth(friction=1.0)
    log = generate_log(truth, "vertical", duration=5.0, seed=8)
    p = write_rig_log(log, tmp_path / "stuck.csv")
    out = tmp_path / "fit.json"
    assert main(["identify", str(p), "--json", str(out), "--no-split-half"]) == 1
    captured = capsys.readouterr()
    assert "not identified" in captured.out and "barely moves" in captured.err
    d = json.loads(out.read_text())
    assert d["adequate"] is False
    for n in ("c_secondary", "k_secondary"):
        assert d["interval_kind"][n].startswith("physical bounds")
        lo, hi = d["ci95"][n]
        assert lo <= getattr(truth, n) <= hi
        assert n in d["diagnostics"]["not_identified"]
    assert d["interval_kind"]["loadcell_gain"] == "newton"
    lo, hi = d["ci95"]["loadcell_gain"]
    assert lo <= truth.loadcell_gain <= hi and hi - lo < 0.02


def test_friction_identified_with_friction_free_on_a_sliding_rig():
    """Lateral rig (soft secondary: the units slide) with 0.2 N friction per unit:
    ``free=... friction_secondary`` recovers friction within 5 %, c and k within 5 % and
    2 %, each truth inside its reported interval, and the fit is adequate."""
    d = RigParameters.design("lateral")
    truth = RigTruth(friction=0.2, k_secondary=d.k_secondary, c_secondary=35.0)
    log = generate_log(truth, "lateral", duration=5.0, seed=8)
    res = identify([log], split_half=False, free=FREE_FRICTION)
    assert res.adequate is True
    limits = {"friction_secondary": 0.05, "c_secondary": 0.05, "k_secondary": 0.02,
              "loadcell_gain": 0.02}
    for n, lim in limits.items():
        tv = truth.friction if n == "friction_secondary" else getattr(truth, n)
        assert abs(res.estimates[n] / tv - 1) < lim, n
        lo, hi = res.ci95[n]
        assert lo <= tv <= hi, n


def test_friction_kernels_compile_without_a_disk_cache(monkeypatch):
    """A read-only install without a writable home: numba refuses ``cache=True`` at
    decoration ("no locator available"); the kernels must still load and compute."""
    import importlib

    import numba

    import hldesign.identification.friction_kernels as fk

    real = numba.njit

    def refusing(*args, **kw):
        if kw.get("cache"):
            def deco(fn):
                raise RuntimeError(f"cannot cache function {fn.__name__!r}: no locator available")
            return deco
        return real(*args, **kw)

    monkeypatch.setattr(numba, "njit", refusing)
    try:
        mod = importlib.reload(fk)
        out = np.zeros(4)
        x = np.array([1e-3, 0.0, 0.0, 0.0])
        mod._fr_forces(x, np.zeros(2), np.zeros(2), 0.9, 1000.0, 10.0, 0.0, 1e-4, out)
        assert out[:2] == pytest.approx([1.0, 1.0])  # k * dz on both units, no friction
    finally:
        monkeypatch.undo()
        importlib.reload(fk)


def test_lm_converges_with_a_parameter_on_its_bound():
    """The unconstrained minimum of (q0 + 1)^2 + (q1 - 2)^2 is outside q0 >= 1e-3: the
    solution sits on the bound, where the clipped step is zero but the raw Gauss-Newton
    step stays large; convergence must be judged on the step taken."""
    def fun(q, jac):
        r = np.array([q[0] + 1.0, q[1] - 2.0])
        return r, (np.eye(2) if jac else None)

    def converged(q, qn, step, dec):
        return float(np.max(np.abs(step))) < 1e-10

    q, r, _, status, it = levenberg_marquardt(fun, [1.0, 0.0], max_iter=100,
                                              converged=converged, lower=[1e-3, -np.inf])
    assert status == CONVERGED and it < 20
    assert q == pytest.approx([1e-3, 2.0])


def test_frictionless_rig_with_friction_free_is_adequate():
    """No friction in the rig, friction_secondary free: the fit pins friction near zero
    (95 % upper limit far below a newton) and must not call it 'not identified'."""
    truth = RigTruth(friction=0.0)
    log = generate_log(truth, "vertical", duration=5.0, seed=3)
    res = identify([log], split_half=False, free=FREE_FRICTION)
    lo, hi = res.ci95["friction_secondary"]
    assert res.interval_kind["friction_secondary"] != "physical bounds (not identified)"
    assert lo <= 0.0 + 1e-12 and hi < 0.01
    assert res.adequate is True
    for n in ("c_secondary", "k_secondary"):
        assert abs(res.estimates[n] / getattr(truth, n) - 1) < 0.05
