"""Linearisation of a capsule model at its static equilibrium (exact CasADi Jacobians).

The model ``xdot = f(x, u, p)``, ``y = h(x, u, p)`` is linearised at the
static equilibrium ``(x0, u0)`` found by
:func:`hldesign.simulation.equilibrium.static_equilibrium`:

.. math::

    \\dot{\\Delta x} = A \\Delta x + B \\Delta u, \\qquad
    \\Delta y = C \\Delta x + D \\Delta u,

with ``A = df/dx``, ``B = df/du``, ``C = dh/dx``, ``D = dh/du`` evaluated
exactly by algorithmic differentiation.  The result is a
:class:`control.StateSpace` with named states (``model.state_names``),
inputs and outputs.

Flexible guideway
-----------------
A moving load makes the coupled vehicle-guideway system time-varying (the
shape-function inputs ``shape_<frame>_s<slot>_m<mode>`` change with the vehicle
position).  :func:`linearize` freezes them at ``position`` (car-body centre
[m]): the result is the coupled system *frozen* at that position, with the
beam modes of the spans in the window coupled to the magnets through the mode
shapes there; the shape-function inputs are not inputs of the linear system.
For the vehicle alone use ``guideway="rigid"``.

Irregularity inputs come in pairs, the irregularity ``r`` (``irr_vertical_<set>``)
and its rate ``rdot`` (``irr_vertical_rate_<set>``).  In the frequency domain
``rdot = s r``; see :func:`irregularity_system` (a proper state space for
outputs without direct ``rdot`` feed-through) and
:func:`hldesign.linear.frequency.irregularity_frequency_response`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from hldesign.errors import HLDesignError, ParameterError
from hldesign.errors import plain_value as _plain
from hldesign.simulation.equilibrium import static_equilibrium

__all__ = [
    "OperatingPoint",
    "operating_point",
    "linearize",
    "linear_matrices",
    "rate_input",
    "irregularity_system",
    "default_position",
]


@dataclass
class OperatingPoint:
    """The equilibrium a model is linearised at.

    Attributes
    ----------
    x, u, p : numpy.ndarray
        State, (frozen) inputs and parameters.
    position : float
        Car-body centre position [m] the loads are frozen at.
    """

    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    position: float


def default_position(model) -> float:
    """Default freeze position [m]: mid-guideway for a flexible guideway, 0 on a rigid one.

    On the flexible guideway the car-body centre is put at the middle of the
    guideway, i.e. over a support for an even number of spans.
    """
    if model.beam is None:
        return 0.0
    return 0.5 * model.beam.span_count * model.beam.span_length


def _with_speed(model, parameters, speed):
    """``parameters`` with the SC-EDS reference speed ``run.speed`` set to ``speed`` [m/s]."""
    from hldesign.model.eds import RUN_SPEED

    if speed is None or RUN_SPEED not in model.parameter_names:
        return parameters
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed >= 0):
        raise ParameterError(f"speed = {_plain(speed)} m/s must be a finite number >= 0")
    return {**(parameters or {}), RUN_SPEED: float(speed)}


def operating_point(model, position=None, parameters=None, speed=None) -> OperatingPoint:
    """Static equilibrium (loads frozen at ``position`` [m]).

    On the flexible guideway this includes the static sag of the spans under
    the vehicle weight; on a rigid guideway it is ``x = 0`` for linear magnets.
    An SC-EDS model is linearised at the speed ``speed`` [m/s] its circuits see
    (default: its reference speed, the parameter ``run.speed``, itself by default
    ``eds.design_speed``); other models ignore ``speed``.
    """
    parameters = _with_speed(model, parameters, speed)
    pos = default_position(model) if position is None else float(position)
    if not math.isfinite(pos):
        raise ParameterError(f"position = {_plain(position)} m must be a finite number")
    if model.beam is not None:
        length = model.beam.span_count * model.beam.span_length
        loads = [(pos + o - 0.5 * ln, pos + o + 0.5 * ln) for _, o, ln in model.load_points]
        if all(b <= 0.0 or a >= length for a, b in loads):
            raise ParameterError(
                f"position = {pos:g} m puts every load off the {length:g} m flexible guideway; "
                "choose a position on it or use guideway='rigid'")
    x0, u0 = static_equilibrium(model, pos, parameters)
    return OperatingPoint(x0, u0, model.parameter_vector(parameters), pos)


def _jacobian_function(model):
    key = "linear_jacobians"
    if key not in model._functions:
        y = ca.vertcat(*model.outputs.values())
        model._functions[key] = ca.Function(
            "linear_jacobians", [model.x, model.u, model.p],
            [ca.jacobian(model.xdot, model.x), ca.jacobian(model.xdot, model.u),
             ca.jacobian(y, model.x), ca.jacobian(y, model.u)])
    return model._functions[key]


def linear_matrices(model, op: OperatingPoint):
    """Full ``A, B, C, D`` (all inputs, all outputs) at ``op``."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in _jacobian_function(model)(op.x, op.u, op.p))
    return A, B, C, D


def _is_frozen(name: str) -> bool:
    from hldesign.model.eds import SPEED_INPUT

    return name.startswith("shape_") or name == SPEED_INPUT


def _select(names, wanted, what, model_name):
    if wanted is None:
        return None
    wanted = [wanted] if isinstance(wanted, str) else list(wanted)
    missing = [w for w in wanted if w not in names]
    if missing:
        raise ParameterError(
            f"model {model_name!r} has no {what} {', '.join(map(repr, missing))}; "
            f"its {what}s are: {', '.join(names)}")
    return wanted


