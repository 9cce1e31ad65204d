"""The capsule-guideway model: car body, two frames, magnet sets, guideway spans.

One builder, :func:`build_capsule_model`, makes every variant from one
parameter set:

* ``layout="3d"`` - the seed-000 capsule: car body bounce, pitch, sway, yaw and
  roll; front and rear frames with vertical, lateral and roll motion; four
  magnet sets (front/rear x left/right), each with a levitation magnet and a
  guidance magnet on its side;
* ``layout="vertical"`` / ``"lateral"`` - the planar car body + two bogie models
  of seed 001 (eqs. 5-6 with the corrections of docs/design-brief.md): bounce and pitch
  (or sway and yaw) of the car body, one coordinate per bogie, per-bogie springs;
* ``guideway="flexible"`` (series of simply supported Euler-Bernoulli spans:
  vertical bending, and with the transverse ``[guideway]`` fields lateral
  bending and St Venant torsion; ``transverse_modes_per_span=0`` keeps them
  laterally rigid) or ``"rigid"``;
* ``magnets="linear"`` (equivalent spring-damper per magnet), ``"ems"``
  (force law, coil dynamics and gap controller of :mod:`hldesign.model.ems`) or
  ``"eds"`` (SC-EDS induced-current circuit levitation with landing wheels and
  null-flux guidance, :mod:`hldesign.model.eds`).

Coordinates: x forward, y left, z up; all vehicle coordinates are deviations
from static equilibrium on a rigid, straight guideway.  See ``docs/model.md``.

The model is composed of components (:mod:`hldesign.model.components`): car
body, frames, guideway, magnet sets (primary) and secondary suspension.
:func:`capsule_components` lists the ones an option set selects, and
:func:`assemble_capsule_model` builds a model from any list of them, so a new
component (an air spring, lateral guideway bending) is a new class passed in
that list.
"""

from __future__ import annotations

from hldesign.errors import ParameterError
from hldesign.model.components import (
    CapsuleContext,
    CarBody,
    EdsGuidance,
    EdsLevitation,
    EmsLevitation,
    FlexibleGuideway,
    Frames,
    LinearGuidance,
    LinearLevitation,
    MagnetSets,
    RigidGuideway,
    Secondary,
    SecondaryActuators,
    assemble,
)
from hldesign.model.system import Model, SystemBuilder
from hldesign.model.transverse import (  # noqa: F401  (re-exported: the options live here)
    TRANSVERSE_FIELDS,
    has_transverse_data,
    resolve_transverse_modes,
)
from hldesign.parameters import ParameterSet, load_parameter_set

__all__ = ["build_capsule_model", "capsule_components", "assemble_capsule_model",
           "LAYOUTS", "GUIDEWAYS", "MAGNET_MODELS", "LAYOUT_MOTIONS", "TRANSVERSE_FIELDS",
           "has_transverse_data", "resolve_transverse_modes"]

LAYOUTS = ("3d", "vertical", "lateral")
GUIDEWAYS = ("flexible", "rigid")
MAGNET_MODELS = ("linear", "ems", "eds")

#: Motions of each layout (see :data:`hldesign.model.components.MOTIONS`).
LAYOUT_MOTIONS = {
    "3d": frozenset({"vertical", "lateral", "roll"}),
    "vertical": frozenset({"vertical"}),
    "lateral": frozenset({"lateral"}),
}


#: Most bending modes per span (as the command line's ``--modes``).
MAX_MODES_PER_SPAN = 20


def _choice(name, value, allowed):
    if value not in allowed:
        raise ParameterError(f"{name} = {value!r} is not one of {', '.join(allowed)}")
    return value


