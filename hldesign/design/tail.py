"""What a verification can show: binomial proof levels and a peaks-over-threshold tail fit.

* :func:`realisations_for` - contact-free crossings needed to show ``P <= p`` at a
  confidence (``ceil(-ln(1 - conf) / p)``: 2 996 for ``p = 1e-3`` at 95 %);
* :func:`upper_bound` - the one-sided Clopper-Pearson upper bound of ``P`` from ``k``
  failures in ``n`` crossings (``1 - 0.05**(1/n)`` for ``k = 0``);
* :func:`tail_probability` - rare-event estimate of ``P(R >= 1)`` for the per-crossing
  worst normalised excursion ``R`` (peak / limit over every gap and force-capacity
  channel): a generalised Pareto tail above a high empirical quantile (peaks over
  threshold), fitted by probability-weighted moments (Hosking & Wallis 1987), with a
  percentile-bootstrap confidence interval that includes the threshold choice.

The binomial bound is a proof (distribution-free); the tail fit is a model-based
estimate: it extrapolates when no crossing failed, and is validated against brute force
on a case where ``P ~ 1e-2`` (``studies/verification_tail.py``).
"""

from __future__ import annotations

import math

import numpy as np

from hldesign.errors import ParameterError

__all__ = ["realisations_for", "upper_bound", "tail_probability", "gpd_pwm", "gpd_sf"]


def realisations_for(probability: float, confidence: float = 0.95) -> int:
    """Failure-free crossings that show ``P(failure) <= probability`` at ``confidence``.

    ``n = ceil(-ln(1 - confidence) / probability)``: at least the exact zero-failure
    Clopper-Pearson count ``ln(1 - confidence) / ln(1 - probability)`` (2 995 for
    ``p = 1e-3``), and the familiar "rule of three" form (2 996).
    """
    if not (0.0 < probability < 1.0) or not (0.0 < confidence < 1.0):
        raise ParameterError(f"probability {probability!r} and confidence {confidence!r} "
                             "must be in (0, 1)")
    return int(math.ceil(-math.log(1.0 - confidence) / probability))


def upper_bound(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper ``confidence`` bound of a binomial proportion."""
    from scipy.stats import beta

    if n <= 0:
        return 1.0
    if k >= n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def gpd_pwm(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Generalised Pareto ``(xi, sigma)`` of excesses by probability-weighted moments.

    Hosking & Wallis (1987): ``a0 = mean``, ``a1 = E[Y (1 - F(Y))]`` estimated without
    bias from the order statistics; ``sigma = 2 a0 a1 / (a0 - 2 a1)``,
    ``xi = 2 - a0 / (a0 - 2 a1)``.  ``y`` is ``(..., m)``: one set of ``m`` excesses
    [any unit] per leading index (vectorised for the bootstrap).
    """
    y = np.sort(np.asarray(y, dtype=float), axis=-1)
    m = y.shape[-1]
    w = (m - 1 - np.arange(m)) / (m - 1)
    a0 = y.mean(axis=-1)
    a1 = (y * w).mean(axis=-1)
    d = np.maximum(a0 - 2.0 * a1, 1e-300)
    return 2.0 - a0 / d, 2.0 * a0 * a1 / d


def gpd_sf(y, xi, sigma):
    """Survival ``(1 + xi y / sigma)^(-1/xi)`` of the generalised Pareto (``exp`` at 0)."""
    y, xi, sigma = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (y, xi, sigma)))
    t = xi * y / sigma
    small = np.abs(xi) < 1e-9
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        base = np.where(1.0 + t > 0, 1.0 + t, 0.0)
        p = np.where(small, np.exp(-y / sigma),
                     np.where(base > 0, base ** (-1.0 / np.where(small, 1.0, xi)), 0.0))
    return p


def _pot(r: np.ndarray, level: float, n_tail: int) -> np.ndarray:
    """``P(R >= level)`` of each row of sorted samples ``r`` (``(B, n)``)."""
    n = r.shape[-1]
    u = r[..., n - n_tail - 1]  # threshold: the (n_tail + 1)-th largest value
    y = r[..., n - n_tail:] - u[..., None]
    xi, sigma = gpd_pwm(y)
    zeta = n_tail / n
    p_tail = zeta * gpd_sf(np.maximum(level - u, 0.0), xi, sigma)
    empirical = np.mean(r >= level, axis=-1)
    # the fit describes the tail above u only: below it the empirical frequency holds
    return np.where(level > u, p_tail, empirical), (xi, sigma)


def tail_probability(ratios, level: float = 1.0, tail_fraction: float = 0.1,
                     min_tail: int = 20, n_boot: int = 1000, confidence: float = 0.95,
                     seed: int = 0) -> dict:
    """Rare-event estimate of ``P(R >= level)`` from per-crossing worst ratios ``R``.

    Peaks over threshold: the threshold ``u`` is the empirical quantile that leaves the
    ``n_tail = max(min_tail, tail_fraction n)`` largest ratios above it (at most half
    of them); their excesses get a generalised Pareto fit (:func:`gpd_pwm`);
    ``P = (n_tail / n) GPD_sf(level - u)``.  The interval is the percentile bootstrap
    (``n_boot`` resamples of the crossings, threshold re-chosen in each), two-sided at
    ``confidence``; ``upper_one_sided`` is its one-sided ``confidence`` upper bound.

    Parameters
    ----------
    ratios : array_like
        Worst peak / limit of each crossing (dimensionless), ``n >= 40``.
    level : float
        Failure level of ``R`` (1: a gap reaches its clearance).

    Returns
    -------
    dict
        ``{"p", "ci", "upper_one_sided", "xi", "sigma", "threshold", "n_tail", "n",
        "method"}`` (the fitted tail: ``P(R >= x) = n_tail / n GPD_sf(x - threshold; xi,
        sigma)`` for ``x > threshold``).
    """
    r = np.sort(np.asarray(ratios, dtype=float).ravel())
    n = r.size
    if n < 40 or not np.all(np.isfinite(r)):
        raise ParameterError(f"tail fit needs >= 40 finite ratios, got {n}")
    n_tail = int(min(n // 2, max(min_tail, round(tail_fraction * n))))
    p, (xi, sigma) = _pot(r[None, :], level, n_tail)
    rng = np.random.default_rng(seed)
    boot = np.sort(r[rng.integers(0, n, size=(n_boot, n))], axis=1)
    pb, _ = _pot(boot, level, n_tail)
    a = 1.0 - confidence
    lo, hi = np.quantile(pb, [a / 2, 1 - a / 2])
    return {"p": float(p[0]), "ci": [float(lo), float(hi)],
            "upper_one_sided": float(np.quantile(pb, confidence)), "xi": float(xi[0]),
            "sigma": float(sigma[0]),
            "threshold": float(r[n - n_tail - 1]), "n_tail": n_tail, "n": n,
            "level": float(level), "confidence": confidence,
            "method": "peaks over threshold, generalised Pareto (PWM), percentile bootstrap"}
