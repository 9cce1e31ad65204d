"""The HIL rig with an active controller at its tick: none, sampled skyhook, scaled LQG.

The plant is the rig model (:func:`~hldesign.model.rig.build_rig_model`) with the
capsule's :class:`~hldesign.model.components.actuator.SecondaryActuators` on the
platforms (the voice coils, :mod:`hldesign.rig.actuators`), in sampled form: the
plant outputs what the laws measure and takes the force commands as inputs.  The
rig's own loop (:func:`~hldesign.model.rig_loop.affine_loop`: virtual bogies by RK4,
plant exactly over the tick) carries it; this module closes the actuator loop
around it once per tick:

1. at the start of tick ``k`` the controller reads the plant outputs it measures
   (the readings after tick ``k - 1``), advances its state and commands a force
   per unit;
2. the voice-coil amplifier limits the coil current: ``i = f / (n K)`` clipped to
   ``+-actuator.current_limit``, and the coils make ``n K i`` (:func:`coil_saturation`);
3. that force command is held over the tick (the actuator's own lag is a plant state).

**Similarity** (seed 001, eqs. 1-2; :mod:`hldesign.parameters.scaling`): length
``phi`` = 0.1, time ``phi^0.5``, mass ``phi^3``, force ``phi^3``, acceleration 1,
frequency ``phi^-0.5``.  The LQG controller is designed at full scale
(:func:`hldesign.linear.lqg.design_lqg` on ``krri2021_full``, whose passive damping is
the rig's scaled back, ``c phi^-2.5``), discretised by Tustin at the rig's rate scaled
to full scale (``rate phi^0.5``: 316 Hz for the 1 kHz rig) and carried to the rig by
``u_rig = phi^3 u``, ``y = S y_rig`` with ``S = 1`` on accelerations and ``1/phi`` on
strokes: the same discrete system in rig units (:func:`scale_lqg`).  The skyhook is
the law of the rig's parameter set (its gains are the full-scale ones times
``phi^2.5``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hldesign.errors import ParameterError

__all__ = ["RIG_CONTROLLERS", "LQG_STEP", "SKYHOOK_STEP", "PHI", "CoilLimits",
           "coil_limits", "coil_saturation", "ScaledLQG", "scale_lqg", "rig_lqg_design",
           "lqg_step_function", "skyhook_step_function", "lqg_codegen_steps", "active_rig_plant",
           "ActiveRigRun", "simulate_active_rig", "full_scale_comfort"]

#: Controllers of :func:`simulate_active_rig`.
RIG_CONTROLLERS = ("none", "skyhook", "lqg")
#: C names of the controller steps with coil saturation.
LQG_STEP = "hl_rig_lqg_step"
SKYHOOK_STEP = "hl_rig_skyhook_step"
#: Length scale of the rig (model / full scale) [-].
PHI = 0.1


@dataclass(frozen=True)
class CoilLimits:
    """Voice coils of one unit in one direction.

    Attributes
    ----------
    coils : int
        Coils per unit acting in the direction [-].
    force_constant : float
        Force per current of one coil [N/A].
    current_limit : float
        Largest current of one coil [A] (the amplifier's limit).
    """

    coils: int
    force_constant: float
    current_limit: float

    @property
    def force_limit(self) -> float:
        """Largest force of the unit's coils, ``n K I_max`` [N]."""
        return self.coils * self.force_constant * self.current_limit


def coil_limits(parameters="krri2021_reduced", direction: str = "vertical",
                overrides=None) -> CoilLimits:
    """The voice coils of ``direction`` from a parameter set's ``[actuator]`` section.

    Parameters
    ----------
    parameters : str or path or ParameterSet
    direction : {"vertical", "lateral"}
    overrides : Mapping[str, float], optional
        ``{"actuator.<field>": value}`` replacing the set's values.

    Raises
    ------
    ParameterError
        If a field is missing or not positive.
    """
    from hldesign.parameters import load_parameter_set

    ps = load_parameter_set(parameters)
    given = dict(overrides or {})
    values = {}
    for key in (f"actuator.coils_{direction}", "actuator.force_constant",
                "actuator.current_limit"):
        if key not in given and key not in ps:
            raise ParameterError(f"parameter set {ps.name}: the voice coils need {key!r} "
                                 f"(give it, e.g. --set {key}=VALUE)")
        v = float(given.get(key, ps[key] if key in ps else math.nan))
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{key} = {v!r} must be finite and > 0")
        values[key] = v
    return CoilLimits(int(round(values[f"actuator.coils_{direction}"])),
                      values["actuator.force_constant"], values["actuator.current_limit"])


def coil_saturation(f_cmd, coils: int, force_constant, current_limit):
    """Amplifier saturation: ``(force made [N], coil current [A])`` for a demand ``f_cmd`` [N].

    ``i = clip(f_cmd / (n K), -I_max, I_max)`` per coil, force ``n K i``; CasADi
    expressions (``force_constant`` and ``current_limit`` may be symbols).
    """
    i = ca.fmin(ca.fmax(f_cmd / (coils * force_constant), -current_limit), current_limit)
    return coils * force_constant * i, i


@dataclass
class ScaledLQG:
    """A full-scale LQG design as the rig's discrete controller (see the module notes).

    Attributes
    ----------
    design : LQGDesign
        The full-scale design.
    phi : float
        Length scale [-].
    rate : float
        Rig controller rate [Hz].
    A, B, C, D : numpy.ndarray
        ``xc[k+1] = A xc[k] + B y[k]``, ``u[k] = C xc[k] + D y[k]``; ``y`` the rig's
        measurements (:attr:`measured`: accelerations [m/s^2], strokes [m]), ``u``
        the force demands [N] of :attr:`commands`.
    """

    design: object
    phi: float
    rate: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def measured(self) -> list:
        """Plant outputs the controller reads."""
        return list(self.design.measured)

    @property
    def commands(self) -> list:
        """Plant inputs it commands (``actuator_command_<dir>_<frame>``)."""
        return list(self.design.commands)


def scale_lqg(design, phi: float = PHI, rate: float = 1000.0) -> ScaledLQG:
    """Carry a full-scale LQG design to the rig by the similarity law (module notes).

    Parameters
    ----------
    design : LQGDesign
        From :func:`hldesign.linear.lqg.design_lqg` on the full-scale set.
    phi : float
        Length scale (model / full scale) [-].
    rate : float
        The rig's controller rate [Hz]; the design is discretised (Tustin) at
        ``rate * phi^0.5`` [Hz], the same instants in full-scale time.
    """
    if not (math.isfinite(phi) and phi > 0):
        raise ParameterError(f"similarity factor phi = {phi!r} must be > 0")
    if not (math.isfinite(rate) and rate > 0):
        raise ParameterError(f"controller rate = {rate!r} Hz must be > 0")
    sysd = design.discrete(rate=rate * math.sqrt(phi))
    S = np.diag([1.0 if n.startswith("acc_") else 1.0 / phi for n in design.measured])
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sysd.A, sysd.B, sysd.C, sysd.D))
    force = phi ** 3
    return ScaledLQG(design, float(phi), float(rate), A, B @ S, force * C, force * D @ S)


