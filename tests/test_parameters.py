"""Parameter sets: loading, overrides, validation errors, similarity scaling."""

import math

import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.parameters import ParameterSet, builtin_parameter_sets, load_parameter_set
from hldesign.parameters.scaling import UNSCALABLE_FIELDS, scale_factor, scale_parameter_set

GOOD = """
[vehicle]
carbody_mass = 15000.0
carbody_pitch_inertia = 1.75e6
carbody_length = 25.0
frame_mass = 11000.0
frame_half_spacing = 9.0
[primary]
vertical_stiffness = 5.9e7
vertical_damping = 1.0e6
lateral_stiffness = 5.9e7
lateral_damping = 1.0e6
[secondary]
vertical_stiffness = 3.4e5
vertical_damping = 4.2e4
lateral_stiffness = 3.4e5
lateral_damping = 4.2e4
[magnets]
length = 5.0
nominal_vertical_gap = 0.01
nominal_lateral_gap = 0.01
vertical_clearance = 0.008
lateral_clearance = 0.002
[guideway]
span_length = 25.0
span_count = 24
mass_per_length = 3500.0
youngs_modulus = 3.5e10
second_moment_of_area = 0.54
damping_ratio = 0.006
[environment]
gravity = 9.81
"""


def write(tmp_path, text, name="set.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_builtin_sets_load_with_table_values():
    assert {"kisilowski2020", "krri2021_full", "krri2021_reduced"} <= set(builtin_parameter_sets())
    ps = load_parameter_set("kisilowski2020")
    # seed 000 Table 1 totals = 2 frames x per-frame values
    assert 2 * ps["primary.vertical_stiffness"] == pytest.approx(1.18e8)
    assert 2 * ps["primary.vertical_damping"] == pytest.approx(2.15e6)
    assert 2 * ps["secondary.vertical_stiffness"] == pytest.approx(6.812e5)
    assert 2 * ps["secondary.vertical_damping"] == pytest.approx(8.46e4)
    assert 2 * ps["vehicle.frame_mass"] == pytest.approx(22000)
    assert ps["guideway.span_count"] * ps["guideway.span_length"] == pytest.approx(600)
    assert "vehicle.carbody_width" in ps.assumptions
    assert "vehicle.carbody_mass" not in ps.assumptions


def test_box_formula_inertias_match_stated_dimensions():
    ps = load_parameter_set("kisilowski2020")
    m, L, b, h = (ps[k] for k in ("vehicle.carbody_mass", "vehicle.carbody_length",
                                  "vehicle.carbody_width", "vehicle.carbody_height"))
    assert ps["vehicle.carbody_yaw_inertia"] == pytest.approx(m * (L**2 + b**2) / 12)
    assert ps["vehicle.carbody_roll_inertia"] == pytest.approx(m * (b**2 + h**2) / 12)


def test_load_file_and_override(tmp_path):
    ps = load_parameter_set(write(tmp_path, GOOD))
    assert ps.name == "set"
    softer = ps.updated({"primary.vertical_stiffness": 3e7})
    assert softer["primary.vertical_stiffness"] == 3e7
    assert ps["primary.vertical_stiffness"] == 5.9e7  # original untouched
    ps2 = load_parameter_set("kisilowski2020", overrides={"secondary.vertical_damping": 1.0})
    assert ps2["secondary.vertical_damping"] == 1.0


@pytest.mark.parametrize(
    "old, new, words",
    [
        ("frame_mass = 11000.0", "frame_mass = -1.0", ["vehicle.frame_mass", "-1.0", "> 0"]),
        ("frame_mass = 11000.0", 'frame_mass = "heavy"', ["vehicle.frame_mass", "heavy", "number"]),
        ("frame_mass = 11000.0", "frame_mass = nan", ["vehicle.frame_mass", "finite"]),
        ("frame_mass = 11000.0", "frame_mass = inf", ["vehicle.frame_mass", "finite"]),
        ("frame_mass = 11000.0", "frame_mass = true", ["vehicle.frame_mass", "number"]),
        ("damping_ratio = 0.006", "damping_ratio = 1.0", ["guideway.damping_ratio", "[0, 1)"]),
        ("damping_ratio = 0.006", "damping_ratio = -0.1", ["guideway.damping_ratio"]),
        ("span_count = 24", "span_count = 2.5", ["guideway.span_count", "whole number"]),
        ("span_length = 25.0", "span_length = 0.0", ["guideway.span_length", "> 0"]),
        ("frame_mass = 11000.0", "frame_mass = 11000.0\nframe_mas = 3.0",
         ["unknown key", "vehicle.frame_mas"]),
        ("frame_mass = 11000.0\n", "", ["missing key", "vehicle.frame_mass"]),
        ("[environment]\ngravity = 9.81", "", ["missing section", "environment"]),
        ("[environment]", "[environmnt]", ["unknown section", "environmnt"]),
    ],
)
def test_bad_files_name_file_key_and_value(tmp_path, old, new, words):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ParameterError) as err:
        load_parameter_set(path)
    msg = str(err.value)
    assert str(path) in msg
    for w in words:
        assert w in msg


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ParameterError, match="no parameter set"):
        load_parameter_set(tmp_path / "nope.toml")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_parameter_set(write(tmp_path, "[vehicle\nx = 1"))
    with pytest.raises(ParameterError, match="built-in"):
        load_parameter_set("not-a-set")


def test_optional_sections_and_update_validation():
    ps = load_parameter_set("krri2021_reduced")
    assert not ps.has_section("ems") and not ps.has_section("guideway")
    with pytest.raises(ParameterError, match="unknown parameter"):
        ps.updated({"primary.stifness": 1.0})
    with pytest.raises(ParameterError, match="> 0"):
        ps.updated({"primary.vertical_stiffness": 0.0})


