"""Load-cell gain from Newton's law on the car body alone (no model of the secondary).

The only forces on the car body in the log's direction are the two secondary
units, so ``m_carbody * ac = -(Fs1 + Fs2)`` for the true unit forces, whatever
the units are (linear, frictional, stuck).  The load cells read
``F_i = loadcell_gain * Fs_i + offset_i + noise``, hence

``F1 + F2 = -loadcell_gain * m_carbody * ac_true + const + noise``.

:func:`newton_gain` regresses ``F1 + F2`` on the measured ``ac`` in the
frequency domain, over a band where the car body moves (default 0.5–30 Hz:
the offsets and gravity drop out).  The accelerometer noise in that band
attenuates the slope (errors in variables); its level is the white floor of
the ``ac`` spectrum in the upper half of the band to Nyquist, and is
subtracted.  The standard error treats the Fourier coefficients of the
regression residual as independent with frequency-dependent variance (an
Eicker–White estimate across frequencies).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["newton_gain", "NEWTON_BAND"]

#: Frequency band of the regression [Hz].
NEWTON_BAND = (0.5, 30.0)


def _terms(F1, F2, ac, dt: float, band):
    y = np.asarray(F1, float) + np.asarray(F2, float)
    x = np.asarray(ac, float)
    n = x.size
    X = np.fft.rfft(x - x.mean())
    Y = np.fft.rfft(y - y.mean())
    f = np.fft.rfftfreq(n, dt)
    sel = (f >= band[0]) & (f <= band[1])
    hi = f >= 0.25 / dt
    floor = float(np.median(np.abs(X[hi]) ** 2)) / math.log(2.0) if np.any(hi) else 0.0
    # |X|^2 of white noise is exponential: median = mean ln 2
    return X[sel], Y[sel], floor


def newton_gain(logs, m_carbody: float, band=NEWTON_BAND) -> dict:
    """Estimate the load-cell gain from ``F1 + F2`` against ``ac`` (see the module docstring).

    Parameters
    ----------
    logs : list of RigLog
        Logs of one direction (``F1, F2`` [N], ``ac`` [m/s^2]).
    m_carbody : float
        Car-body mass [kg] (only ``loadcell_gain * m_carbody`` is determined).
    band : tuple of float
        Frequency band [Hz].

    Returns
    -------
    dict
        ``{"estimate", "stderr", "ci95", "noise_correction"}``; ``noise_correction`` is
        the relative change of the slope by the accelerometer-noise correction.
    """
    sxy = sxx = nxx = 0.0
    parts = []
    for lg in logs:
        X, Y, floor = _terms(lg.F1, lg.F2, lg.ac, lg.dt, band)
        sxy += float(np.real(np.vdot(X, Y)))
        sxx += float(np.sum(np.abs(X) ** 2))
        nxx += floor * X.size
        parts.append((X, Y))
    denom = sxx - nxx
    if not denom > 0:
        return {"estimate": float("nan"), "stderr": float("inf"), "ci95": (0.0, float("inf")),
                "noise_correction": float("nan")}
    b = -sxy / denom
    var = 0.0
    for X, Y in parts:
        E = Y + b * X
        var += float(np.sum(np.abs(X) ** 2 * np.abs(E) ** 2)) / 2.0
    se = math.sqrt(var) / denom
    g = b / m_carbody
    sg = se / m_carbody
    return {"estimate": g, "stderr": sg, "ci95": (g - 1.959964 * sg, g + 1.959964 * sg),
            "noise_correction": sxx / denom - 1.0}
