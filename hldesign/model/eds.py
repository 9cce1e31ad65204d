"""SC-EDS magnet: the induced-current circuit model of levitation, guidance and drag.

A superconducting (SC) coil of constant current ``I_s`` moves at speed ``v`` over
a track of short-circuited coils (ladder / null-flux coils).  The mutual
inductance between the vehicle coil and a track loop at ``xi`` is the first
harmonic ``M(q) cos(k (xi - x))`` of the coil pitch (wavenumber ``k`` [1/m]), ``q``
the relative coordinate the force acts along.  Each track loop (inductance
``L``, resistance ``R``) obeys ``L di/dt + R i = -I_s dM/dt``.  Written as a
travelling wave ``i = Re[I(t) exp(j k (xi - x))]`` with a slowly varying complex
amplitude ``I`` in the vehicle frame (``d/dt exp(-j k x) = -j omega``,
``omega = k v``):

    L dI/dt = -(R - j omega L) I + I_s (j omega M(q) - M'(q) dq/dt).

The averages over one pitch give the force along ``q`` on the vehicle coil,
``F_q = 1/2 I_s M'(q) Re I``, the drag (power ``F_d v`` taken from the propulsion),
``F_d = 1/2 I_s k M(q) Im I``, the stored magnetic energy ``E = L |I|^2 / 4`` and the
ohmic loss ``P = R |I|^2 / 2``; they satisfy exactly

    dE/dt + P = F_d v - F_q dq/dt          (energy balance of the circuit).

**Levitation** (the coil rides above the track, air gap ``delta = delta0 + u``):
the field of a harmonic of wavenumber ``k`` decays as ``exp(-k z)``, so
``M = M0 exp(-k u)``.  With ``g = exp(-k u)``, the dimensionless current
``J = L I / (I_s M0)``, ``omega_c = R / L = k v_c`` (characteristic speed
``v_c = R / (L k)``) and ``F_c = k I_s^2 M0^2 / (2 L)`` [N]:

    dJ/dt = -(omega_c - j omega) J + j omega g + k g du/dt
    lift  F_z = -F_c g Re J,   drag  F_d = F_c g Im J,
    E = F_c |J|^2 / (2 k),     P = F_c omega_c |J|^2 / k.

In steady state ``J = j omega g / (omega_c - j omega)``:
``F_z = F_c g^2 v^2 / (v^2 + v_c^2)`` (the standard ``F_inf v^2 / (v^2 + v_c^2)``
with ``F_inf(delta) = F_c exp(-2 k u)``) and ``F_d = F_z v_c / v``.  The
linearised force ``dF_z = -K(s) du`` has the dynamic stiffness
(:func:`eds_dynamic_stiffness`)

    K(s) = F_c k g^2 [w^2 / (w^2 + w_c^2) + (s^2 + s w_c + w^2) / ((s + w_c)^2 + w^2)],

static stiffness ``K(0) = 2 k F_z`` and equivalent damping
``c = dK/ds(0) = F_c k g^2 w_c (w_c^2 - w^2) / (w_c^2 + w^2)^2``: **negative above
the characteristic speed** (the induced current lags the motion).

**Guidance** (null flux): the cross-connected null-flux coils of both side
walls link no flux at the centre, ``M = M1 y`` for a lateral offset ``y``.  With
``J_y = L I / (I_s M1)`` [m] and ``K_inf = I_s^2 M1^2 / (2 L)`` [N/m]:

    dJ_y/dt = -(omega_c - j omega) J_y + j omega y - dy/dt
    F_y = K_inf Re J_y,   drag F_dy = K_inf k y Im J_y,

steady state ``F_y = -K_inf v^2/(v^2 + v_c^2) y`` (a speed-dependent spring) and
drag ``K_inf v_c v / (v^2 + v_c^2) k y^2``.

At a varying speed ``v(t)`` the travelling-wave equations hold as written with
``omega(t) = k v(t)`` (``d/dt exp(-j k x(t)) = -j k v(t) exp(-j k x(t))``); in the
model the speed is the input :data:`SPEED_INPUT`, and the reference speed
:data:`RUN_SPEED` (a parameter) only fixes the equilibrium the coordinates start from.

Every function accepts floats, NumPy arrays or CasADi symbols.
"""

from __future__ import annotations

import math

__all__ = ["speed_factor", "eds_steady_lift", "eds_steady_drag", "eds_dynamic_stiffness",
           "eds_equivalent_damping", "eds_lift_constants", "eds_liftoff_speed",
           "wheel_force", "WHEEL_SMOOTHING", "RUN_SPEED", "SPEED_INPUT", "set_run_speed",
           "reference_inputs"]

