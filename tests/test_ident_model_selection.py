"""Why the physical model reads the example logs' k high, and ``model="auto"``.

The example logs were made with a 0.1 ms semi-implicit (symplectic) Euler plant
(:mod:`hldesign.rig.hil`, ``integrator="symplectic"``).  For the car body on a
moving base that scheme is only first-order accurate (its velocity state lags
the position's derivative by ``h/2`` times the acceleration and the spring sees
the platform one substep ahead), so continuous physics reads such logs as a
stiffer rig, with a bias proportional to the substep.  Driven by the true
platform state of a continuous (``"exact"``) plant, the car-body model is exact.
"""

import json

import numpy as np
import pytest
from _shared import LOGS

from hldesign.rig.carbody_fit import fit_carbody
from hldesign.rig.generator import RigTruth, generate_log
from hldesign.rig.hil import NX, OUTPUTS, loop_matrices, synthetic_irregularity
from hldesign.rig.identify import LOOP_ACCEPT_RATIO, identify
from hldesign.rig.logs import RigLog, read_rig_log
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters
from hldesign.rig.smoother import SmoothedMotion

FREE = ["c_secondary", "k_secondary", "loadcell_gain"]


def _noise_free_fit(integrator: str, substeps: int) -> np.ndarray:
    """Relative errors of (c, k, gain): noise-free loop log, true platform state as input."""
    p = RigParameters().replace(c_secondary=200.0)
    t, zg1, zg2 = synthetic_irregularity("vertical", 4.0, 1, 1.0, dt=p.controller_period)
    Phi, Gam, _, C = loop_matrices({n: getattr(p, n) for n in CANONICAL_NAMES}, p,
                                   integrator, substeps=substeps)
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
    err = _noise_free_fit("exact", 10)
    assert np.max(np.abs(err)) < 1e-4


def test_example_generator_bias_is_first_order_in_its_substep():
    """Halving the generator's semi-implicit Euler substep halves the k bias (not a
    quarter, as a second-order phase error would): the bias is the integrator's."""
    e10 = _noise_free_fit("symplectic", 10)
    e20 = _noise_free_fit("symplectic", 20)
    assert e10[1] > 0.005  # the example-generator bias is real (percent level)
    assert e10[1] / e20[1] == pytest.approx(2.0, rel=0.1)


@pytest.mark.parametrize("name", ["example_vertical_1", "example_vertical_2_delayed",
                                  "example_lateral_1", "example_lateral_2_delayed"])
def test_auto_model_recovers_the_example_logs(name):
    log = read_rig_log(LOGS / f"{name}.csv")
    truth = json.loads((LOGS / "truth.json").read_text())[log.direction]
    res = identify([log])
    assert res.model == "loop" and res.adequate is True
    assert res.diagnostics["model_selection"]["chosen"] == "loop"
    for n in FREE:
        lo, hi = res.ci95[n]
        assert lo <= truth[n] <= hi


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
