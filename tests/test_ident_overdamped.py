"""Overdamped secondaries (bounce damping ratio 1.07 and 1.2, no friction) are identified
where the data determine them, instead of "not identified".

Logs of the independent generator.  A damping ratio above 1 used to be read as friction
absorbed into c and c and k were reported with the physical bounds.  Now the fit is
probed with a friction refit; with no friction found, c and the load-cell gain are
identified (within the acceptance, truth covered) and only k, which the damper masks, is
reported as not identified.
"""

import math

import pytest

from hldesign.identification.identify import identify
from hldesign.rig.generator import RigTruth, generate_log


@pytest.mark.parametrize("zeta, platform, seed", [(1.2, (25.0, 0.7), 5),
                                                  (1.07, (30.0, 0.6), 6)])
def test_overdamped_rig_identified(zeta, platform, seed):
    truth = RigTruth(c_secondary=zeta * math.sqrt(2 * 12500 * 10), platform=(platform,))
    res = identify([generate_log(truth, "vertical", duration=10.0, seed=seed)],
                   split_half=False)
    assert res.adequate is True
    assert res.diagnostics["overdamped"]["zeta"] == pytest.approx(zeta, rel=0.1)
    for n, tol in (("c_secondary", 0.05), ("loadcell_gain", 0.02)):
        assert "not identified" not in res.interval_kind[n]
        assert res.estimates[n] == pytest.approx(getattr(truth, n), rel=tol), n
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.ci95[n])
    assert res.interval_kind["k_secondary"] == "physical bounds (not identified)"
    lo, hi = res.ci95["k_secondary"]
    assert lo <= truth.k_secondary <= hi
