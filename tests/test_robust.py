"""Robust (sample-based) formulation: statistics, exact gradients, continuous peaks, optimum."""

import math

import casadi as ca
import numpy as np
import pytest
from _models import quarter_car
from scipy import stats

from hldesign.design import DesignVariable, TuningProblem, tune
from hldesign.design.cases import build_models, realisation_irregularity
from hldesign.design.nlp import TuningNLP
from hldesign.design.sample import gumbel_factor, quantile_factor
from hldesign.design.verify import clopper_pearson
from hldesign.simulation import simulate

DT = 2e-3
SPEED_KMH = 100.0
DIST = 200.0


def problem(variables, limit, n=4, **kw):
    return TuningProblem(variables=variables, speeds_kmh=(SPEED_KMH,), dt=DT, distance=DIST,
                         limits={"gap_vertical_front": limit},
                         comfort={"acc_carbody_vertical": "Wk"}, level="high",
                         constraint="sample", realisations=n, max_iter=80, **kw)


@pytest.mark.parametrize("p", [1e-2, 1e-3, 1e-5])
def test_gumbel_factor_is_the_gumbel_quantile(p):
    # independent: scipy's Gumbel (right) distribution, standardised by its mean and std
    g = stats.gumbel_r()
    x = g.mean() + gumbel_factor(p) * g.std()
    assert g.sf(x) == pytest.approx(p, rel=1e-9)


@pytest.mark.parametrize("conf", [0.5, 0.9])
def test_quantile_factor_covers_the_quantile_at_its_confidence(conf):
    # Monte Carlo of the estimator itself, on fresh Gumbel samples of another location
    # and scale: mean + k s from n samples covers the true p-quantile in `conf` of trials
    n, p = 8, 1e-3
    k = quantile_factor(n, p, conf)
    rng = np.random.default_rng(1)
    x = stats.gumbel_r.rvs(loc=3e-3, scale=4e-4, size=(20000, n), random_state=rng)
    q = x.mean(axis=1) + k * x.std(axis=1, ddof=1)
    true_q = stats.gumbel_r.isf(p, loc=3e-3, scale=4e-4)
    assert np.mean(q >= true_q) == pytest.approx(conf, abs=0.01)
    assert k > gumbel_factor(p) if conf > 0.5 else k > 0  # more than the plug-in factor


def test_clopper_pearson_closed_forms():
    n = 200
    lo, hi = clopper_pearson(0, n)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)
    lo, hi = clopper_pearson(n, n)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / n), rel=1e-9)
    lo, hi = clopper_pearson(7, n)  # brackets the estimate
    assert lo < 7 / n < hi


def _nlp(pr, model):
    return TuningNLP(pr, build_models(pr, model)).build()


def test_sample_constraint_gradient_matches_finite_differences():
    m = quarter_car()
    var = [DesignVariable("primary.vertical_stiffness", 3e4, 6e5),
           DesignVariable("secondary.vertical_damping", 200.0, 2e4)]
    nlp = _nlp(problem(var, 0.02), m)
    jac = ca.Function("jg", [nlp.z], [ca.jacobian(nlp.block.g, nlp.z)])
    z0 = np.array([0.3, -0.4])
    J = np.asarray(jac(z0))
    h = 1e-5
    fd = np.column_stack([(nlp.block_values(z0 + h * e) - nlp.block_values(z0 - h * e)) / (2 * h)
                          for e in np.eye(2)])
    assert np.abs(J).max() > 0
    np.testing.assert_allclose(J, fd, rtol=1e-4, atol=1e-7 * np.abs(J).max())


def _fine_peak(pr, model, case, seed, k, dt):
    irr = realisation_irregularity(pr, case, seed, model=model)  # the tuning band
    r = simulate(model, SPEED_KMH / 3.6, irr, dt=dt, distance=DIST,
                 parameters={"primary.vertical_stiffness": k})
    return float(np.max(np.abs(r["gap_vertical_front"])))


