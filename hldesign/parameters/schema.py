"""Schema of a parameter set: every field, its unit, meaning and constraint.

The schema is data too: :data:`SCHEMA` maps section → field → :class:`FieldSpec`.
Parameter files (TOML) are validated against it by :mod:`hldesign.parameters.loader`.
Per-frame quantities are the sum over the frame's left and right side (one
"frame" is one levitation frame of seed 000 or one bogie of seed 001).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FieldSpec", "SCHEMA", "OPTIONAL_SECTIONS", "STRUCTURAL_FIELDS", "FIELD_GROUPS"]


@dataclass(frozen=True)
class FieldSpec:
    """Description of one parameter field.

    Attributes
    ----------
    unit : str
        SI unit of the value ("-" for dimensionless, "1" for counts).
    description : str
        What the value is.
    kind : str
        Constraint: ``"positive"`` (> 0), ``"nonnegative"`` (>= 0), ``"ratio"``
        (0 <= x < 1), ``"count"`` (integer >= 1) or ``"real"`` (any finite).
    required : bool
        Whether the field must be present when its section is.
    structural : bool
        Whether the value fixes the model's structure or the load positions (span
        length, frame spacing, magnet length, counts).  Structural values are
        numbers, not CasADi symbols, and sensitivities with respect to them are
        refused.
    """

    unit: str
    description: str
    kind: str = "positive"
    required: bool = True
    structural: bool = False


def _f(unit, description, kind="positive", required=True, structural=False):
    return FieldSpec(unit, description, kind, required, structural)


SCHEMA: dict[str, dict[str, FieldSpec]] = {
    "vehicle": {
        "carbody_mass": _f("kg", "car-body (carriage) mass"),
        "carbody_pitch_inertia": _f("kg m^2", "car-body pitch moment of inertia"),
        "carbody_yaw_inertia": _f("kg m^2", "car-body yaw moment of inertia", required=False),
        "carbody_roll_inertia": _f("kg m^2", "car-body roll moment of inertia", required=False),
        "carbody_length": _f("m", "car-body length L", structural=True),
        "carbody_width": _f("m", "car-body width b", required=False),
        "carbody_height": _f("m", "car-body height h", required=False),
        "carbody_cg_height": _f(
            "m", "height of the car-body centre of gravity above the secondary spring plane",
            kind="nonnegative", required=False,
        ),
        "frame_mass": _f("kg", "mass of one levitation frame (bogie)"),
        "frame_roll_inertia": _f("kg m^2", "roll moment of inertia of one frame", required=False),
        "frame_half_spacing": _f(
            "m", "longitudinal distance of each frame centre from the car-body centre",
            structural=True,
        ),
    },
    "primary": {
        "vertical_stiffness": _f("N/m", "primary (magnet) vertical stiffness per frame"),
        "vertical_damping": _f("N s/m", "primary vertical damping per frame", "nonnegative"),
        "lateral_stiffness": _f("N/m", "primary (guidance) lateral stiffness per frame"),
        "lateral_damping": _f("N s/m", "primary lateral damping per frame", "nonnegative"),
    },
    "secondary": {
        "vertical_stiffness": _f("N/m", "secondary vertical stiffness per frame"),
        "vertical_damping": _f("N s/m", "secondary vertical damping per frame", "nonnegative"),
        "lateral_stiffness": _f("N/m", "secondary lateral stiffness per frame"),
        "lateral_damping": _f("N s/m", "secondary lateral damping per frame", "nonnegative"),
        "half_track": _f("m", "lateral distance of the secondary springs from the centre line",
                         required=False),
    },
    "magnets": {
        "length": _f("m", "length of one magnet set along the guideway", structural=True),
        "half_track": _f("m", "lateral distance of the magnet sets from the centre line",
                         required=False),
        "nominal_vertical_gap": _f("m", "nominal (static) levitation air gap"),
        "nominal_lateral_gap": _f("m", "nominal (static) guidance air gap"),
        "vertical_clearance": _f("m", "admissible vertical gap excursion (clearance limit)"),
        "lateral_clearance": _f("m", "admissible lateral gap excursion (clearance limit)"),
    },
    "ems": {
        "turns": _f("1", "coil turns N of one levitation magnet set"),
        "pole_area": _f("m^2", "effective pole area A of one magnet set"),
        "coil_resistance": _f("ohm", "coil resistance R of one magnet set"),
        "gap_gain": _f("1/m", "gap controller proportional gain, current per metre of gap "
                              "excursion divided by the nominal current"),
        "rate_gain": _f("s/m", "gap controller derivative gain, current per m/s of gap rate "
                               "divided by the nominal current", "nonnegative"),
        "current_loop_bandwidth": _f("Hz", "bandwidth of the coil current control loop"),
        "max_current": _f("A", "largest coil current of one levitation magnet set (supply / "
                               "thermal limit)", required=False),
        "max_voltage": _f("V", "largest coil voltage of one levitation magnet set (chopper "
                               "supply)", required=False),
    },
    "eds": {  # SC-EDS primary (hldesign.model.eds): induced-current circuit, landing wheels
        "design_speed": _f("m/s", "speed at which the static load is carried at the nominal "
                                  "gap with the primary.* stiffness (the linearised values)"),
        "characteristic_speed": _f("m/s", "characteristic speed v_c = R / (L k) of the track "
                                          "circuit (lift/drag = v / v_c)"),
        "wheel_gap": _f("m", "levitation air gap at which the landing wheels touch"),
        "wheel_stiffness": _f("N/m", "landing-wheel contact stiffness per frame"),
        "wheel_damping": _f("N s/m", "landing-wheel contact damping per frame", "nonnegative"),
    },
    "capacity": {  # magnet force capacity (hldesign.analysis.forces)
        "saturation_flux_density": _f(
            "T", "largest air-gap flux density of the EMS magnet iron (saturation with "
                 "margin): force capacity B_sat^2 A / mu0", required=False),
        "levitation_pole_area": _f(
            "m^2", "pole area of one levitation magnet set for the capacity (default "
                   "ems.pole_area)", required=False),
        "guidance_pole_area": _f("m^2", "pole area of one guidance magnet set", required=False),
    },
    "actuator": {  # active secondary (hldesign.model.components.actuator), per frame/direction
        "bandwidth": _f("Hz", "corner frequency of the actuator's first-order force lag",
                        required=False),
        "delay": _f("s", "computation / sampling delay of the command (first-order Pade; "
                         "half a controller period models a zero-order hold)",
                    "nonnegative", required=False),
        "force_limit": _f("N", "largest force of one actuator (reported, not clipped)",
                          required=False),
        "skyhook_vertical": _f("N s/m", "skyhook gain: vertical actuator force per car-body "
                                        "absolute velocity", "nonnegative", required=False),
        "skyhook_lateral": _f("N s/m", "skyhook gain, lateral", "nonnegative", required=False),
        "groundhook_vertical": _f("N s/m", "groundhook gain: vertical actuator force per frame "
                                           "absolute velocity", "nonnegative", required=False),
        "groundhook_lateral": _f("N s/m", "groundhook gain, lateral", "nonnegative",
                                 required=False),
        # voice coils (the 1/10 rig: seed 001 section 2.2, three per secondary unit);
        # electrical data, dropped by the similarity scaling like the EMS section
        "force_constant": _f("N/A", "force per coil current of one voice coil",
                             required=False),
        "current_limit": _f("A", "largest current of one voice coil (driver / thermal limit)",
                            required=False),
        "coils_vertical": _f("1", "voice coils acting vertically per frame (secondary unit)",
                             "count", required=False, structural=True),
        "coils_lateral": _f("1", "voice coils acting laterally per frame (secondary unit)",
                            "count", required=False, structural=True),
    },
    "guideway": {
        "span_length": _f("m", "length of one simply supported span", structural=True),
        "span_count": _f("1", "number of spans in series", "count", structural=True),
        "mass_per_length": _f("kg/m", "guideway mass per unit length"),
        "youngs_modulus": _f("Pa", "Young's modulus E"),
        "second_moment_of_area": _f("m^4", "second moment of area I (vertical bending)"),
        "damping_ratio": _f("-", "modal damping ratio of every span mode", "ratio"),
        # transverse flexibility (lateral bending + St Venant torsion about the shear
        # centre); a set without these fields has laterally rigid spans
        "lateral_second_moment_of_area": _f(
            "m^4", "second moment of area I_lateral (lateral bending, about the vertical axis)",
            required=False),
        "shear_modulus": _f("Pa", "shear modulus G", required=False),
        "torsion_constant": _f("m^4", "St Venant torsion constant J", required=False),
        "torsional_inertia": _f(
            "kg m", "torsional mass moment of inertia per length about the shear centre "
                    "(kg m^2 per m)", required=False),
        "guidance_height": _f(
            "m", "height of the guidance-force line (guidance rails) above the shear centre "
                 "(negative: below)", kind="real", required=False),
        # elastic vertical bearings (two per span); a set without them has simply
        # supported spans
        "bearing_stiffness": _f("N/m", "vertical stiffness of one span bearing",
                                required=False),
        "bearing_damping": _f("N s/m", "vertical damping of one span bearing", "nonnegative",
                              required=False),
        # elastic lateral bearings (two per span, lateral bending only; torsion keeps its
        # fork supports); a set without them has laterally simply supported spans
        "lateral_bearing_stiffness": _f("N/m", "lateral stiffness of one span bearing",
                                        required=False),
        "lateral_bearing_damping": _f("N s/m", "lateral damping of one span bearing",
                                      "nonnegative", required=False),
    },
    "design": {  # the suspension designer's limits (hldesign.design), with their source
        "secondary_static_deflection": _f(
            "m", "largest static deflection of the secondary under the car-body weight",
            required=False),
        "carbody_frequency_min": _f("Hz", "lower end of the car-body bounce / sway ride band",
                                    required=False),
        "carbody_frequency_max": _f("Hz", "upper end of the car-body bounce / sway ride band",
                                    required=False),
        "secondary_vertical_stroke": _f(
            "m", "secondary vertical working space: car body to frame, +- this", required=False),
        "secondary_lateral_stroke": _f(
            "m", "secondary lateral working space: car body to frame, +- this", required=False),
        "carbody_damping_min": _f(
            "-", "smallest damping ratio of the car-body rigid modes (decay after an event)",
            "ratio", required=False),
        "magnet_dynamic_force_fraction": _f(
            "-", "largest dynamic levitation force of a magnet set as a fraction of its "
                 "static load (magnet capacity above the operating point)", required=False),
        "guideway_deck_acceleration": _f(
            "m/s^2", "largest peak vertical deck acceleration of a span under the passage "
                     "(EN 1990 A2.4.4.2.1: 5 direct-fastened, 3.5 ballasted)", required=False),
        "magnet_force_capacity": _f(
            "-", "1: force demand <= capacity per magnet set and direction is a tuning "
                 "constraint (attraction only for EMS); 0: off", "nonnegative", required=False),
    },
    "environment": {
        "gravity": _f("m/s^2", "gravitational acceleration"),
    },
}

#: Sections a parameter set may leave out (a model that needs one says so).
OPTIONAL_SECTIONS = frozenset({"ems", "eds", "capacity", "guideway", "design", "actuator"})

#: Fields that come together: a set has all of them or none (``transverse`` spans).
FIELD_GROUPS = {
    "guideway transverse flexibility": (
        "guideway.lateral_second_moment_of_area", "guideway.shear_modulus",
        "guideway.torsion_constant", "guideway.torsional_inertia",
        "guideway.guidance_height"),
    "guideway elastic bearings": ("guideway.bearing_stiffness", "guideway.bearing_damping"),
    "guideway lateral elastic bearings": ("guideway.lateral_bearing_stiffness",
                                          "guideway.lateral_bearing_damping"),
}
#: What leaving out a whole :data:`FIELD_GROUPS` group means (for the error message).
FIELD_GROUP_ABSENT = {
    "guideway transverse flexibility": "laterally rigid spans",
    "guideway elastic bearings": "simply supported spans",
    "guideway lateral elastic bearings": "laterally simply supported spans",
}

#: Dotted names of the structural fields.
STRUCTURAL_FIELDS = frozenset(
    f"{s}.{k}" for s, fields in SCHEMA.items() for k, spec in fields.items() if spec.structural
)
