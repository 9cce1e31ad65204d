"""Ride comfort: ISO 2631-1 frequency weightings and the Sperling ride index.

Accelerations are in m/s², sampled at a constant time step ``dt`` [s].

ISO 2631-1 weightings
---------------------
Each weighting is the product of four analogue filters (ISO 2631-1:1997,
Annex A; the parameters are repeated in ISO 8041:2005 Table 3.1 and in
ISO 2631-4 / ISO 8041-1 for ``Wb``)::

    high-pass   Hh(s) = s² / (s² + ω1 s/Q1 + ω1²)
    low-pass    Hl(s) = ω2² / (s² + ω2 s/Q2 + ω2²)           Q1 = Q2 = 1/√2
    a-v trans.  Ht(s) = (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²)
    upward step Hs(s) = (1 + s/(Q5 ω5) + s²/ω5²) / (1 + s/(Q6 ω6) + s²/ω6²) · ω5²/ω6²
    W(s) = K · Hh · Hl · Ht · Hs,     ωi = 2π fi

An infinite ``f3`` drops the numerator ``s/ω3`` term and infinite ``f5, f6``
drop the upward step.  Parameters (Hz):

=====  ====  ===  =====  =====  ====  ======  ====  =====  ====  =====
name   f1    f2   f3     f4     Q4    f5      Q5    f6     Q6    K
=====  ====  ===  =====  =====  ====  ======  ====  =====  ====  =====
Wk     0.4   100  12.5   12.5   0.63  2.37    0.91  3.35   0.91  1
Wd     0.4   100  2.0    2.0    0.63  ∞       --    ∞      --    1
Wb     0.4   100  16     16     0.55  2.5     0.9   4      0.95  1.024
Wc     0.4   100  8.0    8.0    0.63  ∞       --    ∞      --    1
We     0.4   100  1.0    1.0    0.63  ∞       --    ∞      --    1
Wj     0.4   100  ∞      ∞      --    3.75    0.91  5.32   0.91  1
Wf     0.08  0.63 ∞      0.25   0.86  0.0625  0.80  0.10   0.80  1
=====  ====  ===  =====  =====  ====  ======  ====  =====  ====  =====

Source: ISO 2631-1:1997 Tables A.1/A.2 (Wk, Wd, Wc, We, Wj, Wf) and
ISO 2631-4:2001 Table A.1 (Wb), as reproduced in ISO 8041:2005 Table 3.1
(quoted in the Larson Davis HVM200 Reference Manual, Table 3.1,
"Parameters and transfer functions of the frequency weightings (source:
ISO 8041)").  With these values |Wk| = 0.482, 0.967, 1.036, 0.769 at 1, 4, 8,
16 Hz and |Wd| = 0.853, 1.011, 0.890, 0.512 at 0.5, 1, 2, 4 Hz, the values
tabulated in ISO 2631-1 Table 3.

Sperling ride index
-------------------
Sperling's index ``Wz`` (Wertungszahl) for one sinusoidal component of peak
amplitude ``a`` [cm/s²] at frequency ``f`` [Hz] is ``Wz = (a B(f))^0.3``,
where the weighting function (the filter form used by Deutsche Bahn and in
Gangadharan, "Experimental and analytical ride comfort evaluation of a
railway coach", eqs. 7-8)::

    B_s(f) = 0.588 sqrt( (1.911 f² + (0.25 f²)²) /
                         ((1 - 0.277 f²)² + (1.563 f - 0.0368 f³)²) )   vertical
    B_w(f) = 1.25 B_s(f)                                              lateral

``B(f)³`` is the smooth fit of Sperling's original ``0.896¹⁰ F(f)/f`` — the
classical per-component form ``Wz = 0.896 (a³ F(f) / f)^(1/10)`` with the
tabulated correction factor ``F(f)`` (e.g. ``F = 0.325 f²`` for vertical
vibration 0.5-5.9 Hz) — so the constant 0.896 and the ``1/f`` are already
inside ``B`` and must not be applied again.  Several components combine as
``Wz = (Σ_i Wz_i¹⁰)^(1/10) = (Σ_i (a_i B(f_i))³)^(1/10)``.  Some authors
print 0.2777 instead of 0.277 in ``B_s``; the difference in ``Wz`` is below
0.2 % for f < 20 Hz.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import fft as _fft
from scipy import signal as _sig

from hldesign._cache import registered_function
from hldesign.analysis.spectra import (
    _check_choice,
    _check_dt,
    _check_signal,
)
from hldesign.errors import ParameterError
from hldesign.errors import plain_value as _plain

__all__ = [
    "ISO2631_PARAMETERS",
    "iso2631_vdv",
    "iso2631_weighted_rms",
    "iso2631_weighted_signal",
    "iso2631_weighting",
    "sperling_weighting",
    "sperling_wz",
    "weighting_magnitude",
]

_INF = math.inf
_Q = 1.0 / math.sqrt(2.0)

#: ISO 2631-1 / ISO 8041 weighting parameters, frequencies in Hz (see module doc).
ISO2631_PARAMETERS: dict[str, dict[str, float]] = {
    "Wk": dict(
        f1=0.4, f2=100.0, f3=12.5, f4=12.5, Q4=0.63, f5=2.37, Q5=0.91, f6=3.35, Q6=0.91, K=1.0
    ),
    "Wd": dict(f1=0.4, f2=100.0, f3=2.0, f4=2.0, Q4=0.63, f5=_INF, Q5=1.0, f6=_INF, Q6=1.0, K=1.0),
    "Wb": dict(
        f1=0.4, f2=100.0, f3=16.0, f4=16.0, Q4=0.55, f5=2.5, Q5=0.9, f6=4.0, Q6=0.95, K=1.024
    ),
    "Wc": dict(f1=0.4, f2=100.0, f3=8.0, f4=8.0, Q4=0.63, f5=_INF, Q5=1.0, f6=_INF, Q6=1.0, K=1.0),
    "We": dict(f1=0.4, f2=100.0, f3=1.0, f4=1.0, Q4=0.63, f5=_INF, Q5=1.0, f6=_INF, Q6=1.0, K=1.0),
    "Wj": dict(
        f1=0.4, f2=100.0, f3=_INF, f4=_INF, Q4=1.0, f5=3.75, Q5=0.91, f6=5.32, Q6=0.91, K=1.0
    ),
    "Wf": dict(
        f1=0.08, f2=0.63, f3=_INF, f4=0.25, Q4=0.86, f5=0.0625, Q5=0.80, f6=0.10, Q6=0.80, K=1.0
    ),
}


def _params(name: str) -> dict[str, float]:
    if not isinstance(name, str) or name not in ISO2631_PARAMETERS:
        raise ParameterError(f"weighting must be one of {sorted(ISO2631_PARAMETERS)}, got {name!r}")
    return ISO2631_PARAMETERS[name]


def _sections(name: str) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Second-order analogue sections ``(b, a, f_char)``: polynomials in s, char. freq [Hz]."""
    p = _params(name)
    w = {k: 2.0 * math.pi * p[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6")}
    secs = [
        (np.array([1.0, 0.0, 0.0]), np.array([1.0, w["f1"] / _Q, w["f1"] ** 2]), p["f1"]),
        (np.array([0.0, 0.0, w["f2"] ** 2]), np.array([1.0, w["f2"] / _Q, w["f2"] ** 2]), p["f2"]),
    ]
    if math.isfinite(p["f4"]):
        b = (
            np.array([0.0, 0.0, 1.0])
            if not math.isfinite(p["f3"])
            else np.array([0.0, 1.0 / w["f3"], 1.0])
        )
        a = np.array([1.0 / w["f4"] ** 2, 1.0 / (p["Q4"] * w["f4"]), 1.0])
        secs.append((b, a, p["f4"]))
    if math.isfinite(p["f5"]):
        b = np.array([1.0 / w["f5"] ** 2, 1.0 / (p["Q5"] * w["f5"]), 1.0]) * (
            w["f5"] ** 2 / w["f6"] ** 2
        )
        a = np.array([1.0 / w["f6"] ** 2, 1.0 / (p["Q6"] * w["f6"]), 1.0])
        secs.append((b, a, math.sqrt(p["f5"] * p["f6"])))
    b0, a0, fc0 = secs[0]
    secs[0] = (b0 * p["K"], a0, fc0)
    return secs


def iso2631_weighting(name: str = "Wk") -> tuple[np.ndarray, np.ndarray]:
    """Analogue transfer function of an ISO 2631-1 frequency weighting.

    Parameters
    ----------
    name : {"Wk", "Wd", "Wb", "Wc", "We", "Wj", "Wf"}
        ``Wk``: vertical (z) seated/standing/recumbent; ``Wd``: horizontal
        (x, y); ``Wb``: vertical, railway (ISO 2631-4); ``Wf``: motion
        sickness.  Parameters and sources in the module docstring.

    Returns
    -------
    b, a : ndarray
        Numerator and denominator coefficients in descending powers of the
        Laplace variable ``s`` [rad/s] (``scipy.signal.freqs`` convention).
        ``W(j 2π f)`` is dimensionless (weighted acceleration in m/s² per
        m/s² of input).

    Raises
    ------
    ParameterError
        Unknown weighting name.
    """
    b = np.array([1.0])
    a = np.array([1.0])
    for bs, as_, _ in _sections(name):
        b = np.polymul(b, bs)
        a = np.polymul(a, as_)
    b = np.trim_zeros(b, "f")
    return b, a


def _response(name: str, f: np.ndarray) -> np.ndarray:
    s = 2j * math.pi * np.asarray(f, dtype=float)
    h = np.ones_like(s)
    for bs, as_, _ in _sections(name):
        h = h * np.polyval(bs, s) / np.polyval(as_, s)
    return h


@functools.lru_cache(maxsize=16)
def _response_on_grid(name: str, nfft: int, dt: float) -> np.ndarray:
    """``W(j 2π f)`` on the ``rfft`` grid of ``nfft`` samples at ``dt`` (read-only, cached).

    A sweep evaluates thousands of records of the same length and step.
    """
    h = _response(name, np.fft.rfftfreq(nfft, dt))
    h.flags.writeable = False
    return h


@functools.lru_cache(maxsize=16)
def _sperling_band(n: int, dt: float, fmin: float, fmax: float, direction: str):
    """``(first, stop, B)``: the rfft bins ``first:stop`` of ``n`` samples in [fmin, fmax]
    and ``B(f)`` on them (read-only, cached); ``first == stop`` for an empty band."""
    f = np.fft.rfftfreq(n, dt)
    idx = np.flatnonzero((f >= fmin) & (f <= fmax))
    if idx.size == 0:
        return 0, 0, np.zeros(0)
    b = sperling_weighting(f[idx[0]:idx[-1] + 1], direction)
    b.flags.writeable = False
    return int(idx[0]), int(idx[-1]) + 1, b


def _band_amplitudes(x: np.ndarray, first: int, stop: int, axis: int) -> np.ndarray:
    """One-sided amplitudes of bins ``first:stop`` of ``x`` with its mean removed.

    The same numbers as ``amplitude_spectrum(x, dt, window="rect", detrend="mean")``
    restricted to those bins (up to round-off): ``|X_k| / n``, doubled except at
    DC and, for even ``n``, the Nyquist bin.
    """
    n = x.shape[axis]
    spec = _fft.rfft(x - np.mean(x, axis=axis, keepdims=True), axis=axis)
    amp = np.abs(np.take(spec, np.arange(first, stop), axis=axis)) / n
    k = np.arange(first, stop)
    scale = np.where((k == 0) | ((n % 2 == 0) & (k == n // 2)), 1.0, 2.0)
    shape = [1] * x.ndim
    shape[axis] = scale.size
    return amp * scale.reshape(shape)


def weighting_magnitude(name: str, f) -> np.ndarray:
    """Modulus ``|W(j 2π f)|`` of an ISO 2631-1 weighting.

    Parameters
    ----------
    name : str
        Weighting name, see :func:`iso2631_weighting`.
    f : array_like
        Frequencies [Hz], >= 0.

    Returns
    -------
    ndarray
        Dimensionless weighting factor, same shape as ``f``.
    """
    fa = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(fa)) or np.any(fa < 0):
        raise ParameterError("f must contain finite frequencies >= 0 Hz")
    return np.abs(_response(name, fa))


def iso2631_weighted_signal(
    acc, dt: float, weighting: str = "Wk", method: str = "fft", axis: int = -1
) -> np.ndarray:
    """Frequency-weighted acceleration time history ``a_w(t)`` [m/s²].

    Parameters
    ----------
    acc : array_like
        Acceleration [m/s²], 1-D or 2-D (``axis`` is the time axis).
    dt : float
        Sampling interval [s].
    weighting : str
        ISO weighting name (see :func:`iso2631_weighting`).
    method : {"fft", "bilinear"}
        ``"fft"`` (default): the record is zero-padded to at least twice its
        length and multiplied in the frequency domain by the exact analogue
        response ``W(j 2π f)`` (magnitude and phase), i.e. a linear
        convolution with the weighting starting at rest; exact up to the
        Nyquist frequency.  ``"bilinear"``: cascade of second-order sections,
        each discretised by the bilinear transform pre-warped at its own
        characteristic frequency, run causally (``scipy.signal.sosfilt``);
        at 1 kHz sampling |W| is within about 2 % of the analogue weighting
        up to 80 Hz.

    Returns
    -------
    ndarray
        Weighted acceleration [m/s²], same shape as ``acc``.
    """
    dt = _check_dt(dt)
    x, axis = _check_signal(acc, "acc", 4, axis)
    _params(weighting)
    _check_choice(method, ("fft", "bilinear"), "method")
    n = x.shape[axis]
    if method == "fft":
        nfft = _fft.next_fast_len(2 * n, real=True)
        spec = _fft.rfft(x, n=nfft, axis=axis)
        h = _response_on_grid(weighting, nfft, dt)
        shape = [1] * x.ndim
        shape[axis] = h.size
        y = _fft.irfft(spec * h.reshape(shape), n=nfft, axis=axis)
        return y[(slice(None),) * axis + (slice(0, n),)]
    # a copy: sosfilt needs a writable array, the cached sections stay read-only
    return _sig.sosfilt(_bilinear_sos(weighting, dt).copy(), x, axis=axis)


@functools.lru_cache(maxsize=16)
def _bilinear_sos(weighting: str, dt: float) -> np.ndarray:
    """Second-order sections of ``weighting`` at sampling interval ``dt`` [s] (read-only;
    built once per weighting and step: a Monte Carlo filters every channel of every
    crossing with the same few)."""
    fs = 1.0 / dt
    sos = []
    for bs, as_, fc in _sections(weighting):
        wc = 2.0 * math.pi * fc
        if wc * dt / 2.0 >= math.pi / 2.0 * 0.999:
            raise ParameterError(
                f"dt={_plain(dt)} s is too coarse for weighting {weighting}: its {fc:g} Hz "
                f"section is at or above the Nyquist frequency {fs / 2:g} Hz"
            )
        # bilinear transform s = K (z-1)/(z+1), K = wc / tan(wc dt / 2) (pre-warping)
        k_fs = wc / math.tan(wc * dt / 2.0) / 2.0
        bz, az = _sig.bilinear(bs, as_, fs=k_fs)
        bz = np.concatenate([np.zeros(3 - bz.size), bz])
        az = np.concatenate([np.zeros(3 - az.size), az])
        sos.append(np.concatenate([bz, az]) / az[0])
    out = np.array(sos)
    out.setflags(write=False)
    return out


def iso2631_weighted_rms(
    acc, dt: float, weighting: str = "Wk", method: str = "fft", axis: int = -1
):
    """Frequency-weighted r.m.s. acceleration ``a_w`` (ISO 2631-1 eq. 1) [m/s²].

    ``a_w = sqrt(mean(a_w(t)²))`` over the record, with ``a_w(t)`` from
    :func:`iso2631_weighted_signal` (same parameters).  For a long record of
    a sine of amplitude ``A`` at ``f`` this tends to ``A/√2 · |W(f)|``.

    Returns
    -------
    float or ndarray
        Weighted r.m.s. [m/s²]; one value per channel for 2-D input.
    """
    y = iso2631_weighted_signal(acc, dt, weighting, method, axis)
    ax = axis % y.ndim
    r = np.sqrt(np.mean(y**2, axis=ax))
    return float(r) if np.ndim(r) == 0 else r


def iso2631_vdv(acc, dt: float, weighting: str = "Wk", method: str = "fft", axis: int = -1):
    """Fourth-power vibration dose value (ISO 2631-1 eq. 9) [m/s^1.75].

    ``VDV = (∫ a_w(t)⁴ dt)^(1/4)`` over the record, ``a_w(t)`` from
    :func:`iso2631_weighted_signal`.  For a sine of amplitude ``A``,
    weighted amplitude ``Aw = A |W(f)|`` and duration ``T``,
    ``VDV = Aw (3T/8)^(1/4)``.

    Returns
    -------
    float or ndarray
        VDV [m/s^1.75]; one value per channel for 2-D input.
    """
    dt = _check_dt(dt)
    y = iso2631_weighted_signal(acc, dt, weighting, method, axis)
    ax = axis % y.ndim
    v = np.sum(y**4, axis=ax) * dt
    r = v**0.25
    return float(r) if np.ndim(r) == 0 else r


# --------------------------------------------------------------------------
# Sperling
# --------------------------------------------------------------------------
_SPERLING_DIRECTIONS = ("vertical", "lateral")


def sperling_weighting(f, direction: str = "vertical") -> np.ndarray:
    """Sperling frequency weighting ``B(f)`` (dimensionless; f in Hz).

    ``B_s`` (vertical) and ``B_w = 1.25 B_s`` (lateral); formula and sources
    in the module docstring.  ``B`` carries the constant and the ``1/f``
    factor of the classical Sperling formula.

    Parameters
    ----------
    f : array_like
        Frequencies [Hz], >= 0.
    direction : {"vertical", "lateral"}
        Direction of the acceleration.

    Returns
    -------
    ndarray
        ``B(f)``, same shape as ``f``.
    """
    _check_choice(direction, _SPERLING_DIRECTIONS, "direction")
    fa = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(fa)) or np.any(fa < 0):
        raise ParameterError("f must contain finite frequencies >= 0 Hz")
    f2 = fa * fa
    num = 1.911 * f2 + (0.25 * f2) ** 2
    den = (1.0 - 0.277 * f2) ** 2 + (1.563 * fa - 0.0368 * f2 * fa) ** 2
    b = 0.588 * np.sqrt(num / den)
    return b * 1.25 if direction == "lateral" else b


def sperling_wz(
    acc,
    dt: float,
    direction: str = "vertical",
    method: str = "spectrum",
    fmin: float = 0.5,
    fmax: float = 30.0,
    axis: int = -1,
):
    """Sperling ride index ``Wz`` of an acceleration record.

    Parameters
    ----------
    acc : array_like
        Acceleration [m/s²] (converted internally to cm/s², the unit of the
        classical formula), 1-D or 2-D (``axis`` is the time axis).
    dt : float
        Sampling interval [s].
    direction : {"vertical", "lateral"}
        Selects ``B_s`` or ``B_w``.
    method : {"spectrum", "rms"}
        ``"spectrum"`` (default): the one-sided amplitude spectrum
        (rectangular window, mean removed) gives component amplitudes ``a_i``
        [cm/s²] at ``f_i`` and ``Wz = (Σ_i (a_i B(f_i))³)^(1/10)``, summed over
        ``fmin <= f_i <= fmax``.  Exact for tones on FFT bins (records holding
        whole periods); for broadband signals the cubic sum depends on the
        record length.  ``"rms"``: energy form ``Wz = (Σ_i (a_i B_i)²)^0.15
        = (√2 a_w,B)^0.3`` with ``a_w,B`` the B-weighted r.m.s. [cm/s²]; equal
        to the spectrum form for a single tone and independent of the record
        length.
    fmin, fmax : float
        Evaluation band [Hz] (Sperling's method: 0.5-30 Hz).

    Returns
    -------
    float or ndarray
        ``Wz`` (dimensionless); one per channel for 2-D input.  Scaling: for a
        single tone ``Wz ∝ a^0.3``.
    """
    dt = _check_dt(dt)
    _check_choice(direction, _SPERLING_DIRECTIONS, "direction")
    _check_choice(method, ("spectrum", "rms"), "method")
    if not (math.isfinite(fmin) and math.isfinite(fmax) and 0.0 <= fmin < fmax):
        raise ParameterError(f"need 0 <= fmin < fmax (Hz), got fmin={_plain(fmin)}, "
                             f"fmax={_plain(fmax)}")
    x, axis = _check_signal(acc, "acc", 4, axis)
    first, stop, b = _sperling_band(x.shape[axis], dt, float(fmin), float(fmax), direction)
    if first == stop:
        raise ParameterError(
            f"no spectral line in [{fmin}, {fmax}] Hz: the record of "
            f"{x.shape[axis]} samples at dt={dt} s is too short or too coarse"
        )
    a_cm = _band_amplitudes(x, first, stop, axis) * 100.0  # m/s² -> cm/s²
    shape = [1] * a_cm.ndim
    shape[axis] = b.size
    ab = a_cm * b.reshape(shape)
    if method == "spectrum":
        wz = np.sum(ab**3, axis=axis) ** 0.1
    else:
        wz = np.sum(ab**2, axis=axis) ** 0.15
    return float(wz) if np.ndim(wz) == 0 else wz

registered_function("analysis.comfort._response_on_grid", _response_on_grid)
registered_function("analysis.comfort._sperling_band", _sperling_band)
registered_function("analysis.comfort._bilinear_sos", _bilinear_sos)
