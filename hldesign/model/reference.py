"""Reference models with published or closed-form solutions, built like the capsule.

* :func:`build_moving_force_model` - a constant force crossing simply supported
  spans (Fryba's problem; docs/design-brief.md's dynamic amplification table).
* :func:`build_sprung_mass_model` - a single sprung mass crossing the spans
  (Biggs; Yang & Yau), with no damping.
* :func:`build_eccentric_load_model` - a constant vertical force at a lateral
  offset from the shear centre: vertical bending and St Venant torsion of
  fork-supported spans.

Both use the same beam window, shape functions and engine as the capsule.
"""

from __future__ import annotations

from hldesign.model.guideway import (
    add_beam_families,
    add_deck_acceleration_outputs,
    bearing_mean_dofs,
    mean_deflection,
    midspan_deflection,
)
from hldesign.model.system import MagnetChannel, Model, SystemBuilder
from hldesign.parameters import ParameterSet

__all__ = ["build_moving_force_model", "build_sprung_mass_model", "build_eccentric_load_model",
           "beam_parameter_set"]

#: Length of a "point" load, relative to the span length (the shape functions average
#: over the load; 1e-4 L reproduces a point load to ~1e-9).
POINT_LOAD_FRACTION = 1e-4


def beam_parameter_set(span_length, mass_per_length, youngs_modulus, second_moment,
                       damping_ratio=0.0, span_count=1, gravity=9.81, name="beam",
                       transverse=None, bearings=None, lateral_bearings=None):
    """A minimal :class:`ParameterSet` holding a guideway (vehicle fields are placeholders).

    ``transverse``: optional ``{field: value}`` of the transverse ``[guideway]`` fields
    (``lateral_second_moment_of_area`` [m^4], ``shear_modulus`` [Pa],
    ``torsion_constant`` [m^4], ``torsional_inertia`` [kg m], ``guidance_height`` [m]).
    ``bearings``: optional ``(stiffness [N/m], damping [N s/m])`` per bearing (elastic
    bearings; default simply supported); ``lateral_bearings`` the same for the lateral
    bearings (needs ``transverse``).
    """
    raw = {
        "vehicle": {"carbody_mass": 1.0, "carbody_pitch_inertia": 1.0, "carbody_length": 1e-9,
                    "frame_mass": 1.0, "frame_half_spacing": POINT_LOAD_FRACTION * span_length},
        "primary": {"vertical_stiffness": 1.0, "vertical_damping": 0.0,
                    "lateral_stiffness": 1.0, "lateral_damping": 0.0},
        "secondary": {"vertical_stiffness": 1.0, "vertical_damping": 0.0,
                      "lateral_stiffness": 1.0, "lateral_damping": 0.0},
        "magnets": {"length": POINT_LOAD_FRACTION * span_length, "nominal_vertical_gap": 1.0,
                    "nominal_lateral_gap": 1.0, "vertical_clearance": 1.0,
                    "lateral_clearance": 1.0},
        "guideway": {"span_length": span_length, "span_count": span_count,
                     "mass_per_length": mass_per_length, "youngs_modulus": youngs_modulus,
                     "second_moment_of_area": second_moment, "damping_ratio": damping_ratio,
                     **dict(transverse or {}),
                     **({} if bearings is None else {"bearing_stiffness": bearings[0],
                                                     "bearing_damping": bearings[1]}),
                     **({} if lateral_bearings is None
                        else {"lateral_bearing_stiffness": lateral_bearings[0],
                              "lateral_bearing_damping": lateral_bearings[1]})},
        "environment": {"gravity": gravity},
        "meta": {"name": name},
    }
    return ParameterSet.from_dict(raw, name=name)


