"""Extreme values of a stationary Gaussian response from its spectral moments.

For a zero-mean stationary Gaussian process ``x(t)`` with one-sided PSD ``G(omega)``
the spectral moments are ``lambda_k = int_0^inf omega^k G(omega) d omega``;
``sigma^2 = lambda_0`` and the velocity variance is ``lambda_2``.

* Rice: the mean rate of up-crossings of the level ``b`` is
  ``nu_b = nu_0 exp(-b^2 / (2 sigma^2))`` with the zero up-crossing rate
  ``nu_0 = sqrt(lambda_2 / lambda_0) / (2 pi)`` [1/s] (:func:`rice_rate`).
* Poisson (crossings of ``|x| = b`` independent, rate ``2 nu_b`` for the two
  barriers ``+-b``): ``P(max_T |x| > b) = 1 - exp(-2 nu_0 T exp(-r^2/2))``,
  ``r = b / sigma``.
* Vanmarcke (1975, J. Appl. Mech. 42 215; "modified" form with
  ``q_e = q^1.2``): crossings come in clumps for a narrow-band process; with
  the bandwidth ``q = sqrt(1 - lambda_1^2 / (lambda_0 lambda_2))``
  (:func:`bandwidth`) the survival probability of the double barrier is
  ``L = A exp(-alpha T)``, ``A = 1 - exp(-r^2/2)`` and
  ``alpha = 2 nu_0 exp(-r^2/2) (1 - exp(-sqrt(pi/2) q_e r)) / (1 - exp(-r^2/2))``.
  It tends to Poisson for ``q -> 1`` and ``r -> inf`` and is less
  conservative for narrow-band responses.

The inverse, :func:`peak_level`, is the level ``b`` exceeded with probability
``p`` during ``T``.  Every function works on numbers, numpy arrays and CasADi
expressions (the Vanmarcke inverse through a CasADi ``rootfinder``, so its
derivatives are exact by the implicit-function theorem).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from hldesign._cache import registered
from hldesign.errors import ParameterError

__all__ = ["METHODS", "rice_rate", "bandwidth", "exceedance_probability", "peak_factor",
           "peak_level", "gaussian_tail_factor", "mean_crossing_rate", "mean_level"]

#: Extreme-value approximations of :func:`exceedance_probability`.
METHODS = ("poisson", "vanmarcke")

_SQRT_HALF_PI = math.sqrt(0.5 * math.pi)


def _lib(*xs):
    return ca if any(isinstance(x, (ca.SX, ca.MX, ca.DM)) for x in xs) else np


def rice_rate(lambda0, lambda2):
    """Mean zero up-crossing rate ``nu_0 = sqrt(lambda_2 / lambda_0) / (2 pi)`` [1/s].

    Parameters
    ----------
    lambda0, lambda2 : float, array or casadi expression
        Spectral moments of order 0 [x^2] and 2 [x^2/s^2].
    """
    lib = _lib(lambda0, lambda2)
    return lib.sqrt(lambda2 / lambda0) / (2.0 * math.pi)


def bandwidth(lambda0, lambda1, lambda2):
    """Vanmarcke's bandwidth ``q = sqrt(1 - lambda_1^2 / (lambda_0 lambda_2))`` in [0, 1]."""
    lib = _lib(lambda0, lambda1, lambda2)
    return lib.sqrt(lib.fmax(1.0 - lambda1**2 / (lambda0 * lambda2), 0.0))


def _check_method(method):
    if method not in METHODS:
        raise ParameterError(f"extreme-value method = {method!r} is not one of "
                             f"{', '.join(METHODS)}")


def _log_survival(r, nu0T, q, method, lib):
    """``ln P(max |x| < r sigma over T)`` for the double barrier."""
    e = lib.exp(-0.5 * r**2)
    if method == "poisson":
        return -2.0 * nu0T * e
    qe = q**1.2
    clump = (1.0 - lib.exp(-_SQRT_HALF_PI * qe * r)) / (1.0 - e)
    return lib.log(1.0 - e) - 2.0 * nu0T * e * clump