def _full_scale_set(full_scale, rig_params, direction: str, phi: float):
    """The full-scale set with the rig's passive damping scaled back (``c phi^-2.5``)."""
    from hldesign.parameters import load_parameter_set

    ps = load_parameter_set(full_scale)
    return ps.updated({f"secondary.{direction}_damping":
                       rig_params.c_secondary * phi ** -2.5})


def rig_lqg_design(rig_params, direction: str = "vertical", full_scale="krri2021_full",
                   phi: float = PHI, weights=None):
    """The full-scale LQG design for the rig (:func:`hldesign.linear.lqg.design_lqg`).

    Designed on ``full_scale`` with the rig's secondary damping scaled back, at the
    full-scale design speed (``eds.design_speed`` of the set, else 1000 km/h), and
    discretised at the rig's rate scaled to full scale.
    """
    from hldesign.linear.lqg import design_lqg

    ps = _full_scale_set(full_scale, rig_params, direction, phi)
    speed = float(ps["eds.design_speed"]) if "eds.design_speed" in ps else 1000.0 / 3.6
    rate = math.sqrt(phi) / rig_params.controller_period
    return design_lqg(ps, direction, weights, speed=speed, controller_rate=rate)


def lqg_step_function(lqg: ScaledLQG, coils: CoilLimits):
    """The LQG step with coil saturation, a :class:`~hldesign.rig.codegen.StepFunction`.

    ``(xc, meas, p) -> (xc_next, f_cmd, i_cmd)``: ``xc`` the controller state,
    ``meas`` the measurements (:attr:`ScaledLQG.measured`), ``p`` = [force constant
    [N/A], current limit [A]]; ``f_cmd`` the force the coils make [N] (after the
    current limit), ``i_cmd`` the current per coil [A].  The state update uses the
    measurements only (the estimator is not told of the saturation).
    """
    from hldesign.rig.codegen import StepFunction

    nx, ny = lqg.A.shape[0], lqg.B.shape[1]
    xc, y, p = ca.SX.sym("xc", nx), ca.SX.sym("meas", ny), ca.SX.sym("p", 2)
    x_next = ca.mtimes(ca.DM(lqg.A), xc) + ca.mtimes(ca.DM(lqg.B), y)
    demand = ca.mtimes(ca.DM(lqg.C), xc) + ca.mtimes(ca.DM(lqg.D), y)
    f, i = coil_saturation(demand, coils.coils, p[0], p[1])
    fn = ca.Function(LQG_STEP, [xc, y, p], [x_next, f, i], ["xc", "meas", "p"],
                     ["xc_next", "f_cmd", "i_cmd"])
    tags = [c.removeprefix("actuator_command_") for c in lqg.commands]
    units = ["m/s^2" if n.startswith("acc_") else "m" for n in lqg.measured]
    states = [f"xc_{k}" for k in range(nx)]
    return StepFunction(
        LQG_STEP, fn,
        [("xc", states, ["-"] * nx), ("meas", lqg.measured, units),
         ("p", ["actuator.force_constant", "actuator.current_limit"], ["N/A", "A"])],
        [("xc_next", [f"{s}_next" for s in states], ["-"] * nx),
         ("f_cmd", [f"actuator_command_{t}" for t in tags], ["N"] * len(tags)),
         ("i_cmd", [f"current_command_{t}" for t in tags], ["A"] * len(tags))],
        ["actuator.force_constant", "actuator.current_limit"],
        np.array([coils.force_constant, coils.current_limit]),
        f"LQG controller (full-scale design x similarity, Tustin at {lqg.rate:g} Hz, "
        f"{nx} states) with the coil current limited to +-p[1] A")


