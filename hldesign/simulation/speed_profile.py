"""Speed profiles: the vehicle's longitudinal motion ``s(t)``, ``v(t)``, ``a(t)``.

A :class:`SpeedProfile` is a sequence of segments of constant longitudinal
acceleration.  On segment ``k`` (``t_k <= t < t_{k+1}``)

    a(t) = a_k,   v(t) = v_k + a_k (t - t_k),   s(t) = s_k + v_k (t - t_k) + a_k (t - t_k)^2 / 2

which is exact (closed form, no numerical integration, no drift however long
the run).  After the last knot the vehicle keeps its final speed (``a = 0``);
a profile that ends at rest therefore stands still.  ``s`` is the distance
travelled since ``t = 0`` [m]; a run adds its start position.

Constructors: :meth:`SpeedProfile.constant`, :meth:`SpeedProfile.trapezoid`
(accelerate, cruise, brake), :meth:`SpeedProfile.from_time_table` (``v``
piecewise linear in ``t``), :meth:`SpeedProfile.from_distance_table`
(constant acceleration between distance knots, i.e. ``v^2`` piecewise linear
in ``x``), :meth:`SpeedProfile.from_csv` and :meth:`SpeedProfile.from_spec`
(the text of ``hldesign simulate --speed-profile``).
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path

import numpy as np

from hldesign.errors import ParameterError, plain_value

__all__ = ["SpeedProfile", "as_profile", "SPEC_HELP"]

#: Standard gravity [m/s^2] (``accel=0.5g`` in a spec).
G = 9.80665

#: What ``--speed-profile`` accepts (shown in ``hldesign simulate --help``).
SPEC_HELP = (
    "constant:v_kmh=V | trapezoid:v_max_kmh=V,accel=A,decel=D[,v0_kmh=V0][,v_end_kmh=V1]"
    "[,cruise=M] | FILE.csv.  Speeds in km/h, accel/decel in m/s^2 (or with a g suffix: "
    "0.5g), cruise distance M in m (default 0).  A CSV file has a header 't,v' (s, m/s: v "
    "linear in t) or 'x,v' (m, m/s: constant acceleration between rows, v^2 linear in x), "
    "first row at t = 0 / x = 0.")


def _number(name, value, *, positive=False, nonneg=False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ParameterError(
            f"speed profile: {name} = {plain_value(value)} must be a finite number")
    if positive and value <= 0:
        raise ParameterError(f"speed profile: {name} = {plain_value(value)} must be > 0")
    if nonneg and value < 0:
        raise ParameterError(f"speed profile: {name} = {plain_value(value)} must be >= 0")
    return float(value)


def _array(name, values) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"speed profile: {name} must be a sequence of numbers") from None
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"speed profile: {name} has non-finite values (NaN or inf)")
    return a


def _knots(name, values, v, what, unit):
    """Checked knot arrays ``(values, v)`` of a table in ``name`` (``"t"`` or ``"x"``).

    ``values`` start at 0 and increase strictly; speeds are >= 0.  ``what`` names the axis
    in messages (``"time"`` / ``"distance"``), ``unit`` its unit (``"s"`` / ``"m"``).
    """
    x = _array(name, values)
    v = _array("v", v)
    if x.size == 0 or x.size != v.size:
        raise ParameterError(f"speed profile: {name} and v need the same number (>= 1) of "
                             f"values, got {x.size} and {v.size}")
    if x[0] != 0.0:
        raise ParameterError(f"speed profile: the first {what} must be 0 {unit}, "
                             f"got {x[0]:.10g}")
    if np.any(np.diff(x) <= 0):
        k = int(np.nonzero(np.diff(x) <= 0)[0][0])
        raise ParameterError(f"speed profile: {what}s must increase strictly ({name}[{k}] = "
                             f"{x[k]:.10g} {unit}, {name}[{k + 1}] = {x[k + 1]:.10g} {unit})")
    if np.any(v < 0):
        k = int(np.nonzero(v < 0)[0][0])
        raise ParameterError(f"speed profile: negative speed {v[k]:.10g} m/s at {name} = "
                             f"{x[k]:.10g} {unit} (the vehicle moves forward only)")
    return x, v


class SpeedProfile:
    """Longitudinal motion of piecewise-constant acceleration (see the module docstring).

    Build it with the class methods; the constructor takes the knots directly.

    Parameters
    ----------
    t : array_like
        Knot times ``t_0 = 0 < t_1 < ... < t_n`` [s].
    v : array_like
        Speed at each knot [m/s] (>= 0).
    kind : str
        What built it (recorded in :meth:`to_dict`).
    spec : dict, optional
        The constructor's arguments (recorded in :meth:`to_dict`).

    Notes
    -----
    Between knots the acceleration is ``(v_{k+1} - v_k) / (t_{k+1} - t_k)``; the
    distance at each knot is summed exactly (trapezoid rule, exact for linear
    ``v``).
    """

    def __init__(self, t, v, kind: str = "table", spec: dict | None = None):
        t, v = _knots("t", t, v, "time", "s")
        self._t = t
        self._v = v
        a = np.zeros_like(t)
        a[:-1] = np.diff(v) / np.diff(t)
        self._a = a
        s = np.zeros_like(t)
        if t.size > 1:
            s[1:] = np.cumsum(0.5 * (v[:-1] + v[1:]) * np.diff(t))
        self._s = s
        self.kind = kind
        self.spec = dict(spec or {"t": t.tolist(), "v": v.tolist()})

    # -- constructors ----------------------------------------------------------
    @classmethod
    def constant(cls, speed: float) -> SpeedProfile:
        """Constant speed [m/s] (>= 0) for ever: ``s = v t``."""
        v = _number("speed", speed, nonneg=True)
        return cls([0.0], [v], "constant", {"speed_m_s": v})

    @classmethod
    def trapezoid(cls, v_start: float, v_cruise: float, accel: float, decel: float,
                  cruise_distance: float | None = 0.0, v_end: float = 0.0,
                  total_distance: float | None = None) -> SpeedProfile:
        """Accelerate from ``v_start`` to ``v_cruise``, cruise, brake to ``v_end``.

        Parameters
        ----------
        v_start, v_cruise, v_end : float
            Speeds [m/s], ``v_cruise >= max(v_start, v_end)``; ``v_end`` default 0 (stop).
        accel, decel : float
            Acceleration and braking deceleration [m/s^2] (> 0 where the speed changes).
        cruise_distance : float, optional
            Distance at ``v_cruise`` [m] (default 0).
        total_distance : float, optional
            Instead of ``cruise_distance``: the whole run's length [m]; the cruise is
            what is left after accelerating and braking (refused if that is negative:
            the profile cannot stop within it).
        """
        v0 = _number("v_start", v_start, nonneg=True)
        vc = _number("v_cruise", v_cruise, nonneg=True)
        v1 = _number("v_end", v_end, nonneg=True)
        if vc < v0 or vc < v1:
            raise ParameterError(f"speed profile: v_cruise = {vc:g} m/s must be >= v_start "
                                 f"({v0:g}) and v_end ({v1:g})")
        acc = _number("accel", accel)
        dec = _number("decel", decel)
        if vc > v0 and acc <= 0:
            raise ParameterError(f"speed profile: accel = {acc:g} m/s^2 must be > 0 to reach "
                                 f"{vc:g} m/s from {v0:g} m/s")
        if vc > v1 and dec <= 0:
            raise ParameterError(f"speed profile: decel = {dec:g} m/s^2 must be > 0 to brake "
                                 f"from {vc:g} m/s to {v1:g} m/s (it could never stop)")
        d_acc = (vc * vc - v0 * v0) / (2 * acc) if vc > v0 else 0.0
        d_dec = (vc * vc - v1 * v1) / (2 * dec) if vc > v1 else 0.0
        if total_distance is not None:
            total = _number("total_distance", total_distance, positive=True)
            cruise = total - d_acc - d_dec
            if cruise < 0:
                raise ParameterError(
                    f"speed profile: accelerating to {3.6 * vc:.4g} km/h takes {d_acc:.4g} m and "
                    f"braking at {dec:g} m/s^2 {d_dec:.4g} m, more than total_distance = "
                    f"{total:.4g} m: the profile cannot stop in time (raise decel or lower "
                    f"v_cruise)")
        else:
            cruise = _number("cruise_distance", 0.0 if cruise_distance is None
                             else cruise_distance, nonneg=True)
        if cruise > 0 and vc == 0:
            raise ParameterError("speed profile: a cruise distance at v_cruise = 0 never ends")
        t, v, a = [0.0], [v0], []
        if vc > v0:
            t.append(t[-1] + (vc - v0) / acc)
            v.append(vc)
            a.append(acc)
        if cruise > 0:
            t.append(t[-1] + cruise / vc)
            v.append(vc)
            a.append(0.0)
        if vc > v1:
            t.append(t[-1] + (vc - v1) / dec)
            v.append(v1)
            a.append(-dec)
        spec = {"v_start_m_s": v0, "v_cruise_m_s": vc, "v_end_m_s": v1, "accel_m_s2": acc,
                "decel_m_s2": dec, "cruise_distance_m": cruise}
        prof = cls(t, v, "trapezoid", spec)
        prof._a[:-1] = a  # the given rates exactly (not re-derived from rounded knot times)
        return prof

    @classmethod
    def from_time_table(cls, t, v) -> SpeedProfile:
        """Speed ``v`` [m/s] piecewise linear in time ``t`` [s] (``t[0] = 0``, increasing)."""
        return cls(t, v, "time_table")

    @classmethod
    def from_distance_table(cls, x, v) -> SpeedProfile:
        """Speed ``v`` [m/s] at distances ``x`` [m] (``x[0] = 0``, increasing).

        Between two rows the acceleration is constant, ``a = (v1^2 - v0^2) / (2 dx)``
        (``v^2`` linear in ``x``), which takes ``dt = 2 dx / (v0 + v1)``.
        """
        x, v = _knots("x", x, v, "distance", "m")
        dx = np.diff(x)
        vs = v[:-1] + v[1:]
        if np.any(vs <= 0):
            k = int(np.nonzero(vs <= 0)[0][0])
            raise ParameterError(f"speed profile: zero speed at both x = {x[k]:.10g} m and "
                                 f"{x[k + 1]:.10g} m: the vehicle never covers that distance")
        t = np.concatenate([[0.0], np.cumsum(2 * dx / vs)])
        prof = cls(t, v, "distance_table", {"x": x.tolist(), "v": v.tolist()})
        prof._s[1:] = x[1:]  # the given distances (equal to the trapezoid sums up to rounding)
        return prof

    @classmethod
    def from_csv(cls, path) -> SpeedProfile:
        """Read a table: header ``t,v`` (s, m/s) or ``x,v`` (m, m/s), one row per knot."""
        path = Path(path)
        try:
            lines = [ln.strip() for ln in path.read_text().splitlines()]
        except OSError as exc:
            raise ParameterError(f"speed profile {path}: cannot read ({exc.strerror or exc})") \
                from None
        lines = [ln for ln in lines if ln and not ln.startswith("#")]
        if not lines:
            raise ParameterError(f"speed profile {path}: empty file")
        head = [h.strip().lower() for h in lines[0].split(",")]
        if head not in (["t", "v"], ["x", "v"]):
            raise ParameterError(f"speed profile {path}: the header must be 't,v' (s, m/s) or "
                                 f"'x,v' (m, m/s), got {lines[0]!r}")
        rows = []
        for i, ln in enumerate(lines[1:], start=2):
            parts = ln.split(",")
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                vals = []
            if len(vals) != 2:
                raise ParameterError(f"speed profile {path}: row {i} {ln!r} is not two numbers")
            rows.append(vals)
        if not rows:
            raise ParameterError(f"speed profile {path}: no rows after the header")
        a = np.asarray(rows)
        try:
            if head[0] == "t":
                prof = cls.from_time_table(a[:, 0], a[:, 1])
            else:
                prof = cls.from_distance_table(a[:, 0], a[:, 1])
        except ParameterError as exc:
            raise ParameterError(f"{path}: {exc}") from None
        prof.spec["file"] = str(path)
        return prof

    @classmethod
    def from_spec(cls, text: str) -> SpeedProfile:
        """Parse ``constant:v_kmh=V``, ``trapezoid:v_max_kmh=V,accel=A,decel=D,...`` or a CSV path.

        See :data:`SPEC_HELP` (speeds in km/h, accelerations in m/s^2 or with a
        ``g`` suffix, cruise distance in m).
        """
        text = str(text).strip()
        kind, sep, rest = text.partition(":")
        if not sep or kind not in ("constant", "trapezoid"):
            if text.lower().endswith(".csv") or Path(text).is_file():
                return cls.from_csv(text)
            raise ParameterError(f"speed profile {text!r}: use {SPEC_HELP}")
        args = {}
        for item in filter(None, (s.strip() for s in rest.split(","))):
            key, eq, val = item.partition("=")
            val = val.strip()
            scale = 1.0
            if key.strip() in ("accel", "decel") and val.lower().endswith("g"):
                val, scale = val[:-1], G
            try:
                num = float(val) * scale
            except ValueError:
                num = None
            if not eq or num is None or not math.isfinite(num):
                raise ParameterError(f"speed profile {text!r}: {item!r} is not KEY=NUMBER")
            args[key.strip()] = num
        allowed = ({"v_kmh"} if kind == "constant"
                   else {"v_max_kmh", "accel", "decel", "v0_kmh", "v_end_kmh", "cruise"})
        need = {"v_kmh"} if kind == "constant" else {"v_max_kmh", "accel", "decel"}
        unknown = sorted(set(args) - allowed)
        if unknown:
            raise ParameterError(f"speed profile {text!r}: unknown key(s) {', '.join(unknown)} "
                                 f"(allowed: {', '.join(sorted(allowed))})")
        missing = sorted(need - set(args))
        if missing:
            raise ParameterError(f"speed profile {text!r}: missing {', '.join(missing)}")
        if kind == "constant":
            return cls.constant(args["v_kmh"] / 3.6)
        return cls.trapezoid(args.get("v0_kmh", 0.0) / 3.6, args["v_max_kmh"] / 3.6,
                             args["accel"], args["decel"], args.get("cruise", 0.0),
                             v_end=args.get("v_end_kmh", 0.0) / 3.6)

    @classmethod
    def from_dict(cls, d: dict) -> SpeedProfile:
        """Inverse of :meth:`to_dict`."""
        prof = cls(d["t"], d["v"], d.get("kind", "table"), d.get("spec"))
        if "s" in d:
            prof._s = _array("s", d["s"])
        return prof

    # -- evaluation ------------------------------------------------------------
    def _segment(self, t, side: str = "start", tol: float = 0.0):
        """Segment index of each time: ``start``: last knot <= t + tol (right limit);
        ``end``: last knot < t - tol (left limit, the segment a step that ends at t is in)."""
        if self._t.size == 1:
            return np.zeros(np.shape(t), dtype=np.int64)
        if side == "start":
            k = np.searchsorted(self._t, np.asarray(t) + tol, side="right") - 1
        else:
            k = np.searchsorted(self._t, np.asarray(t) - tol, side="left") - 1
        return np.clip(k, 0, self._t.size - 1)

    def motion(self, t, side: str = "start", tol: float = 0.0):
        """``(s, v, a)`` at times ``t`` [s]: distance [m], speed [m/s], acceleration [m/s^2].

        ``side="end"`` takes the acceleration of the segment *before* a knot at ``t``
        (within ``tol`` [s]), as the end stage of a step that ends at that knot needs.
        """
        t = np.asarray(t, dtype=float)
        k = self._segment(t, side, tol)
        tau = t - self._t[k]
        s = self._s[k] + self._v[k] * tau + 0.5 * self._a[k] * tau * tau
        v = self._v[k] + self._a[k] * tau
        return s, v, self._a[k]

    def distance(self, t):
        """Distance travelled since ``t = 0`` [m] at times ``t`` [s]."""
        return self.motion(t)[0]

    def speed(self, t):
        """Speed [m/s] at times ``t`` [s]."""
        return self.motion(t)[1]

    def acceleration(self, t):
        """Longitudinal acceleration [m/s^2] at times ``t`` [s] (right limit at a knot)."""
        return self.motion(t)[2]

    def time_at(self, distance: float) -> float:
        """The time [s] at which the vehicle has travelled ``distance`` [m] (exact).

        Raises
        ------
        ParameterError
            If the vehicle stops before it gets there.
        """
        d = _number("distance", distance, nonneg=True)
        if d == 0:
            return 0.0
        k = int(np.searchsorted(self._s, d, side="left")) - 1
        k = max(k, 0)
        if k >= self._t.size - 1:  # beyond the last knot: constant final speed
            v = self._v[-1]
            if v <= 0:
                raise ParameterError(
                    f"speed profile stops after {self._s[-1]:.6g} m, before distance = {d:.6g} m")
            return float(self._t[-1] + (d - self._s[-1]) / v)
        v0, a, r = self._v[k], self._a[k], d - self._s[k]
        if a == 0:
            tau = r / v0
        else:  # s_k + v0 tau + a tau^2 / 2 = d, the smaller positive root (stable form)
            disc = max(v0 * v0 + 2 * a * r, 0.0)
            tau = 2 * r / (v0 + math.sqrt(disc))
        return float(self._t[k] + tau)

    # -- properties ------------------------------------------------------------
    @property
    def knots(self):
        """``(t, s, v, a)`` arrays of the knots [s, m, m/s, m/s^2] (``a`` after each knot)."""
        return self._t.copy(), self._s.copy(), self._v.copy(), self._a.copy()

    @property
    def duration(self) -> float:
        """Time of the last knot [s] (0 for a constant speed)."""
        return float(self._t[-1])

    @property
    def total_distance(self) -> float:
        """Distance at the last knot [m]."""
        return float(self._s[-1])

    @property
    def max_speed(self) -> float:
        """Largest speed [m/s] (at a knot: the speed is linear between knots)."""
        return float(self._v.max())

    @property
    def final_speed(self) -> float:
        """Speed after the last knot [m/s]."""
        return float(self._v[-1])

    @property
    def is_constant(self) -> bool:
        """Whether the speed never changes."""
        return bool(np.all(self._v == self._v[0]))

    def max_travel(self, dt: float) -> float:
        """Upper bound of the distance [m] covered in any interval of ``dt`` [s]."""
        return self.max_speed * float(dt)

    def to_dict(self) -> dict:
        """JSON-friendly description (knots and the constructor's arguments)."""
        return {"kind": self.kind, "spec": dict(self.spec), "t": self._t.tolist(),
                "v": self._v.tolist(), "s": self._s.tolist()}

    def __repr__(self) -> str:
        if self.kind == "constant":
            return f"SpeedProfile.constant({float(self._v[0])!r})"
        return (f"SpeedProfile({self.kind}, {self._t.size} knots, {self.duration:.4g} s, "
                f"{self.total_distance:.4g} m, max {3.6 * self.max_speed:.4g} km/h)")


def as_profile(speed) -> SpeedProfile:
    """A :class:`SpeedProfile` from a profile or a constant speed [m/s]."""
    if isinstance(speed, SpeedProfile):
        return speed
    if isinstance(speed, bool) or not isinstance(speed, numbers.Real):
        raise ParameterError(f"speed = {speed!r} must be a number [m/s] or a SpeedProfile")
    return SpeedProfile.constant(speed)
