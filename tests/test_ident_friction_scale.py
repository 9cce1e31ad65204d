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
