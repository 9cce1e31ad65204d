"""Designer limits: car-body mode frequencies against the linear model's modal analysis;
the car-body damping rows *are* the modal damping ratios of the linearised model (the
modes ``hldesign linear`` prints), with an exact gradient, tracked by mode shape."""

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



DAMPING = ["primary.vertical_stiffness", "primary.vertical_damping",
           "primary.lateral_stiffness", "primary.lateral_damping",
           "secondary.vertical_stiffness", "secondary.vertical_damping",
           "secondary.lateral_stiffness", "secondary.lateral_damping"]


@pytest.fixture(scope="module")
def stiff():
    """The default basis's 3-D model on its flexible guideway (``hldesign linear``'s model)."""
    return build_models(TuningProblem(parameters="kisilowski2020_stiff"))[0]


def _rows(m, names=DAMPING):
    """The damping rows of :class:`DesignLimits` as a Function of the design values."""
    nlp = _Stub(m, names)
    values = dict(zip(m.parameter_names, np.asarray(m.parameter_values, dtype=float)))
    lim = DesignLimits(nlp)
    zeta = lim.damping_ratios(values)
    g = ca.vertcat(*zeta.values())
    return lim, list(zeta), ca.Function("z", [nlp.p], [g, ca.jacobian(g, nlp.p)])


def _p0(m, names=DAMPING):
    return np.array([float(m.parameter_values[m.parameter_index(n)]) for n in names])


def _modal_zetas(m, names, p):
    modes = modal_analysis(linearize(m, parameters=dict(zip(names, p))))
    return {md.dominant: md for md in modes if md.dominant.startswith("carbody")}


@pytest.mark.parametrize("seed", [None, 0, 1])
def test_damping_rows_are_the_modal_damping_of_the_linear_model(stiff, seed):
    p0 = _p0(stiff)
    p = p0 if seed is None else p0 * np.exp(np.random.default_rng(seed).uniform(-1, 1, 8))
    lim, labels, f = _rows(stiff)
    assert sorted(labels) == sorted(MODES)  # one row per car-body mode, named by its shape
    zeta = np.asarray(f(p)[0]).ravel()
    ref = _modal_zetas(stiff, DAMPING, p)
    # the same five modes as linearize + modal_analysis (what `hldesign linear` prints)
    np.testing.assert_allclose(np.sort(zeta), np.sort([md.damping_ratio for md in
                                                        ref.values()]), rtol=0, atol=1e-6)
    for k, z in zip(labels, zeta):  # the symmetric modes keep their dominant coordinate
        if k in ("bounce", "pitch", "yaw"):
            assert z == pytest.approx(ref[MODES[k]].damping_ratio, abs=1e-6), k


def test_damping_gradient_matches_finite_differences(stiff):
    p = _p0(stiff) * np.exp(np.random.default_rng(3).uniform(-0.8, 0.8, 8))
    _, _, f = _rows(stiff)
    J = np.asarray(f(p)[1])
    fd = np.zeros_like(J)
    for j in range(p.size):
        h = 1e-6 * p[j]
        a, b = p.copy(), p.copy()
        a[j] += h
        b[j] -= h
        fd[:, j] = (np.asarray(f(a)[0]).ravel() - np.asarray(f(b)[0]).ravel()) / (2 * h)
    scale = np.abs(fd * p).max()
    assert scale > 0.05  # the secondary dampers move the ratios: the check bites
    np.testing.assert_allclose(J * p, fd * p, rtol=0, atol=1e-6 * scale)


def test_rows_follow_their_mode_when_the_frequencies_cross(stiff):
    """Sweeping the lateral secondary stiffness moves the yaw mode through pitch and bounce
    in frequency; each row stays with its mode (the one dominated by its coordinate)."""
    lim, labels, f = _rows(stiff)
    i = DAMPING.index("secondary.lateral_stiffness")
    order = []
    for fac in np.geomspace(0.3, 2.0, 15):  # one NLP's rows along a path: tracked
        p = _p0(stiff)
        p[i] *= fac
        zeta = dict(zip(labels, np.asarray(f(p)[0]).ravel()))
        ref = _modal_zetas(stiff, DAMPING, p)
        for k in ("bounce", "pitch", "yaw"):
            assert zeta[k] == pytest.approx(ref[MODES[k]].damping_ratio, abs=1e-9), (fac, k)
        order.append(sorted(ref, key=lambda d: ref[d].frequency_hz).index("carbody_yaw"))
    assert len(set(order)) >= 3  # yaw below pitch, between, above bounce: frequencies cross


def test_tuned_car_body_modes_meet_the_damping_limit_in_the_linear_model():
    """The ride optimum wants soft dampers; the modal limit holds them at 0.15 in the exact
    linear model (the closed form with the frames held still was ~10 % optimistic)."""
    from hldesign.design import tune

    names = ["secondary.vertical_stiffness", "secondary.vertical_damping"]
    pr = TuningProblem(layout="vertical", guideway="rigid", constraint="path",
                       speeds_kmh=(1000.0,), seeds=(0,), distance=300.0, executor="serial",
                       variables=[v for v in default_variables_of(names)])
    res = tune(pr)
    assert res.feasible
    m = build_models(pr)[0]
    zetas = [md.damping_ratio for md in
             modal_analysis(linearize(m, parameters=res.optimum))
             if md.dominant.startswith("carbody")]
    assert len(zetas) == 2  # bounce and pitch of the planar model
    assert min(zetas) >= 0.15 - 1e-6
    assert min(zetas) == pytest.approx(0.15, abs=1e-5)  # the limit binds: the test bites
    assert res.optimum["secondary.vertical_damping"] < res.initial["secondary.vertical_damping"]
    active = [c["channel"] for c in res.active_constraints if "damping" in c["channel"]]
    assert active and res.carbody_modes["set_by"]


def default_variables_of(names):
    from hldesign.design.problem import default_variables

    m = build_models(TuningProblem(layout="vertical", guideway="rigid"))[0]
    return [v for v in default_variables(m) if v.name in names]


def test_ems_damping_gradient_includes_the_equilibrium_shift():
    """With EMS magnets A depends on the state: dA/dp carries dx0/dp = -A^-1 df/dp."""
    from hldesign.design.modal import CarbodyDamping
    from hldesign.design.problem import default_variables

    m = build_models(TuningProblem(magnets="ems", guideway="rigid"))[0]
    names = [v.name for v in default_variables(m)]
    cd = CarbodyDamping(m, names)
    assert cd.depends_on_state and sorted(cd.labels) == sorted(MODES)
    p = _p0(m, names) * np.exp(np.random.default_rng(1).uniform(-0.5, 0.5, len(names)))
    zeta, J = cd.evaluate(p)
    fd = np.zeros_like(J)
    for j in range(p.size):
        h = 1e-6 * p[j]
        a, b = p.copy(), p.copy()
        a[j] += h
        b[j] -= h
        fd[:, j] = (cd.evaluate(a)[0] - cd.evaluate(b)[0]) / (2 * h)
    scale = np.abs(fd * p).max()
    assert scale > 0.05
    np.testing.assert_allclose(J * p, fd * p, rtol=0, atol=1e-6 * scale)