def skyhook_step_function(rig, coils: CoilLimits):
    """The rig's sampled law (:func:`~hldesign.rig.codegen.active_step_function`) with saturation.

    ``(meas, p) -> (f_cmd, i_cmd)``; ``p`` = the law's parameters, then the current
    limit [A].  ``rig`` has the sampled law (:func:`~hldesign.rig.actuators.build_active_rig`).
    """
    from hldesign.rig.codegen import StepFunction, active_step_function

    law = active_step_function(rig)
    meas = ca.SX.sym("meas", len(law.inputs[0][1]))
    p = ca.SX.sym("p", len(law.parameter_names) + 1)
    f_demand = law.function(meas, p[:-1])
    f_demand = f_demand[0] if isinstance(f_demand, (tuple, list)) else f_demand
    kf = law.parameter_names.index("actuator.force_constant")
    f, i = coil_saturation(f_demand, coils.coils, p[kf], p[-1])
    fn = ca.Function(SKYHOOK_STEP, [meas, p], [f, i], ["meas", "p"], ["f_cmd", "i_cmd"])
    names = [*law.parameter_names, "actuator.current_limit"]
    outs = [law.outputs[0], ("i_cmd", [n.replace("actuator_command_", "current_command_")
                                       for n in law.outputs[0][1]],
                             ["A"] * len(law.outputs[0][1]))]
    return StepFunction(SKYHOOK_STEP, fn, [law.inputs[0], ("p", names, [
        *law.inputs[1][2], "A"])], outs, names,
        np.array([*law.parameter_values, coils.current_limit]),
        law.summary + ", coil current limited to +-p[-1] A")


def lqg_codegen_steps(rig_params, direction: str = "vertical", parameters="krri2021_reduced",
                      overrides=None, full_scale="krri2021_full", phi: float = PHI,
                      weights=None, design=None):
    """``(rig, steps)`` for :func:`hldesign.rig.codegen.generate` with the LQG controller.

    ``rig`` the rig model whose controller is the virtual bogies only (the LQG runs
    beside it), ``steps`` its bogie step and :func:`lqg_step_function`.
    """
    from hldesign.rig.codegen import bogie_step_function

    coils = coil_limits(parameters, direction, overrides)
    if design is None:
        design = rig_lqg_design(rig_params, direction, full_scale, phi, weights)
    lqg = scale_lqg(design, phi, 1.0 / rig_params.controller_period)
    rig = active_rig_plant(rig_params, direction, parameters, overrides)
    return rig, [bogie_step_function(rig), lqg_step_function(lqg, coils)]


