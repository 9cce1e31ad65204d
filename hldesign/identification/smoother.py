"""State-space smoother for a measured platform displacement (position and velocity).

The platform displacement ``zb`` of a rig log is a noisy reading of a smooth
motion.  The car-body model of :mod:`hldesign.identification.carbody` needs the platform
position *and velocity*; differentiating the raw reading would multiply its
noise by ``2 / dt``.  This module models the motion as a triple integrator
driven by white jerk of intensity ``q`` [m^2/s^5], read with white noise of
variance ``r`` [m^2]:

``x = (z, v, a)``, ``x+ = A x + w``, ``y = z + e``.

The ratio ``q / r`` is chosen by maximum likelihood of the steady-state
Kalman innovations (``r`` concentrated out, a bounded 1-D search), then a
steady-state Rauch–Tung–Striebel pass returns the smoothed ``z, v`` and their
posterior standard deviations.  By the orthogonality of the conditional mean,
the smoothing error is uncorrelated with the smoothed signal, so using the
smoothed motion as the model input does not attenuate the estimates
(regression calibration); the error itself is left in the residuals and is
covered by the robust (HAC) intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.optimize import minimize_scalar
from scipy.signal import lfilter, ss2tf

__all__ = ["SmoothedMotion", "smooth_motion", "slice_motion"]


@dataclass
class SmoothedMotion:
    """Result of :func:`smooth_motion`.

    Attributes
    ----------
    z, v, a : numpy.ndarray
        Smoothed displacement [m], velocity [m/s] and acceleration [m/s^2].
    sigma_meas : float
        Estimated measurement noise standard deviation [m].
    sigma_z, sigma_v : float
        Steady-state posterior standard deviation of ``z`` [m] and ``v`` [m/s].
    jerk_intensity : float
        Estimated white-jerk intensity ``q / dt`` [m^2/s^5].
    ratio : float
        The ratio ``q / r`` used [1/s^5].
    """

    z: np.ndarray
    v: np.ndarray
    a: np.ndarray
    sigma_meas: float
    sigma_z: float
    sigma_v: float
    jerk_intensity: float
    ratio: float = 0.0


def slice_motion(m: SmoothedMotion, a: int, b: int) -> SmoothedMotion:
    """Samples ``a:b`` of a smoothed motion (same noise levels)."""
    return SmoothedMotion(z=m.z[a:b], v=m.v[a:b], a=m.a[a:b], sigma_meas=m.sigma_meas,
                          sigma_z=m.sigma_z, sigma_v=m.sigma_v,
                          jerk_intensity=m.jerk_intensity, ratio=m.ratio)


def _model(dt: float, lam: float):
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    # white jerk of unit intensity times lam, integrated over dt (r = 1 units)
    Q = lam * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6],
                        [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                        [dt**3 / 6, dt**2 / 2, dt]])
    C = np.array([[1.0, 0.0, 0.0]])
    return A, Q, C


def _steady(dt: float, lam: float):
    A, Q, C = _model(dt, lam)
    Pp = solve_discrete_are(A.T, C.T, Q, np.array([[1.0]]))  # predicted covariance (r = 1)
    S = float((C @ Pp @ C.T)[0, 0]) + 1.0
    K = Pp @ C.T / S  # filter gain
    return A, C, Pp, S, K


def _neg_loglik(loglam: float, y: np.ndarray, dt: float, skip: int) -> float:
    A, C, _, S, K = _steady(dt, math.exp(loglam))
    F = A - A @ K @ C
    b, a = ss2tf(F, A @ K, -C, np.array([[1.0]]))
    e = lfilter(b[0], a, y - y[0])[skip:]
    n = e.size
    r = float(e @ e) / (n * S)  # concentrated measurement variance
    return n * math.log(r * S)


def smooth_motion(y, dt: float, lam_bounds=(1e6, 1e18), lam: float | None = None,
                  ) -> SmoothedMotion:
    """Smooth a noisy displacement reading and estimate its velocity.

    Parameters
    ----------
    y : array_like
        Displacement readings at a constant period [m].
    dt : float
        Sample period [s].
    lam_bounds : (float, float)
        Search range of ``q / r`` [1/s^5].
    lam : float, optional
        Use this ``q / r`` instead of the maximum-likelihood one.

    Returns
    -------
    SmoothedMotion
    """
    y = np.asarray(y, float)
    skip = min(50, y.size // 10)
    if lam is None:
        res = minimize_scalar(_neg_loglik, bounds=tuple(math.log(b) for b in lam_bounds),
                              args=(y, dt, skip), method="bounded",
                              options={"xatol": 1e-3})
        lam = math.exp(res.x)
    A, C, Pp, S, K = _steady(dt, lam)
    # filter with the same steady-state gains, then RTS backwards (plain loops: 3 states)
    n = y.size
    y0 = y[0]
    yc = y - y0
    xf = np.empty((n, 3))
    e = np.empty(n)
    x = np.zeros(3)
    Kv = K[:, 0]
    for k in range(n):
        e[k] = yc[k] - x[0]
        xk = x + Kv * e[k]
        xf[k] = xk
        x = A @ xk
    Pf = Pp - K @ C @ Pp
    G = Pf @ A.T @ np.linalg.inv(Pp)
    d = xf - xf @ (G @ A).T  # xs_k = G xs_{k+1} + (xf_k - G A xf_k)
    xs = np.empty_like(xf)
    xs[-1] = xf[-1]
    GT = G.T
    for k in range(n - 2, -1, -1):
        xs[k] = xs[k + 1] @ GT + d[k]
    xs = xs.T
    # steady-state smoothed covariance: Ps = Pf + G (Ps - Pp) G^T  (fixed point)
    Ps = Pf.copy()
    for _ in range(2000):
        Pn = Pf + G @ (Ps - Pp) @ G.T
        if np.allclose(Pn, Ps, rtol=1e-10, atol=0):
            break
        Ps = Pn
    r = float(e[skip:] @ e[skip:]) / ((n - skip) * S)
    return SmoothedMotion(z=xs[0] + y0, v=xs[1], a=xs[2], sigma_meas=math.sqrt(r),
                          sigma_z=math.sqrt(r * Ps[0, 0]), sigma_v=math.sqrt(r * Ps[1, 1]),
                          jerk_intensity=lam * r, ratio=lam)
