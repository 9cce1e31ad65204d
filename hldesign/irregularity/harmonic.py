"""Random profiles: sums of cosines and their synthesis from a spectrum."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hldesign._cache import registered, trim
from hldesign.errors import ParameterError
from hldesign.irregularity._checks import (
    _as_float_array,
    _check_finite,
    _check_positive,
    _check_seed,
)
from hldesign.irregularity.profile import Profile
from hldesign.irregularity.spectra import Spectrum, get_psd, psd_from_dict

__all__ = ["HarmonicProfile", "evaluated_together", "harmonic_parts", "synthesize"]

#: Upper bound on the number of (point x component) phase values held in memory
#: at once by :meth:`HarmonicProfile.__call__` (2**21 doubles = 16 MiB).
_MAX_CHUNK_ELEMENTS = 2**21

#: Inputs with at least this many points that form a uniform grid are evaluated
#: with the block-factorised complex product (same values, much faster).
_UNIFORM_MIN_POINTS = 4096


#: Uniform grids of at least this many points are sampled by the chirp z-transform
#: when the wavenumbers form a comb (synthesised spectra).
_CZT_MIN_POINTS = 64

#: Points per chirp z-transform block (keeps the chirp phase theta k^2 / 2 below ~1e4 rad).
_CZT_BLOCK = 8192


class _Bluestein:
    """``X_k = sum_n x_n exp(i theta n k)``, ``k < m``, by Bluestein's FFT convolution."""

    def __init__(self, n: int, m: int, theta: float) -> None:
        from scipy import fft

        self._fft = fft
        self.n, self.m = n, m
        size = fft.next_fast_len(n + m - 1)
        q = np.arange(max(n, m), dtype=np.int64)
        half = np.exp(0.5j * theta * (q * q).astype(float))  # w^(q^2 / 2)
        self._pre = half[:n]
        self._post = half[:m]
        b = np.zeros(size, dtype=complex)
        b[:m] = np.conj(half[:m])
        b[size - n + 1:] = np.conj(half[1:n])[::-1]
        self._b = fft.fft(b)
        self._size = size
        self._factors: dict = {}

    def __call__(self, x: np.ndarray) -> np.ndarray:
        a = self._fft.fft(x * self._pre, self._size)
        return self._post * self._fft.ifft(a * self._b)[: self.m]

    def comb_block(self, c: np.ndarray, w0: float, dw: float, xs: float, dx: float,
                   m: int) -> np.ndarray:
        """``Re sum_i c_i exp(i (w0 + i dw) (xs + j dx))`` for ``j < m`` (``m <= self.m``).

        The comb's phase factors at the block start (``exp(i i dw xs)``, folded into
        the chirp pre-multiplier) and along the block (``exp(i w0 x_j)``, folded into
        the post-multiplier) are kept per block, so realisations of one spectrum on
        one grid (a Monte Carlo run) compute only the two FFTs.
        """
        key = (float(w0), float(dw), float(xs), float(dx), int(m))
        f = self._factors.pop(key, None)
        if f is None:
            idx = np.arange(self.n)
            pre = self._pre * np.exp(1j * (idx * dw) * xs)
            post = self._post[:m] * np.exp(1j * (w0 * (xs + dx * np.arange(m))))
            f = (pre, post)
        self._factors[key] = f
        trim(self._factors, 8)
        a = self._fft.fft(c * f[0], self._size)  # c: (n,) or (rows, n), one FFT per row
        return (self._fft.ifft(a * self._b)[..., :m] * f[1]).real


#: Recent Bluestein plans, keyed by (components, points, theta): realisations of one
#: spectrum share their wavenumber comb, so a Monte Carlo run reuses one plan.
_PLANS: dict = registered("irregularity.harmonic._PLANS")


def _bluestein(n: int, m: int, theta: float) -> _Bluestein:
    """A (cached) :class:`_Bluestein` transform of ``n`` inputs to ``m`` outputs."""
    key = (n, m, float(theta))
    plan = _PLANS.pop(key, None) or _Bluestein(n, m, theta)
    _PLANS[key] = plan  # most recent last
    trim(_PLANS, 8)
    return plan


def _uniform_comb(w: np.ndarray) -> tuple[float, float] | None:
    """``(W0, dW)`` [rad/m] if the wavenumbers are ``W0 + i dW`` (to rounding), else None."""
    n = w.size
    if n < 16:
        return None
    dw = (w[-1] - w[0]) / (n - 1)
    if not dw > 0:
        return None
    if np.max(np.abs(w - (w[0] + dw * np.arange(n)))) > 1e-13 * np.max(np.abs(w)):
        return None
    return float(w[0]), float(dw)


