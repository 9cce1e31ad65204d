"""ISO 2631-1 and Sperling frequency weightings as discrete-time linear filters for CasADi graphs.

Each weighting is the cascade of second-order analogue sections of ISO 2631-1
Annex A (high-pass, low-pass, acceleration-velocity transition, upward step;
parameters in :data:`hldesign.analysis.comfort.ISO2631_PARAMETERS`).  Every
section is discretised with the bilinear transform pre-warped at its own
characteristic frequency (the same discretisation as
``iso2631_weighted_signal(..., method="bilinear")``), and the cascade is
written as one discrete state-space system::

    z[k+1] = A z[k] + B a[k],     a_w[k] = C z[k] + D a[k],     z[0] = 0

which is linear, so it can sit inside a CasADi expression graph (a
``mapaccum`` over the samples) and be differentiated exactly.  The filter is
started at rest, as the FFT method of :mod:`hldesign.analysis.comfort` is.
:meth:`WeightingFilter.magnitude` is checked against
:func:`hldesign.analysis.weighting_magnitude` in the tests.

Sperling weighting (``"Bs"`` vertical, ``"Bw"`` lateral)
--------------------------------------------------------
``B_s(f)`` of :func:`hldesign.analysis.sperling_weighting` is the modulus of a
rational function: with ``x = j f`` (f in Hz),
``(1 - 0.277 f²)² + (1.563 f - 0.0368 f³)² = |1 + 1.563 x + 0.277 x² + 0.0368 x³|²``
and ``1.911 f² + (0.25 f²)² = |x (√1.911 + 0.25 x)|²``, so with ``x = s / 2π``::

    B_s(s) = 0.588 x (√1.911 + 0.25 x) / (1 + 1.563 x + 0.277 x² + 0.0368 x³)

has ``|B_s(j 2π f)| = B_s(f)`` exactly.  The denominator is Hurwitz (poles at
0.724 Hz, real, and a pair at 6.13 Hz, ζ = 0.555) and the zeros (0 and
-5.53 Hz) are in the closed left half-plane, so the filter is stable and
minimum-phase.  It is realised as one second-order section (numerator over
the complex pole pair, pre-warped at 6.13 Hz) and one first-order section
(the real pole, pre-warped at 0.724 Hz), discretised like the ISO sections;
``B_w = 1.25 B_s``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy import signal as _sig

from hldesign._cache import registered
from hldesign.analysis.comfort import ISO2631_PARAMETERS
from hldesign.errors import ParameterError

__all__ = ["SPERLING_WEIGHTINGS", "WeightingFilter", "weighting_filter"]

_Q = 1.0 / math.sqrt(2.0)


#: Sperling weightings: name -> factor on ``B_s`` (``B_w = 1.25 B_s``).
SPERLING_WEIGHTINGS = {"Bs": 1.0, "Bw": 1.25}


def _sperling_sections(gain: float):
    """Analogue sections of ``gain * B_s(s)`` (see the module docstring)."""
    tw = 2.0 * math.pi
    # denominator in x = s / 2 pi: 0.0368 (x - x_r) (x^2 - 2 Re(x_c) x + |x_c|^2)
    roots = np.roots([0.0368, 0.277, 1.563, 1.0])
    x_r = float(np.real(roots[np.argmin(np.abs(np.imag(roots)))]))
    x_c = roots[np.argmax(np.imag(roots))]
    # in s: x - x_r = (s - 2 pi x_r) / 2 pi, quadratic / (2 pi)^2: constant 0.0368 / (2 pi)^3
    a2 = np.array([1.0, -2.0 * tw * float(np.real(x_c)), (tw * abs(x_c)) ** 2])
    a1 = np.array([1.0, -tw * x_r])
    # numerator 0.588 x (sqrt(1.911) + 0.25 x) = 0.588 (0.25 s^2 / (2 pi)^2 + sqrt(1.911) s / 2 pi)
    k = gain * 0.588 * tw**3 / 0.0368
    b2 = k * np.array([0.25 / tw**2, math.sqrt(1.911) / tw, 0.0])
    return [(b2, a2, float(abs(x_c))), (np.array([1.0]), a1, float(-x_r))]


def _analogue_sections(name: str):
    """Analogue sections ``(b, a, f_char [Hz])`` (polynomials in s, order <= 2)."""
    if name in SPERLING_WEIGHTINGS:
        return _sperling_sections(SPERLING_WEIGHTINGS[name])
    if name not in ISO2631_PARAMETERS:
        raise ParameterError(f"weighting must be one of "
                             f"{sorted(ISO2631_PARAMETERS) + sorted(SPERLING_WEIGHTINGS)}, "
                             f"got {name!r}")
    p = ISO2631_PARAMETERS[name]
    w = {k: 2.0 * math.pi * p[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6")}
    secs = [
        (np.array([p["K"], 0.0, 0.0]), np.array([1.0, w["f1"] / _Q, w["f1"] ** 2]), p["f1"]),
        (np.array([0.0, 0.0, w["f2"] ** 2]), np.array([1.0, w["f2"] / _Q, w["f2"] ** 2]), p["f2"]),
    ]
    if math.isfinite(p["f4"]):
        b = (np.array([0.0, 0.0, 1.0]) if not math.isfinite(p["f3"])
             else np.array([0.0, 1.0 / w["f3"], 1.0]))
        secs.append((b, np.array([1.0 / w["f4"] ** 2, 1.0 / (p["Q4"] * w["f4"]), 1.0]), p["f4"]))
    if math.isfinite(p["f5"]):
        b = np.array([1.0 / w["f5"] ** 2, 1.0 / (p["Q5"] * w["f5"]), 1.0]) * (
            w["f5"] ** 2 / w["f6"] ** 2)
        a = np.array([1.0 / w["f6"] ** 2, 1.0 / (p["Q6"] * w["f6"]), 1.0])
        secs.append((b, a, math.sqrt(p["f5"] * p["f6"])))
    return secs


class WeightingFilter:
    """A discrete ISO 2631-1 or Sperling weighting ``a -> a_w`` at sample time ``dt``.

    Parameters
    ----------
    name : str
        ``"Wk"`` (vertical), ``"Wd"`` (horizontal), or any name of
        :data:`~hldesign.analysis.comfort.ISO2631_PARAMETERS`; ``"Bs"`` / ``"Bw"``:
        Sperling ``B_s`` (vertical) / ``B_w = 1.25 B_s`` (lateral), see the module
        docstring.
    dt : float
        Sample time [s]; every section's characteristic frequency must lie
        below the Nyquist frequency ``1 / (2 dt)``.

    Attributes
    ----------
    A, B, C, D : ndarray
        Discrete state-space matrices (``A`` is ``n x n``, ``B`` ``n x 1``,
        ``C`` ``1 x n``, ``D`` ``1 x 1``); input and output in m/s².
    sos : ndarray
        The same filter as second-order sections (``scipy.signal`` layout).
    """

    def __init__(self, name: str = "Wk", dt: float = 1e-3):
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt = {dt!r} s must be a positive number")
        self.name = name
        self.dt = float(dt)
        sos = []
        for bs, as_, fc in _analogue_sections(name):
            wc = 2.0 * math.pi * fc
            if wc * dt / 2.0 >= 0.999 * math.pi / 2.0:
                raise ParameterError(
                    f"dt = {dt:g} s is too coarse for weighting {name}: its {fc:g} Hz section "
                    f"is at or above the Nyquist frequency {0.5 / dt:g} Hz")
            k_fs = wc / math.tan(wc * dt / 2.0) / 2.0  # pre-warped bilinear transform
            # leading zeros would add a spurious pole-zero pair at z = -1
            bz, az = _sig.bilinear(np.trim_zeros(bs, "f"), np.trim_zeros(as_, "f"), fs=k_fs)
            # descending powers of z, same degree: b0 + b1 z^-1 (+ b2 z^-2); a first-order
            # section is padded with a trailing zero
            bz = np.concatenate([np.zeros(az.size - bz.size), bz])
            bz = np.concatenate([bz, np.zeros(3 - bz.size)])
            az = np.concatenate([az, np.zeros(3 - az.size)])
            sos.append(np.concatenate([bz, az]) / az[0])
        self.sos = np.array(sos)
        self.A, self.B, self.C, self.D = self._cascade_state_space()

    def _cascade_state_space(self):
        A = np.zeros((0, 0))
        B = np.zeros((0, 1))
        C = np.zeros((1, 0))
        D = np.ones((1, 1))
        for row in self.sos:
            a2, b2, c2, d2 = _sig.tf2ss(row[:3], row[3:])  # one section, 2 states
            n1 = A.shape[0]
            # series connection: the section's input is the cascade's output so far
            A = np.block([[A, np.zeros((n1, 2))], [b2 @ C, a2]])
            B = np.vstack([B, b2 @ D])
            C = np.hstack([d2 @ C, c2])
            D = d2 @ D
        return A, B, C, D

    @property
    def n_states(self) -> int:
        """Number of filter states."""
        return self.A.shape[0]

    def analogue_response(self, f) -> np.ndarray:
        """Complex response of the analogue prototype at ``j 2 pi f`` (f [Hz])."""
        s = 2j * math.pi * np.asarray(f, dtype=float)
        h = np.ones_like(s)
        for bs, as_, _ in _analogue_sections(self.name):
            h = h * np.polyval(bs, s) / np.polyval(as_, s)
        return h

    def frequency_response(self, f) -> np.ndarray:
        """Complex response ``W(exp(j 2 pi f dt))`` at frequencies ``f`` [Hz]."""
        z = np.exp(2j * math.pi * np.asarray(f, dtype=float) * self.dt)
        n = self.n_states
        out = np.empty(z.shape, dtype=complex)
        for i, zi in np.ndenumerate(z):
            x = np.linalg.solve(zi * np.eye(n) - self.A, self.B)
            out[i] = (self.C @ x + self.D)[0, 0]
        return out

    def magnitude(self, f) -> np.ndarray:
        """``|W|`` (dimensionless) at frequencies ``f`` [Hz]."""
        return np.abs(self.frequency_response(f))

    def apply(self, acc, axis: int = -1) -> np.ndarray:
        """Weighted signal of ``acc`` [m/s²] (numpy; filter at rest at the first sample)."""
        return _sig.sosfilt(self.sos, np.asarray(acc, dtype=float), axis=axis)

    def weighted_rms(self, acc, axis: int = -1):
        """Weighted r.m.s. [m/s²] of ``acc`` along ``axis``."""
        y = self.apply(acc, axis=axis)
        return np.sqrt(np.mean(y**2, axis=axis))

    def step_function(self) -> ca.Function:
        """CasADi Function ``(z, a) -> (z_next, a_w)`` of one sample."""
        z = ca.SX.sym("z", self.n_states)
        a = ca.SX.sym("a")
        zn = ca.mtimes(ca.DM(self.A), z) + ca.DM(self.B) * a
        y = ca.mtimes(ca.DM(self.C), z) + ca.DM(self.D) * a
        return ca.Function(f"iso_{self.name}_step", [z, a], [zn, y], ["z", "a"], ["z_next", "a_w"])

    def casadi_filter(self, n: int) -> ca.Function:
        """CasADi Function ``a (1 x n) -> a_w (1 x n)`` built with ``mapaccum``."""
        acc = self.step_function().mapaccum(f"iso_{self.name}_filter", int(n))
        a = ca.MX.sym("a", 1, int(n))
        _, y = acc(ca.DM.zeros(self.n_states), a)
        return ca.Function(f"iso_{self.name}_{n}", [a], [y], ["a"], ["a_w"])

    def weighted_rms_expr(self, a_row):
        """CasADi expression of the weighted r.m.s. [m/s²] of a ``1 x n`` row ``a_row``."""
        n = a_row.size2() if a_row.size1() == 1 else a_row.size1()
        y = self.casadi_filter(n)(ca.reshape(a_row, 1, n))
        return ca.sqrt(ca.sumsqr(y) / n)


_CACHE: dict = registered("design.comfort_filter._CACHE")


def weighting_filter(name: str = "Wk", dt: float = 1e-3) -> WeightingFilter:
    """Cached :class:`WeightingFilter` for ``(name, dt)``."""
    key = (name, float(dt))
    if key not in _CACHE:
        _CACHE[key] = WeightingFilter(name, dt)
    return _CACHE[key]
