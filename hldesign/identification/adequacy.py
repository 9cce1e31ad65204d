"""Model-adequacy diagnostics of a rig fit: residual whiteness, chi-square, split halves.

A fit whose residuals are not the sensor noise is a fit of the wrong model,
and its Fisher intervals are then too narrow.  These tests say so:

* :func:`whiteness` — per channel, the normalised autocorrelation of the
  residual at lags ``1..L`` and its Ljung–Box statistic ``Q = n (n + 2) sum
  rho_l^2 / (n - l)`` (chi-square with ``L`` degrees of freedom for white
  residuals), with the frequency of the largest residual spectral excess
  (where the model misses most);
* :func:`chi_square` — the residual variance against a stated sensor noise;
* split-half consistency (done in :mod:`hldesign.identification.identify`): the
  estimates from the first and the second half of the data must agree within
  their (robust) standard errors.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2 as _chi2

__all__ = ["whiteness", "chi_square", "spectral_excess_frequency"]


def _acf(x: np.ndarray, lags: int) -> np.ndarray:
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    f = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[: lags + 1]
    return ac[1:] / ac[0] if ac[0] > 0 else np.zeros(lags)


def _segment_spectrum(x: np.ndarray, dt: float, segments: int):
    """Frequencies [Hz] and Hann-windowed segment-averaged power of ``x`` (mean removed)."""
    x = np.asarray(x, float) - np.mean(x)
    seg = max(64, x.size // segments)
    win = np.hanning(seg)
    P = np.zeros(seg // 2 + 1)
    for i in range(max(1, x.size // seg)):
        P += np.abs(np.fft.rfft(win * x[i * seg:(i + 1) * seg])) ** 2
    return np.fft.rfftfreq(seg, dt), P


def spectral_excess_frequency(x: np.ndarray, dt: float, segments: int = 16) -> float:
    """Frequency [Hz] where the residual's smoothed spectrum most exceeds its median level.

    For white residuals this is noise; for a model mismatch it points at the
    band the model gets wrong (e.g. the platform or a delay near 10–40 Hz).
    """
    f, P = _segment_spectrum(x, dt, segments)
    ratio = P[1:] / max(np.median(P[1:]), 1e-300)
    return float(f[1 + int(np.argmax(ratio))])


def whiteness(residuals: dict, dt: float, lags: int = 20, alpha: float = 0.01) -> dict:
    """Ljung–Box whiteness test of each channel's residual.

    Parameters
    ----------
    residuals : dict of str to numpy.ndarray
        Residual time series per channel (one log).
    dt : float
        Sample period [s].
    lags : int
        Number of autocorrelation lags tested.
    alpha : float
        Significance level.

    Returns
    -------
    dict
        Per channel ``{"Q", "p_value", "white", "max_abs_rho", "peak_hz"}``.
    """
    out = {}
    for c, r in residuals.items():
        r = np.asarray(r, float)
        n = r.size
        rho = _acf(r, lags)
        q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lags + 1))))
        p = float(_chi2.sf(q, lags))
        out[c] = {"Q": q, "p_value": p, "white": bool(p >= alpha),
                  "max_abs_rho": float(np.max(np.abs(rho))),
                  "peak_hz": spectral_excess_frequency(r, dt)}
    return out


def chi_square(residuals: dict, sigma: dict) -> dict:
    """Residual variance relative to a stated noise ``sigma`` per channel.

    Returns per channel ``{"chi2_reduced", "p_value"}``: ``sum(r^2) / (n
    sigma^2)`` and the two-sided chi-square probability of a deviation at
    least as large.
    """
    out = {}
    for c, r in residuals.items():
        r = np.asarray(r, float)
        n = r.size
        s = float(r @ r) / sigma[c] ** 2
        lo = float(_chi2.cdf(s, n))
        out[c] = {"chi2_reduced": s / n, "p_value": float(2 * min(lo, 1 - lo))}
    return out



def band_excess(x: np.ndarray, dt: float, band=(0.5, 30.0), floor_from: float = 0.5,
                segments: int = 16) -> float:
    """Residual power in ``band`` [Hz] over what a white residual would put there.

    The white level is the median of the smoothed spectrum above
    ``floor_from`` x Nyquist.  About 1 for white residuals; a model that
    misses the car-body dynamics (friction, a wrong mass) leaves its error in
    the 0.5–30 Hz band of the car-body modes and gives values well above 1.
    """
    f, P = _segment_spectrum(x, dt, segments)
    fny = 0.5 / dt
    hi = f >= floor_from * fny
    sel = (f >= band[0]) & (f <= band[1])
    floor = float(np.median(P[hi])) if np.any(hi) else float(np.median(P))
    return float(np.mean(P[sel]) / max(floor, 1e-300)) if np.any(sel) else 1.0