class _PlantSideActuators:
    """Marker mix-in: the actuators' plant side only (the law runs in this module's loop)."""

    def controller_part(self):
        """No controller component: the command stays a plant input."""
        return None


def active_rig_plant(rig_params, direction: str, parameters="krri2021_reduced",
                     overrides=None):
    """The rig model with sampled voice coils whose commands are plant inputs.

    Built like :func:`~hldesign.rig.actuators.build_active_rig` (skyhook gain and coil
    data from ``parameters``), with the law left out of the rig's controller, so the
    loop of :func:`simulate_active_rig` drives ``actuator_command_<dir>_<frame>``.
    """
    from hldesign.model.components.actuator import SecondaryActuators
    from hldesign.model.rig import build_rig_model
    from hldesign.rig.actuators import rig_actuator_parameters

    class PlantActuators(_PlantSideActuators, SecondaryActuators):
        pass

    extra = rig_actuator_parameters(parameters, direction, "skyhook", overrides)
    acts = PlantActuators("skyhook", directions=(direction,), sampled=True)
    return build_rig_model(rig_params, direction, extra_components=[acts],
                           extra_parameters=extra)


@dataclass
class ActiveRigRun:
    """A noise-free run of the rig with an active controller (SI units).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s] (one per controller tick).
    zg1, zg2 : numpy.ndarray
        Commanded irregularity under unit 1 and 2 [m].
    channels : dict of str to numpy.ndarray
        ``zb1, zb2`` [m], ``F1, F2`` [N], ``ac`` [m/s^2] and the plant outputs the
        controller measured, read after each tick.
    force : numpy.ndarray, (n, 2)
        Force the coils were commanded over each tick, units 1 and 2 [N] (after the
        current limit).
    current : numpy.ndarray, (n, 2)
        Current per coil [A].
    saturated : int
        Ticks on which a coil current hit its limit.
    controller : str
    direction : str
    params : RigParameters
    coils : CoilLimits
    """

    t: np.ndarray
    zg1: np.ndarray
    zg2: np.ndarray
    channels: dict
    force: np.ndarray
    current: np.ndarray
    saturated: int
    controller: str
    direction: str
    params: object
    coils: CoilLimits
    info: dict = field(default_factory=dict)

    def rms(self, name: str = "ac", start: float = 0.0) -> float:
        """R.m.s. of channel ``name`` over ``t >= start`` [s]."""
        x = self.channels[name][self.t >= start]
        return float(np.sqrt(np.mean(x ** 2)))

    def to_log(self, seed: int = 1, note: str = ""):
        """The run as a rig log with sensor noise and the actuator columns.

        Noise of :data:`~hldesign.rig.hil.NOISE_SIGMA` on the log channels (drawn as
        :func:`~hldesign.rig.hil.synthetic_log` draws it, from ``seed``; the
        controller read the noise-free outputs), and ``fa1, fa2`` [N], ``ia1, ia2``
        [A] the coils' force and current commands.

        Returns
        -------
        RigLog
        """
        from hldesign.rig.hil import NOISE_SIGMA, OUTPUTS
        from hldesign.rig.logs import RigLog

        rng = np.random.default_rng(seed + 7919)
        n = self.t.size
        noise = {c: rng.normal(0, NOISE_SIGMA[c], n) for c in ("F1", "F2")}
        out = {c: self.channels[c] + (noise[c] if c in noise else
                                      rng.normal(0, NOISE_SIGMA[c], n)) for c in OUTPUTS}
        rate = 1.0 / self.params.controller_period
        meta = {"format": "hldesign-rig-log 1", "direction": self.direction,
                "scale": f"{PHI:g}", "sample_rate_hz": f"{rate:g}",
                "speed_kmh_full_scale": "1000", "controller": self.controller, "note": note}
        optional = {"fa1": self.force[:, 0], "fa2": self.force[:, 1],
                    "ia1": self.current[:, 0], "ia2": self.current[:, 1]}
        return RigLog(t=self.t, zg1=self.zg1, zg2=self.zg2, direction=self.direction,
                      sample_rate_hz=rate, metadata=meta, scale=PHI,
                      speed_kmh_full_scale=1000.0, note=note, optional=optional, **out)