def _check_options(ps: ParameterSet, layout, guideway, magnets, modes_per_span,
                   transverse_modes_per_span=None) -> int:
    """Raise :class:`ParameterError` for an unknown or inconsistent option.

    Returns the number of transverse modes per span (:func:`resolve_transverse_modes`).
    """
    _choice("layout", layout, LAYOUTS)
    _choice("guideway", guideway, GUIDEWAYS)
    _choice("magnets", magnets, MAGNET_MODELS)
    vertical = "vertical" in LAYOUT_MOTIONS[layout]
    if guideway == "flexible" and not ps.has_section("guideway"):
        raise ParameterError(
            f"{ps.source}: guideway='flexible' needs a [guideway] section, which parameter set "
            f"{ps.name!r} does not have (use guideway='rigid')"
        )
    if magnets == "ems" and not vertical:
        raise ParameterError("magnets='ems' models levitation magnets; it needs a vertical layout")
    if magnets == "ems" and not ps.has_section("ems"):
        raise ParameterError(
            f"{ps.source}: magnets='ems' needs an [ems] section, which parameter set "
            f"{ps.name!r} does not have"
        )
    if magnets == "eds" and not ps.has_section("eds"):
        raise ParameterError(
            f"{ps.source}: magnets='eds' needs an [eds] section, which parameter set "
            f"{ps.name!r} does not have"
        )
    if not (isinstance(modes_per_span, int) and modes_per_span >= 1):
        raise ParameterError(f"modes_per_span = {modes_per_span!r} must be an integer >= 1")
    if modes_per_span > MAX_MODES_PER_SPAN:  # 10000 modes: a symbolic model that never builds
        raise ParameterError(
            f"modes_per_span = {modes_per_span}: at most {MAX_MODES_PER_SPAN} bending modes per "
            f"span (mode n bends at n^2 f1: mode {MAX_MODES_PER_SPAN} is above 1.6 kHz)")
    n_t = resolve_transverse_modes(ps, guideway, modes_per_span, transverse_modes_per_span)
    if guideway == "flexible" and not vertical and n_t == 0:
        raise ParameterError(
            "guideway='flexible' in the lateral layout needs laterally bending spans "
            f"(the transverse [guideway] fields {', '.join(TRANSVERSE_FIELDS)} and "
            "transverse_modes_per_span >= 1); otherwise use guideway='rigid'")
    return n_t


def capsule_components(layout: str = "3d", guideway: str = "flexible",
                       magnets: str = "linear", modes_per_span: int = 3,
                       transverse_modes_per_span: int | None = None) -> list:
    """The components :func:`build_capsule_model` composes for these options.

    Parameters
    ----------
    layout, guideway, magnets, modes_per_span
        As :func:`build_capsule_model` (not validated here).
    transverse_modes_per_span : int, optional
        Lateral-bending and torsion modes per span (0: laterally rigid spans;
        ``None``: ``modes_per_span`` if the parameter set has the transverse
        fields, else 0, decided when the model is assembled).

    Returns
    -------
    list[Component]
        Car body, frames, guideway, magnet sets, secondary - in this order, which
        fixes the order of states, inputs, parameters and outputs.
    """
    motions = LAYOUT_MOTIONS[layout]
    levitation = guidance = None
    if "vertical" in motions:
        levitation = {"ems": EmsLevitation, "eds": EdsLevitation}.get(magnets,
                                                                      LinearLevitation)()
    if "lateral" in motions:
        guidance = EdsGuidance() if magnets == "eds" else LinearGuidance()
    track = (FlexibleGuideway(modes_per_span, transverse_modes_per_span)
             if guideway == "flexible" else RigidGuideway())
    return [CarBody(), Frames(), track, MagnetSets(levitation, guidance), Secondary()]


def assemble_capsule_model(parameters, layout: str, components, name: str | None = None,
                           options: dict | None = None) -> Model:
    """Build a capsule model from any list of components.

    Parameters
    ----------
    parameters : str, path or ParameterSet
        Built-in set name, TOML file or a loaded set.
    layout : {"3d", "vertical", "lateral"}
        Fixes the motions, the frames (front and rear at
        ``+-vehicle.frame_half_spacing`` [m]) and the sides (left and right in 3-D).
    components : sequence of Component
        E.g. :func:`capsule_components` with one entry replaced.
    name : str, optional
        Model name (default ``"<set>-<layout>-custom"``).
    options : dict, optional
        Recorded as :attr:`Model.options` (``layout`` is always included).

    Returns
    -------
    Model
    """
    ps: ParameterSet = load_parameter_set(parameters)
    _choice("layout", layout, LAYOUTS)
    name = name or f"{ps.name}-{layout}-custom"
    motions = LAYOUT_MOTIONS[layout]
    x_f = ps["vehicle.frame_half_spacing"]
    ctx = CapsuleContext(
        builder=SystemBuilder(name), ps=ps, motions=motions,
        frames=[("front", x_f), ("rear", -x_f)],
        sides=[("left", 1.0), ("right", -1.0)] if "roll" in motions else [(None, 0.0)],
        frame_half_spacing=x_f, magnet_length=ps["magnets.length"], purpose=name)
    for dotted in ("environment.gravity", "vehicle.carbody_mass", "vehicle.frame_mass"):
        ctx.P(dotted)  # shared by several components: declared first
    return assemble(ctx, components, {"layout": layout, **dict(options or {})})


