"""Spectral analysis of uniformly sampled time histories.

All functions take plain :class:`numpy.ndarray` signals sampled at a constant
time step ``dt`` [s] and return frequencies in hertz [Hz].  They know nothing
about the capsule model; any quantity (acceleration [m/s²], gap [m], force [N])
can be analysed, and the spectra carry the unit of the signal.

Array layout
------------
A signal is either 1-D (``n_samples``) or 2-D.  For 2-D input the keyword
``axis`` names the *time* axis: the default ``axis=-1`` means one channel per
row, shape ``(n_channels, n_samples)``; pass ``axis=0`` for one channel per
column, shape ``(n_samples, n_channels)``.  Spectra are returned with the
frequency axis in place of the time axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal as _sig

from hldesign.errors import ParameterError
from hldesign.errors import plain_value as _plain

__all__ = [
    "SpectralPeak",
    "amplitude_spectrum",
    "spectral_peaks",
    "welch_psd",
]

_WINDOWS = ("hann", "rect")
_DETRENDS = ("mean", "linear", None)


# --------------------------------------------------------------------------
# validation helpers (shared with comfort.py)
# --------------------------------------------------------------------------
def _check_dt(dt: float, name: str = "dt") -> float:
    """Return ``dt`` as a float after checking it is a finite positive scalar [s]."""
    arr = np.asarray(dt)
    if arr.ndim != 0:
        raise ParameterError(
            f"{name} must be a scalar constant time step in s, got an array of shape "
            f"{arr.shape}; resample non-uniform data first"
        )
    try:
        value = float(arr)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number in s, got {_plain(dt)}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(f"{name} must be a finite time step > 0 s, got {_plain(dt)}")
    return value


def _check_signal(
    x, name: str = "signal", min_samples: int = 4, axis: int = -1, max_ndim: int = 2
) -> tuple[np.ndarray, int]:
    """Return ``(x, axis)`` with ``x`` a finite float array and ``axis`` normalised."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a numeric array, got {type(x).__name__}") from None
    if arr.ndim == 0 or arr.ndim > max_ndim:
        raise ParameterError(
            f"{name} must be a 1-D{' or 2-D' if max_ndim >= 2 else ''} array, got shape {arr.shape}"
        )
    if not -arr.ndim <= axis < arr.ndim:
        raise ParameterError(f"axis={axis} is out of range for {name} of shape {arr.shape}")
    axis = axis % arr.ndim
    n = arr.shape[axis]
    if n < min_samples:
        raise ParameterError(
            f"{name} is too short: {n} samples along axis {axis}, need at least {min_samples}"
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ParameterError(f"{name} contains {bad} NaN or infinite value(s)")
    return arr, axis


def _check_choice(value, choices, name: str):
    if value not in choices:
        raise ParameterError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def _detrend(x: np.ndarray, how: str | None, axis: int) -> np.ndarray:
    if how is None:
        return x
    return _sig.detrend(x, axis=axis, type="constant" if how == "mean" else "linear")


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------
def amplitude_spectrum(
    signal,
    dt: float,
    window: str = "hann",
    detrend: str | None = "mean",
    axis: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided FFT amplitude spectrum.

    The spectrum is scaled so that a sine ``A·sin(2π f t)`` whose frequency
    falls on a bin reads ``A`` at ``f``: the FFT modulus is divided by the sum
    of the window (its coherent gain times ``n``) and doubled, except at the
    DC bin and, for an even number of samples, the Nyquist bin, which are not
    doubled (a constant ``C`` reads ``C`` at 0 Hz when ``detrend=None``).

    Parameters
    ----------
    signal : array_like
        Time history, 1-D ``(n,)`` or 2-D; for 2-D input ``axis`` is the time
        axis (default: one channel per row). Any unit ``[u]``.
    dt : float
        Constant sampling interval [s], > 0.
    window : {"hann", "rect"}
        Data window. ``"hann"`` (periodic Hann) limits leakage; amplitudes of
        tones between bins are then read low by at most about 15 %
        (scalloping). ``"rect"`` is exact for tones on a bin.
    detrend : {"mean", "linear", None}
        Trend removed before windowing.
    axis : int
        Time axis of a 2-D ``signal`` (``-1``: ``(n_channels, n)``;
        ``0``: ``(n, n_channels)``).

    Returns
    -------
    f : ndarray
        Frequencies [Hz], ``n//2 + 1`` values from 0 to ``1/(2 dt)``.
    amplitude : ndarray
        Amplitude [u] (peak, not r.m.s.), same layout as ``signal`` with the
        time axis replaced by frequency.

    Raises
    ------
    ParameterError
        Non-positive/non-finite/array ``dt``, fewer than 4 samples, NaN/inf in
        the signal, or an unknown ``window``/``detrend``.
    """
    dt = _check_dt(dt)
    x, axis = _check_signal(signal, "signal", 4, axis)
    _check_choice(window, _WINDOWS, "window")
    _check_choice(detrend, _DETRENDS, "detrend")
    n = x.shape[axis]
    x = _detrend(x, detrend, axis)
    w = _sig.get_window("hann", n, fftbins=True) if window == "hann" else np.ones(n)
    shape = [1] * x.ndim
    shape[axis] = n
    spec = np.fft.rfft(x * w.reshape(shape), axis=axis)
    amp = np.abs(spec) / np.sum(w)
    scale = np.full(spec.shape[axis], 2.0)
    scale[0] = 1.0
    if n % 2 == 0:
        scale[-1] = 1.0
    shape[axis] = scale.size
    amp = amp * scale.reshape(shape)
    f = np.fft.rfftfreq(n, dt)
    return f, amp


def welch_psd(
    signal,
    dt: float,
    segment_duration: float | None = None,
    window: str = "hann",
    overlap: float = 0.5,
    detrend: str | None = "mean",
    axis: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density by Welch's method.

    Thin wrapper of :func:`scipy.signal.welch` with ``scaling="density"`` and
    ``return_onesided=True``; the integral of the PSD over frequency equals the
    variance of the (detrended) signal.

    Parameters
    ----------
    signal : array_like
        Time history ``[u]``, 1-D or 2-D (see ``axis``).
    dt : float
        Constant sampling interval [s], > 0.
    segment_duration : float, optional
        Length of one Welch segment [s]; the frequency resolution is about
        ``1/segment_duration`` [Hz]. Default: a quarter of the record
        (7 averages at 50 % overlap). Clipped to the record length.
    window : {"hann", "rect"}
        Segment window.
    overlap : float
        Fractional segment overlap, ``0 <= overlap < 1``.
    detrend : {"mean", "linear", None}
        Per-segment detrending.
    axis : int
        Time axis of a 2-D ``signal``.

    Returns
    -------
    f : ndarray
        Frequencies [Hz].
    psd : ndarray
        Power spectral density [u²/Hz].

    Raises
    ------
    ParameterError
        Invalid ``dt``, ``segment_duration``, ``overlap``, window, detrend,
        too short or non-finite signal.
    """
    dt = _check_dt(dt)
    x, axis = _check_signal(signal, "signal", 8, axis)
    _check_choice(window, _WINDOWS, "window")
    _check_choice(detrend, _DETRENDS, "detrend")
    if not (isinstance(overlap, (int, float)) and 0.0 <= overlap < 1.0):
        raise ParameterError(f"overlap must be a fraction in [0, 1), got {_plain(overlap)}")
    n = x.shape[axis]
    if segment_duration is None:
        nperseg = max(n // 4, 8)
    else:
        seg = _check_dt(segment_duration, "segment_duration")
        nperseg = int(round(seg / dt))
        if nperseg < 4:
            raise ParameterError(
                f"segment_duration={_plain(segment_duration)} s is shorter than 4 samples at "
                f"dt={_plain(dt)} s"
            )
    nperseg = min(nperseg, n)
    noverlap = min(int(round(overlap * nperseg)), nperseg - 1)
    f, psd = _sig.welch(
        x,
        fs=1.0 / dt,
        window="hann" if window == "hann" else "boxcar",
        nperseg=nperseg,
        noverlap=noverlap,
        detrend=False if detrend is None else ("constant" if detrend == "mean" else "linear"),
        return_onesided=True,
        scaling="density",
        axis=axis,
    )
    return f, psd


@dataclass(frozen=True)
class SpectralPeak:
    """A peak of a spectrum.

    Attributes
    ----------
    frequency_hz : float
        Peak frequency [Hz], refined by parabolic interpolation through the
        local maximum and its two neighbours.
    amplitude : float
        Value of the interpolating parabola at its vertex [unit of the
        spectrum].
    index : int
        Index of the local-maximum bin in the input arrays.
    """

    frequency_hz: float
    amplitude: float
    index: int


def _check_spectrum(f, amplitude) -> tuple[np.ndarray, np.ndarray]:
    """``f`` [Hz] and ``amplitude`` as equal-length, finite 1-D arrays, ``f`` increasing."""
    fa = np.asarray(f, dtype=float)
    ya = np.asarray(amplitude, dtype=float)
    if fa.ndim != 1 or ya.ndim != 1 or fa.shape != ya.shape:
        raise ParameterError(
            f"f and amplitude must be 1-D arrays of equal length, got shapes "
            f"{fa.shape} and {ya.shape}"
        )
    if fa.size < 3:
        raise ParameterError(f"spectrum is too short: {fa.size} bins, need at least 3")
    if not (np.all(np.isfinite(fa)) and np.all(np.isfinite(ya))):
        raise ParameterError("f and amplitude must not contain NaN or infinite values")
    if np.any(np.diff(fa) <= 0):
        raise ParameterError("f must be strictly increasing")
    return fa, ya


def _interpolated_peak(fa: np.ndarray, ya: np.ndarray, k: int) -> SpectralPeak:
    """The parabola through bins ``k-1, k, k+1``: its vertex (see :func:`spectral_peaks`)."""
    a, b, c = ya[k - 1], ya[k], ya[k + 1]
    den = a - 2.0 * b + c
    p = 0.0 if den == 0.0 else 0.5 * (a - c) / den
    p = float(np.clip(p, -0.5, 0.5))
    step = fa[k + 1] - fa[k] if p >= 0 else fa[k] - fa[k - 1]
    return SpectralPeak(frequency_hz=float(fa[k] + p * step),
                        amplitude=float(b - 0.25 * (a - c) * p), index=int(k))


def _separated(candidates: list, n: int, min_separation_hz: float | None) -> list:
    """The first ``n`` of ``candidates`` (largest first) at least ``min_separation_hz``
    [Hz] from every larger one accepted."""
    out: list[SpectralPeak] = []
    for pk in candidates:
        if min_separation_hz is not None and any(
            abs(pk.frequency_hz - q.frequency_hz) < min_separation_hz for q in out
        ):
            continue
        out.append(pk)
        if len(out) == n:
            break
    return out


def spectral_peaks(
    f,
    amplitude,
    n: int = 5,
    fmin: float = 0.0,
    fmax: float | None = None,
    min_separation_hz: float | None = None,
) -> list[SpectralPeak]:
    """Largest local maxima of a 1-D spectrum.

    Parameters
    ----------
    f : array_like
        Frequencies [Hz], strictly increasing, uniformly spaced for the
        interpolation to be exact (as returned by :func:`amplitude_spectrum`).
    amplitude : array_like
        Spectrum values (amplitude [u] or PSD [u²/Hz]), same length as ``f``.
    n : int
        Maximum number of peaks returned (>= 1).
    fmin, fmax : float
        Band [Hz] in which peaks are searched (inclusive); ``fmax=None`` means
        the highest frequency.
    min_separation_hz : float, optional
        Peaks closer than this [Hz] to a larger, already accepted peak are
        discarded.

    Returns
    -------
    list of SpectralPeak
        Sorted by decreasing amplitude. A bin counts as a local maximum if it
        is strictly greater than one neighbour and not smaller than the other;
        end bins are never peaks.

    Notes
    -----
    With ``y0, y1, y2`` the values at bins ``k-1, k, k+1`` the vertex offset is
    ``p = (y0 - y2) / (2 (y0 - 2 y1 + y2))`` bins, ``|p| <= 1/2``, and the peak
    value is ``y1 - (y0 - y2) p / 4``.
    """
    fa, ya = _check_spectrum(f, amplitude)
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"n must be an integer >= 1, got {_plain(n)}")
    if fmax is None:
        fmax = float(fa[-1])
    if not fmax >= fmin:
        raise ParameterError(f"fmax={_plain(fmax)} Hz must be >= fmin={_plain(fmin)} Hz")
    if min_separation_hz is not None and not min_separation_hz >= 0:
        raise ParameterError(f"min_separation_hz must be >= 0 Hz, got {_plain(min_separation_hz)}")

    y0, y1, y2 = ya[:-2], ya[1:-1], ya[2:]
    is_max = ((y1 > y0) & (y1 >= y2)) | ((y1 >= y0) & (y1 > y2))
    idx = np.nonzero(is_max)[0] + 1
    idx = idx[(fa[idx] >= fmin) & (fa[idx] <= fmax)]
    candidates = [_interpolated_peak(fa, ya, k) for k in idx]
    candidates.sort(key=lambda pk: pk.amplitude, reverse=True)
    return _separated(candidates, n, min_separation_hz)
