"""LQG controller of the active secondary (issue 21): the synthesis (hldesign.linear.lqg)
against the Riccati equations and the separation principle, the controller as a model
component (its closed loop is the design's), its margins, its discretisation and the ride
it gives on random track against the passive design."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from hldesign.errors import ParameterError
from hldesign.linear import linearize
from hldesign.linear.lqg import LQGWeights, design_lqg, loop_margins
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set

PS = load_parameter_set("kisilowski2020")


@pytest.fixture(scope="module")
def design():
    return design_lqg(PS, layout="vertical")


def _lqg_model(design, layout="vertical", ps=PS):
    return build_capsule_model(ps, layout=layout, guideway="rigid", active="lqg",
                               controller=design)


def test_the_lqr_and_kalman_gains_solve_their_riccati_equations(design):
    d = design
    P = sla.solve_continuous_are(d.A, d.B, d.Q, d.R)
    np.testing.assert_allclose(d.K, np.linalg.solve(d.R, d.B.T @ P), rtol=1e-6,
                               atol=1e-9 * np.abs(d.K).max())
    S = sla.solve_continuous_are(d.A.T, d.Cy.T, d.Bw @ d.W @ d.Bw.T, d.V)
    np.testing.assert_allclose(d.L, S @ d.Cy.T @ np.linalg.inv(d.V), rtol=1e-6,
                               atol=1e-9 * np.abs(d.L).max())
    # the closed loop under the optimal gain: (A-BK)'P + P(A-BK) + Q + K'RK = 0
    Acl = d.A - d.B @ d.K
    res = Acl.T @ d.P + d.P @ Acl + d.Q + d.K.T @ d.R @ d.K
    assert np.abs(res).max() < 1e-8 * np.abs(d.Q).max() * max(1.0, np.abs(d.P).max())


def _lqg_cost(d, K):
    """E[x'Qx + u'Ru] of the design plant under the Kalman filter and the gain K
    (closed-loop covariance from a Lyapunov equation)."""
    n = d.A.shape[0]
    Acl = np.block([[d.A, -d.B @ K], [d.L @ d.Cy, d.A - d.B @ K - d.L @ d.Cy]])
    G = np.block([[d.Bw, np.zeros((n, d.V.shape[0]))], [np.zeros((n, d.W.shape[0])), d.L]])
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return math.inf
    X = sla.solve_continuous_lyapunov(Acl, -G @ sla.block_diag(d.W, d.V) @ G.T)
    Qcl = sla.block_diag(d.Q, K.T @ d.R @ K)
    return float(np.trace(Qcl @ X))


def test_the_lqg_cost_is_the_separation_formula_and_the_gain_is_optimal(design):
    d = design
    J = _lqg_cost(d, d.K)
    # separation principle: J = tr(Q S) + tr(P L V L')
    assert J == pytest.approx(np.trace(d.Q @ d.S) + np.trace(d.P @ d.L @ d.V @ d.L.T),
                              rel=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(4):
        dK = rng.standard_normal(d.K.shape) * 0.05 * np.abs(d.K).max()
        assert _lqg_cost(d, d.K + dK) > J


def test_the_model_component_closes_the_designed_loop(design):
    """The capsule model with the controller's states has the design's closed-loop poles
    without the (uncontrollable) track-model poles."""
    sys = linearize(_lqg_model(design))
    ev_model = np.sort_complex(np.linalg.eigvals(np.asarray(sys.A)))
    d = design
    Ac, Bc, Cc = d.controller_matrices
    ev_design = np.linalg.eigvals(np.block([[d.A, d.B @ Cc], [Bc @ d.Cy, Ac]]))
    track = -d.A[-1, -1]
    keep = np.abs(ev_design + track) > 1e-6 * track
    assert np.count_nonzero(~keep) == 2       # the track model of each frame
    ev_design = np.sort_complex(ev_design[keep])
    np.testing.assert_allclose(ev_model, ev_design, rtol=1e-6, atol=1e-6)
    assert np.max(ev_model.real) < 0


def test_the_closed_loop_keeps_the_margins_its_disk_margin_guarantees(design):
    m = loop_margins(design)
    assert m["stable"] and m["disk"] > 0.5
    lo, hi = m["gain_range"]            # exact, from the eigenvalues
    g_lo, g_hi = m["gain_margin"]       # guaranteed by the disk margin
    assert lo <= g_lo and hi >= g_hi
    assert m["phase_margin_deg"] > 30.0


def test_the_discretised_controller_equals_the_continuous_one_at_low_frequency(design):
    cont = design.controller()
    disc = design.discrete()               # 1 kHz, Tustin
    assert disc.dt == pytest.approx(1e-3)
    T = disc.dt
    for f in (0.1, 1.0, 5.0, 20.0, 100.0):
        w = 2 * math.pi * f
        hd = np.asarray(disc(np.exp(1j * w * T)))
        # Tustin: exactly the continuous controller at the warped (2/T) tan(wT/2)
        hw = np.asarray(cont(1j * 2 / T * math.tan(w * T / 2)))
        np.testing.assert_allclose(hd, hw, rtol=1e-7, atol=1e-9 * np.abs(hw).max())
        if f <= 5.0:    # and at low frequency the continuous one at w itself
            hc = np.asarray(cont(1j * w))
            assert np.abs(hd - hc).max() < 1e-3 * np.abs(hc).max(), f
    zoh = design.discrete(method="zoh")
    hc, hz = np.asarray(cont(1j * 2 * math.pi)), np.asarray(zoh(np.exp(2j * math.pi * T)))
    assert np.abs(hz - hc).max() < 1e-2 * np.abs(hc).max()


def test_the_design_trades_ride_against_force_with_its_weights():
    from hldesign.linear import stochastic_response
    from hldesign.simulation import kmh

    out = {}
    for fw in (0.1, 0.5, 5.0):
        d = design_lqg(PS, weights=LQGWeights(force=fw))
        r = stochastic_response(_lqg_model(d), kmh(1000), n_points=800,
                                outputs=["acc_carbody_vertical_front",
                                         "force_actuator_vertical_front"]).rms
        out[fw] = (r["acc_carbody_vertical_front"], r["force_actuator_vertical_front"])
    acc = [out[k][0] for k in sorted(out)]
    force = [out[k][1] for k in sorted(out)]
    assert acc == sorted(acc) and force == sorted(force, reverse=True)


def test_lqg_improves_the_ride_over_passive_on_random_track(design):
    from hldesign.irregularity import TrackIrregularity
    from hldesign.simulation import kmh, simulate

    track = TrackIrregularity.from_psd("low", seed=3)
    passive = simulate(build_capsule_model(PS, layout="vertical", guideway="rigid"),
                       kmh(1000), track, distance=1500.0)
    active = simulate(_lqg_model(design), kmh(1000), track, distance=1500.0)

    def rms(r, name):
        return float(np.sqrt(np.mean(r[name] ** 2)))

    for frame in ("front", "rear"):
        assert rms(active, f"acc_carbody_vertical_{frame}") < 0.7 * rms(
            passive, f"acc_carbody_vertical_{frame}")
        f = active[f"force_actuator_vertical_{frame}"]
        assert np.all(np.isfinite(f)) and np.max(np.abs(f)) < PS["actuator.force_limit"]


def test_the_3d_design_controls_both_directions():
    d = design_lqg(PS, layout="3d")
    assert d.commands == ["actuator_command_vertical_front", "actuator_command_lateral_front",
                          "actuator_command_vertical_rear", "actuator_command_lateral_rear"]
    m = loop_margins(d)
    assert m["stable"] and m["disk"] > 0.5


def test_bad_weights_and_missing_controller_are_refused_in_one_line():
    with pytest.raises(ParameterError, match="LQG weight force = 0"):
        LQGWeights(force=0.0)
    with pytest.raises(ParameterError, match="LQG weight comfort = -1"):
        LQGWeights(comfort=-1)
    with pytest.raises(ParameterError, match="controller rate"):
        design_lqg(PS).discrete(rate=0.0)
    from hldesign.model.components.actuator import SecondaryActuators
    with pytest.raises(ParameterError, match="needs controller="):
        SecondaryActuators("lqg")
    # the model layer does not design controllers: the design is passed in
    with pytest.raises(ParameterError, match="needs controller="):
        build_capsule_model(PS, layout="vertical", guideway="rigid", active="lqg")


def test_the_tuning_sees_the_actuator_force_limit_and_names_the_controller(design):
    """The sample formulation's designer groups carry actuator.force_limit per actuator
    (from zero), and a problem with an LQG controller is JSON data and pickles (workers)."""
    import json
    import pickle

    from hldesign.design import TuningProblem
    from hldesign.design.sample import SampleFormulation

    groups = dict(SampleFormulation()._designer_groups(_lqg_model(design)))
    ch = groups["actuator force vertical"]
    assert [c[0] for c in ch] == ["force_actuator_vertical_front",
                                  "force_actuator_vertical_rear"]
    assert all(c[2] == PS["actuator.force_limit"] and c[3] is False for c in ch)
    passive = build_capsule_model(PS, layout="vertical", guideway="rigid")
    assert not any(g.startswith("actuator") for g, _ in
                   SampleFormulation()._designer_groups(passive))
    pr = TuningProblem(layout="vertical", guideway="rigid", active="lqg", controller=design)
    d = json.loads(json.dumps(pr.to_dict()))
    assert d["controller"]["weights"] == {"comfort": 1.0, "stroke": 0.1, "gap": 0.1,
                                          "force": 0.5}
    other = design_lqg(PS, weights=LQGWeights(force=2.0))
    assert other.summary()["digest"] != design.summary()["digest"]
    again = pickle.loads(pickle.dumps(pr))
    np.testing.assert_array_equal(again.controller.K, design.K)


def test_a_screened_candidate_is_feasible_only_without_failures_and_within_force():
    from hldesign.design.codesign import _screened

    def mc(failures, act):
        return {"n": 5, "speeds": [{"label": "1000 km/h", "crossings": 5,
                                    "failures": failures, "contacts": failures,
                                    "max_ratio": 0.9, "max_ratio_channel": "gap",
                                    "comfort_mean": 0.2,
                                    "designer_max": {"actuator force vertical": act}}]}

    assert _screened("a", None, None, {}, mc(0, 0.8))["feasible"]
    assert not _screened("a", None, None, {}, mc(1, 0.8))["feasible"]
    c = _screened("a", None, None, {}, mc(0, 1.02))
    assert not c["feasible"] and c["actuator_ratio"] == pytest.approx(1.02)
    assert c["objective"] == pytest.approx(0.2)