def _beam_model(ps: ParameterSet, n_modes: int, name: str, add_load, families=("vertical",)):
    b = SystemBuilder(name)

    def P(dotted):
        return b.parameter(dotted, ps[dotted])

    length = ps["magnets.length"]
    beam, family_q, shapes = add_beam_families(b, P, ps, [(f, n_modes) for f in families],
                                               groups=["load"], extent=length,
                                               rear_extent=0.5 * length)
    supports = shapes.get("supports", {})
    means = {f: mean_deflection(rows, shapes, "load", supports.get(f))
             for f, rows in family_q.items()}
    add_load(b, P, means[families[0]] if len(families) == 1 else means)
    prefix = {"vertical": "deflection_midspan_slot", "lateral": "deflection_lateral_midspan_slot",
              "torsion": "twist_midspan_slot"}
    for fam, rows in family_q.items():
        for s, row in enumerate(rows):
            sup = supports[fam][s] if fam in supports else None
            b.add_output(f"{prefix[fam]}{s}", midspan_deflection(row, sup),
                         "rad" if fam == "torsion" else "m")
    if len(families) == 1:
        b.add_output("deflection_under_load", means[families[0]], "m")
    qdd = b.freeze_accelerations()
    index = {n: i for i, n in enumerate(b.dof_names)}
    add_deck_acceleration_outputs(
        b, family_q, lambda dof: qdd[index[dof]],
        bearing_dofs=bearing_mean_dofs(supports))
    channel = MagnetChannel("load", 0.0, length, None, None)
    return b.build(beam=beam, magnets=[channel], options={"modes_per_span": n_modes},
                   parameter_set=ps, load_points=[("load", 0.0, length)])


def build_moving_force_model(ps: ParameterSet, force: float, n_modes: int = 10,
                             family: str = "vertical") -> Model:
    """A constant force ``force`` [N] crossing the spans of ``ps``.

    The force is the parameter ``load.force``; the reference point is the force itself.
    ``family="vertical"``: downward on vertically bending spans; ``"lateral"``: toward
    ``-y`` (right) on laterally bending spans (needs the transverse fields of ``ps``).
    """
    def add_load(b, P, w_bar):
        f = b.parameter("load.force", force)
        b.force_along(w_bar, f)

    return _beam_model(ps, n_modes, f"moving-force-{family}", add_load, (family,))


def build_eccentric_load_model(ps: ParameterSet, force: float, eccentricity: float,
                               n_modes: int = 10) -> Model:
    """A constant downward force ``force`` [N] at ``eccentricity`` [m] left of the shear centre.

    The spans bend vertically and twist (St Venant, fork supports): the force acts
    along the track height at the load, ``w_bar + e theta_bar``, so it loads the
    torsion modes with its moment ``force * e`` about the shear centre.
    Parameters ``load.force``, ``load.eccentricity``.
    """
    def add_load(b, P, means):
        f = b.parameter("load.force", force)
        e = b.parameter("load.eccentricity", eccentricity)
        z = means["vertical"] + e * means["torsion"]
        b.force_along(z, f, f * z)
        b.add_output("deflection_under_load", z, "m")

    return _beam_model(ps, n_modes, "eccentric-load", add_load, ("vertical", "torsion"))


def build_sprung_mass_model(ps: ParameterSet, mass: float, stiffness: float,
                            damping: float = 0.0, n_modes: int = 10) -> Model:
    """A sprung mass ``mass`` [kg] on a spring ``stiffness`` [N/m] (and damper) crossing the spans.

    The weight acts on the beam through the spring; the mass coordinate
    ``mass_vertical`` is measured from its static position on a rigid track.
    Parameters ``load.mass``, ``load.stiffness``, ``load.damping``.
    """
    def add_load(b, P, w_bar):
        m = b.parameter("load.mass", mass)
        k = b.parameter("load.stiffness", stiffness)
        c = b.parameter("load.damping", damping)
        g = P("environment.gravity")
        z, _ = b.dof("mass_vertical", m)
        gap = w_bar - z
        b.spring_damper(gap, k, c)
        b.force_along(w_bar, m * g)
        b.add_output("mass_vertical", z, "m")

    return _beam_model(ps, n_modes, "sprung-mass", add_load)
