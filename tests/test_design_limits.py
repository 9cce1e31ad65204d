"""Designer limits: car-body mode frequencies against the linear model's modal analysis."""

import casadi as ca
import numpy as np
import pytest

from hldesign.design import TuningProblem
from hldesign.design.cases import build_models
from hldesign.design.formulation import DesignLimits
from hldesign.linear.linearize import linearize
from hldesign.linear.modes import modal_analysis

MODES = {"bounce": "carbody_vertical", "pitch": "carbody_pitch", "yaw": "carbody_yaw",
         "sway-roll (lower)": "carbody_lateral", "roll-sway (upper)": "carbody_roll"}


class _Stub:  # the part of TuningNLP that DesignLimits reads
    def __init__(self, model, names):
        self.names, self.models = names, [model]
        self.p = ca.MX.sym("p", len(names))


@pytest.mark.parametrize("factors", [{}, {"secondary.lateral_stiffness": 1.8,
                                          "secondary.vertical_stiffness": 0.6,
                                          "primary.vertical_stiffness": 0.05}])
def test_carbody_frequencies_match_the_modal_analysis(factors):
    m = build_models(TuningProblem(guideway="rigid"))[0]
    names = ["secondary.vertical_stiffness", "secondary.lateral_stiffness",
             "primary.vertical_stiffness", "primary.lateral_stiffness"]
    p0 = np.array([float(m.parameter_values[m.parameter_index(n)]) for n in names])
    p = p0 * np.array([factors.get(n, 1.0) for n in names])
    nlp = _Stub(m, names)
    values = dict(zip(m.parameter_names, np.asarray(m.parameter_values, dtype=float)))
    freqs = DesignLimits(nlp).frequencies(values, 2, 9.0)
    f = ca.Function("f", [nlp.p], [ca.vertcat(*freqs.values())])
    ours = dict(zip(freqs, np.asarray(f(p)).ravel()))
    modes = modal_analysis(linearize(m, parameters=dict(zip(names, p))))
    ref = sorted(md.frequency_hz for md in modes if md.dominant.startswith("carbody"))[:5]
    # frames held still in the formula (primary in series): within 3 % of the full model
    # (the five lowest modes dominated by the car body; with a soft primary the frame modes
    # come down among them)
    np.testing.assert_allclose(sorted(ours[k] for k in MODES), ref, rtol=0.03)


@pytest.mark.parametrize("factors", [{}, {"secondary.vertical_damping": 0.2,
                                          "secondary.lateral_damping": 0.2},
                                     {"secondary.vertical_damping": 1.5,
                                      "secondary.vertical_stiffness": 0.6,
                                      "secondary.lateral_damping": 0.5}])
def test_carbody_damping_ratios_match_the_modal_analysis(factors):
    m = build_models(TuningProblem(guideway="rigid"))[0]
    names = ["secondary.vertical_stiffness", "secondary.lateral_stiffness",
             "secondary.vertical_damping", "secondary.lateral_damping"]
    p0 = np.array([float(m.parameter_values[m.parameter_index(n)]) for n in names])
    p = p0 * np.array([factors.get(n, 1.0) for n in names])
    nlp = _Stub(m, names)
    values = dict(zip(m.parameter_names, np.asarray(m.parameter_values, dtype=float)))
    lim = DesignLimits(nlp)
    zeta, freq = lim.damping_ratios(values, 2, 9.0), lim.frequencies(values, 2, 9.0)
    f = ca.Function("z", [nlp.p], [ca.vertcat(*zeta.values(), *(freq[k] for k in zeta))])
    out = np.asarray(f(p)).ravel()
    modes = [md for md in modal_analysis(linearize(m, parameters=dict(zip(names, p))))
             if md.dominant.startswith("carbody")][:5]
    for i, k in enumerate(zeta):  # the modal-analysis mode nearest in frequency
        md = min(modes, key=lambda md: abs(md.frequency_hz - out[len(zeta) + i]))
        assert out[i] == pytest.approx(md.damping_ratio, rel=0.03), k
