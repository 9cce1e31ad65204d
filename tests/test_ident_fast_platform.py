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