def test_finer_resimulation_never_exceeds_the_accepted_peak():
    """The per-realisation peak the optimiser accepts bounds the continuous-time peak."""
    m = quarter_car()
    var = [DesignVariable("primary.vertical_stiffness", 3e4, 6e5)]
    limit = 0.01  # of the order of the peaks, as in a design where the constraint matters
    pr = problem(var, limit, n=4)
    nlp = _nlp(pr, m)
    k = 6e4
    z = np.array([math.log(k / 2e5)])
    accepted = nlp.formulation.block_cb.peaks(z)[0]
    case = nlp.cases[0]
    for spec, acc in zip(nlp.runs.specs, accepted):
        coarse = _fine_peak(pr, m, case, spec.seed, k, DT)
        fine = _fine_peak(pr, m, case, spec.seed, k, DT / 8)
        assert coarse <= fine  # the sampled peak alone would let the fine run exceed it
        assert fine <= acc * limit  # the accepted (scaled) peak bounds it
        assert acc * limit <= coarse * 1.03  # ... and is not grossly conservative


def test_robust_optimum_is_where_the_independent_quantile_meets_the_limit():
    m = quarter_car()
    var = [DesignVariable("primary.vertical_stiffness", 3e4, 6e5)]
    n = 5
    pr1 = problem(var, 1.0, n=n)
    nlp = _nlp(pr1, m)
    case, seeds = nlp.cases[0], [s.seed for s in nlp.runs.specs]
    k_q = nlp.formulation.k

    def quantile(k):  # independent: simulate() at a fine step, numpy statistics
        peaks = np.array([_fine_peak(pr1, m, case, s, k, DT / 4) for s in seeds])
        return peaks.mean() + k_q * peaks.std(ddof=1)

    limit = quantile(1.2e5)
    res = tune(problem(var, limit, n=n), model=m)
    assert res.feasible and res.active_constraints
    k_opt = res.optimum[var[0].name]
    q_opt = quantile(k_opt)
    assert q_opt <= limit * (1 + 1e-6)  # honoured when re-evaluated independently
    assert q_opt >= 0.95 * limit  # and the optimum is on the limit, not far inside
    assert quantile(0.9 * k_opt) > limit  # a softer design would break it
    assert res.limit_multipliers["vertical"] < 0


def test_spectral_formulation_rows_are_the_spectral_peaks_over_the_limits():
    spectral = pytest.importorskip("hldesign.design.spectral")
    pr = TuningProblem(layout="vertical", guideway="rigid", speeds_kmh=(1000.0,),
                       constraint="spectral",
                       variables=[DesignVariable("primary.vertical_stiffness", 3e6, 2e8),
                                  DesignVariable("secondary.vertical_damping", 8e3, 2e5)])
    models = build_models(pr)
    nlp = TuningNLP(pr, models).build()
    names = nlp.names
    case = nlp.cases[0]
    f, chans = spectral.spectral_peak_function(models[0], case, names,
                                               probability=pr.probability / len(chans_of(nlp)))
    z = np.array([-1.0, -0.5])
    p = np.array(list(nlp.values(z).values()))
    peaks = dict(zip(chans, np.asarray(f(p)).ravel()))
    g = nlp.block_values(z)
    rows = [(r, v) for r, v in zip(nlp.block.rows, g) if r["kind"] == "spectral"]
    assert rows
    for r, v in rows:
        assert v * r["limit"] == pytest.approx(peaks[r["channel"]], rel=1e-9)


def chans_of(nlp):
    lim, _ = nlp.channels(nlp.models[0])
    return list(lim)


def test_a_result_that_cannot_be_written_is_saved_elsewhere_and_said(tmp_path):
    from hldesign.design import save_result
    from hldesign.errors import OutputExistsError

    m = quarter_car()
    var = [DesignVariable("secondary.vertical_damping", 200.0, 2e4)]
    pr = TuningProblem(variables=var, speeds_kmh=(SPEED_KMH,), seeds=(3,), dt=DT,
                       distance=DIST, limits={"gap_vertical_front": 1.0},
                       comfort={"acc_carbody_vertical": "Wk"}, constraint="path")
    res = tune(pr, model=m)
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(OutputExistsError) as err:
        save_result(res, blocker / "out", figures=False)
    rescue = str(err.value).split("saved in ")[1].strip().rstrip("/")
    import json
    from pathlib import Path

    saved = json.loads((Path(rescue) / "tuning_result.json").read_text())
    assert saved["optimum"] == pytest.approx(res.optimum)