def _uniform_step(flat: np.ndarray, min_points: int = _UNIFORM_MIN_POINTS) -> float | None:
    """Return the step [m] if ``flat`` is a uniform grid (to rounding), else None."""
    n = flat.size
    if n < max(min_points, 2) or not np.isfinite(flat[0]) or not np.isfinite(flat[-1]):
        return None
    dx = (flat[-1] - flat[0]) / (n - 1)
    if dx == 0.0:
        return None
    ideal = flat[0] + dx * np.arange(n)
    scale = max(abs(flat[0]), abs(flat[-1]))
    if np.max(np.abs(flat - ideal)) <= 1e-13 * scale + 1e-300:
        return float(dx)
    return None


def _czt_rows(profiles, x0: float, dx: float, n: int, derivative: bool) -> np.ndarray:
    """``(len(profiles), n)`` values (or slopes) of profiles on one wavenumber comb with
    the same number of components at ``x0 + j dx``: one FFT per block and profile, the
    profiles as rows of one transform (the numbers of each profile alone)."""
    w0, dw = profiles[0]._comb
    c = np.stack([p._comb_coefficients(derivative) for p in profiles])
    out = np.empty((len(profiles), n), dtype=float)
    block = min(n, _CZT_BLOCK)
    chirp = _bluestein(profiles[0].n_components, block, dw * dx)
    for j0 in range(0, n, block):
        m = min(block, n - j0)
        out[:, j0:j0 + m] = chirp.comb_block(c, w0, dw, x0 + dx * j0, dx, m)
    return out


class _Group:
    """Harmonic profiles evaluated together (:func:`evaluated_together`): the first one
    sampled on a grid samples every member on its comb there that has not been sampled
    there yet; the others take theirs (a member sampled again computes alone)."""

    def __init__(self, members) -> None:
        self.members = list(members)
        self.ready: dict = {}
        self.taken: set = set()

    def values(self, profile, key) -> np.ndarray:
        mine = (id(profile), key)
        hit = self.ready.pop(mine, None)
        if hit is None:
            same = [p for p in self.members
                    if (p is profile or (id(p), key) not in self.taken)
                    and p._comb == profile._comb and p.n_components == profile.n_components]
            if mine in self.taken:
                same = [profile]
            rows = _czt_rows(same, *key)
            for p, row in zip(same, rows):
                if p is not profile:
                    self.ready[(id(p), key)] = row
            hit = rows[same.index(profile)]
        self.taken.add(mine)
        return hit


def harmonic_parts(profile) -> list:
    """The :class:`HarmonicProfile` terms of a profile (through faded, scaled and summed
    profiles), or ``[]``."""
    if isinstance(profile, HarmonicProfile):
        return [profile]
    if hasattr(profile, "terms"):
        return [h for t in profile.terms for h in harmonic_parts(t)]
    inner = getattr(profile, "profile", None) or getattr(profile, "base", None)
    return harmonic_parts(inner) if isinstance(inner, Profile) else []


@contextlib.contextmanager
def evaluated_together(profiles):
    """Within the block, harmonic profiles on a wavenumber comb are sampled together.

    The realisations of one spectrum (the lanes of a batch) share their comb: the first
    of them sampled on a uniform grid (chirp z-transform) samples all of them there, one
    FFT over their rows per block, and each of the others takes its values when it is
    sampled on that grid -- the numbers each computes alone, bit for bit.

    Parameters
    ----------
    profiles : iterable of Profile
        Profiles (faded, scaled and summed ones are searched for their harmonic terms).
    """
    members = [h for p in profiles for h in harmonic_parts(p)
               if h._comb is not None and getattr(h, "_group", None) is None]
    group = _Group(members)
    for h in members:
        h._group = group
    try:
        yield group
    finally:
        for h in members:
            h._group = None
        group.ready.clear()
        group.taken.clear()