class _Controller:
    """One controller's step in the loop: ``step(meas) -> (force [N], current [A])``."""

    def __init__(self, step=None, stateful=False):
        self.fn = None if step is None else step.function
        self.p = None if step is None else step.parameter_values
        self.stateful = stateful
        self.xc = np.zeros(step.function.size1_in(0)) if stateful else None

    def __call__(self, meas):
        if self.fn is None:
            return np.zeros(2), np.zeros(2)
        if self.stateful:
            xc, f, i = self.fn(self.xc, meas, self.p)
            self.xc = np.asarray(xc).ravel()
        else:
            f, i = self.fn(meas, self.p)
        return np.asarray(f).ravel(), np.asarray(i).ravel()


def _controller(name, rig_params, direction, parameters, overrides, coils, full_scale, phi,
                weights, design):
    """``(_Controller, measured output names, info)`` of controller ``name``."""
    if name == "none":
        return _Controller(), [], {}
    if name == "skyhook":
        from hldesign.rig.actuators import build_active_rig

        rig = build_active_rig(parameters, direction, "skyhook", sampled=True,
                               rig_parameters=rig_params, overrides=overrides)
        step = skyhook_step_function(rig, coils)
        return _Controller(step), list(step.inputs[0][1]), {}
    if design is None:
        design = rig_lqg_design(rig_params, direction, full_scale, phi, weights)
    lqg = scale_lqg(design, phi, 1.0 / rig_params.controller_period)
    step = lqg_step_function(lqg, coils)
    return _Controller(step, stateful=True), lqg.measured, {"lqg": lqg, "step": step}


def _check_controller(controller: str, duration: float) -> None:
    if controller not in RIG_CONTROLLERS:
        raise ParameterError(f"controller = {controller!r}: use one of "
                             + ", ".join(RIG_CONTROLLERS))
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration = {duration!r} s must be finite and > 0")


def simulate_active_rig(controller: str = "lqg", direction: str = "vertical", *,
                        duration: float = 10.0, seed: int = 1, irregularity=None,
                        parameters="krri2021_reduced", rig_params=None,
                        full_scale="krri2021_full", phi: float = PHI, weights=None,
                        design=None, overrides=None, irregularity_gain: float = 1.0,
                        delayed: bool = True) -> ActiveRigRun:
    """Run the HIL rig with an active controller at its tick (see the module notes).

    Parameters
    ----------
    controller : {"none", "skyhook", "lqg"}
        ``"none"``: the coils stay off (the passive rig); ``"skyhook"``: the sampled
        law of ``parameters``; ``"lqg"``: the full-scale design carried to the rig.
    direction : {"vertical", "lateral"}
    duration : float
        Run length [s] (rig time).
    seed : int
        Seed of the irregularity (:func:`~hldesign.rig.hil.synthetic_irregularity`).
    irregularity : tuple of numpy.ndarray, optional
        ``(t, zg1, zg2)`` [s, m, m] at the controller period instead of the synthetic one.
    parameters : str or path or ParameterSet
        The rig's set (masses, springs, actuator and voice-coil data).
    rig_params : RigParameters, optional
        The rig's values (default from ``parameters``).
    full_scale : str or path or ParameterSet
        Set of the full-scale design the LQG controller is designed on.
    phi : float
        Length scale rig / full scale [-].
    weights : LQGWeights, optional
        LQG weights (default :class:`~hldesign.linear.lqg.LQGWeights`).
    design : LQGDesign, optional
        A full-scale design to use instead of designing one.
    overrides : Mapping[str, float], optional
        ``{"actuator.<field>": value}`` for the rig's actuators and coils.
    irregularity_gain : float
        Amplitude factor on the synthetic irregularity [-].
    delayed : bool
        The rear unit sees the front's irregularity 18 m (full scale) later.

    Returns
    -------
    ActiveRigRun
    """
    from hldesign.model.rig_loop import affine_loop
    from hldesign.rig.from_set import rig_parameters_from_set
    from hldesign.rig.hil import synthetic_irregularity

    _check_controller(controller, duration)
    if rig_params is None:
        rig_params = rig_parameters_from_set(parameters, direction)
    dt = rig_params.controller_period
    if irregularity is None:
        irregularity = synthetic_irregularity(direction, duration, seed, irregularity_gain,
                                              delayed=delayed, dt=dt)
    t, zg1, zg2 = (np.asarray(a, dtype=float) for a in irregularity)
    coils = coil_limits(parameters, direction, overrides)
    ctrl, measured, info = _controller(controller, rig_params, direction, parameters,
                                       overrides, coils, full_scale, phi, weights, design)
    rig = active_rig_plant(rig_params, direction, parameters, overrides)
    _check_stiffness(rig, rig.parameter_vector())
    names = ["zb1", "zb2", "F1", "F2", "ac", *measured]
    mats = affine_loop(rig, names)(rig.parameter_vector())
    Phi, Gam, Gn, Gw, d, C, Dw, y0 = (np.array(m, dtype=float) for m in mats)
    cmd_idx = [rig.exogenous_inputs.index(f"actuator_command_{direction}_{f}")
               for f in ("front", "rear")]
    Y, F, cur, sat = _run_loop((Phi, Gam, Gw, d.ravel(), C, Dw, y0.ravel()),
                               np.vstack([zg1, zg2]), ctrl, len(names) - len(measured),
                               cmd_idx, coils)
    return ActiveRigRun(t=t, zg1=zg1, zg2=zg2,
                        channels={n: Y[:, j] for j, n in enumerate(names)}, force=F,
                        current=cur, saturated=sat, controller=controller,
                        direction=direction, params=rig_params, coils=coils, info=info)


