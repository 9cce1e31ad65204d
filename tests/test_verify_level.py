"""Verification at the specified level: binomial proof sizes, verdicts, the tail estimator."""

import math

import numpy as np
import pytest
from _models import quarter_car
from scipy import stats

from hldesign.design import TuningProblem
from hldesign.design.tail import gpd_pwm, realisations_for, tail_probability, upper_bound
from hldesign.design.verify import crossing_failure, monte_carlo, verdict, verification_size
from hldesign.errors import ParameterError
from hldesign.simulation.result import SimulationResult


@pytest.mark.parametrize("p", [1e-2, 1e-3, 1e-4])
def test_spec_size_is_the_smallest_zero_failure_proof(p):
    n = realisations_for(p)
    exact = math.ceil(math.log(0.05) / math.log1p(-p))  # zero-failure Clopper-Pearson count
    assert n >= exact and n - exact <= 2
    assert upper_bound(0, n) <= p  # 0 of n shows P <= p at 95 %
    assert upper_bound(0, exact - 1) > p  # one fewer does not
    assert realisations_for(1e-3) == 2996


def test_upper_bound_closed_forms():
    n = 200
    assert upper_bound(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-12)
    # one-sided bound for k = n - 1: P(X >= n-1 ... ) -> 1 - ... ; use the beta/binomial duality
    k = 7
    ub = upper_bound(k, n)
    assert stats.binom.cdf(k, n, ub) == pytest.approx(0.05, rel=1e-9)


def test_verdict_states_the_level_shown():
    v = verdict(0, 2996, 1e-3)
    assert v["shown"] and v["text"] == "P ≤ 0.001 shown (0 of 2 996)"
    v = verdict(0, 200, 1e-3)
    assert not v["shown"]
    assert v["text"].startswith(f"P ≤ {1 - 0.05 ** (1 / 200):.2g} shown (0 of 200); 0.001 "
                                "not demonstrated — run --verify-level spec")
    v = verdict(30, 3000, 1e-3)  # clearly above p: said so
    assert not v["shown"] and "NOT met" in v["text"]


def test_verification_size_levels():
    # the zero-failure count (2 996) rounded up to whole hundreds: the acceptance's 3 000
    assert verification_size(1e-3, "spec") == 3000 >= realisations_for(1e-3)
    assert verification_size(1e-2, "spec") == 300 == realisations_for(1e-2)
    assert verification_size(1e-3, "quick") == 200
    assert verification_size(1e-3, "spec", n=17) == 17
    with pytest.raises(ParameterError):
        verification_size(1e-3, "exhaustive")


def test_failure_predicate_counts_force_capacity_and_flags():
    t = np.linspace(0, 1, 11)
    ch = {"gap_vertical_front": 0.5e-3 * np.sin(t), "magnet_force_capacity_ratio": 0.4 + t,
          "lift_flag": np.zeros(11)}
    r = SimulationResult(t, ch, {}, {})
    f = crossing_failure(r, {"gap_vertical_front": 8e-3})
    assert f["failed"] and f["worst_ratio"] == pytest.approx(1.4)
    ch["magnet_force_capacity_ratio"] = 0.4 + 0 * t
    f = crossing_failure(r, {"gap_vertical_front": 8e-3})
    assert not f["failed"] and f["worst_ratio"] == pytest.approx(0.4)
    ch["lift_flag"] = (t > 0.5).astype(float)
    assert crossing_failure(r, {"gap_vertical_front": 8e-3})["flags"] == ["lift_flag"]


def test_pwm_recovers_generalised_pareto_parameters():
    rng = np.random.default_rng(0)
    for xi, sigma in [(-0.2, 2.0), (0.0, 1.0), (0.2, 0.5)]:
        y = stats.genpareto.rvs(xi, scale=sigma, size=200_000, random_state=rng)
        x_est, s_est = gpd_pwm(y)
        assert x_est == pytest.approx(xi, abs=0.01)
        assert s_est == pytest.approx(sigma, rel=0.01)


def test_tail_interval_covers_the_exact_probability_of_gaussian_maxima():
    # independent truth: R = max of 50 iid normals / z, P(R >= 1) = 1 - Phi(z)^50 = 1e-2
    m, p = 50, 1e-2
    z = stats.norm.isf(1 - (1 - p) ** (1 / m))
    rng = np.random.default_rng(11)
    hits, est = 0, []
    for _ in range(80):
        e = tail_probability(rng.standard_normal((300, m)).max(axis=1) / z, n_boot=400)
        hits += e["ci"][0] <= p <= e["ci"][1]
        est.append(e["p"])
    assert hits / 80 >= 0.8  # nominal 95 %; percentile bootstrap measured ~90 % here
    assert 0.7 < np.median(est) / p < 1.4


def test_tail_estimate_agrees_with_brute_force_on_simulated_crossings():
    """Small sizes of studies/verification_tail.py: quarter car, P ~ 3e-2 by brute force."""
    m = quarter_car()
    pr = TuningProblem(speeds_kmh=(100.0,), dt=2e-3, distance=150.0, level="high",
                       limits={"gap_vertical_front": 1.0},
                       comfort={"acc_carbody_vertical": "Wk"}, constraint="sample",
                       realisations=4)
    mc = monte_carlo({}, pr, n=700, dt=2e-3, model=m)
    r = np.asarray(mc["speeds"][0]["worst_ratio"])  # peak / 1 m: the peaks themselves
    pilot, brute, fit = r[:100], r[100:], r[100:300]
    limit = float(np.quantile(pilot, 0.97))  # a clearance with P ~ 3e-2, chosen on pilot seeds
    k = int(np.sum(brute >= limit))
    lo, hi = stats.beta.ppf([0.025, 0.975], [k, k + 1], [brute.size - k + 1, brute.size - k])
    e = tail_probability(fit / limit)
    assert 0 < k < brute.size
    assert e["ci"][0] <= hi and lo <= e["ci"][1]  # the two 95 % intervals overlap
    assert e["ci"][0] <= k / brute.size <= e["ci"][1]  # brute force inside the tail interval


def test_verification_counts_a_magnet_force_beyond_capacity_as_a_failure():
    """The default (untuned) linear design asks its magnets for more than their capacity
    (total vertical force below zero: an attractive magnet that would push) on every
    crossing at 1000 km/h; verification must fail it even where the gaps stay inside
    their clearances (clearances relaxed to 1 m here)."""
    pr = TuningProblem(speeds_kmh=(1000.0,), dt=2e-4, distance=150.0, constraint="sample",
                       realisations=3, limits={"gap_vertical_front_left": 1.0})
    mc = monte_carlo({}, pr, n=2, dt=2e-4)
    sp = mc["speeds"][0]
    assert sp["failures"] == 2
    assert sp["force_capacity_exceedances"] == 2
    assert sp["contacts"] == 0
