"""The hardware-in-the-loop rig as a CasADi model composed from the shared components.

The rig of ``docs/rig-log-format.md`` (seed 001, KRRI 1/10) is two models
made by the same component mechanism as the capsule
(:func:`~hldesign.model.components.base.assemble`):

* the **plant** (continuous): the capsule's :class:`~.components.CarBody` and
  :class:`~.components.Secondary` standing on :class:`~.components.rig.Platforms`
  (second-order servos following their command) instead of frames, and the log
  channels of :class:`~.components.rig.RigSensors` (``zb1, zb2, F1, F2, ac``);
* the **controller** (advanced once per tick): the
  :class:`~.components.rig.VirtualBogies` driven by the measured force, and the
  law of any sampled extra component (``controller_part()``, e.g.
  :class:`~.components.actuator.SecondaryActuators` with ``sampled=True``).

The controller's outputs named as plant inputs drive them (``platform_command_<f>``,
``actuator_command_<dir>_<f>``; zero-order hold), and its inputs named as plant
outputs read them at the start of the tick (e.g. ``velocity_carbody_<dir>_<f>``).

:mod:`hldesign.model.rig_loop` closes the loop at the controller rate (zero-order
hold of the command between ticks).  Extra components (an actuator, friction,
another suspension) are appended to the plant's list; nothing else changes.

Parameters are the spec's canonical names (``m_carbody``, ``k_secondary``,
``c_secondary``, ``loadcell_gain``, ``m_bogie``, ``k_primary``) and
``carbody_length`` [m], ``platform_omega`` [rad/s], ``platform_zeta`` [-]; the
components' dotted names map onto them (:data:`ALIASES`), the car body's pitch
or yaw inertia is ``m_carbody carbody_length^2 / 12`` [kg m^2] (an expression,
so that derivatives with respect to ``m_carbody`` carry it).  The units sit at
``+-unit_offset`` [m] (structural, not a CasADi parameter).  States, inputs and
outputs are named (:attr:`Model.state_names` ...); all are deviations from the
tared static equilibrium (no gravity).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hldesign.errors import ParameterError
from hldesign.model.components import CarBody, Secondary, assemble
from hldesign.model.components.base import CapsuleContext
from hldesign.model.components.rig import Platforms, RigSensors, VirtualBogies
from hldesign.model.system import Model, SystemBuilder

__all__ = ["RigModel", "RigContext", "build_rig_model", "rig_plant_components",
           "ALIASES", "RIG_PARAMETERS", "CHANNELS", "FRAMES"]

#: Log channels the plant outputs (spec order).
CHANNELS = ("zb1", "zb2", "F1", "F2", "ac")
#: Frames (secondary units) in log order: unit 1 front, unit 2 rear.
FRAMES = ("front", "rear")
#: Rig parameters a model can declare (CasADi parameters), in declaration order.
RIG_PARAMETERS = ("m_carbody", "m_bogie", "k_secondary", "c_secondary", "k_primary",
                  "loadcell_gain", "carbody_length", "platform_omega", "platform_zeta")
#: Dotted component parameter -> rig parameter, per direction.
ALIASES = {
    d: {"vehicle.carbody_mass": "m_carbody", f"secondary.{d}_stiffness": "k_secondary",
        f"secondary.{d}_damping": "c_secondary", "vehicle.frame_mass": "m_bogie",
        f"primary.{d}_stiffness": "k_primary"}
    for d in ("vertical", "lateral")
}
_INERTIA = {"vertical": "vehicle.carbody_pitch_inertia", "lateral": "vehicle.carbody_yaw_inertia"}


class RigContext(CapsuleContext):
    """A :class:`CapsuleContext` whose parameters are the rig's (see the module docstring).

    ``ps`` is a plain ``{name: value}`` of :data:`RIG_PARAMETERS` (SI units) plus
    any parameter an extra component needs under its own name.
    """

    def P(self, dotted: str):
        """CasADi symbol (or expression) of component parameter ``dotted``."""
        d = "vertical" if self.has("vertical") else "lateral"
        if dotted == _INERTIA[d]:
            return self.P("m_carbody") * self.P("carbody_length") ** 2 / 12.0
        name = ALIASES[d].get(dotted, dotted)
        if name not in self.ps:
            raise ParameterError(f"model {self.purpose}: no rig parameter {dotted!r} "
                                 f"(known: {', '.join(sorted(self.ps))})")
        return self.builder.parameter(name, self.ps[name])


@dataclass
class RigModel:
    """The rig's plant and controller models and how the loop connects them.

    Attributes
    ----------
    plant : Model
        Continuous part; inputs ``platform_command_<frame>`` [m] and any other
        (exogenous, e.g. ``acceleration_longitudinal`` [m/s^2], held 0 by default);
        outputs include :data:`CHANNELS`.
    controller : Model
        Virtual bogies; inputs ``irr_<direction>_<frame>`` [m] and
        ``force_measured_<frame>`` [N]; its bogie displacements are the commands.
    direction : str
        ``"vertical"`` or ``"lateral"``.
    controller_period : float
        Period of the controller tick [s].
    parameter_names : list[str]
        Names of the joint parameter vector ``p`` (plant's, then the controller's
        own), :attr:`p` its CasADi symbols and :attr:`parameter_values` the values.
    """

    plant: Model
    controller: Model
    direction: str
    controller_period: float
    parameter_names: list
    p: ca.SX
    parameter_values: np.ndarray

    @property
    def command_inputs(self) -> list:
        """Plant inputs the controller drives (its outputs of the same names), plant order."""
        return [n for n in self.plant.input_names if n in self.controller.outputs]

    @property
    def measured_outputs(self) -> list:
        """Plant outputs the controller reads (its inputs of the same names), controller order."""
        return [n for n in self.controller.input_names if n in self.plant.outputs]

    @property
    def exogenous_inputs(self) -> list:
        """Plant inputs the loop does not drive (held per tick; zero by default)."""
        return [n for n in self.plant.input_names if n not in self.command_inputs]

    def parameter_vector(self, overrides=None) -> np.ndarray:
        """Joint parameter vector with some entries replaced (``{name: value}``, SI)."""
        p = np.array(self.parameter_values, dtype=float)
        for name, value in dict(overrides or {}).items():
            if name not in self.parameter_names:
                raise ParameterError(f"rig model has no parameter {name!r}; it has: "
                                     + ", ".join(self.parameter_names))
            if not np.isfinite(value):
                raise ParameterError(f"parameter {name} = {value!r} must be finite")
            p[self.parameter_names.index(name)] = value
        return p


def rig_plant_components(extra=()) -> list:
    """The plant's components: car body, platforms, secondary, ``extra``, sensors."""
    return [CarBody(), Platforms(), Secondary(), *extra, RigSensors()]


