"""Linear sensor drift of the force and acceleration readings (a load cell or
accelerometer warming up) is a nuisance of the car-body fit, not a model failure.

A log of the independent generator with drifts drawn by the test: before the drift was
modelled such logs were flagged (the ramp coloured the residuals: "ac residuals coloured
near 2 Hz ... friction?") and the refinement did not run.  Now the drift of every channel
is recovered, the fit is adequate and c, k and the gain are within the acceptance.
"""

import numpy as np
import pytest

from hldesign.identification.identify import identify
from hldesign.rig.generator import RigTruth, generate_log


@pytest.mark.slow
def test_drifting_readings_are_fitted_as_drift():
    rng = np.random.default_rng(2207)
    drift = (rng.uniform(3e-3, 6e-3) * rng.choice([-1, 1]),
             rng.uniform(3e-3, 6e-3) * rng.choice([-1, 1]),
             rng.uniform(0.5e-3, 1e-3) * rng.choice([-1, 1]))
    truth = RigTruth(k_secondary=12500 * rng.uniform(0.9, 1.1),
                     c_secondary=200 * rng.uniform(0.8, 1.2),
                     platform=((rng.uniform(15, 30), rng.uniform(0.5, 0.9)),),
                     force_delay=1e-3, drift=drift,
                     noise={"zb": 1e-6, "F": 0.02, "ac": 2e-3})
    lg = generate_log(truth, "vertical", duration=6.0, seed=int(rng.integers(1000)))
    res = identify([lg], split_half=False, prediction_error=False)
    assert res.adequate, res.diagnostics["warnings"]
    got = res.nuisance["log0"]["drift_per_s"]
    # slope standard error ~ sigma / (sqrt(n) std(t)) ~ 1e-4 N/s, 1e-5 m/s^3
    assert got["F1"] == pytest.approx(drift[0], abs=5e-4)
    assert got["F2"] == pytest.approx(drift[1], abs=5e-4)
    assert got["ac"] == pytest.approx(drift[2], abs=5e-5)
    for n, tol in (("c_secondary", 0.05), ("k_secondary", 0.02), ("loadcell_gain", 0.02)):
        assert res.estimates[n] == pytest.approx(getattr(truth, n), rel=tol), n
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.estimates[n], res.ci95[n])
