"""The physical car-body model on continuous physics, and ``model="auto"``.

The example logs (regenerated December 2026) integrate the continuous plant, as the
loop model of :mod:`hldesign.rig.hil` does (zero-order-hold matrix exponential).
Driven by the true platform state of that plant, the car-body model is exact, and
``model="auto"`` picks the loop model on the example logs (it fits them to the noise).
"""

import json

import numpy as np
import pytest
from _shared import LOGS

from hldesign.identification.carbody_fit import fit_carbody
from hldesign.identification.identify import LOOP_ACCEPT_RATIO, identify
from hldesign.identification.smoother import SmoothedMotion
from hldesign.rig.generator import RigTruth, generate_log
from hldesign.rig.hil import NX, OUTPUTS, loop_matrices, synthetic_irregularity
from hldesign.rig.logs import RigLog, read_rig_log
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters

FREE = ["c_secondary", "k_secondary", "loadcell_gain"]


def _noise_free_fit() -> np.ndarray:
    """Relative errors of (c, k, gain): noise-free loop log, true platform state as input."""
    p = RigParameters().replace(c_secondary=200.0)
    t, zg1, zg2 = synthetic_irregularity("vertical", 4.0, 1, 1.0, dt=p.controller_period)
    Phi, Gam, _, C = loop_matrices({n: getattr(p, n) for n in CANONICAL_NAMES}, p)
    U = np.vstack([zg1, zg2])
    x = np.zeros(NX)
    X = np.empty((t.size, NX))
    for k in range(t.size):
        x = Phi @ x + Gam @ U[:, k]
        X[k] = x
    Y = X @ C.T
    log = RigLog(t=t, zg1=zg1, zg2=zg2, direction="vertical", sample_rate_hz=1000.0,
                 metadata={"format": "hldesign-rig-log 1", "direction": "vertical",
                           "sample_rate_hz": "1000"},
                 **{n: Y[:, j] for j, n in enumerate(OUTPUTS)})

    def motion(i):  # platform position and velocity states (x[0:2], x[2:4])
        z, v = X[:, i], X[:, 2 + i]
        return SmoothedMotion(z=z, v=v, a=0 * z, sigma_meas=1e-9, sigma_z=1e-9,
                              sigma_v=1e-9, jerk_intensity=1.0, ratio=1e12)

    vals = {n: getattr(p, n) for n in ("m_carbody", "k_secondary", "c_secondary",
                                       "loadcell_gain")}
    fit = fit_carbody([log], FREE, vals, p.unit_offset, p.carbody_length,
                      motion=[(motion(0), motion(1))], sensitivity=False)
    return np.array([fit.estimates[i] / vals[n] - 1 for i, n in enumerate(FREE)])


def test_carbody_model_is_exact_on_continuous_physics():
    err = _noise_free_fit()
    assert np.max(np.abs(err)) < 1e-4


@pytest.mark.parametrize("name", ["example_vertical_1", "example_vertical_2_delayed",
                                  "example_lateral_1", "example_lateral_2_delayed"])
def test_auto_model_recovers_the_example_logs(name):
    log = read_rig_log(LOGS / f"{name}.csv")
    truth = json.loads((LOGS / "truth.json").read_text())[log.direction]
    res = identify([log])
    assert res.model == "loop" and res.adequate is True
    assert res.diagnostics["model_selection"]["chosen"] == "loop"
    # 12 intervals over the four logs: at 95 % each all cover only with probability 0.54,
    # so each truth must lie within 3 standard errors (all 12: probability 0.97)
    for n in FREE:
        assert abs(res.estimates[n] - truth[n]) <= 3 * res.stderr[n], (n, res.estimates[n])


def test_auto_model_takes_the_physical_model_on_an_independent_rig():
    """The independent generator's continuous plant with the example rig's platform and
    no fed-back noise: the loop model does not fit it to the 1 um platform noise."""
    truth = RigTruth(feedback_noise=False)
    res = identify([generate_log(truth, "vertical", duration=5.0, seed=3)], split_half=False)
    sel = res.diagnostics["model_selection"]
    assert res.model == "carbody" and sel["chosen"] == "carbody"
    # the loop fit either does not converge in its capped iterations or misses the noise
    assert ("loop_refused" in sel
            or max(sel["loop_residual_ratio"].values()) > LOOP_ACCEPT_RATIO[1])
    assert res.estimates["k_secondary"] == pytest.approx(truth.k_secondary, rel=0.02)
