"""0.1 N of secondary Coulomb friction is flagged, with covering intervals, and its
velocity scale identified by the friction refit's profile (was fixed at 1e-4 m/s).

Logs of the independent generator: ``friction * tanh(v_rel / v0)`` per unit with
v0 = 1e-4 m/s (the generator's default) and 3e-4 m/s.  Without the profile, a refit at
1e-4 m/s of the 3e-4 m/s log mis-fits the friction's shape.
"""

import pytest

from hldesign.identification.identify import identify
from hldesign.rig.generator import RigTruth, generate_log

PARAMS = ("c_secondary", "k_secondary", "loadcell_gain")


@pytest.mark.parametrize("v0", [1e-4, 3e-4])
def test_tenth_newton_friction_flagged_covered_and_its_velocity_scale_found(v0):
    truth = RigTruth(friction=0.1, friction_velocity=v0)
    res = identify([generate_log(truth, "vertical", duration=10.0, seed=7)])
    assert res.adequate is False
    assert any("friction" in w for w in res.diagnostics["warnings"])
    for n in PARAMS:
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.estimates[n], res.ci95[n])
    ff = res.diagnostics["friction_fit"]
    assert "rejected" not in ff
    assert ff["friction_velocity"] == pytest.approx(v0)  # the profile's best grid point
    assert ff["velocity_profile_cost"][v0] == min(ff["velocity_profile_cost"].values())
    est = ff["estimates"]
    assert est["friction_secondary"] == pytest.approx(0.1, rel=0.1)
    assert est["c_secondary"] == pytest.approx(truth.c_secondary, rel=0.05)
    assert est["k_secondary"] == pytest.approx(truth.k_secondary, rel=0.05)


@pytest.mark.slow
def test_almost_viscous_friction_is_flagged_with_covering_intervals():
    """A friction whose velocity scale (6e-4 m/s) is above the relative velocities acts
    almost as a viscous damper F / v0 and lifts the fitted bounce damping ratio above 0.9:
    the fit must be flagged (damping-ambiguous, or frictional where the friction refit
    determines it) with the truth inside every interval (issue 22: 0.21 N read as
    c +106 %, reported adequate)."""
    import math

    import numpy as np

    rng = np.random.default_rng(515)
    k = 12500 * rng.uniform(0.9, 1.1)
    c = rng.uniform(0.4, 0.6) * math.sqrt(2 * k * 10)
    truth = RigTruth(k_secondary=k, c_secondary=c, friction=rng.uniform(0.2, 0.3),
                     friction_velocity=6e-4, platform=((rng.uniform(20, 25), 0.8),),
                     noise={"zb": 1e-6, "F": 0.03, "ac": 2e-3})
    res = identify([generate_log(truth, "vertical", duration=10.0, seed=7)],
                   split_half=False)
    assert res.adequate is False
    for n in ("c_secondary", "k_secondary", "loadcell_gain"):
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.estimates[n], res.ci95[n])