def test_roundtrip_to_dict():
    ps = load_parameter_set("kisilowski2020")
    again = ParameterSet.from_dict(ps.to_dict())
    assert again.flat() == ps.flat()
    assert dict(again.assumptions) == dict(ps.assumptions)


# --- similarity law (seed 001 eqs. 1-2, docs/design-brief.md) -------------------------------------
def test_table1_full_scaled_by_tenth_gives_reduced_column():
    full = load_parameter_set("krri2021_full")
    reduced = load_parameter_set("krri2021_reduced")
    scaled = scale_parameter_set(full, 0.1)
    for key, value in reduced.flat().items():
        if key in UNSCALABLE_FIELDS:  # the rig's voice-coil data: its own design
            assert key not in scaled
            continue
        assert scaled[key] == pytest.approx(value, rel=1e-6, abs=1e-12), key


def test_scaling_exponents_follow_from_length_mass_time():
    phi = 0.1
    # stiffness = force / length = phi^3 / phi; damping = force / velocity = phi^3 / phi^0.5
    assert scale_factor("N/m", phi) == pytest.approx(phi**3 / phi)
    assert scale_factor("N s/m", phi) == pytest.approx(phi**3 / math.sqrt(phi))
    assert scale_factor("Hz", phi) == pytest.approx(1 / math.sqrt(phi))
    assert scale_factor("m/s^2", phi) == 1.0
    # a scaled set scaled back is the original
    full = load_parameter_set("kisilowski2020")
    back = scale_parameter_set(scale_parameter_set(full, 0.1), 10.0)
    for key, value in back.flat().items():
        assert value == pytest.approx(full[key], rel=1e-12)
    with pytest.raises(ParameterError):
        scale_factor("N/m", -1.0)


def test_scaled_sets_have_frequencies_sqrt10_apart():
    from hldesign.model import build_capsule_model
    from hldesign.simulation.stability import spectral_radius  # noqa: F401

    freqs = []
    for name in ("krri2021_full", "krri2021_reduced"):
        m = build_capsule_model(name, layout="vertical", guideway="rigid")
        import casadi as ca

        A = np.asarray(ca.Function("A", [m.x, m.u, m.p], [ca.jacobian(m.xdot, m.x)])(
            np.zeros(m.nx), np.zeros(m.nu), m.parameter_values))
        freqs.append(np.sort(np.abs(np.linalg.eigvals(A))))
    np.testing.assert_allclose(freqs[1] / freqs[0], math.sqrt(10.0), rtol=1e-9)


def test_cross_field_consistency(tmp_path):
    with pytest.raises(ParameterError, match="touch before reaching"):
        load_parameter_set("kisilowski2020", {"magnets.vertical_clearance": 0.02})
    with pytest.raises(ParameterError, match="overlap"):
        load_parameter_set("kisilowski2020", {"magnets.length": 40.0})


def test_model_overrides_are_validated():
    from hldesign.model import build_capsule_model
    from hldesign.simulation import simulate

    model = build_capsule_model("kisilowski2020", guideway="rigid")
    with pytest.raises(ParameterError, match="primary.vertical_stiffness"):
        model.parameter_vector({"primary.vertical_stiffness": -5.0})
    with pytest.raises(ParameterError, match="finite|> 0"):
        simulate(model, 100.0, distance=10.0, parameters={"secondary.vertical_damping": np.nan})


# --- robustness: BOM, physical ranges, TOML writer ---------------------------------------
def test_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + GOOD.encode("utf-8"))
    assert load_parameter_set(path).flat() == load_parameter_set(write(tmp_path, GOOD)).flat()


@pytest.mark.parametrize("dotted, value, word", [
    ("primary.vertical_stiffness", 1e300, "above the sane bound"),
    ("vehicle.carbody_mass", 1e300, "above the sane bound"),
    ("vehicle.carbody_mass", 1e-12, "below the sane bound"),
    ("guideway.youngs_modulus", 1e300, "above the sane bound"),
    ("guideway.span_count", 1e6, "above the sane bound"),
])
def test_values_outside_physical_ranges_are_refused_with_the_reason(dotted, value, word):
    ps = load_parameter_set("kisilowski2020")
    with pytest.raises(ParameterError) as err:
        ps.updated({dotted: value})
    msg = str(err.value)
    assert dotted in msg and word in msg and "np.float64" not in msg
    assert repr(float(value)) in msg


def test_similarity_scaled_rig_sets_stay_inside_the_ranges():
    # a 1:100 model of the full capsule must still be a valid set (the bounds are not tight)
    from hldesign.parameters.scaling import scale_parameter_set

    small = scale_parameter_set(load_parameter_set("kisilowski2020"), 0.01)
    assert small["vehicle.carbody_mass"] == pytest.approx(15000.0 * 1e-6)


@pytest.mark.parametrize("text", ['line one\nline two', 'a "quoted" word', "back\\slash",
                                  "tab\tand 'single' and ünïcode", '"""', "x = 1\n[vehicle]"])
def test_to_toml_round_trips_any_string(tmp_path, text):
    ps = load_parameter_set("kisilowski2020")
    ps = ParameterSet(name=ps.name, values=ps.values,
                      assumptions=dict(ps.assumptions) | {"vehicle.frame_mass": text},
                      meta=dict(ps.meta) | {"notes": text}, source=ps.source)
    path = tmp_path / "out.toml"
    path.write_text(ps.to_toml(), encoding="utf-8")
    again = load_parameter_set(path)
    assert again.flat() == ps.flat()
    assert again.assumptions["vehicle.frame_mass"] == text
    assert again.meta["notes"] == text
    assert "# N/m, primary (magnet) vertical stiffness per frame" in path.read_text()