def linearize(model, position=None, parameters=None, inputs=None, outputs=None, speed=None):
    """Linearise ``model`` at its static equilibrium.

    Parameters
    ----------
    model : Model
        From :func:`hldesign.model.build_capsule_model`.
    position : float, optional
        Car-body centre position [m] at which the moving-load shape functions are
        frozen (flexible guideway; default :func:`default_position`).  Irrelevant
        on a rigid guideway.
    parameters : dict, optional
        Parameter overrides ``{dotted name: value}`` (SI units).
    inputs : list of str, optional
        Inputs of the linear system (default: every model input except the
        frozen shape-function inputs, i.e. irregularities, their rates and
        the EMS gap references).
    outputs : list of str, optional
        Outputs (default: all model outputs except ``energy``).
    speed : float, optional
        Speed [m/s] of an SC-EDS model's operating point (its circuits'
        ``omega = k v``; sets ``run.speed``, default that parameter).  The speed
        input is not an input of the linear system.  Ignored by other models.

    Returns
    -------
    control.StateSpace
        Continuous-time system with ``states=model.state_names`` and the named
        inputs and outputs; deviation variables around the equilibrium.  The
        equilibrium is attached as ``sys.operating_point``
        (:class:`OperatingPoint`).
    """
    op = operating_point(model, position, parameters, speed)
    A, B, C, D = linear_matrices(model, op)
    in_names = [n for n in model.input_names if not _is_frozen(n)]
    in_names = _select(in_names, inputs, "input", model.name) or in_names
    out_names = [n for n in model.output_names if n != "energy"]
    out_names = _select(model.output_names, outputs, "output", model.name) or out_names
    iu = [model.input_names.index(n) for n in in_names]
    iy = [model.output_names.index(n) for n in out_names]
    sys = control.ss(A, B[:, iu], C[iy, :], D[np.ix_(iy, iu)], inputs=in_names,
                     outputs=out_names, states=list(model.state_names),
                     name=model.name.replace(".", "_"))
    sys.operating_point = op
    return sys


def rate_input(name: str) -> str | None:
    """Name of the rate input paired with irregularity input ``name`` (else None)."""
    for kind in ("vertical", "lateral"):
        if name.startswith(f"irr_{kind}_") and not name.startswith(f"irr_{kind}_rate_"):
            return name.replace(f"irr_{kind}_", f"irr_{kind}_rate_", 1)
    return None


def irregularity_system(sys, outputs=None, tol: float = 1e-12):
    """Proper state space from the irregularities ``r`` (rates eliminated) to ``outputs``.

    With ``xdot = A x + B_r r + B_rd rdot`` and ``y = C x + D_r r + D_rd rdot``,
    the state transformation ``z = x - B_rd r`` removes the rate:

    .. math::

        \\dot z = A z + (B_r + A B_{\\dot r}) r, \\qquad
        y = C z + (D_r + C B_{\\dot r}) r + D_{\\dot r} \\dot r .

    The result is proper (a plain state space in ``r``) for outputs with
    ``D_rd = 0`` - gaps, displacements and, with linear magnets, car-body
    accelerations - but not for outputs that feel ``rdot`` directly (gap
    rates, and accelerations of bodies attached to the track by a damper: their
    transfer function from ``r`` is improper).  For those use
    :func:`~hldesign.linear.frequency.irregularity_frequency_response`.

    Parameters
    ----------
    sys : control.StateSpace
        From :func:`linearize` (inputs must include the irregularities and their rates).
    outputs : list of str, optional
        Outputs to keep (default: all outputs of ``sys`` without direct rate feed-through).
    tol : float
        Relative threshold for "direct feed-through".

    Returns
    -------
    control.StateSpace
        Inputs ``irr_vertical_<set>`` / ``irr_lateral_<set>`` [m], states ``z``
        (named ``<state>~z``), the chosen outputs.

    Raises
    ------
    HLDesignError
        If a requested output has direct rate feed-through.
    """
    ins = list(sys.input_labels)
    pairs = [(n, rate_input(n)) for n in ins if rate_input(n) in ins]
    if not pairs:
        raise HLDesignError("the system has no irregularity inputs with their rates")
    A, B, C, D = (np.asarray(M) for M in (sys.A, sys.B, sys.C, sys.D))
    ir = [ins.index(a) for a, _ in pairs]
    ird = [ins.index(b) for _, b in pairs]
    Br, Brd, Dr, Drd = B[:, ir], B[:, ird], D[:, ir], D[:, ird]
    scale = 1.0 + np.max(np.abs(C @ Brd), axis=1, initial=0.0) + np.max(
        np.abs(Dr), axis=1, initial=0.0)
    improper = np.max(np.abs(Drd), axis=1, initial=0.0) > tol * scale
    names = list(sys.output_labels)
    if outputs is None:
        keep = [i for i in range(len(names)) if not improper[i]]
    else:
        outputs = [outputs] if isinstance(outputs, str) else list(outputs)
        bad = [o for o in outputs if o in names and improper[names.index(o)]]
        missing = [o for o in outputs if o not in names]
        if missing:
            raise ParameterError(f"the system has no output(s) {missing}")
        if bad:
            raise HLDesignError(
                f"output(s) {bad} depend directly on the irregularity rate: their transfer "
                "function from the irregularity is improper; use "
                "irregularity_frequency_response instead")
        keep = [names.index(o) for o in outputs]
    Az = A
    Bz = Br + A @ Brd
    Cz = C[keep, :]
    Dz = Dr[keep, :] + C[keep, :] @ Brd
    return control.ss(Az, Bz, Cz, Dz, inputs=[a for a, _ in pairs],
                      outputs=[names[i] for i in keep],
                      states=[f"{s}~z" for s in sys.state_labels], name=f"{sys.name}~irr")
