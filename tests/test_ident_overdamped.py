"""Overdamped secondaries (bounce damping ratio 1.07 and 1.2, no friction) are identified
where the data determine them, instead of "not identified".

Logs of the independent generator.  A damping ratio above 1 used to be read as friction
absorbed into c and c and k were reported with the physical bounds; then k alone was
reported as not identified.  Now the fit is probed with a friction refit; with no
friction found, the prediction-error refinement runs as on any adequate fit (started also
from the stiffness the output-error bias points to) and c, k and the load-cell gain are
estimated within the acceptance (c 5 %, k and gain 2 %) with the truth inside the
reported interval (k's carries the structural floor that grows with the
damping ratio).  The fit is flagged: above a bounce damping ratio 0.9 an almost viscous
friction fits the data alike, so the intervals span a fit with friction.
"""

import math

import pytest

from hldesign.identification.identify import identify
from hldesign.rig.generator import RigTruth, generate_log


@pytest.mark.parametrize("zeta, platform, seed, k_tol", [(1.2, (25.0, 0.7), 5, 0.02),
                                                         (1.07, (30.0, 0.6), 6, 0.02)])
def test_overdamped_rig_identified(zeta, platform, seed, k_tol):
    """The refined k was +7.2 % (ratio 1.2) and +3.3 % (1.07) off while the refinement
    started from the output-error k alone (+12 % on the 1.07 rig): its platform then
    converged to a basin of its own (damping ratio ~2).  Started also from the k the
    output-error bias scale points to (``pem_stage.stiffness_starts``), the likelihood
    picks the true servo (30.7 Hz / 0.62 against 30 / 0.6) and k is within the 2 %
    acceptance (measured -0.09 % / -0.37 %), covered by its (whole-sample) floor."""
    truth = RigTruth(c_secondary=zeta * math.sqrt(2 * 12500 * 10), platform=(platform,))
    res = identify([generate_log(truth, "vertical", duration=10.0, seed=seed)],
                   split_half=False)
    assert res.adequate is False  # viscous vs almost viscous friction: ambiguous
    assert "damping_ambiguity" in res.diagnostics
    assert res.diagnostics["overdamped"]["zeta"] == pytest.approx(zeta, rel=0.1)
    pe = res.diagnostics["prediction_error"]
    assert pe["outcome"] in ("accepted", "disagrees")
    # the refinement's servo is the true one's, not the damping-ratio-2 basin
    assert pe["platform"][0]["platform_zeta"] < 1.0
    assert pe["platform"][0]["platform_hz"] == pytest.approx(platform[0], rel=0.1)
    for n, tol in (("c_secondary", 0.05), ("k_secondary", k_tol), ("loadcell_gain", 0.02)):
        assert "not identified" not in res.interval_kind[n]
        if tol is not None:
            assert res.estimates[n] == pytest.approx(getattr(truth, n), rel=tol), n
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.ci95[n])
    # the floor: 2 zeta_b omega_b tau with tau the whole 1 ms sample interval (overdamped)
    floor = res.diagnostics["structural_floor"]["relative_half_width"]["k_secondary"]
    zeta_b = res.estimates["c_secondary"] / math.sqrt(2 * res.estimates["k_secondary"] * 10)
    omega_b = math.sqrt(2 * res.estimates["k_secondary"] / 10)
    assert floor == pytest.approx(2 * zeta_b * omega_b * 1e-3, rel=1e-9)
    lo, hi = res.ci95["k_secondary"]
    assert hi - lo >= 2 * floor * res.estimates["k_secondary"] * (1 - 1e-9)