def exceedance_probability(b, sigma, nu0, duration, q=1.0, method="vanmarcke"):
    """Probability that ``max |x(t)|`` over ``duration`` exceeds ``b``.

    Parameters
    ----------
    b : float or array
        Level [unit of x] (> 0).
    sigma : float
        Standard deviation [unit of x].
    nu0 : float
        Zero up-crossing rate [1/s] (:func:`rice_rate`).
    duration : float
        Exposure time T [s].
    q : float
        Bandwidth (:func:`bandwidth`); only used by ``"vanmarcke"``.
    method : {"vanmarcke", "poisson"}
        Approximation (module docstring).

    Returns
    -------
    float or array
        Probability in [0, 1].
    """
    _check_method(method)
    lib = _lib(b, sigma, nu0, duration, q)
    r = b / sigma
    return 1.0 - lib.exp(_log_survival(r, nu0 * duration, q, method, lib))


def gaussian_tail_factor(probability):
    """``r`` with ``P(|x| > r sigma) = probability`` at one instant (two-sided Gaussian)."""
    from scipy.special import erfcinv

    return math.sqrt(2.0) * float(erfcinv(probability))


def _poisson_factor(probability, nu0T, lib):
    # 2 nu0 T exp(-r^2/2) = -ln(1 - p); below the one-instant Gaussian factor the
    # formula is meaningless (fewer than one expected crossing), so it is floored there.
    arg = 2.0 * nu0T / (-math.log1p(-probability))
    r0 = gaussian_tail_factor(probability)
    return lib.sqrt(2.0 * lib.log(lib.fmax(arg, math.exp(0.5 * r0**2))))


_ROOTFINDER = registered("design.extreme._ROOTFINDER")


def _vanmarcke_rootfinder():
    if "f" not in _ROOTFINDER:
        r = ca.SX.sym("r")
        par = ca.SX.sym("par", 3)  # nu0 T, q, ln(1 - p)
        res = _log_survival(r, par[0], par[1], "vanmarcke", ca) - par[2]
        g = ca.Function("g", [r, par], [res])
        _ROOTFINDER["f"] = ca.rootfinder("vanmarcke_level", "newton", g,
                                         {"abstol": 1e-12, "max_iter": 50,
                                          "error_on_fail": True})
    return _ROOTFINDER["f"]


def peak_factor(probability, nu0T, q=1.0, method="vanmarcke"):
    """Peak factor ``r = b / sigma`` exceeded with ``probability`` during ``T``.

    Parameters
    ----------
    probability : float
        Exceedance probability p in (0, 1) per exposure.
    nu0T : float or casadi expression
        ``nu_0 T``, expected number of zero up-crossings in the exposure.
    q : float or casadi expression
        Bandwidth (``"vanmarcke"`` only).
    method : {"vanmarcke", "poisson"}

    Returns
    -------
    float or casadi expression
    """
    _check_method(method)
    if not (0.0 < float(probability) < 1.0):
        raise ParameterError(f"exceedance probability = {probability!r} must be in (0, 1)")
    symbolic = isinstance(nu0T, (ca.SX, ca.MX)) or isinstance(q, (ca.SX, ca.MX))
    lib = ca if symbolic else np
    r0 = _poisson_factor(probability, nu0T, lib)
    if method == "poisson":
        return r0
    solve = _vanmarcke_rootfinder()
    par = ca.vertcat(nu0T, q, math.log1p(-probability))
    r = solve(r0, par)
    return r if symbolic else float(r)


def peak_level(probability, sigma, nu0, duration, q=1.0, method="vanmarcke"):
    """Level ``b`` [unit of x] with ``P(max_T |x| > b) = probability``.

    ``b = r sigma`` with ``r`` from :func:`peak_factor`; see :func:`exceedance_probability`.
    """
    return sigma * peak_factor(probability, nu0 * duration, q, method)


# ---------------------------------------------------------------------------
# Gaussian process around a periodic deterministic mean
# ---------------------------------------------------------------------------


