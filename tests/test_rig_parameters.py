"""The rig's parameters have one source: the parameter set krri2021_reduced."""

import pytest

from hldesign.identification.experiment_design import platform_reports  # noqa: F401 (imports cleanly)
from hldesign.parameters import load_parameter_set
from hldesign.rig.from_set import rig_parameters_from_set
from hldesign.rig.parameters import RigParameters, gravity


@pytest.mark.parametrize("direction", ["vertical", "lateral"])
def test_design_values_equal_the_parameter_set(direction):
    ps = load_parameter_set("krri2021_reduced")
    d = RigParameters.design(direction)
    assert d.m_carbody == ps["vehicle.carbody_mass"]
    assert d.m_bogie == ps["vehicle.frame_mass"]
    assert d.k_secondary == ps[f"secondary.{direction}_stiffness"]
    assert d.k_primary == ps[f"primary.{direction}_stiffness"]
    assert d.unit_offset == ps["vehicle.frame_half_spacing"]
    assert d.carbody_length == ps["vehicle.carbody_length"]
    # plate inertia of the spec = the set's pitch/yaw inertia
    key = "vehicle.carbody_pitch_inertia" if direction == "vertical" else \
        "vehicle.carbody_yaw_inertia"
    assert d.inertia == pytest.approx(ps[key], rel=1e-12)
    assert rig_parameters_from_set("krri2021_reduced", direction) == d


def test_dataclass_defaults_are_the_vertical_design():
    d = RigParameters.design("vertical")
    base = RigParameters()
    for n in ("m_carbody", "m_bogie", "k_secondary", "k_primary", "unit_offset",
              "carbody_length"):
        assert getattr(base, n) == getattr(d, n), n


def test_gravity_from_the_parameter_set():
    assert gravity() == load_parameter_set("krri2021_reduced")["environment.gravity"]
