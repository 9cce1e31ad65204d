"""Car-body + secondary model driven by the measured platform motion.

The car body (bounce and pitch, or sway and yaw) rides on the two secondary
units at ``+-unit_offset``; the bottom of each unit moves with the platform.
Driving this *physical* part of the rig with the measured platform
displacement (smoothed by :func:`hldesign.identification.smoother.smooth_motion`, which
also gives its velocity) removes everything the platform, its servo tuning,
the delays, the controller rate and the fed-back load-cell noise do: they
only shape the input, which is measured.  The model is continuous-time
physics, discretised exactly:

* between two samples the platform motion is the cubic Hermite interpolant of
  the smoothed position and velocity at both ends, and the car-body response
  to that input is the matrix exponential of the augmented (car body +
  input polynomial) system — exact for the interpolated input at any sample
  rate (no integrator of the example generator);
* bounce and pitch decouple (units symmetric about the centre), each a
  base-excited oscillator ``m_e x'' = -2 (k (x - u) + c (x' - u'))`` with
  ``m_e = m_carbody`` (bounce) or the plate inertia / ``unit_offset**2``
  (pitch);
* outputs: load-cell forces ``F_i = loadcell_gain * (k (z_i - zb_i) +
  c (v_i - vb_i)) + offset_i`` and car-body acceleration ``ac = -(F1 + F2)
  / m_carbody + offset_ac`` (true forces), ``z_i = z_c +- a theta``.

Optional smooth Coulomb friction ``friction_secondary * tanh(v_rel / v0)`` in
each unit makes the model nonlinear; it is then integrated by RK4 on four
substeps per sample with the same Hermite input (compiled with numba on first
use; see :func:`simulate`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

__all__ = ["FRICTION_VELOCITY", "CarBodyInput", "simulate", "hermite_discretisation"]

#: Velocity scale of the smooth Coulomb friction ``tanh(v / v0)`` [m/s].
FRICTION_VELOCITY = 1e-4


class CarBodyInput:
    """Smoothed platform motion of one log in bounce/pitch coordinates.

    Parameters
    ----------
    z1, v1, z2, v2 : numpy.ndarray
        Smoothed platform displacement [m] and velocity [m/s] under units 1, 2.
    dt : float
        Sample period [s].
    a : float
        Unit offset from the car-body centre [m].
    """

    def __init__(self, z1, v1, z2, v2, dt: float, a: float):
        self.z = np.vstack([z1, z2])
        self.v = np.vstack([v1, v2])
        self.dt = float(dt)
        self.a = float(a)
        self.us = 0.5 * (self.z[0] + self.z[1])
        self.vs = 0.5 * (self.v[0] + self.v[1])
        self.ud = (self.z[0] - self.z[1]) / (2 * a)
        self.vd = (self.v[0] - self.v[1]) / (2 * a)
        self.n = self.z.shape[1]


def hermite_discretisation(kappa_k: float, kappa_c: float, dt: float):
    """Exact one-sample map of ``x'' = -kappa_k (x - u) - kappa_c (x' - u')``.

    ``u`` is the cubic Hermite interpolant of ``(u_k, u'_k, u_k+1, u'_k+1)``.

    Returns
    -------
    Ad : numpy.ndarray, (2, 2)
        Transition of ``(x, x')``.
    B0, B1 : numpy.ndarray, (2, 2)
        Input matrices of ``(u_k, u'_k)`` and ``(u_k+1, u'_k+1)``.
    """
    # augmented state (x, x', u, u', u'', u''') with u''' constant on the interval
    M = np.zeros((6, 6))
    M[0, 1] = 1.0
    M[1, 0] = -kappa_k
    M[1, 1] = -kappa_c
    M[1, 2] = kappa_k
    M[1, 3] = kappa_c
    M[2, 3] = 1.0
    M[3, 4] = 1.0
    M[4, 5] = 1.0
    # balance: states (x, h x', u, h u', h^2 u'', h^3 u''') make every entry O(1)
    S = np.array([1.0, dt, 1.0, dt, dt**2, dt**3])
    E = _expm((M * dt) * S[:, None] / S[None, :]) / S[:, None] * S[None, :]
    h = dt
    # (u, u', u'', u''') at the interval start from the Hermite data
    T = np.array([[1.0, 0.0, 0.0, 0.0],
                  [0.0, 1.0, 0.0, 0.0],
                  [-6 / h**2, -4 / h, 6 / h**2, -2 / h],
                  [12 / h**3, 6 / h**2, -12 / h**3, 6 / h**2]])
    Bu = E[:2, 2:] @ T
    return E[:2, :2], Bu[:, :2], Bu[:, 2:]


def _expm(M: np.ndarray, order: int = 14) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices).

    Agrees with :func:`scipy.linalg.expm` to rounding for the 6 x 6 augmented
    matrices used here (tested); avoids its overhead in the fit's inner loop.
    """
    nrm = float(np.max(np.sum(np.abs(M), axis=1)))
    sq = max(0, int(math.ceil(math.log2(nrm / 0.25)))) if nrm > 0.25 else 0
    A = M / (2.0**sq)
    E = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for k in range(1, order + 1):
        term = term @ A / k
        E = E + term
    for _ in range(sq):
        E = E @ E
    return E


def _linear_response(Ad, B0, B1, u, v):
    """Forced response (from rest) of ``x_k+1 = Ad x_k + B0 w_k + B1 w_k+1``."""
    w = np.vstack([u, v])
    drive = np.zeros((2, u.size))
    drive[:, 1:] = B0 @ w[:, :-1] + B1 @ w[:, 1:]
    # x_k = sum_m Ad^(k-m) drive_m: a 2-state filter, exact via its transfer function
    a11, a12, a21, a22 = Ad[0, 0], Ad[0, 1], Ad[1, 0], Ad[1, 1]
    den = [1.0, -(a11 + a22), a11 * a22 - a12 * a21]
    x = lfilter([1.0, -a22], den, drive[0]) + lfilter([0.0, a12], den, drive[1])
    xd = lfilter([0.0, a21], den, drive[0]) + lfilter([1.0, -a11], den, drive[1])
    return x, xd


def _free_response(Ad, n):
    """``out[:, :, k] = Ad^k`` for ``k < n`` (eigen-decomposition)."""
    # (I - Ad z^-1)^-1 = [[1 - a22 z^-1, a12 z^-1], [a21 z^-1, 1 - a11 z^-1]] / det
    a11, a12, a21, a22 = Ad[0, 0], Ad[0, 1], Ad[1, 0], Ad[1, 1]
    den = [1.0, -(a11 + a22), a11 * a22 - a12 * a21]
    imp = np.zeros(n)
    imp[0] = 1.0
    out = np.empty((2, 2, n))
    out[0, 0] = lfilter([1.0, -a22], den, imp)
    out[0, 1] = lfilter([0.0, a12], den, imp)
    out[1, 0] = lfilter([0.0, a21], den, imp)
    out[1, 1] = lfilter([1.0, -a11], den, imp)
    return out


def simulate(inp: CarBodyInput, m_carbody: float, inertia: float, k: float, c: float,
             friction: float = 0.0, x0=None, with_basis: bool = False,
             with_dv: bool = False, friction_velocity: float = FRICTION_VELOCITY):
    """True suspension forces ``Fs (2, n)`` [N] for the platform motion ``inp``.

    Parameters
    ----------
    inp : CarBodyInput
    m_carbody, inertia : float
        Car-body mass [kg] and pitch/yaw inertia [kg m^2].
    k, c : float
        Secondary stiffness [N/m] and damping [N s/m] of each unit.
    friction : float
        Smooth Coulomb friction level of each unit [N] (0: linear model).
    x0 : array_like, optional
        Initial ``(z_c, v_c, theta, omega)`` (default rest).
    with_basis : bool
        Also return ``basis (2, n, 4)``: the forces' response to a unit
        initial state (linear model only).
    with_dv : bool
        Return ``(Fs, dv)`` with the relative velocity across each unit
        ``dv (2, n)`` [m/s] instead.
    friction_velocity : float
        Velocity scale ``v0`` of the smooth friction ``friction * tanh(v_rel / v0)``
        [m/s].

    Returns
    -------
    Fs : numpy.ndarray, (2, n)
    basis : numpy.ndarray, (2, n, 4), only with ``with_basis``
    """
    if friction > 0:
        Fs, dv = _simulate_friction(inp, m_carbody, inertia, k, c, friction, x0,
                                    friction_velocity=friction_velocity)
        return (Fs, dv) if with_dv else Fs
    a = inp.a
    n = inp.n
    me_b = m_carbody / 2.0
    me_p = inertia / (2.0 * a * a)
    Ab, B0b, B1b = hermite_discretisation(k / me_b, c / me_b, inp.dt)
    Ap, B0p, B1p = hermite_discretisation(k / me_p, c / me_p, inp.dt)
    zc, vc = _linear_response(Ab, B0b, B1b, inp.us, inp.vs)
    th, om = _linear_response(Ap, B0p, B1p, inp.ud, inp.vd)
    x0 = np.zeros(4) if x0 is None else np.asarray(x0, float)
    need_free = with_basis or np.any(x0 != 0)
    if need_free:
        Pb = _free_response(Ab, n)  # 2 x 2 x n
        Pp = _free_response(Ap, n)
        zc = zc + Pb[0, 0] * x0[0] + Pb[0, 1] * x0[1]
        vc = vc + Pb[1, 0] * x0[0] + Pb[1, 1] * x0[1]
        th = th + Pp[0, 0] * x0[2] + Pp[0, 1] * x0[3]
        om = om + Pp[1, 0] * x0[2] + Pp[1, 1] * x0[3]
    Fs = np.empty((2, n))
    dv = np.empty((2, n))
    for i, s in enumerate((1.0, -1.0)):
        dv[i] = vc + s * a * om - inp.v[i]
        Fs[i] = k * (zc + s * a * th - inp.z[i]) + c * dv[i]
    if with_dv:
        return Fs, dv
    if not with_basis:
        return Fs
    basis = np.zeros((2, n, 4))
    for i, s in enumerate((1.0, -1.0)):
        basis[i, :, 0] = k * Pb[0, 0] + c * Pb[1, 0]
        basis[i, :, 1] = k * Pb[0, 1] + c * Pb[1, 1]
        basis[i, :, 2] = s * a * (k * Pp[0, 0] + c * Pp[1, 0])
        basis[i, :, 3] = s * a * (k * Pp[0, 1] + c * Pp[1, 1])
    return Fs, basis


def _hermite_eval(z0, v0, z1, v1, h, tau):
    """Cubic Hermite position and velocity at ``tau`` in ``[0, h]``."""
    s = tau / h
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    z = h00 * z0 + h10 * h * v0 + h01 * z1 + h11 * h * v1
    d00 = (6 * s**2 - 6 * s) / h
    d10 = 3 * s**2 - 4 * s + 1
    d01 = (-6 * s**2 + 6 * s) / h
    d11 = 3 * s**2 - 2 * s
    v = d00 * z0 + d10 * v0 + d01 * z1 + d11 * v1
    return z, v


def _friction_kernel():
    """Compiled (numba) RK4 of the car body with smooth Coulomb friction."""
    return _kernels().friction_run


def _kernels():
    """:mod:`hldesign.identification.friction_kernels` (numba), with a clear error without numba."""
    try:
        from hldesign.identification import friction_kernels
    except ImportError:
        from hldesign.errors import ParameterError

        raise ParameterError("friction_secondary needs numba, not installed: install "
                             "hldesign[rig] (pip install 'hldesign[rig]')") from None
    return friction_kernels


def _simulate_friction(inp, m_carbody, inertia, k, c, friction, x0, substeps: int = 4,
                       friction_velocity: float = FRICTION_VELOCITY):
    """RK4 (``substeps`` per sample, Hermite input) of the car body with smooth Coulomb
    friction ``friction * tanh(v_rel / friction_velocity)`` in each unit (compiled).

    Returns the forces ``Fs (2, n)`` [N] and relative velocities ``dv (2, n)`` [m/s]."""
    run = _friction_kernel()
    x = np.zeros(4) if x0 is None else np.asarray(x0, float)
    return run(np.ascontiguousarray(inp.z), np.ascontiguousarray(inp.v), inp.dt, inp.a,
               float(m_carbody), float(inertia), float(k), float(c), float(friction),
               float(friction_velocity), x, int(substeps))


#: Directions of :func:`simulate_friction_sensitivity`: ``k, c, friction`` then ``x0[0..3]``.
SENSITIVITY_DIRECTIONS = ("k_secondary", "c_secondary", "friction_secondary",
                          "z_c", "v_c", "theta", "omega")


def _sensitivity_kernel():
    """Compiled RK4 of the friction model together with its forward sensitivities."""
    return _kernels().sensitivity_run


def simulate_friction_sensitivity(inp: CarBodyInput, m_carbody: float, inertia: float,
                                  k: float, c: float, friction: float, x0=None,
                                  substeps: int = 4,
                                  friction_velocity: float = FRICTION_VELOCITY):
    """Forces of the friction model and their exact derivatives (forward sensitivities).

    The same RK4 scheme as :func:`simulate` with ``friction > 0``, applied to the
    state and its tangent, so the derivatives are those of the discrete map
    (exact, no finite differences).

    Returns
    -------
    Fs : numpy.ndarray, (2, n)
        True unit forces [N].
    dFs : numpy.ndarray, (2, n, 7)
        Their derivatives along :data:`SENSITIVITY_DIRECTIONS` (``k`` [N/m],
        ``c`` [N s/m], ``friction`` [N], then the initial state ``z_c, v_c,
        theta, omega``).
    """
    run = _sensitivity_kernel()
    x = np.zeros(4) if x0 is None else np.asarray(x0, float)
    p = np.array([inp.a, k, c, friction, friction_velocity, m_carbody, inertia], float)
    return run(np.ascontiguousarray(inp.z), np.ascontiguousarray(inp.v), inp.dt, p, x,
               int(substeps))


def plate_inertia(m_carbody: float, length: float) -> float:
    """Pitch/yaw inertia of a uniform plate ``m L^2 / 12`` [kg m^2]."""
    return m_carbody * length * length / 12.0


_ = math
