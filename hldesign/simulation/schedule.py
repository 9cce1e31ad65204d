"""Input schedules: what every model input is at every integration stage.

The vehicle follows a :class:`~hldesign.simulation.speed_profile.SpeedProfile`
(a constant speed ``v`` is the profile ``s = v t``); its car-body centre is at
``X(t) = X0 + s(t)``, in closed form.  From that the engine knows, without event
detection, which span each magnet is on (docs/design-brief.md: "times at which loads
enter/leave spans are known from the speed").  For each step ``k`` the beam window starts at
span ``n0_k = floor((X(t_k) - rear_extent) / L)``; the shape-function inputs
are evaluated in that window at the step's RK stages (start, middle, end) and
the window shifts by one span after the step whenever ``n0_{k+1} > n0_k``.

Irregularities are evaluated on a fine spatial grid once, interpolated by a
cubic spline, and averaged over each magnet's length exactly through the
spline's antiderivative; the rate is ``v(t) (z(x + l/2) - z(x - l/2)) / l``.
The longitudinal acceleration ``a(t)`` is the input ``acceleration_longitudinal``
and the speed ``v(t)`` the input ``speed`` (SC-EDS models) where the model has
them.  At a knot of the profile (where ``a`` jumps) the end
stage of the step that ends there takes the acceleration before the knot and the
next step's start the one after it, like the window shift.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

from hldesign._cache import registered, trim
from hldesign.errors import ParameterError, StepSizeError
from hldesign.model.eds import SPEED_INPUT  # the input v(t) [m/s] of SC-EDS models
from hldesign.model.guideway import (
    RIGID_SHAPES,
    magnet_mode_shape,
    magnet_mode_shape_slope,
    magnet_rigid_shapes,
)
from hldesign.model.system import Model
from hldesign.simulation import fill
from hldesign.simulation.speed_profile import SpeedProfile, as_profile

__all__ = ["ACCELERATION_INPUT", "SPEED_INPUT", "InputSchedule", "TrackSampler", "build_schedule",
           "check_step_travel", "cubic_spline", "grid_step", "knot_tolerance", "make_samplers",
           "profile_is_smooth", "profile_key", "reusable_samplers", "shortest_wavelength",
           "track_range", "window_slack", "window_start"]


@dataclass(frozen=True)
class _ProfileView:
    """What the sampler needs from a profile (read from the :class:`Profile` protocol)."""

    func: object
    smooth: bool
    knots: np.ndarray
    wavelength: float | None


def _view(profile) -> _ProfileView | None:
    """The protocol view of ``profile`` (``None`` for no profile or an identically zero one).

    Profiles are :class:`hldesign.irregularity.Profile` objects; any other callable
    ``z(x)`` (with ``derivative`` if a point magnet needs rates) is sampled as a
    general, non-smooth profile, with the knots and wavelength it declares as
    ``x`` / ``wavenumbers`` / ``wavelength`` attributes (legacy duck typing, kept
    for profile-like objects that are not Profiles).
    """
    from hldesign.irregularity import Profile

    if profile is None:
        return None
    if isinstance(profile, Profile):
        if profile.is_zero:
            return None
        smooth = profile.is_smooth  # the knots only matter to non-smooth sampling
        knots = np.empty(0) if smooth else np.asarray(profile.knots(), float)
        return _ProfileView(profile, smooth, knots, profile.shortest_wavelength)
    lam = 1.0
    if hasattr(profile, "wavenumbers"):
        k = np.asarray(profile.wavenumbers)
        lam = 2 * math.pi / k.max() if k.size and k.max() > 0 else None
    elif hasattr(profile, "wavelength"):
        lam = float(profile.wavelength)
    return _ProfileView(profile, False, np.asarray(getattr(profile, "x", []), float), lam)


def profile_is_smooth(profile) -> bool:
    """Whether ``profile`` is zero (or ``None``) or sampled by a cubic spline."""
    view = _view(profile)
    return view is None or view.smooth


#: Finest sampling step [m] of non-smooth profiles (knots closer than 2 x this are merged).
_MIN_SPACING = 1e-4


def _spacing(view: _ProfileView, spacing: float) -> float:
    """Grid step [m]: ``spacing`` if smooth, else at most 1 cm and half the knot spacing."""
    if view.smooth:
        return spacing
    spacing = min(spacing, 0.01)
    if view.knots.size > 1:
        gaps = np.diff(view.knots)
        gaps = gaps[gaps > 2 * _MIN_SPACING]
        if gaps.size:
            spacing = min(spacing, 0.5 * float(np.min(gaps)))
    return spacing


def _not_a_knot_slopes(x: np.ndarray, y: np.ndarray, dx: np.ndarray, slope: np.ndarray):
    """Knot slopes of the not-a-knot cubic spline through ``(x, y)`` (``x.size >= 4``).

    The tridiagonal system of :class:`scipy.interpolate.CubicSpline` (same
    entries), solved with LAPACK ``gtsv`` as :func:`scipy.linalg.solve_banded` does.
    """
    from scipy.linalg.lapack import dgtsv

    n = x.size
    diag = np.empty(n)
    upper = np.empty(n - 1)
    lower = np.empty(n - 1)
    b = np.empty(n)
    diag[1:-1] = 2 * (dx[:-1] + dx[1:])
    upper[1:] = dx[:-1]
    lower[:-1] = dx[1:]
    b[1:-1] = 3 * (dx[1:] * slope[:-1] + dx[:-1] * slope[1:])
    d = x[2] - x[0]
    diag[0], upper[0] = dx[1], d
    b[0] = ((dx[0] + 2 * d) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d
    d = x[-1] - x[-3]
    diag[-1], lower[-1] = dx[-2], d
    b[-1] = (dx[-1] ** 2 * slope[-2] + (2 * d + dx[-1]) * dx[-2] * slope[-1]) / d
    *_, s, info = dgtsv(lower, diag, upper, b, overwrite_dl=True, overwrite_d=True,
                        overwrite_du=True, overwrite_b=True)
    if info != 0:
        raise ParameterError(f"the track spline system is singular (LAPACK gtsv info {info})")
    return s


def cubic_spline(x, y):
    """Not-a-knot cubic spline through ``(x, y)``, its antiderivative and its derivative.

    The interpolant of ``scipy.interpolate.CubicSpline(x, y)`` (same system, same
    coefficient formulas) with the antiderivative (zero at ``x[0]``) and derivative
    coefficients written directly, without the general-purpose ``PPoly`` machinery.

    Parameters
    ----------
    x : numpy.ndarray
        Increasing knots [m], at least 4.
    y : numpy.ndarray
        Values at the knots [m].

    Returns
    -------
    (spline, antiderivative, derivative) : scipy.interpolate.PPoly
    """
    from scipy.interpolate import PPoly

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size < 4:
        from scipy.interpolate import CubicSpline  # imported here: scipy.interpolate costs ~1 s

        spline = CubicSpline(x, y)
        return spline, spline.antiderivative(), spline.derivative()
    dx = np.diff(x)
    slope = np.diff(y) / dx
    s = _not_a_knot_slopes(x, y, dx, slope)
    t = (s[:-1] + s[1:] - 2 * slope) / dx
    c = np.empty((4, dx.size))
    c[0] = t / dx
    c[1] = (slope - s[:-1]) / dx - t
    c[2] = s[:-1]
    c[3] = y[:-1]
    ca = np.empty((5, dx.size))
    ca[0], ca[1], ca[2], ca[3] = c[0] / 4, c[1] / 3, c[2] / 2, c[3]
    step = dx * (ca[3] + dx * (ca[2] + dx * (ca[1] + dx * ca[0])))  # integral per interval
    ca[4, 0] = 0.0
    np.cumsum(step[:-1], out=ca[4, 1:])
    cd = np.empty((3, dx.size))
    cd[0], cd[1], cd[2] = 3 * c[0], 2 * c[1], c[2]
    return PPoly.construct_fast(c, x), PPoly.construct_fast(ca, x), PPoly.construct_fast(cd, x)


def _packed_spline(x: np.ndarray, y: np.ndarray):
    """``(n - 1, 12)`` coefficients per interval ``[spline 4 | antiderivative 5 | slope 3]``
    of :func:`cubic_spline`, computed in C (:mod:`.fill`), or ``None`` (no compiler, too
    few points, or the elimination would need a row interchange)."""
    import ctypes

    lib = fill.library()
    if lib is None or x.size < 4:
        return None
    x = np.ascontiguousarray(x, dtype=float)
    y = np.ascontiguousarray(y, dtype=float)
    out = np.empty((x.size - 1, 12))
    work = np.empty(4 * x.size)
    p = [a.ctypes.data_as(ctypes.c_void_p) for a in (x, y, work, out)]
    if lib.hl_spline(ctypes.c_longlong(x.size), *p):
        return None
    return out


def _ppolys(x: np.ndarray, packed: np.ndarray):
    """Spline, antiderivative and derivative ``PPoly`` views of packed coefficients."""
    from scipy.interpolate import PPoly

    return tuple(PPoly.construct_fast(packed[:, a:b].T, x) for a, b in ((0, 4), (4, 9), (9, 12)))


#: Grid points a :class:`TrackSampler` of part of a range (``within``) holds beyond that
#: part on each side: the end conditions' influence, ``(2 - sqrt 3)^64 ~ 1e-37``, is gone.
WINDOW_MARGIN = 64


class TrackSampler:
    """A profile sampled once on a fine grid, with exact magnet averages.

    Smooth profiles (``profile.is_smooth``: synthesised spectra, sines, their
    sums, scaled and faded versions) are interpolated by a cubic spline (error
    ~ (2 pi h / lambda)^4 / 384 of each component); any other profile (steps,
    pier settlements, measured tables) piecewise linearly, which keeps kinks
    and steps sharp, with its exact piecewise-quadratic antiderivative for the
    magnet average.

    Parameters
    ----------
    profile : Profile or callable or None
        ``profile(x) -> z`` [m] (``None`` or a zero profile for a perfect track).
    x_min, x_max : float
        Range of positions that will be asked for [m].
    spacing : float
        Grid spacing [m] for smooth profiles (non-smooth ones use at most 1 cm,
        or half the smallest knot spacing of ``profile.knots()``).
    within : (float, float), optional
        Only the part ``[lo, hi]`` [m] of the range is asked for: the sampler holds
        the points of the grid of ``[x_min, x_max]`` from :data:`WINDOW_MARGIN` points
        before ``lo`` to as many after ``hi`` (a block of a long run: memory of the
        block, not of the run).  Where it is read the spline equals the whole range's
        to round-off (the influence of an end condition decays by ``2 - sqrt(3)`` per
        knot), and the grid points are the same numbers.
    """

    def __init__(self, profile, x_min: float, x_max: float, spacing: float,
                 within: tuple[float, float] | None = None):
        view = _view(profile)
        self.profile = None if view is None else view.func
        if view is None:
            return
        profile = view.func
        self.smooth = view.smooth
        spacing = _spacing(view, spacing)
        n = int(math.ceil((x_max - x_min) / spacing)) + 5
        i0, i1 = 0, n
        if within is not None:
            i0 = max(0, int(math.floor((within[0] - x_min) / spacing)) + 2 - WINDOW_MARGIN)
            i1 = min(n, int(math.ceil((within[1] - x_min) / spacing)) + 3 + WINDOW_MARGIN)
            i0 = max(0, min(i0, n - 4))
            i1 = min(n, max(i1, i0 + 4))
        start = x_min - 2 * spacing
        grid = start + spacing * np.arange(i0, i1)
        if within is not None and hasattr(profile, "grid_values"):  # the whole grid's values
            z = np.asarray(profile.grid_values(start, spacing, n, i0, i1), dtype=float)
        else:
            z = np.asarray(profile(grid), dtype=float)
        if z.shape != grid.shape or not np.all(np.isfinite(z)):
            raise ParameterError(
                f"irregularity profile {profile!r} returned non-finite or mis-shaped values"
            )
        if self.smooth:
            self._packed = _packed_spline(grid, z)
            if self._packed is not None:
                self._spline, self._anti, self._slope = _ppolys(grid, self._packed)
            else:
                self._spline, self._anti, self._slope = cubic_spline(grid, z)
        else:
            self._grid, self._z, self._h = grid, z, spacing
            self._cum = np.concatenate([[0.0], np.cumsum(0.5 * spacing * (z[1:] + z[:-1]))])

    @staticmethod
    def grid_points(profile, x_min: float, x_max: float, spacing: float) -> int:
        """Number of grid points a sampler of ``profile`` over ``[x_min, x_max]`` [m] uses."""
        view = _view(profile)
        return int(math.ceil((x_max - x_min) / _spacing(view, spacing))) + 5 if view else 0

    def _linear(self, x):
        return np.interp(x, self._grid, self._z)

    def _linear_anti(self, x):
        j = np.clip(((x - self._grid[0]) / self._h).astype(int), 0, self._grid.size - 2)
        d = x - self._grid[j]
        slope = (self._z[j + 1] - self._z[j]) / self._h
        return self._cum[j] + self._z[j] * d + 0.5 * slope * d * d

    def mean_and_rate(self, x, length: float, speed: float):
        """Mean of the profile over ``[x - l/2, x + l/2]`` [m] and its rate at ``speed`` [m/s]."""
        x = np.asarray(x, dtype=float)
        if self.profile is None:
            return np.zeros_like(x), np.zeros_like(x)
        value = self._spline if self.smooth else self._linear
        if length <= 0:
            slope = (self._slope(x) if self.smooth
                     else np.asarray(self.profile.derivative(x), dtype=float))
            return value(x), speed * slope
        anti = self._anti if self.smooth else self._linear_anti
        a, b = x - 0.5 * length, x + 0.5 * length
        mean = (anti(b) - anti(a)) / length
        rate = speed * (value(b) - value(a)) / length
        return mean, rate


def shortest_wavelength(irregularity) -> float | None:
    """Shortest wavelength [m] in an irregularity's non-zero profiles.

    A profile without a wavelength of its own (steps, tables:
    ``Profile.shortest_wavelength`` is ``None``) counts as 1 m, so that the
    automatic step resolves 1 m features; ``None`` if both profiles are zero.
    """
    best = None
    for prof in (getattr(irregularity, "vertical", None), getattr(irregularity, "lateral", None)):
        view = _view(prof)
        if view is None:
            continue
        lam = 1.0 if view.wavelength is None else view.wavelength
        best = lam if best is None else min(best, lam)
    return best


def window_slack(model: Model) -> float:
    """How far [m] the loads may move within one step and stay inside the beam window."""
    beam = model.beam
    ends = [(o - 0.5 * ln, o + 0.5 * ln) for _, o, ln in model.load_points]
    extent = max(b for _, b in ends) - min(a for a, _ in ends)
    return (beam.n_slots - 1) * beam.span_length - extent


def window_start(model: Model, position):
    """Index of the span under the rearmost load end (the beam window's slot 0)."""
    beam = model.beam
    return np.floor((np.asarray(position) - beam.rear_extent) / beam.span_length).astype(int)


@dataclass
class InputSchedule:
    """Model inputs at every RK stage and the window shifts.

    Attributes
    ----------
    t : numpy.ndarray
        Output times ``t_0 .. t_N`` [s].
    u_start : numpy.ndarray
        ``(nu, N + 1)`` inputs at ``t_k`` in window ``n0_k`` (output grid).
    u_mid, u_end : numpy.ndarray
        ``(nu, N)`` inputs at ``t_k + dt/2`` and ``t_{k+1}``, in window ``n0_k``.
    shift : numpy.ndarray
        ``(N,)`` 1.0 where the window moves on by one span after step ``k``.
    n0 : numpy.ndarray
        ``(N + 1,)`` window start span at each output time.
    position : numpy.ndarray
        Car-body centre position ``X(t_k)`` [m].
    speed : numpy.ndarray or None
        Vehicle speed ``v(t_k)`` [m/s].
    acceleration : numpy.ndarray or None
        Longitudinal acceleration ``a(t_k)`` [m/s^2] (right limit at a profile knot).
    """

    t: np.ndarray
    u_start: np.ndarray
    u_mid: np.ndarray
    u_end: np.ndarray
    shift: np.ndarray
    n0: np.ndarray
    position: np.ndarray
    speed: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    _packed: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_steps(self) -> int:
        """Number of integration steps the schedule covers."""
        return self.u_mid.shape[1]

    def packed(self) -> np.ndarray:
        """``(3 nu + 1, N)`` per-step input columns ``[u_start; u_mid; u_end; shift]``.

        The array is the transpose of a C-ordered ``(N, 3 nu + 1)`` buffer, the
        layout the compiled loop reads, so handing it over copies nothing.
        """
        if self._packed is not None:
            return self._packed.T
        return np.vstack([self.u_start[:, :-1], self.u_mid, self.u_end, self.shift[None, :]])


def _shape_tasks(model):
    """``[(name, offset, length, slot, mode), ...]`` of the beam's shape-function inputs."""
    beam = model.beam
    return [(f"shape_{group}_s{s}_m{k + 1}", offset, length, s, k + 1)
            for group, offset, length in model.load_points
            for s in range(beam.n_slots) for k in range(beam.n_modes)]


def _fill_shapes(model, X, n0, speed, idx, out, lib):
    beam = model.beam
    L = beam.span_length
    tasks = _shape_tasks(model)
    if lib is not None:
        groups = [(offset, length, s, [(idx[f"shape_{group}_s{s}_m{k}"],
                                        idx[f"shape_{group}_s{s}_m{k}_rate"])
                                       for k in range(1, beam.n_modes + 1)])
                  for group, offset, length in model.load_points for s in range(beam.n_slots)]
        fill.shape_inputs(lib, X, n0, speed, L, beam.span_count, groups, beam.n_modes, out)
    else:
        for name, offset, length, s, k in tasks:
            span = n0 + s
            real = (span >= 0) & (span < beam.span_count)
            local = X + offset - (n0 + s) * L
            shape = magnet_mode_shape(local, length, L, k)
            rate = speed * magnet_mode_shape_slope(local, length, L, k)
            out[idx[name]] = np.where(real, shape, 0.0)
            out[idx[f"{name}_rate"]] = np.where(real, rate, 0.0)
    if beam.bearings:
        _fill_rigid_shapes(model, X, n0, speed, idx, out, lib)


def _rigid_rows(model, idx):
    """``[(offset, length, slot, [rows of r0, r0 rate, r1, r1 rate]), ...]`` per load group
    and window slot (spans on elastic bearings)."""
    return [(offset, length, s, [idx[f"shape_{group}_s{s}_{r}{tail}"] for r in RIGID_SHAPES
                                 for tail in ("", "_rate")])
            for group, offset, length in model.load_points for s in range(model.beam.n_slots)]


def _fill_rigid_shapes(model, X, n0, speed, idx, out, lib=None):
    """The magnet means of 1 and x / L on each slot's span (elastic bearings), with rates
    (compiled ``hl_rigid`` with ``lib``, else numpy: the same formulas)."""
    beam = model.beam
    L = beam.span_length
    if lib is not None:
        fill.rigid_inputs(lib, X, n0, speed, L, beam.span_count, _rigid_rows(model, idx), out)
        return
    for group, offset, length in model.load_points:
        for s in range(beam.n_slots):
            span = n0 + s
            real = (span >= 0) & (span < beam.span_count)
            values = magnet_rigid_shapes(X + offset - span * L, length, L, speed)
            names = [f"shape_{group}_s{s}_{r}{tail}" for r in RIGID_SHAPES
                     for tail in ("", "_rate")]
            for name, value in zip(names, values):
                out[idx[name]] = np.where(real, value, 0.0)


def _fill_track(model, X, speed, samplers, idx, out, lib):
    # left and right magnet sets of a frame read the same track position: one task each
    tasks: dict = {}
    for ch in model.magnets:
        for kind, inp, sampler in (("vertical", ch.vertical_input, samplers[0]),
                                   ("lateral", ch.lateral_input, samplers[1])):
            if inp:
                rate = inp.replace(f"irr_{kind}", f"irr_{kind}_rate")
                tasks.setdefault((kind, ch.offset, ch.length), (sampler, []))[1].append(
                    (idx[inp], idx[rate]))
    for (_, offset, length), (sampler, rows) in tasks.items():
        if sampler.profile is None:
            for r_mean, r_rate in rows:
                out[r_mean] = 0.0
                out[r_rate] = 0.0
        elif lib is not None and sampler.smooth:
            (r_mean, r_rate), *same = rows
            fill.track_inputs(lib, X, speed, sampler._spline, sampler._anti, sampler._slope,
                              [(r_mean, r_rate, offset, length)], out)
            for rm, rr in same:
                out[rm] = out[r_mean]
                out[rr] = out[r_rate]
        else:
            m, r = sampler.mean_and_rate(X + offset, length, speed)
            for r_mean, r_rate in rows:
                out[r_mean] = m
                out[r_rate] = r


#: Name of the model input that carries the longitudinal acceleration a(t) [m/s^2].
ACCELERATION_INPUT = "acceleration_longitudinal"


def _fill_inputs(model, X, n0, speed, samplers, out, accel=None):
    """Write the inputs for positions ``X`` in windows ``n0`` into ``out`` (nu, n).

    ``speed`` [m/s] and ``accel`` [m/s^2]: one number or one per point (``accel``
    ``None``: 0, the input is left as it is); ``speed`` also fills the speed input.  Compiled
    (:mod:`hldesign.simulation.fill`) when a C compiler is available and ``out``
    is a contiguous float array (or its transpose), numpy otherwise.
    """
    idx = {n: i for i, n in enumerate(model.input_names)}
    lib = fill.library() if fill.usable(out) else None
    if model.beam is not None:
        _fill_shapes(model, X, n0, speed, idx, out, lib)
    _fill_track(model, X, speed, samplers, idx, out, lib)
    if accel is not None and ACCELERATION_INPUT in idx:
        out[idx[ACCELERATION_INPUT]] = accel
    if SPEED_INPUT in idx:
        out[idx[SPEED_INPUT]] = speed


def check_step_travel(model: Model, speed, dt: float) -> None:
    """Refuse a negative speed and a step [s] that carries the loads out of the beam window.

    ``speed``: [m/s] or a :class:`SpeedProfile` (its maximum speed bounds the travel
    of any step).
    """
    if isinstance(speed, SpeedProfile):
        speed = speed.max_speed
    if not (np.isfinite(speed) and speed >= 0):
        raise ParameterError(f"speed = {speed!r} m/s must be finite and >= 0")
    if model.beam is not None:
        beam = model.beam
        slack = window_slack(model)
        if speed * dt > slack:
            raise StepSizeError(
                f"step dt = {dt:g} s moves the vehicle up to {speed * dt:.4g} m per step (at "
                f"{3.6 * speed:.4g} km/h), more than "
                f"the {slack:.4g} m its loads can move before leaving the window of "
                f"{beam.n_slots} spans; use dt < {slack / speed:.3g} s"
            )


def track_range(model: Model, first: float, last: float) -> tuple[float, float]:
    """Track positions [m] read while the car-body centre moves from ``first`` to ``last`` [m]."""
    offsets = [c.offset for c in model.magnets] or [0.0]
    lengths = [c.length for c in model.magnets] or [0.0]
    return (first + min(offsets) - max(lengths) - 1.0, last + max(offsets) + max(lengths) + 1.0)


def grid_step(irregularity, grid_spacing: float | None = None) -> float:
    """Sampling step [m] of smooth profiles: ``min(0.05, lambda_min / 20)`` unless given.

    20 samples per shortest wavelength: the cubic spline's error is then ~3e-5 of
    the amplitude of that wavelength (and far less for the longer ones that
    carry the power).
    """
    lam = shortest_wavelength(irregularity)
    return grid_spacing or min(0.05, lam / 20.0 if lam else 0.05)


def make_samplers(irregularity, x_lo: float, x_hi: float, spacing: float, within=None):
    """``(vertical, lateral)`` :class:`TrackSampler` of an irregularity over ``[x_lo, x_hi]``
    (``within``: only that part of it, see :class:`TrackSampler`)."""
    vprof = getattr(irregularity, "vertical", None) if irregularity is not None else None
    lprof = getattr(irregularity, "lateral", None) if irregularity is not None else None
    return (TrackSampler(vprof, x_lo, x_hi, spacing, within),
            TrackSampler(lprof, x_lo, x_hi, spacing, within))


#: Samplers of recent runs: ``(profile keys, x_lo, x_hi, spacing) -> (held objects,
#: samplers)`` (:func:`reusable_samplers`); bounded in entries and grid points.
_SAMPLER_CACHE: dict = registered("simulation.schedule._SAMPLER_CACHE")
#: Entries of :data:`_SAMPLER_CACHE` (the repeated crossings of a few tracks).
SAMPLER_CACHE_ENTRIES = 4
#: Largest sampler (grid points of both profiles) kept in :data:`_SAMPLER_CACHE`
#: (~10 MiB of coefficients: a crossing of a few km); longer runs build their own.
SAMPLER_CACHE_POINTS = 100_000


def profile_key(profile, hold: list):
    """A hashable key equal for two profiles with the same values everywhere.

    Faded, scaled and summed profiles are keyed by their parts, harmonic ones by a
    digest of their amplitudes, wavenumbers and phases, frozen dataclass profiles
    (sines, bumps, steps, linear trends) by value; any other profile by identity,
    appending it to ``hold`` so that its ``id`` stays its own while the key is in use.

    Parameters
    ----------
    profile : Profile or callable or None
        The profile.
    hold : list
        Objects the caller keeps alive with the key.

    Returns
    -------
    tuple
    """
    import dataclasses

    from hldesign.irregularity import FadedProfile, HarmonicProfile, ScaledProfile, SumProfile

    if profile is None or getattr(profile, "is_zero", False) is True:
        return ("zero",)
    if isinstance(profile, FadedProfile):
        return ("faded", profile.start, profile.length, profile_key(profile.profile, hold))
    if isinstance(profile, ScaledProfile):
        return ("scaled", profile.factor, profile.length_scale,
                profile_key(profile.base, hold))
    if isinstance(profile, SumProfile):
        return ("sum",) + tuple(profile_key(t, hold) for t in profile.terms)
    if type(profile) is HarmonicProfile:
        digest = hashlib.blake2b(digest_size=20)
        for a in (profile.amplitudes, profile.wavenumbers, profile.phases):
            digest.update(np.ascontiguousarray(a).tobytes())
        return ("harmonic", profile.amplitudes.size, digest.hexdigest())
    params = getattr(type(profile), "__dataclass_params__", None)
    if params is not None and params.frozen:
        try:
            hash(profile)
            return ("value", type(profile), tuple(dataclasses.astuple(profile)))
        except TypeError:
            pass
    hold.append(profile)
    return ("id", id(profile))


def reusable_samplers(irregularity, x_lo: float, x_hi: float, spacing: float):
    """:func:`make_samplers`, reused when the same track is sampled over the same range.

    The samplers depend only on the track, the range and the grid step, not on the
    model parameters or the time step, so the repeated crossings of one realisation
    (a tuning's or a verification's designs, a dt study) build them once.  The samplers
    of a range of more than :data:`SAMPLER_CACHE_POINTS` grid points are not kept.

    Parameters
    ----------
    irregularity : TrackIrregularity-like or None
        Object with ``vertical`` and ``lateral`` profiles.
    x_lo, x_hi : float
        Range of positions [m].
    spacing : float
        Grid step [m] of smooth profiles.

    Returns
    -------
    (TrackSampler, TrackSampler)
    """
    profiles = [getattr(irregularity, c, None) if irregularity is not None else None
                for c in ("vertical", "lateral")]
    points = sum(TrackSampler.grid_points(p, x_lo, x_hi, spacing) for p in profiles)
    if points > SAMPLER_CACHE_POINTS:
        return make_samplers(irregularity, x_lo, x_hi, spacing)
    hold: list = []
    key = (tuple(profile_key(p, hold) for p in profiles), float(x_lo), float(x_hi),
           float(spacing))
    hit = _SAMPLER_CACHE.pop(key, None)
    if hit is not None:  # most recently used last: trim drops the oldest
        _SAMPLER_CACHE[key] = hit
        return hit[1]
    samplers = make_samplers(irregularity, x_lo, x_hi, spacing)
    _SAMPLER_CACHE[key] = (hold, samplers)
    trim(_SAMPLER_CACHE, SAMPLER_CACHE_ENTRIES)
    return samplers


def build_schedule(model: Model, speed, dt: float, n_steps: int, start_position: float,
                   irregularity=None, grid_spacing: float | None = None, *,
                   samplers=None, first_step: int = 0) -> InputSchedule:
    """Evaluate every model input for a run at constant or varying speed.

    The inputs are evaluated once on the half-step grid ``t_0, t_0 + dt/2, t_1,
    ...`` (the end of step ``k`` is the start of step ``k + 1`` except after a
    window shift or at a knot of the speed profile, where the end stage is
    re-evaluated in the old window with the acceleration before the knot), and
    written directly in the layout of the compiled loop.

    Parameters
    ----------
    model : Model
        The model whose inputs to fill.
    speed : float or SpeedProfile
        Vehicle speed [m/s] (>= 0), or the profile ``s(t)``, ``v(t)``, ``a(t)``.
    dt : float
        Step [s].
    n_steps : int
        Number of steps.
    start_position : float
        Car-body centre position at ``t = 0`` [m], guideway starts at 0.
    irregularity : TrackIrregularity-like, optional
        Object with ``vertical`` and ``lateral`` profiles
        (:class:`hldesign.irregularity.Profile`).
    grid_spacing : float, optional
        Spatial sampling of smooth irregularities [m] (default :func:`grid_step`).
    samplers : tuple of TrackSampler, optional
        Ready samplers (:func:`make_samplers`) covering the run, e.g. to build
        the schedule of a long run chunk by chunk.
    first_step : int
        Index of the first step (the schedule covers steps ``first_step`` ..
        ``first_step + n_steps - 1``; times ``dt * k``).
    """
    profile = as_profile(speed)
    check_step_travel(model, profile, dt)
    t = dt * np.arange(first_step, first_step + n_steps + 1)
    tol = knot_tolerance(dt)
    s, V, A = profile.motion(t, "start", tol)
    sm, Vm, Am = profile.motion(t[:-1] + 0.5 * dt, "start", tol)
    X = start_position + s
    Xm = start_position + sm
    n0 = window_start(model, X) if model.beam is not None else np.zeros(n_steps + 1, dtype=int)
    if samplers is None:
        x_lo, x_hi = track_range(model, X[0], X[-1])
        samplers = make_samplers(irregularity, x_lo, x_hi, grid_step(irregularity, grid_spacing))
    nu = model.nu
    pos = np.empty(2 * n_steps + 1)
    pos[0::2], pos[1::2] = X, Xm
    win = np.empty(2 * n_steps + 1, dtype=n0.dtype)
    win[0::2], win[1::2] = n0, n0[:-1]
    vel = np.empty(2 * n_steps + 1)
    vel[0::2], vel[1::2] = V, Vm
    acc = np.empty(2 * n_steps + 1)
    acc[0::2], acc[1::2] = A, Am
    constant = profile.is_constant
    half = np.zeros((2 * n_steps + 1, nu))  # point-major: the copies below are row blocks
    _fill_inputs(model, pos, win, V[0] if constant else vel, samplers, half.T,
                 None if constant else acc)
    buf = np.empty((n_steps, 3 * nu + 1))
    buf[:, :nu] = half[0:-1:2]
    buf[:, nu:2 * nu] = half[1::2]
    buf[:, 2 * nu:3 * nu] = half[2::2]
    shift = np.diff(n0).astype(float)
    buf[:, 3 * nu] = shift
    moved = shift != 0.0
    if not constant:  # a step ending at a knot: its end stage has the acceleration before it
        _, V_end, A_end = profile.motion(t[1:], "end", tol)
        moved |= A_end != A[1:]
    moved = np.nonzero(moved)[0]
    if moved.size:  # the end stage of a step after which the window moves: the old window
        fix = np.zeros((nu, moved.size))
        if constant:
            _fill_inputs(model, X[moved + 1], n0[moved], V[0], samplers, fix)
        else:
            _fill_inputs(model, X[moved + 1], n0[moved], V_end[moved], samplers, fix,
                         A_end[moved])
        buf[moved, 2 * nu:3 * nu] = fix.T
    return InputSchedule(t, half[0::2].T, buf[:, nu:2 * nu].T, buf[:, 2 * nu:3 * nu].T,
                         shift, n0, X, V, A, _packed=buf)


def knot_tolerance(dt: float) -> float:
    """Times within this [s] of a speed-profile knot count as at the knot (``1e-9 dt``)."""
    return 1e-9 * float(dt)