#: Model parameter of an EDS model: the reference speed [m/s] whose equilibrium is the
#: zero state (the coordinates are deviations from it) and at which the model is
#: linearised.  ``simulate()`` sets it to the run's (largest) speed.
RUN_SPEED = "run.speed"

#: Model input of an EDS model: the speed v(t) [m/s] the circuits see (``omega = k v``),
#: filled by the input schedule from the speed profile at every stage.
SPEED_INPUT = "speed"

#: Smoothing length of the landing-wheel contact as a fraction of the nominal gap [-].
WHEEL_SMOOTHING = 0.002

#: ``exp(-a)`` is exactly 0 in double precision for every ``a`` at or beyond this [-]
#: (``exp(-745.14)`` rounds below half the smallest subnormal, 2**-1075).
_EXP_ZERO = 746.0


def _lib(x):
    try:
        import casadi as ca

        if isinstance(x, (ca.SX, ca.MX, ca.DM)):
            return ca
    except ImportError:  # pragma: no cover
        pass
    import numpy as np

    return np


def speed_factor(v, v_c):
    """``v^2 / (v^2 + v_c^2)`` [-]: share of the high-speed force reached at speed ``v`` [m/s]."""
    return v**2 / (v**2 + v_c**2)


def eds_lift_constants(static_load, stiffness, v_design, v_c):
    """``(F_c [N], k [1/m])`` of a levitation set that carries ``static_load`` [N] at the
    nominal gap at ``v_design`` [m/s] with the linearised (static) stiffness ``stiffness`` [N/m].

    ``K(0) = 2 k F_z`` gives ``k = stiffness / (2 static_load)``; ``F_c s(v_design) = static_load``.
    """
    return static_load / speed_factor(v_design, v_c), stiffness / (2.0 * static_load)


def eds_steady_lift(u, v, F_c, k, v_c):
    """Steady lift [N] at gap change ``u`` [m] (positive: gap opens) and speed ``v`` [m/s]."""
    lib = _lib(u)
    return F_c * lib.exp(-2.0 * k * u) * speed_factor(v, v_c)


def eds_steady_drag(u, v, F_c, k, v_c):
    """Steady magnetic drag [N]: ``F_z v_c / v`` = ``F_c g^2 v v_c / (v^2 + v_c^2)``."""
    lib = _lib(u)
    return F_c * lib.exp(-2.0 * k * u) * v * v_c / (v**2 + v_c**2)


def eds_dynamic_stiffness(s, u, v, F_c, k, v_c):
    """Dynamic stiffness ``K(s) = -dF_z/du`` [N/m] of the linearised levitation circuit.

    Parameters
    ----------
    s : complex or numpy.ndarray
        Laplace variable [1/s] (``1j * Omega`` for a frequency response).
    u : float
        Air-gap change from nominal at the operating point [m] (positive: open).
    v : float
        Speed [m/s].
    F_c : float
        Force constant [N] (:func:`eds_lift_constants`).
    k : float
        Wavenumber of the coil pitch [1/m].
    v_c : float
        Characteristic speed [m/s].

    Returns
    -------
    complex or numpy.ndarray
        ``F_c k g^2 [w^2/(w^2+w_c^2) + (s^2 + s w_c + w^2)/((s+w_c)^2 + w^2)]`` [N/m],
        ``g = exp(-k u)``, ``w = k v``, ``w_c = k v_c``.
    """
    import numpy as np

    g2 = np.exp(-2.0 * k * u)
    w, wc = k * v, k * v_c
    return F_c * k * g2 * (w**2 / (w**2 + wc**2)
                           + (s**2 + s * wc + w**2) / ((s + wc) ** 2 + w**2))


def eds_equivalent_damping(u, v, F_c, k, v_c):
    """``dK/ds`` at ``s = 0`` [N s/m]: ``F_c k g^2 w_c (w_c^2 - w^2) / (w_c^2 + w^2)^2``."""
    import numpy as np

    g2 = np.exp(-2.0 * k * u)
    w, wc = k * v, k * v_c
    return F_c * k * g2 * wc * (wc**2 - w**2) / (wc**2 + w**2) ** 2


