"""The component structure of the capsule model: assembly, ports, and a component added
from outside the library (an air-spring secondary, defined in this file only).

The air spring is the classic reservoir model: the bag's stiffness ``k_s`` (the
``secondary.vertical_*`` values) in parallel with a reservoir stiffness ``k_r`` in series
with the orifice damping ``c_r``; the orifice displacement ``s`` is a first-order state,
``c_r ds/dt = k_r (delta - s)``.  Independent references: an orifice that is locked
(``c_r`` -> infinity) makes it a plain spring ``k_s + k_r``, an open one (``c_r`` -> 0) a plain
``k_s`` - both the library's own linear secondary with a different stiffness; and with
all other damping removed the energy lost is exactly the orifice's ``f_r^2 / c_r``.
"""

import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.linear import linearize, modal_analysis
from hldesign.model import assemble_capsule_model, build_capsule_model, capsule_components
from hldesign.model.components import Secondary
from hldesign.simulation import simulate

K_R = 3.0e5  # reservoir stiffness per frame [N/m]
C_R = 2.0e4  # orifice damping per frame [N s/m]


class AirSpringSecondary(Secondary):
    """Secondary with air springs vertically (reservoir model), linear laterally."""

    def __init__(self, reservoir_stiffness=K_R, orifice_damping=C_R):
        self.k_r, self.c_r = reservoir_stiffness, orifice_damping

    def add_elements(self, ctx):
        self.declare(ctx)
        b, n = ctx.builder, ctx.n_sides
        k_r = b.parameter("air_spring.reservoir_stiffness", self.k_r) / n
        c_r = b.parameter("air_spring.orifice_damping", self.c_r) / n
        for fname, x_off in ctx.frames:
            for side, sign in ctx.sides:
                name = f"air_spring_{fname}_{side}" if side else f"air_spring_{fname}"
                d = self.vertical_elongation(ctx, fname, x_off, sign * self.b_s)
                b.spring_damper(d, self.ksv, self.csv)  # the bag
                s = b.extra_state(name)  # orifice displacement [m]
                f_r = k_r * (d - s)
                b.force_along(d, f_r, potential=0.5 * k_r * (d - s) ** 2)
                b.set_extra_rhs(name, f_r / c_r)
                b.add_output(f"force_{name}", f_r, "N")
                b.add_output(f"power_{name}", f_r**2 / c_r, "W")  # dissipated in the orifice
                if ctx.has("lateral"):
                    d = self.lateral_elongation(ctx, fname, x_off)
                    b.spring_damper(d, self.ksl, self.csl)


def air_spring_model(layout="3d", **kw):
    parts = capsule_components(layout, "rigid", "linear")
    parts[-1] = AirSpringSecondary(**kw)
    return assemble_capsule_model("kisilowski2020", layout, parts)


def bounce_hz(model, parameters=None):
    modes = modal_analysis(linearize(model, parameters=parameters))
    (m,) = [m for m in modes if m.dominant == "carbody_vertical" and m.oscillatory]
    return m.frequency_hz


def test_assembled_components_are_the_built_model():
    built = build_capsule_model("kisilowski2020", layout="3d", guideway="flexible")
    made = assemble_capsule_model("kisilowski2020", "3d", capsule_components("3d", "flexible"))
    assert made.state_names == built.state_names and made.input_names == built.input_names
    assert made.parameter_names == built.parameter_names
    assert made.output_names == built.output_names
    rng = np.random.default_rng(3)
    x, u = rng.normal(size=built.nx) * 1e-3, rng.normal(size=built.nu) * 1e-3
    for kind in ("rhs", "outputs"):
        a = np.asarray(built.function(kind)(x, u, built.parameter_values))
        b = np.asarray(made.function(kind)(x, u, made.parameter_values))
        assert np.array_equal(a, b)


def test_missing_component_is_named():
    parts = [p for p in capsule_components("3d", "rigid") if type(p).__name__ != "RigidGuideway"]
    with pytest.raises(ParameterError, match="'guideway'"):
        assemble_capsule_model("kisilowski2020", "3d", parts)


def test_ems_model_has_no_energy_output_and_linear_has():
    """The energy output exists exactly when every element knows its stored energy."""
    assert "energy" in build_capsule_model("kisilowski2020", guideway="rigid").outputs
    assert "energy" not in build_capsule_model("kisilowski2020", guideway="rigid",
                                               magnets="ems").outputs


def test_air_spring_adds_one_state_per_spring_and_keeps_the_rest():
    base = build_capsule_model("kisilowski2020", guideway="rigid")
    air = air_spring_model()
    extra = [n for n in air.state_names if n not in base.state_names]
    assert extra == ["air_spring_front_left", "air_spring_front_right",
                     "air_spring_rear_left", "air_spring_rear_right"]
    assert air.parameter_names[:len(base.parameter_names)] == base.parameter_names
    kept = [n for n in base.output_names if not n.startswith("force_secondary")]
    assert [n for n in air.output_names if n in base.output_names] == kept  # same order


@pytest.mark.parametrize("layout", ["3d", "vertical"])
def test_air_spring_limits_are_plain_springs(layout):
    """Locked orifice: bounce of a k_s + k_r secondary; open orifice: of a k_s secondary."""
    base = build_capsule_model("kisilowski2020", layout=layout, guideway="rigid")
    k_s = base.parameter_set["secondary.vertical_stiffness"]
    stiff = bounce_hz(base, {"secondary.vertical_stiffness": k_s + K_R})
    soft = bounce_hz(base)
    locked = bounce_hz(air_spring_model(layout, orifice_damping=1e13))
    opened = bounce_hz(air_spring_model(layout, orifice_damping=1e-4))
    between = bounce_hz(air_spring_model(layout))
    np.testing.assert_allclose(locked, stiff, rtol=1e-6)
    np.testing.assert_allclose(opened, soft, rtol=1e-6)
    assert soft < between < stiff


def test_air_spring_energy_balance():
    """No other damping: kinetic + stored energy + work of the orifices is constant."""
    model = air_spring_model()
    undamped = {"primary.vertical_damping": 0.0, "primary.lateral_damping": 0.0,
                "secondary.vertical_damping": 0.0, "secondary.lateral_damping": 0.0}
    x0 = np.zeros(model.nx)
    x0[model.state_names.index("carbody_vertical")] = 1e-2
    x0[model.state_names.index("carbody_roll")] = 1e-3
    res = simulate(model, 0.0, duration=2.0, dt=2e-4, parameters=undamped, x0=x0)
    power = sum(res[n] for n in res.channels if n.startswith("power_air_spring"))
    lost = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(res.t))])
    e = res["energy"]
    assert lost[-1] > 0.3 * e[0]  # the orifices really dissipate
    np.testing.assert_allclose(e + lost, e[0], rtol=0, atol=1e-5 * e[0])