def build_capsule_model(
    parameters="kisilowski2020",
    layout: str = "3d",
    guideway: str = "flexible",
    magnets: str = "linear",
    modes_per_span: int = 3,
    name: str | None = None,
    transverse_modes_per_span: int | None = None,
    active: str | None = None,
    controller=None,
) -> Model:
    """Build the symbolic capsule-guideway model.

    Parameters
    ----------
    parameters : str, path or ParameterSet
        Built-in set name, TOML file or a loaded set.
    layout : {"3d", "vertical", "lateral"}
        Degrees of freedom (see the module docstring).
    guideway : {"flexible", "rigid"}
        Flexible spans (needs a ``[guideway]`` section) or rigid.  Flexible spans
        bend vertically in the layouts with vertical motion, and when the set has
        the transverse fields (:data:`TRANSVERSE_FIELDS`) they also bend laterally
        (layouts with lateral motion) and twist (the 3-D layout).
    magnets : {"linear", "ems", "eds"}
        Primary model; guidance magnets are linear with "linear" and "ems", SC-EDS
        null-flux guidance with "eds" (needs an ``[eds]`` section).
    modes_per_span : int
        Bending modes per span (flexible guideway only).
    name : str, optional
        Model name.
    transverse_modes_per_span : int, optional
        Lateral-bending and torsion modes per span each (flexible guideway).
        Default: ``modes_per_span`` if the parameter set has the transverse fields,
        else 0.  0 gives laterally rigid spans (vertical bending only: the model
        before lateral flexibility, for comparisons).
    active : {"skyhook", "groundhook", "open-loop", "lqg"}, optional
        Force actuators in parallel with the secondary suspension, per frame and
        direction, commanded by this law
        (:class:`~hldesign.model.components.actuator.SecondaryActuators`; gains and
        bandwidth from the set's ``[actuator]`` section).  Default: passive.
        ``"lqg"``: the LQG controller ``controller``.
    controller : LQGDesign, optional
        The design of ``active="lqg"`` (required with it), e.g.
        ``hldesign.linear.lqg.design_lqg(parameters, layout=..., magnets=...)``; a
        :class:`~hldesign.design.TuningProblem` with ``active="lqg"`` and no controller
        designs one with the default weights.

    Returns
    -------
    Model
        Inputs, all evaluated by the simulation engine from the speed and the
        guideway geometry: per frame, slot and mode the moving-load shape function
        ``shape_<frame>_s<slot>_m<mode>`` (dimensionless, the mean of the mode shape
        over the magnet, :func:`~hldesign.model.guideway.magnet_mode_shape`, zero
        where slot ``s`` is no real span) with its time derivative ``..._rate``
        [1/s]; and per magnet set ``irr_vertical_<set>`` / ``irr_lateral_<set>``
        [m] with their ``_rate`` [m/s] (irregularity averaged over the magnet
        length).  EMS models also have ``gap_reference_<set>`` [m], the gap
        controller's set point relative to the nominal gap (zero by default).
        EDS models have the input ``speed`` [m/s] (the speed v(t) their circuits
        see, filled from the speed profile) and the parameter ``run.speed`` [m/s]
        (default ``eds.design_speed``), the reference speed whose equilibrium is the
        zero state, which :func:`~hldesign.simulation.simulate` sets to the run's
        (largest) speed.
    """
    ps: ParameterSet = load_parameter_set(parameters)
    n_t = _check_options(ps, layout, guideway, magnets, modes_per_span,
                         transverse_modes_per_span)
    options = {"layout": layout, "guideway": guideway, "magnets": magnets,
               "modes_per_span": modes_per_span, "transverse_modes_per_span": n_t}
    components = capsule_components(layout, guideway, magnets, modes_per_span, n_t)
    default_name = f"{ps.name}-{layout}-{guideway}-{magnets}"
    if active == "lqg" and controller is None:
        # the model layer builds, it does not design: the synthesis is numerics (linear)
        raise ParameterError("active='lqg' needs controller=hldesign.linear.lqg.design_lqg("
                             "parameters, layout=..., magnets=...) (the model layer does not "
                             "design controllers)")
    if active is not None:
        components.append(SecondaryActuators(active, controller=controller))
        options["active"] = active
        default_name += f"-{active}"
    return assemble_capsule_model(ps, layout, components, name=name or default_name,
                                  options=options)