def _check_stiffness(rig, p) -> None:
    from hldesign.rig.hil import _check_stiffness as check

    check(rig, p, caller="simulate_active_rig")


def _run_loop(mats, U, ctrl, n_channels, cmd_idx, coils):
    """Tick by tick: read, command (held), advance the rig's affine loop one tick."""
    Phi, Gam, Gw, d, C, Dw, y0 = mats
    n = U.shape[1]
    x = np.zeros(Phi.shape[0])
    w = np.zeros(Gw.shape[1])
    y = y0.copy()                        # readings at the zero state, nothing commanded
    Y = np.empty((n, C.shape[0]))
    F, cur = np.zeros((n, 2)), np.zeros((n, 2))
    GU = (Gam @ U).T + d
    limit = coils.current_limit * (1.0 - 1e-12)
    for k in range(n):
        F[k], cur[k] = ctrl(y[n_channels:])
        w[cmd_idx] = F[k]
        x = Phi @ x + GU[k] + Gw @ w
        y = C @ x + Dw @ w + y0
        Y[k] = y
    sat = int(np.count_nonzero(np.any(np.abs(cur) >= limit, axis=1)))
    return Y, F, cur, sat


def full_scale_comfort(full_set, direction: str, t_full, zg_full, active=None, design=None):
    """Car-body acceleration [m/s^2] of the full-scale capsule model on a given input.

    The linearised model (:func:`hldesign.linear.linearize.linearize`) of
    :func:`~hldesign.model.build_capsule_model` on a rigid guideway, passive
    (``active=None``, no actuators) or with the continuous ``"skyhook"`` of the set or
    the LQG controller ``design`` (``"lqg"``), driven by the irregularity ``zg_full``
    ``(2, n)`` [m] under the front and rear frames, held over each step of ``t_full``
    [s] (zero-order hold, exact discretisation).

    Returns
    -------
    numpy.ndarray
        ``acc_carbody_<direction>`` (the car-body centre) at the end of each step.
    """
    import scipy.signal

    from hldesign.linear.linearize import linearize, rate_input
    from hldesign.model import build_capsule_model

    kw = {} if active is None else {"active": active}
    if active == "lqg":
        kw["controller"] = design
    model = build_capsule_model(full_set, layout=direction, guideway="rigid", **kw)
    irr = [f"irr_{direction}_front", f"irr_{direction}_rear"]
    rates = [rate_input(n) for n in irr if rate_input(n) in model.input_names]
    sysl = linearize(model, inputs=irr + rates, outputs=[f"acc_carbody_{direction}"])
    dt = float(t_full[1] - t_full[0])
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
        (np.asarray(sysl.A), np.asarray(sysl.B), np.asarray(sysl.C), np.asarray(sysl.D)),
        dt, method="zoh")
    U = np.vstack([zg_full, np.gradient(zg_full, dt, axis=1)[:len(rates)]])
    x = np.zeros(Ad.shape[0])
    out = np.empty(U.shape[1])
    BU = (Bd @ U).T
    for k in range(U.shape[1]):
        x = Ad @ x + BU[k]
        out[k] = (Cd @ x + Dd @ U[:, k]).item()
    return out