def eds_liftoff_speed(static_load, F_c, k, v_c, wheel_opening):
    """Speed [m/s] at which the steady lift at the wheel-touch gap carries ``static_load``.

    Parameters
    ----------
    static_load : float
        Static load of the set [N].
    F_c, k, v_c : float
        Force constant [N], wavenumber [1/m], characteristic speed [m/s].
    wheel_opening : float
        ``wheel_gap - nominal_gap`` [m] (< 0).

    Returns
    -------
    float
        ``v_c sqrt(s / (1 - s))`` with ``s = F0 / (F_c exp(-2 k opening))`` [m/s]; ``inf``
        if the lift never carries the load.  Below it the capsule rests on its wheels.
    """
    s = static_load / (F_c * math.exp(-2.0 * k * wheel_opening))
    if s >= 1.0:
        return math.inf
    return v_c * math.sqrt(s / (1.0 - s))


def wheel_force(compression, compression_rate, stiffness, damping, smoothing):
    """Landing-wheel force [N] (upward on the frame): a unilateral spring-damper.

    ``stiffness * eps * softplus(c / eps) + damping * sigma(c / eps) * dc/dt`` with
    ``c`` the compression [m] (air gap below the wheel-touch gap), ``eps`` the
    smoothing length [m]; ``-> stiffness * c`` in contact, ``-> 0`` off it.

    Both use ``e = exp(-|x|)``, ``x = c / eps``: ``softplus(x) = max(x, 0) + log1p(e)``
    and the logistic ``sigma(x) = 1 / (1 + exp(-x)) = 0.5 (1 + tanh(x / 2))`` as
    ``1 / (1 + e)`` (``x >= 0``) or ``e / (1 + e)`` (``x < 0``): one exponential, no
    ``tanh`` (the two forms of ``sigma`` agree to rounding, a few 1e-16 relative).
    Symbolically, ``e`` is 0 without evaluating the exponential where it is exactly 0
    (``|x| >= 746``, far off the wheels), and ``max(x, 0)`` is a selection: the same
    numbers, without the library's slow underflow path (taken at every stage while the
    wheels are clear) and without a call of ``fmax``.
    """
    lib = _lib(compression)
    x = compression / smoothing
    if lib.__name__ == "casadi":
        ax = lib.fabs(x)
        live = ax < _EXP_ZERO
        e = lib.if_else(live, lib.exp(lib.if_else(live, -ax, 0.0)), 0.0)
        sigma = lib.if_else(x >= 0.0, 1.0, e) / (1.0 + e)
        softplus = lib.if_else(x > 0.0, x, 0.0) + lib.log1p(e)  # max(x, 0): no libm call
    else:
        e = lib.exp(-lib.abs(x))
        sigma = lib.where(x >= 0.0, 1.0, e) / (1.0 + e)
        softplus = lib.maximum(x, 0.0) + lib.log1p(e)
    return stiffness * smoothing * softplus + damping * sigma * compression_rate


def set_run_speed(model, p, speed, overrides=None):
    """Parameter vector ``p`` with ``run.speed`` set to ``speed`` [m/s] if the model has it.

    ``run.speed`` is the reference speed (:data:`RUN_SPEED`): the zero state is the
    equilibrium at it.  The speed the forces follow is the input :data:`SPEED_INPUT`.

    An explicit ``overrides["run.speed"]`` is kept.  Returns a copy when it changes ``p``.
    """
    if RUN_SPEED not in model.parameter_names or RUN_SPEED in (overrides or {}):
        return p
    import numpy as np

    p = np.array(p, dtype=float)
    p[model.parameter_index(RUN_SPEED)] = float(speed)
    return p


def reference_inputs(model, p, u=None):
    """Model inputs ``u`` (default zeros) with the speed input at the reference speed.

    Parameters
    ----------
    model : Model
        Any capsule model; without the :data:`SPEED_INPUT` input ``u`` is returned as is.
    p : numpy.ndarray
        Parameter vector; its :data:`RUN_SPEED` entry [m/s] is the speed used.
    u : numpy.ndarray, optional
        Inputs to start from (``model.nu`` entries; default zeros).

    Returns
    -------
    numpy.ndarray
        A copy of ``u`` whose speed input is ``p[run.speed]`` [m/s]: with all other
        inputs zero the zero state is the model's equilibrium.
    """
    import numpy as np

    u = np.zeros(model.nu) if u is None else np.array(u, dtype=float).reshape(-1)
    if SPEED_INPUT in model.input_names and RUN_SPEED in model.parameter_names:
        u[model.input_names.index(SPEED_INPUT)] = float(
            np.asarray(p, dtype=float).reshape(-1)[model.parameter_index(RUN_SPEED)])
    return u
