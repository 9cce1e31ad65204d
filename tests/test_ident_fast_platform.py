"""A fast platform (35-40 Hz, damping 0.5) whose prediction-error refinement disagrees with
the output-error fit: the result is never the biased fit with its narrow interval.

The independent generator's rig (:mod:`hldesign.rig.generator`): 40 Hz / 0.5 platform,
2 ms load-cell delay, 500 Hz log of a 1 kHz controller, fed-back force noise.  Its
output-error stiffness carries the platform-velocity bias (about +2 %); the agreement
limit is lowered so that the refinement counts as disagreeing, as it does on the blind
logs of issue 22 whose bias is larger.
"""

import pytest

from hldesign.identification import pem_stage
from hldesign.identification.identify import identify
from hldesign.rig.generator import RigTruth, generate_log

PARAMS = ("c_secondary", "k_secondary", "loadcell_gain")


@pytest.fixture(scope="module")
def fast_log():
    truth = RigTruth(platform=((40.0, 0.5),), decimation=2, force_delay=2e-3,
                     noise={"zb": 1e-6, "F": 0.03, "ac": 2e-3})
    return truth, generate_log(truth, "vertical", duration=10.0, seed=43)


@pytest.mark.slow
def test_disagreeing_refinement_on_a_fast_platform_covers_the_truth(fast_log):
    truth, lg = fast_log
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pem_stage, "AGREE_SE", 0.5)
        res = identify([lg], split_half=False)
    pe = res.diagnostics["prediction_error"]
    assert pe["outcome"] == "disagrees"
    oe = pe["output_error_estimates"]
    # the reported stiffness is the refinement's, within the 2 % acceptance, and closer
    # to the truth than the output-error one
    k = res.estimates["k_secondary"]
    assert k == pytest.approx(truth.k_secondary, rel=0.02)
    assert abs(k - truth.k_secondary) < abs(oe["k_secondary"] - truth.k_secondary)
    for n in PARAMS:
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.estimates[n], res.ci95[n])
        assert lo <= oe[n] <= hi  # the envelope spans the output-error fit too


@pytest.mark.slow
def test_rejected_refinement_widens_the_output_error_stiffness(fast_log):
    """A refinement that does not converge leaves the output-error estimates, whose
    stiffness carries the platform-velocity bias: their k interval gets the output-error
    structural floor (a whole sample interval of velocity timing), never the narrow
    robust interval alone, and it covers the truth."""
    truth, lg = fast_log
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pem_stage, "ACCEPTED_STATUS", ())  # every scoring outcome rejected
        res = identify([lg], split_half=False)
    pe = res.diagnostics["prediction_error"]
    assert pe["outcome"] == "rejected"
    fl = res.diagnostics["structural_floor"]
    assert fl["timing_fraction_of_sample"] == 1.0
    k = res.estimates["k_secondary"]
    assert k == pe["output_error_estimates"]["k_secondary"]
    f = fl["relative_half_width"]["k_secondary"]
    zeta_b = res.estimates["c_secondary"] / (2 * k * truth.m_carbody) ** 0.5
    assert f == pytest.approx(2 * zeta_b * (2 * k / truth.m_carbody) ** 0.5 * lg.dt, rel=1e-9)
    lo, hi = res.ci95["k_secondary"]
    assert lo <= k * (1 - f) * (1 + 1e-12) and hi >= k * (1 + f) * (1 - 1e-12)
    assert "structural floor" in res.interval_kind["k_secondary"]
    for n in PARAMS:
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.estimates[n], res.ci95[n])