def _phi(x, lib):
    return lib.exp(-0.5 * x**2) / math.sqrt(2.0 * math.pi)


def _Phi(x, lib):
    from scipy.special import erfc

    if lib is ca:
        return 0.5 * (1.0 + ca.erf(x / math.sqrt(2.0)))
    return 0.5 * erfc(-x / math.sqrt(2.0))


def mean_crossing_rate(b, sigma, sigma_dot, mean, mean_rate, weights, lib=np):
    """Mean rate [1/s] of crossings of ``|x| = b`` by ``x = m(t) + xi(t)``.

    ``xi`` zero-mean stationary Gaussian (``sigma``, velocity ``sigma_dot``), ``m`` a
    deterministic mean given at phases ``k`` with weights ``w_k`` (sum 1) and its rate.
    Rice's formula for a moving level (``x`` and ``xdot`` independent at one instant):
    up-crossings of ``+b`` at ``(sigma_dot / sigma) phi((b - m)/sigma) (phi(u) - u Phi(-u))``
    and down-crossings of ``-b`` at ``(sigma_dot / sigma) phi((b + m)/sigma)
    (phi(u) + u Phi(u))``, ``u = mdot / sigma_dot``; the weighted mean over the phases.
    With ``m = 0`` it is ``2 nu_0 exp(-b^2 / (2 sigma^2))``.
    """
    u = mean_rate / sigma_dot
    up = _phi((b - mean) / sigma, lib) * (_phi(u, lib) - u * _Phi(-u, lib))
    down = _phi((b + mean) / sigma, lib) * (_phi(u, lib) + u * _Phi(u, lib))
    s = up + down
    total = lib.dot(weights, s) if lib is np else ca.dot(weights, s)
    return sigma_dot / sigma * total


_MEAN_ROOTFINDERS = registered("design.extreme._MEAN_ROOTFINDERS")


def _mean_rootfinder(n):
    if n not in _MEAN_ROOTFINDERS:
        b = ca.SX.sym("b")
        par = ca.SX.sym("par", 4 + 3 * n)  # sigma, sigma_dot, T, ln(-ln(1-p)), m, mdot, w
        m, md, w = par[4:4 + n], par[4 + n:4 + 2 * n], par[4 + 2 * n:]
        rate = mean_crossing_rate(b, par[0], par[1], m, md, w, ca)
        res = ca.log(par[2] * rate) - par[3]
        g = ca.Function("g", [b, par], [res])
        _MEAN_ROOTFINDERS[n] = ca.rootfinder("mean_level", "newton", g,
                                             {"abstol": 1e-12, "max_iter": 60,
                                              "error_on_fail": True})
    return _MEAN_ROOTFINDERS[n]


def mean_level(probability, sigma, sigma_dot, duration, mean, mean_rate, weights):
    """Level ``b`` with ``1 - exp(-T nu(b)) = probability`` (Poisson, moving mean).

    ``nu`` from :func:`mean_crossing_rate`; works on numbers and CasADi expressions
    (``mean``, ``mean_rate`` column vectors of the phases, ``weights`` numbers).
    """
    if not (0.0 < float(probability) < 1.0):
        raise ParameterError(f"exceedance probability = {probability!r} must be in (0, 1)")
    weights = np.asarray(weights, dtype=float).ravel()
    n = weights.size
    nu0T = sigma_dot / (2 * math.pi * sigma) * duration
    symbolic = any(isinstance(x, (ca.SX, ca.MX)) for x in (sigma, sigma_dot, mean, mean_rate))
    lib = ca if symbolic else np
    mmax = ca.mmax(ca.fabs(mean)) if symbolic else float(np.max(np.abs(mean)))
    b0 = mmax + sigma * _poisson_factor(probability, nu0T, lib)  # the conservative sum
    par = ca.vertcat(sigma, sigma_dot, duration, math.log(-math.log1p(-probability)),
                     mean, mean_rate, weights)
    b = _mean_rootfinder(n)(b0, par)
    return b if symbolic else float(b)