class HarmonicProfile(Profile):
    r"""Sum of cosines :math:`z(x) = \sum_i a_i \cos(\Omega_i x + \varphi_i)`.

    Evaluation is chunked over the points so that at most about 2**21 phase
    values are held in memory, which keeps 10^6 points x 2000 components at a
    few tens of MB (run time is then dominated by the 2e9 cosines, some
    seconds).

    Parameters
    ----------
    amplitudes : array_like
        Amplitudes ``a_i`` [m].
    wavenumbers : array_like
        Spatial angular frequencies ``Omega_i`` [rad/m].
    phases : array_like
        Phases ``phi_i`` [rad].
    synthesis : dict, optional
        Recipe of :func:`synthesize` that produced the components (psd, band,
        number of components, seed, gain); when present :meth:`to_dict`
        stores the recipe instead of the arrays.

    Raises
    ------
    ParameterError
        If the arrays are not 1-D of equal length or contain non-finite values.
    """

    type_name = "harmonic"

    def __init__(
        self,
        amplitudes: Sequence[float] | np.ndarray,
        wavenumbers: Sequence[float] | np.ndarray,
        phases: Sequence[float] | np.ndarray,
        synthesis: dict[str, Any] | None = None,
    ) -> None:
        a = np.array(amplitudes, dtype=float).ravel()
        w = np.array(wavenumbers, dtype=float).ravel()
        p = np.array(phases, dtype=float).ravel()
        if not (a.size == w.size == p.size):
            raise ParameterError(
                "HarmonicProfile: amplitudes, wavenumbers and phases must have equal length, "
                f"got {a.size}, {w.size}, {p.size}"
            )
        for nm, arr in (("amplitudes", a), ("wavenumbers", w), ("phases", p)):
            if not np.all(np.isfinite(arr)):
                raise ParameterError(f"HarmonicProfile: {nm} contain non-finite values")
        for arr in (a, w, p):
            arr.setflags(write=False)
        self.amplitudes = a
        self.wavenumbers = w
        self.phases = p
        self.synthesis = dict(synthesis) if synthesis is not None else None
        self._comb = _uniform_comb(w)
        self._group = None  # set by evaluated_together()

    @property
    def n_components(self) -> int:
        """Number of cosine components."""
        return int(self.amplitudes.size)

    @property
    def variance(self) -> float:
        """Spatial variance ``sum(a_i**2) / 2`` [m^2] (distinct nonzero Omega_i)."""
        return float(0.5 * np.sum(self.amplitudes**2))

    def _evaluate(self, x: np.ndarray, derivative: bool) -> np.ndarray:
        xa = _as_float_array(x)
        flat = xa.ravel()
        if self.n_components == 0:
            return np.zeros(xa.shape)
        # the chirp z-transform pays from a few dozen points (the start-state grid of a
        # sweep task: ~600 points x 2000 components), the block product from thousands
        dx = _uniform_step(flat, _CZT_MIN_POINTS if self._comb is not None
                           else _UNIFORM_MIN_POINTS)
        if dx is not None:
            if self._comb is not None:
                out = self._evaluate_czt(flat[0], dx, flat.size, derivative)
            else:
                out = self._evaluate_uniform(flat[0], dx, flat.size, derivative)
        else:
            out = self._evaluate_direct(flat, derivative)
        return out.reshape(xa.shape)

    def _evaluate_direct(self, flat: np.ndarray, derivative: bool) -> np.ndarray:
        # z = cos(x Omega^T + phi) @ a, in chunks of points
        if derivative:
            func, weights = np.sin, -self.amplitudes * self.wavenumbers
        else:
            func, weights = np.cos, self.amplitudes
        out = np.empty(flat.size, dtype=float)
        chunk = max(1, _MAX_CHUNK_ELEMENTS // self.n_components)
        for start in range(0, flat.size, chunk):
            arg = np.multiply.outer(flat[start : start + chunk], self.wavenumbers)
            arg += self.phases
            func(arg, out=arg)
            out[start : start + chunk] = arg @ weights
        return out

    def _evaluate_uniform(self, x0: float, dx: float, n: int, derivative: bool) -> np.ndarray:
        # Uniform grid x = x0 + (m B + j) dx: exp(i(Omega x + phi)) factorises into
        # E[j, i] = exp(i Omega_i j dx) times F[i, m] = exp(i(Omega_i (x0 + m B dx) + phi_i)),
        # so z[m, j] = Re(E @ (w * F)) is one complex matrix product (BLAS) and only
        # (B + M) N complex exponentials.  w = a for z, w = i a Omega for dz/dx.
        w = self.wavenumbers
        weights = (1j * self.amplitudes * w) if derivative else self.amplitudes.astype(complex)
        n_comp = self.n_components
        block = max(1, min(n, _MAX_CHUNK_ELEMENTS // (8 * n_comp) or 1))
        n_blocks = -(-n // block)
        e = np.exp(1j * np.multiply.outer(np.arange(block) * dx, w))  # (B, N)
        out = np.empty(n_blocks * block, dtype=float)
        group = max(1, _MAX_CHUNK_ELEMENTS // (8 * n_comp))
        for m0 in range(0, n_blocks, group):
            m = np.arange(m0, min(n_blocks, m0 + group))
            base = x0 + m * (block * dx)  # (G,)
            f = np.exp(1j * (np.multiply.outer(w, base) + self.phases[:, None]))  # (N, G)
            f *= weights[:, None]
            zz = (e @ f).real  # (B, G)
            out[m0 * block : (m0 + m.size) * block] = zz.T.ravel()
        return out[:n]

    def _evaluate_czt(self, x0: float, dx: float, n: int, derivative: bool) -> np.ndarray:
        # Wavenumbers on a comb Omega_i = W0 + i dW and points x_j = x0 + j dx:
        # sum_i c_i exp(i Omega_i x_j) = exp(i W0 x_j) sum_i [c_i exp(i i dW x0)] w^(i j) with
        # w = exp(i dW dx), a chirp z-transform (Bluestein: FFTs of ~N + M points), so the
        # cost is O((N + M) log(N + M)) instead of O(N M).  Blocks of _CZT_BLOCK points keep
        # the chirp phases small (rounding ~1e-13 of sum |a_i|).
        group = getattr(self, "_group", None)  # (an object unpickled from before: None)
        if group is not None:
            return group.values(self, (x0, dx, n, derivative))
        return _czt_rows([self], x0, dx, n, derivative)[0]

    def _comb_coefficients(self, derivative: bool) -> np.ndarray:
        """``c_i`` of the chirp z-transform: ``a_i exp(i phi_i)`` (times ``i Omega_i``)."""
        c = self.amplitudes * np.exp(1j * self.phases)
        return c * (1j * self.wavenumbers) if derivative else c

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at positions ``x`` [m] (any shape)."""
        return self._evaluate(x, derivative=False)

    def grid_values(self, start: float, step: float, n: int, i0: int, i1: int) -> np.ndarray:
        """:meth:`Profile.grid_values`: on a wavenumber comb, the chirp z-transform blocks of
        the whole grid that hold points ``i0 .. i1 - 1`` (the same numbers as evaluating the
        whole grid); otherwise point by point."""
        if self.n_components == 0:
            return np.zeros(i1 - i0)
        if self._comb is None or n < _CZT_MIN_POINTS or n < 2:
            return super().grid_values(start, step, n, i0, i1)
        last = start + step * (n - 1)  # the whole grid's ends, as _evaluate sees them
        dx = (last - start) / (n - 1)
        if not dx != 0.0:
            return super().grid_values(start, step, n, i0, i1)
        w0, dw = self._comb
        c = self.amplitudes * np.exp(1j * self.phases)
        block = min(n, _CZT_BLOCK)
        chirp = _bluestein(self.n_components, block, dw * dx)
        first = (i0 // block) * block
        parts = []
        for j0 in range(first, i1, block):
            m = min(block, n - j0)
            parts.append(chirp.comb_block(c, w0, dw, start + dx * j0, dx, m))
        return np.concatenate(parts)[i0 - first:i1 - first]

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Slope ``-sum a_i Omega_i sin(Omega_i x + phi_i)`` [dimensionless] at ``x`` [m]."""
        return self._evaluate(x, derivative=True)

    def to_dict(self, include_components: bool | None = None) -> dict[str, Any]:
        """Return a description of the profile.

        Parameters
        ----------
        include_components : bool, optional
            Store the component arrays (amplitudes [m], wavenumbers [rad/m],
            phases [rad]).  Default: only if there is no synthesis recipe
            (a synthesised profile is reproduced exactly from its recipe).

        Returns
        -------
        dict
            ``{"type": "harmonic", "synthesis": recipe-or-None, ...arrays}``.
        """
        if include_components is None:
            include_components = self.synthesis is None
        d: dict[str, Any] = {"type": "harmonic", "synthesis": self.synthesis}
        if include_components:
            d["amplitudes"] = self.amplitudes.tolist()
            d["wavenumbers"] = self.wavenumbers.tolist()
            d["phases"] = self.phases.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HarmonicProfile:
        """Rebuild from :meth:`to_dict` (re-synthesised from the recipe if no arrays)."""
        if "amplitudes" in d:
            return cls(d["amplitudes"], d["wavenumbers"], d["phases"], synthesis=d.get("synthesis"))
        r = d["synthesis"]
        if not r:
            raise ParameterError("harmonic profile dict has neither components nor recipe")
        return synthesize(
            psd_from_dict(r["psd"]),
            wavelength_min=r["wavelength_min"],
            wavelength_max=r["wavelength_max"],
            n_components=int(r["n_components"]),
            seed=int(r["seed"]),
            gain=r["gain"],
        )

    @property
    def is_smooth(self) -> bool:
        """True (a finite sum of cosines)."""
        return True

    @property
    def is_zero(self) -> bool:
        """Whether the profile has no components."""
        return self.n_components == 0

    @property
    def shortest_wavelength(self) -> float | None:
        """``2 pi / max(Omega_i)`` [m] (``None`` without a positive wavenumber)."""
        k = self.wavenumbers
        return 2 * math.pi / float(k.max()) if k.size and k.max() > 0 else None

    def __repr__(self) -> str:
        src = f", synthesis={self.synthesis!r}" if self.synthesis else ""
        return f"HarmonicProfile(n_components={self.n_components}{src})"


def synthesize(
    psd: Spectrum | str,
    wavelength_min: float = 1.0,
    wavelength_max: float = 300.0,
    n_components: int = 2000,
    seed: int = 0,
    gain: float = 1.0,
) -> HarmonicProfile:
    r"""Synthesise a random profile from a spectrum (spectral representation).

    The band ``[2 pi / wavelength_max, 2 pi / wavelength_min]`` [rad/m] is cut
    into ``n_components`` equal intervals of width ``dOmega``; component ``i``
    sits at the midpoint ``Omega_i`` with amplitude
    :math:`a_i = g \sqrt{2 S(\Omega_i)\, \Delta\Omega}` [m] and phase
    :math:`\varphi_i \sim U(0, 2\pi)` drawn as
    ``numpy.random.default_rng(seed).uniform(0, 2*pi, n_components)``.
    The profile variance is then ``gain**2 * sum S(Omega_i) dOmega``, the
    midpoint rule for the band integral of ``S``.  The profile repeats (up
    to a common phase shift) with period ``2 pi / dOmega`` [m].

    Parameters
    ----------
    psd : Spectrum or str
        One-sided spectrum ``S(Omega)`` [m^2/(rad/m)], or a name for
        :func:`get_psd`.
    wavelength_min, wavelength_max : float
        Shortest and longest wavelength [m], ``0 < min < max``.
    n_components : int
        Number of cosines (>= 1).
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives an identical
        profile.
    gain : float
        Amplitude factor (dimensionless) applied to all components.

    Returns
    -------
    HarmonicProfile
        With its synthesis recipe attached (``to_dict()`` stores the recipe).

    Raises
    ------
    ParameterError
        For invalid band, number of components, seed or gain, or an unknown
        spectrum name.
    """
    if isinstance(psd, str):
        psd = get_psd(psd)
    lam_min = _check_positive("wavelength_min", wavelength_min)
    lam_max = _check_positive("wavelength_max", wavelength_max)
    if lam_max <= lam_min:
        raise ParameterError(
            f"wavelength_max ({wavelength_max!r} m) must exceed wavelength_min "
            f"({wavelength_min!r} m)"
        )
    if (
        isinstance(n_components, bool)
        or not isinstance(n_components, (int, np.integer))
        or n_components < 1
    ):
        raise ParameterError(f"n_components must be an integer >= 1, got {n_components!r}")
    _check_seed(seed)
    g = _check_finite("gain", gain)
    n = int(n_components)

    w_lo = 2.0 * math.pi / lam_max
    w_hi = 2.0 * math.pi / lam_min
    dw = (w_hi - w_lo) / n
    omega = w_lo + (np.arange(n) + 0.5) * dw
    s = np.asarray(psd(omega), dtype=float)
    if s.shape != omega.shape or not np.all(np.isfinite(s)) or np.any(s < 0.0):
        raise ParameterError(
            f"spectrum {getattr(psd, 'name', psd)!r} returned invalid values over the band"
        )
    amplitudes = g * np.sqrt(2.0 * s * dw)
    rng = np.random.default_rng(int(seed))
    phases = rng.uniform(0.0, 2.0 * math.pi, n)

    to_dict = getattr(psd, "to_dict", None)
    recipe = {
        "psd": to_dict() if callable(to_dict) else None,
        "wavelength_min": lam_min,
        "wavelength_max": lam_max,
        "n_components": n,
        "seed": int(seed),
        "gain": g,
    }
    if recipe["psd"] is None:
        # a user-supplied callable cannot be rebuilt: keep the arrays instead
        return HarmonicProfile(amplitudes, omega, phases, synthesis=None)
    return HarmonicProfile(amplitudes, omega, phases, synthesis=recipe)

