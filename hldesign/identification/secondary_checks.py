"""Is the secondary determined by the data?  Motion, plausibility and physical bounds.

A car-body fit estimates ``c_secondary`` and ``k_secondary`` from the force
that the relative motion across each secondary unit produces.  When the
units barely move relative to the platform (a friction-locked or blocked
joint: the car body rides rigidly), that motion is below what the measured
platform motion resolves and the data say nothing about ``c`` and ``k``:
any fit then returns arbitrary, often huge values, sometimes with residuals
that look fine.  The tests here fail for that reason:

* :func:`secondary_motion` — the r.m.s. relative velocity across the units
  of the fitted model against the posterior standard deviation of the
  smoothed platform velocity (its resolution) and against the friction
  velocity scale ``FRICTION_VELOCITY`` (below it smooth Coulomb friction
  acts as a viscous damper ``friction / v0`` and cannot be told from ``c``);
* :func:`plausibility` — the fitted stiffness against the rig's design
  stiffness (parameter set ``krri2021_reduced``), as the static deflection
  ``m_carbody g / (2 k)``, and the bounce damping ratio
  ``c / sqrt(2 k m_carbody)``;
* :func:`physical_bounds` — the interval reported for a parameter the data
  do not determine: the credible range of the rig, not a number the fit made.
"""

from __future__ import annotations

import math

import numpy as np

from hldesign.identification.carbody import FRICTION_VELOCITY, CarBodyInput, simulate

__all__ = ["MOTION_LIMIT", "STIFFNESS_FACTOR", "ZETA_LIMIT", "ZETA_MAX", "physical_bounds",
           "plausibility", "secondary_motion"]

#: Smallest accepted r.m.s. relative velocity across the units, in units of the
#: posterior standard deviation of the smoothed platform velocity [-].
MOTION_LIMIT = 2.0
#: Fitted stiffness accepted within ``[1 / f, f]`` times the design stiffness [-].
STIFFNESS_FACTOR = 5.0
#: Fitted bounce damping ratio ``c / sqrt(2 k m_carbody)`` above which a fit is suspected
#: of friction absorbed into c [-]: it is probed with a friction refit and flagged only if
#: that fit finds friction (an overdamped rubber secondary, e.g. 1.07 or 1.2, is real);
#: without friction its k is not identified (the damper masks the spring: the fitted k of
#: a heavily damped rig reads high, so a true ratio of 1.07 is fitted at ~1.0; hence 0.9).
ZETA_LIMIT = 0.9
#: Largest credible bounce damping ratio [-]: beyond it c is not a damper's.
ZETA_MAX = 2.0


def physical_bounds(k_design: float, m_carbody: float, gravity: float) -> dict:
    """Credible range of each secondary parameter of the rig.

    ``k_secondary`` within :data:`STIFFNESS_FACTOR` of the design value (static
    deflection within that factor of the design deflection); ``c_secondary`` from
    0 to a bounce damping ratio :data:`ZETA_MAX` at the stiffest credible
    ``k``; ``friction_secondary`` from 0 to the weight each unit carries
    ``m_carbody g / 2`` [N].

    Returns
    -------
    dict of str to (float, float)
    """
    k_hi = STIFFNESS_FACTOR * k_design
    return {"k_secondary": (k_design / STIFFNESS_FACTOR, k_hi),
            "c_secondary": (0.0, ZETA_MAX * math.sqrt(2.0 * k_hi * m_carbody)),
            "friction_secondary": (0.0, 0.5 * m_carbody * gravity)}


def secondary_motion(motion, nuisance, values: dict, dt_list, unit_offset: float,
                     length: float) -> dict:
    """Relative motion across the secondary units of a fitted car-body model.

    Parameters
    ----------
    motion : list of (SmoothedMotion, SmoothedMotion)
        Smoothed platform motion per log (``fit.motion``).
    nuisance : list of dict
        Per log ``{"initial_state": ...}`` of the fit.
    values : dict
        Fitted ``m_carbody, k_secondary, c_secondary`` and ``friction_secondary``.
    dt_list : list of float
        Sample period of each log [s].
    unit_offset, length : float
        Geometry [m].

    Returns
    -------
    dict
        ``dv_rms`` [m/s] (all logs, both units), ``velocity_resolution`` [m/s] (the
        largest posterior standard deviation of a smoothed platform velocity),
        ``ratio_resolution = dv_rms / velocity_resolution``, ``ratio_friction =
        dv_rms / FRICTION_VELOCITY``, ``ok`` (``ratio_resolution >= MOTION_LIMIT``),
        ``c_effective`` [N s/m]: the mean local damping ``c + friction sech^2(dv / v0) / v0``.
    """
    m = values["m_carbody"]
    sq, cnt, res, sech2 = 0.0, 0, 0.0, 0.0
    fr = values.get("friction_secondary", 0.0)
    for (s1, s2), nu, dt in zip(motion, nuisance, dt_list, strict=True):
        inp = CarBodyInput(s1.z, s1.v, s2.z, s2.v, dt, unit_offset)
        _, dv = simulate(inp, m, m * length**2 / 12.0, values["k_secondary"],
                         values["c_secondary"], values.get("friction_secondary", 0.0),
                         x0=nu["initial_state"], with_dv=True)
        sq += float(np.sum(dv * dv))
        if fr > 0:
            sech2 += float(np.sum(1.0 - np.tanh(dv / FRICTION_VELOCITY) ** 2))
        cnt += dv.size
        res = max(res, s1.sigma_v, s2.sigma_v)
    dv_rms = math.sqrt(sq / max(cnt, 1))
    ratio = dv_rms / res if res > 0 else math.inf
    return {"dv_rms": dv_rms, "velocity_resolution": res, "ratio_resolution": ratio,
            "ratio_friction": dv_rms / FRICTION_VELOCITY, "limit": MOTION_LIMIT,
            "c_effective": values["c_secondary"] + fr * sech2 / max(cnt, 1) / FRICTION_VELOCITY,
            "ok": bool(ratio >= MOTION_LIMIT)}


def plausibility(values: dict, k_design: float, gravity: float) -> dict:
    """Static deflection and bounce damping ratio of fitted secondary values.

    Returns
    -------
    dict
        ``static_deflection_m`` and ``design_static_deflection_m`` (``m g / (2 k)``),
        ``stiffness_ratio`` (fitted / design), ``stiffness_ok``, ``zeta``, ``zeta_ok``
        (``zeta <= ZETA_MAX``) and ``zeta_suspect`` (``zeta > ZETA_LIMIT``: overdamped,
        to be probed for friction).
    """
    m, k, c = values["m_carbody"], values["k_secondary"], values["c_secondary"]
    ratio = k / k_design
    zeta = c / math.sqrt(2.0 * k * m) if k > 0 else math.inf
    return {"static_deflection_m": m * gravity / (2.0 * k) if k > 0 else math.inf,
            "design_static_deflection_m": m * gravity / (2.0 * k_design),
            "stiffness_ratio": ratio, "stiffness_factor_limit": STIFFNESS_FACTOR,
            "stiffness_ok": bool(1.0 / STIFFNESS_FACTOR <= ratio <= STIFFNESS_FACTOR),
            "zeta": zeta, "zeta_limit": ZETA_LIMIT, "zeta_max": ZETA_MAX,
            "zeta_ok": bool(zeta <= ZETA_MAX), "zeta_suspect": bool(zeta > ZETA_LIMIT)}
