"""Small, fast version of ``studies/rig_ident_coverage.py`` (40 logs there, 6 here).

Six rigs drawn over the acceptance ranges of issue 12 (platform 10-40 Hz, damping
0.4-1.0, delays 0-3 ms, fed-back noise up to 50 mN, every second log decimated 2x from a
1 kHz controller), 5 s logs from the independent generator, default ``identify`` without
the split-half check.  Accuracy: c within 5 %, k and gain within 2 % on every log.
Coverage: with a 95 % interval the number of logs covering the truth is Binomial(6, 0.95)
if the intervals are honest; P(X <= 4) = 0.033, so at least 5/6 per parameter is required.
"""

import importlib.util
from pathlib import Path

import pytest

from hldesign.identification.identify import identify
from hldesign.rig.generator import RigTruth, generate_log
from hldesign.rig.parameters import RigParameters

_PATH = Path(__file__).resolve().parents[1] / "studies" / "rig_ident_coverage.py"
_spec = importlib.util.spec_from_file_location("rig_ident_coverage", _PATH)
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)


def _fit(case):
    d = RigParameters.design("vertical")
    truth = RigTruth(
        k_secondary=case["k_secondary"], c_secondary=case["c_secondary"],
        loadcell_gain=case["loadcell_gain"], m_bogie=d.m_bogie, k_primary=d.k_primary,
        platform=tuple(tuple(s) for s in case["platform"]), force_delay=case["force_delay"],
        command_delay=case["command_delay"], decimation=case["decimation"],
        noise={"zb": 1e-6, "F": case["noise_F"], "ac": 2e-3})
    log = generate_log(truth, "vertical", duration=5.0, seed=case["seed"])
    return truth, identify([log], split_half=False)


def _fit_rig(i):
    """Rig ``i`` of the test (a module-level task for the process executor)."""
    truth, res = _fit(study.draw_case(200 + i))
    return truth, {n: res.estimates[n] for n in study.PARAMS}, {n: res.ci95[n]
                                                                 for n in study.PARAMS}


@pytest.mark.slow
def test_accuracy_and_coverage_on_six_random_rigs():
    from hldesign.execution import make_executor

    covered = dict.fromkeys(study.PARAMS, 0)
    with make_executor("processes", workers=2, batch_size=1) as ex:  # the machine's two cores
        fits = ex.map(_fit_rig, range(6))
    for i, (truth, estimates, ci95) in enumerate(fits):
        for n in study.PARAMS:
            t = getattr(truth, n)
            assert abs(estimates[n] - t) <= study.LIMITS[n] * t, (i, n, estimates[n], t)
            lo, hi = ci95[n]
            covered[n] += lo <= t <= hi
    for n, k in covered.items():
        assert k >= 5, (n, k)
