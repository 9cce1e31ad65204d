"""Step-size control: RK4 is stable only while |lambda| dt stays below ~2.8.

The fastest eigenvalue of the model's Jacobian at equilibrium (with the loads
at a representative position) bounds the step.  :func:`check_step` refuses a
step that would be unstable, naming the limit, and :func:`choose_step` picks a
step from the model's fastest mode and the shortest input wavelength.
:func:`check_accuracy` warns when an accepted step is stable but inaccurate:
RK4's amplification factor on an undamped mode ``i omega`` is
``|R(i y)|^2 = 1 - y^6 / 72 + y^8 / 576`` with ``y = omega dt``, so the fastest
mode loses ``1 - |R|^(2 pi / y)`` of its amplitude per period (0.13 % at ``y = 0.5``,
3.8 % at ``y = 1``, 60 % at ``y = 2``); a step near the stability limit changed a peak
gap by 4 % (1.880 vs 1.957 mm).
"""

from __future__ import annotations

import logging
import math

import casadi as ca
import numpy as np

from hldesign.errors import StepSizeError

__all__ = ["spectral_radius", "check_step", "check_accuracy", "choose_step",
           "rk4_period_loss", "RK4_STABILITY_LIMIT", "RK4_ACCURACY_LIMIT"]

log = logging.getLogger(__name__)

#: |lambda| dt below which RK4 is stable on the imaginary axis (2 sqrt 2 = 2.83) and on the
#: negative real axis (2.79); a margin is kept below it.
RK4_STABILITY_LIMIT = 2.5


def spectral_radius(model, p, u) -> float:
    """Largest eigenvalue magnitude [1/s] of ``d xdot / d x`` at ``x = 0``."""
    key = "jac_x"
    if key not in model._functions:
        model._functions[key] = ca.Function("jac_x", [model.x, model.u, model.p],
                                            [ca.jacobian(model.xdot, model.x)])
    A = np.asarray(model._functions[key](np.zeros(model.nx), u, p))
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def check_step(model, dt: float, rho: float) -> None:
    """Raise :class:`StepSizeError` if RK4 with step ``dt`` [s] is unstable for ``rho`` [1/s]."""
    if not (dt > 0 and math.isfinite(dt)):
        raise StepSizeError(f"time step dt = {dt!r} s must be a positive number")
    if rho * dt > RK4_STABILITY_LIMIT:
        raise StepSizeError(
            f"time step dt = {dt:g} s is unstable for RK4 on model {model.name!r}: its fastest "
            f"mode has |lambda| = {rho:.4g} 1/s, so dt must stay below "
            f"{RK4_STABILITY_LIMIT / rho:.3g} s (|lambda| dt < {RK4_STABILITY_LIMIT}); use a "
            f"smaller dt, fewer beam modes, or dt=None to choose it automatically"
        )


#: |lambda| dt above which an accepted RK4 step draws an accuracy warning: the fastest
#: mode then loses more than 3.8 % of its amplitude per period (:func:`rk4_period_loss`).
RK4_ACCURACY_LIMIT = 1.0


def rk4_period_loss(y: float) -> float:
    """Fraction of amplitude RK4 removes from an undamped mode per period, ``y = omega dt``."""
    if y <= 0:
        return 0.0
    r2 = 1.0 - y**6 / 72.0 + y**8 / 576.0
    return 1.0 - r2 ** (math.pi / y)


def check_accuracy(model, dt: float, rho: float) -> bool:
    """Warn (``logging``) if ``dt`` [s] is stable but inaccurate for ``rho`` [1/s].

    Returns
    -------
    bool
        True if a warning was issued (``rho dt > RK4_ACCURACY_LIMIT``).
    """
    y = rho * dt
    if y <= RK4_ACCURACY_LIMIT:
        return False
    log.warning(
        "time step dt = %.3g s is stable but inaccurate for RK4 on model %r: |lambda| dt = "
        "%.2f (> %.1f), the fastest mode (|lambda| = %.4g 1/s) loses %.1f %% of its amplitude "
        "per period; peak values may be off by several per cent. Use dt <= %.3g s "
        "(|lambda| dt <= 0.5, the automatic choice) for accurate results",
        dt, model.name, y, RK4_ACCURACY_LIMIT, rho, 100 * rk4_period_loss(y), 0.5 / rho)
    return True


def _nice_floor(x: float) -> float:
    e = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**e <= x * (1 + 1e-12):
            return m * 10**e
    return 10 ** (e - 1) * 5.0


def choose_step(rho: float, speed: float, shortest_wavelength: float | None,
                mode_wavelength: float | None, max_step: float = 1e-3,
                max_travel: float | None = None) -> float:
    """Pick ``dt`` [s]: ``|lambda| dt <= 0.5``, 10 steps per shortest input wavelength.

    Parameters
    ----------
    rho : float
        Spectral radius of the model [1/s].
    speed : float
        Vehicle speed [m/s].
    shortest_wavelength : float or None
        Shortest irregularity wavelength [m].
    mode_wavelength : float or None
        Shortest bending wavelength of the beam modes, ``2 L / n_modes`` [m]
        (the moving load's shape functions need ~20 steps per wavelength).
    max_step : float
        Upper bound [s].
    max_travel : float, optional
        Largest distance [m] the vehicle may move in one step (beam window slack).
    """
    dt = max_step
    if rho > 0:
        dt = min(dt, 0.5 / rho)
    if speed > 0 and shortest_wavelength:
        dt = min(dt, shortest_wavelength / (10.0 * speed))
    if speed > 0 and mode_wavelength:
        dt = min(dt, mode_wavelength / (20.0 * speed))
    if speed > 0 and max_travel:
        dt = min(dt, max_travel / speed)
    return _nice_floor(dt)
