"""Stochastic state-space model of one car-body mode on a digitally commanded platform.

The model layer of the prediction-error fit (:mod:`hldesign.identification.carbody_pem`).  One
decoupled mode of the car body (bounce or pitch for a vertical log, sway or yaw for a
lateral one) rides on the secondary units; the bottom of the units is the platform,
which follows the controller's command.  The controller updates the command every
``T_c = h / D`` (``h`` the log's sample period, ``D`` the decimation from the
controller rate) and *holds* it in between; the platform follows the held command as
a second-order servo.  The command itself samples a smooth random motion (the
virtual bogie), modelled as a triple integrator driven by white jerk.  Continuous
state (8):

``X = (x, x', u, u', c, s, s', s'')``

* car body: ``x'' = -kappa_k (x - u) - kappa_c (x' - u')`` (exact physics, no
  integrator of a log generator);
* platform: ``u'' = omega^2 (c - u) - 2 zeta omega u'``;
* held command ``c' = 0``, reset ``c <- s`` at every controller tick;
* bogie motion ``s''' = w + w_a'``: white jerk ``w`` of intensity ``q`` [unit^2/s^5]
  plus white acceleration ``w_a`` of intensity ``q_a`` [unit^2/s^3] (the controller
  integrates the *noisy* measured force, so the bogie acceleration carries white noise).

The ticks fall at ``phi * T_c + i T_c`` (``0 <= phi < 1``, ``i = 0 .. D-1``) within
each sample interval (``phi`` the unknown phase between the logger's sampling and the
command updates, delays included).  A held command gives the platform an acceleration
jump at every tick, so its displacement is only once differentiable there: no smooth
reconstruction of the platform velocity from the displacement samples is unbiased at
the sample instants (docs/identification.md, "Known limitations"), while this model
is exact for it.  :func:`mode_transition` returns the exact discrete transition and
process-noise covariance over one sample interval (matrix exponentials and Van Loan's
integral per sub-interval, the reset between them); :func:`innovations` runs the
steady-state Kalman predictor.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from hldesign.identification.friction_kernels import _jit

__all__ = ["N_STATES", "mode_transition", "steady_predictor", "innovations"]

#: Number of states of one mode.
N_STATES = 8
_JERK = 7  # index of s'' (driven by the white jerk)
_ACC = 6  # index of s' (driven by the white acceleration)
#: Leak of the commanded-motion integrators [1/s] (0.05 Hz: far below the car-body band).
#: It makes every state stable, so the Riccati equation is well posed even where the data
#: drive an intensity to ~0 (e.g. the pitch of a log with the same irregularity on both
#: platforms: "symplectic pencil has eigenvalues too close to the unit circle").
LEAK = 2 * math.pi * 0.05


def _continuous(kappa_k: float, kappa_c: float, omega: float, zeta: float) -> np.ndarray:
    A = np.zeros((N_STATES, N_STATES))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1], A[1, 2], A[1, 3] = -kappa_k, -kappa_c, kappa_k, kappa_c
    A[2, 3] = 1.0
    A[3, 2], A[3, 3], A[3, 4] = -omega * omega, -2.0 * zeta * omega, omega * omega
    A[5, 6] = 1.0
    A[6, 7] = 1.0
    for i in (5, 6, 7):
        A[i, i] = -LEAK
    return A


def _van_loan(A: np.ndarray, q: float, qa: float, dt: float):
    """Exact ``(Phi, Qd)`` of ``X' = A X + e_jerk w + e_acc w_a`` over ``dt``."""
    n = N_STATES
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[_JERK, n + _JERK] = q
    M[_ACC, n + _ACC] = qa
    M[n:, n:] = A.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def mode_transition(kappa_k: float, kappa_c: float, omega: float, zeta: float, q: float,
                    qa: float, h: float, D: int, phi: float):
    """Exact one-sample transition of the mode with the held command.

    Parameters
    ----------
    kappa_k, kappa_c : float
        Stiffness and damping of the mode per unit modal mass [1/s^2], [1/s].
    omega, zeta : float
        Platform servo natural frequency [rad/s] and damping ratio [-].
    q, qa : float
        White-jerk [unit^2/s^5] and white-acceleration [unit^2/s^3] intensities of the
        commanded motion.
    h : float
        Sample period of the log [s].
    D : int
        Controller ticks per sample (``controller_rate_hz / sample_rate_hz``).
    phi : float
        Phase of the first tick in the interval, as a fraction of ``h / D`` (taken
        modulo 1).

    Returns
    -------
    Phi, Q : numpy.ndarray, (8, 8)
        State transition and process-noise covariance from one sample to the next.
    """
    A = _continuous(kappa_k, kappa_c, omega, zeta)
    T = h / D
    first = (phi % 1.0) * T
    reset = np.eye(N_STATES)
    reset[4, 4], reset[4, 5] = 0.0, 1.0
    spans = [first] + [T] * (D - 1) + [h - first - (D - 1) * T]
    Phi = np.eye(N_STATES)
    Q = np.zeros((N_STATES, N_STATES))
    for i, d in enumerate(spans):
        if d > 1e-15 * h:
            Ad, Qd = _van_loan(A, q, qa, d)
            Phi = Ad @ Phi
            Q = Ad @ Q @ Ad.T + Qd
        if i < D:
            Phi = reset @ Phi
            Q = reset @ Q @ reset.T
    return Phi, 0.5 * (Q + Q.T)