def _context(name, values, direction, unit_offset) -> RigContext:
    return RigContext(builder=SystemBuilder(name), ps=values, motions=frozenset({direction}),
                      frames=[("front", unit_offset), ("rear", -unit_offset)],
                      sides=[(None, 0.0)], frame_half_spacing=unit_offset,
                      magnet_length=0.0, purpose=name)


def build_rig_model(params=None, direction: str = "vertical", extra_components=(),
                    extra_parameters=None, plant_components=None) -> RigModel:
    """Compose the rig model.

    Parameters
    ----------
    params : RigParameters or str or path, optional
        Values (SI units) of :data:`RIG_PARAMETERS`, the unit offset [m] and the
        controller period [s]; a parameter set (name or TOML file) is mapped by
        :func:`hldesign.rig.from_set.rig_parameters_from_set`;
        ``RigParameters.design(direction)`` if omitted.
    direction : {"vertical", "lateral"}
        Bounce + pitch or sway + yaw of the car body.
    extra_components : sequence of Component
        Added to the plant between the secondary and the sensors.
    extra_parameters : Mapping[str, float], optional
        Values of parameters the extra components declare (``ctx.P(name)``).
    plant_components : sequence of Component, optional
        Replace the whole plant list (:func:`rig_plant_components`).

    Returns
    -------
    RigModel
    """
    from hldesign.rig.parameters import RigParameters

    if direction not in ("vertical", "lateral"):
        raise ParameterError(f"build_rig_model: direction {direction!r} is not "
                             "'vertical' or 'lateral'")
    if params is None:
        params = RigParameters.design(direction)
    elif not isinstance(params, RigParameters):
        from hldesign.rig.from_set import rig_parameters_from_set

        params = rig_parameters_from_set(params, direction)
    values = {n: float(getattr(params, n)) for n in RIG_PARAMETERS}
    clash = sorted(set(extra_parameters or {}) & set(values))
    if clash:
        raise ParameterError(f"build_rig_model: extra parameters {clash} are rig parameters")
    values.update({k: float(v) for k, v in dict(extra_parameters or {}).items()})
    a = float(params.unit_offset)
    ctx = _context(f"rig-{direction}", values, direction, a)
    for n in ("m_carbody", "k_secondary", "c_secondary", "loadcell_gain", "carbody_length",
              "platform_omega", "platform_zeta"):
        ctx.P(n)  # a fixed order of the plant parameters
    parts = plant_components if plant_components is not None else \
        rig_plant_components(extra_components)
    plant = assemble(ctx, parts, {"direction": direction, "rig": "plant"})
    missing = [c for c in CHANNELS if c not in plant.outputs]
    if missing:
        raise ParameterError(f"build_rig_model: the plant has no output(s) {missing}")
    cctx = _context(f"rig-{direction}-controller", values, direction, a)
    laws = [c.controller_part() for c in parts if hasattr(c, "controller_part")]
    controller = assemble(cctx, [VirtualBogies(), *[c for c in laws if c is not None]],
                          {"direction": direction, "rig": "controller"})
    # their parameters are rig names, not fields of a parameter-set schema
    plant.parameter_set = controller.parameter_set = None
    # one parameter vector: the plant's symbols, then the controller's own (a shared
    # name is substituted in the controller's xdot and outputs, all the loop uses)
    names = list(plant.parameter_names)
    syms = [plant.p[i] for i in range(plant.p.numel())]
    vals = list(plant.parameter_values)
    old, new = [], []
    for i, n in enumerate(controller.parameter_names):
        if n in names:
            old.append(controller.p[i])
            new.append(syms[names.index(n)])
        else:
            names.append(n)
            syms.append(controller.p[i])
            vals.append(controller.parameter_values[i])
    if old:
        controller.xdot = ca.substitute(controller.xdot, ca.vertcat(*old), ca.vertcat(*new))
        controller.outputs = {k: ca.substitute(v, ca.vertcat(*old), ca.vertcat(*new))
                              for k, v in controller.outputs.items()}
    return RigModel(plant=plant, controller=controller, direction=direction,
                    controller_period=float(params.controller_period),
                    parameter_names=names, p=ca.vertcat(*syms),
                    parameter_values=np.array(vals, dtype=float))