def steady_predictor(Phi: np.ndarray, Q: np.ndarray, C: np.ndarray, R: np.ndarray):
    """Steady-state Kalman predictor gain and innovation covariance.

    Parameters
    ----------
    Phi, Q : numpy.ndarray
        Transition and process-noise covariance (from :func:`mode_transition`).
    C : numpy.ndarray, (m, 8)
        Measurement matrix.
    R : numpy.ndarray, (m, m)
        Measurement-noise covariance.

    Returns
    -------
    PhiK : numpy.ndarray, (8, m)
        ``Phi K``: the gain of the one-step predictor ``x+ = Phi x + Phi K e``.
    S : numpy.ndarray, (m, m)
        Innovation covariance.
    """
    # a tiny floor keeps the Riccati equation well posed for the deterministic car body
    floor = 1e-30 * max(float(np.max(np.abs(np.diag(Q)))), 1e-300)
    P = solve_discrete_are(Phi.T, C.T, Q + floor * np.eye(N_STATES), R)
    S = C @ P @ C.T + R
    K = P @ C.T @ np.linalg.inv(S)
    return Phi @ K, 0.5 * (S + S.T)


@_jit
def _innovations(y, Phi, PhiK, C, d, out):
    n, m = y.shape
    ns = Phi.shape[0]
    x = np.zeros(ns)
    xn = np.zeros(ns)
    for k in range(n):
        for i in range(m):
            s = d[i]
            for j in range(ns):
                s += C[i, j] * x[j]
            out[k, i] = y[k, i] - s
        for i in range(ns):
            s = 0.0
            for j in range(ns):
                s += Phi[i, j] * x[j]
            for j in range(m):
                s += PhiK[i, j] * out[k, j]
            xn[i] = s
        for i in range(ns):
            x[i] = xn[i]


def innovations(y: np.ndarray, Phi: np.ndarray, PhiK: np.ndarray, C: np.ndarray,
                d: np.ndarray) -> np.ndarray:
    """One-step prediction errors of the steady-state predictor (state starts at rest).

    Parameters
    ----------
    y : numpy.ndarray, (n, m)
        Measurements (rows: samples).
    Phi, PhiK, C : numpy.ndarray
        Transition, predictor gain and measurement matrix.
    d : numpy.ndarray, (m,)
        Measurement offsets.

    Returns
    -------
    numpy.ndarray, (n, m)
    """
    out = np.empty(y.shape)
    _innovations(np.ascontiguousarray(y, float), np.ascontiguousarray(Phi),
                 np.ascontiguousarray(PhiK), np.ascontiguousarray(C),
                 np.ascontiguousarray(d, float), out)
    return out


def gaussian_nll(e: np.ndarray, S: np.ndarray) -> float:
    """``0.5 * sum(e_k' S^-1 e_k + log det S)`` (constant dropped)."""
    Si = np.linalg.inv(S)
    sign, logdet = np.linalg.slogdet(S)
    if sign <= 0:
        return math.inf
    return 0.5 * (float(np.einsum("ki,ij,kj->", e, Si, e)) + e.shape[0] * logdet)
