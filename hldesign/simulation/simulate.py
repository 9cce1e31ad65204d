"""Simulate a capsule crossing the guideway at constant or varying speed.

Data flows one way: model (symbolic) + parameter values + load case
(speed or :class:`~hldesign.simulation.speed_profile.SpeedProfile`, irregularity)
-> input schedule -> integrator -> :class:`SimulationResult`.
"""

from __future__ import annotations

import datetime
import math
import numbers
import platform
import time
import weakref
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hldesign import __version__
from hldesign._cache import registered, trim
from hldesign.errors import ParameterError, SolverError, StepSizeError
from hldesign.interrupts import check_interrupt
from hldesign.model.eds import set_run_speed
from hldesign.model.system import Model
from hldesign.resources import check_memory, memory_limit_bytes
from hldesign.simulation import crossing
from hldesign.simulation.compiled import Simulator
from hldesign.simulation.integrators import cvodes_step, rk4_step
from hldesign.simulation.result import SimulationResult
from hldesign.simulation.schedule import (
    TrackSampler,
    build_schedule,
    grid_step,
    make_samplers,
    reusable_samplers,
    shortest_wavelength,
    track_range,
    window_slack,
)
from hldesign.simulation.spans import (
    ACCELERATION_KEYS,
    MAX_SPAN_MATRIX,
    MIDSPAN_PREFIX,
    SpanTrackers,
    acceleration_outputs,
)
from hldesign.simulation.speed_profile import SpeedProfile
from hldesign.simulation.stability import (
    RK4_STABILITY_LIMIT,
    check_accuracy,
    check_step,
    choose_step,
    spectral_radius,
)
from hldesign.simulation.statistics import ChannelStatistics

__all__ = ["simulate", "default_run", "kmh", "versions", "fade_start", "faded_irregularity",
           "DEFAULT_FADE_IN", "MAX_SPEED", "MOTION_CHANNELS"]

#: Default fade-in length [m] of an irregularity when the run starts from the ideal-track
#: equilibrium (see ``simulate(fade_in=)``; the tuning problem's default fade length too).
DEFAULT_FADE_IN = 50.0
#: Physical bound on the speed [m/s]: the circular orbital speed sqrt(g R_earth)
#: (g = 9.80665 m/s^2, R_earth = 6.371e6 m), 7.9 km/s = 28 460 km/h.
MAX_SPEED = math.sqrt(9.80665 * 6.371e6)
#: Channel-name prefixes whose whole history ``record="peaks"`` keeps (comfort figures).
PEAKS_KEEP_PREFIXES = ("acc_carbody",)
#: Channels of the longitudinal motion every result carries (from the speed profile).
MOTION_CHANNELS = {"speed": "m/s", "distance": "m", "acceleration_longitudinal": "m/s^2"}
_SIMULATOR_CACHE: dict = registered("simulation.simulate._SIMULATOR_CACHE")
#: :func:`versions` of this process (reading package metadata costs ~15 ms a call).
_VERSIONS_CACHE: dict = registered("simulation.simulate._VERSIONS_CACHE")
#: Spectral radius per model: ``id(model) -> (weakref to it, {(parameters, speed, probe
#: position): radius})``; a collected model's entry is dropped (weakref.finalize).
_RADIUS_CACHE: dict = registered("simulation.simulate._RADIUS_CACHE")


@dataclass(frozen=True)
class RunPlan:
    """What one run of :func:`simulate` will do, checked (made by :func:`_prepare`).

    Attributes
    ----------
    speed : float
        Largest speed of the run [m/s] (the constant speed, or the profile's maximum).
    profile : SpeedProfile
        The speed profile (a constant one for a constant speed).
    start_position : float
        Car-body centre at ``t = 0`` [m].
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.
    spectral_radius : float
        Spectral radius of the run's linearisation [1/s] (the step's stability check).
    integrator : str
        ``"rk4"`` or ``"cvodes"``.
    fade_in : float
        Fade-in length of the irregularity [m] (0: none).
    record : str
        ``"full"`` or ``"peaks"``.
    chunk : int
        Steps per block of a ``record="peaks"`` run.
    keep_states : bool
        Store the state history.
    keep_channels : tuple of str
        Outputs whose history a ``record="peaks"`` run keeps.
    histories : bool
        Keep any history (always ``True`` with ``record="full"``).
    duration : float
        Run length [s].
    """

    speed: float
    profile: SpeedProfile
    start_position: float
    dt: float
    n_steps: int
    spectral_radius: float
    integrator: str
    fade_in: float
    record: str
    chunk: int
    keep_states: bool
    keep_channels: tuple
    histories: bool
    duration: float

    #: The keys of the plan when it was a dict, for code that still reads it that way.
    _LEGACY_KEYS = {"X0": "start_position", "rho": "spectral_radius"}

    def __getitem__(self, key: str):
        """Read-only compatibility: ``plan["dt"]`` is ``plan.dt`` (``"X0"``:
        :attr:`start_position`, ``"rho"``: :attr:`spectral_radius`), for
        :mod:`hldesign.simulation.batch`, which reads the plan by key."""
        return getattr(self, self._LEGACY_KEYS.get(key, key))


@dataclass(frozen=True)
class RunOutput:
    """What a run path (``_run_full``, ``_run_peaks``) hands to :func:`_result`.

    Attributes
    ----------
    t : numpy.ndarray
        Output times [s].
    channels : dict
        ``{output name: history}`` of the kept channels (SI units of the model's outputs).
    statistics : dict or None
        Per-channel statistics of a ``record="peaks"`` run.
    spans : dict
        ``{family: (mid-span history or None, peak per span)}`` (``{}`` on a rigid track).
    states : numpy.ndarray or None
        State history ``(nx, n_t)`` when kept.
    timing : dict
        ``{"inputs": s, "integration": s}`` wall times [s].
    """

    t: np.ndarray
    channels: dict
    statistics: dict | None
    spans: dict
    states: np.ndarray | None
    timing: dict = field(default_factory=dict)

    @classmethod
    def of(cls, run) -> RunOutput:
        """``run`` itself, or the :class:`RunOutput` of a dict with its fields (the form
        :mod:`hldesign.simulation.batch` builds)."""
        return run if isinstance(run, cls) else cls(**run)


def kmh(speed_kmh: float) -> float:
    """Convert a speed from km/h to m/s.

    Parameters
    ----------
    speed_kmh : float
        Speed [km/h].

    Returns
    -------
    float
        Speed [m/s].

    Raises
    ------
    ParameterError
        ``speed_kmh`` is not a finite number.
    """
    if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, numbers.Real) \
            or not math.isfinite(speed_kmh):
        raise ParameterError(f"kmh({speed_kmh!r}): the speed must be a finite number of km/h")
    return speed_kmh / 3.6


def versions() -> dict:
    """Versions of the software that produced a result.

    Returns
    -------
    dict
        ``{"hldesign", "casadi", "numpy", "scipy", "control", "python"}`` version strings.
    """
    if not _VERSIONS_CACHE:
        _VERSIONS_CACHE["versions"] = _read_versions()
    return dict(_VERSIONS_CACHE["versions"])


def _read_versions() -> dict:
    """The :func:`versions` dict, read from the installed packages' metadata."""
    from importlib.metadata import PackageNotFoundError, version

    def installed(name):  # the version string, without importing the package (control: ~2 s)
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    return {"hldesign": __version__, "casadi": ca.__version__, "numpy": np.__version__,
            "scipy": installed("scipy"), "control": installed("control"),
            "python": platform.python_version()}


def default_run(model: Model):
    """Default start position [m] and distance [m] for a crossing of the model's guideway.

    The run starts with the front end of the front magnet at the first support
    (x = 0) and ends when the vehicle has travelled the guideway length plus
    the car-body length, i.e. the last magnet has left the last span.
    """
    front = max((c.offset + 0.5 * c.length for c in model.magnets), default=0.0)
    ps = model.parameter_set
    if model.beam is not None:
        length = model.beam.span_count * model.beam.span_length
    elif ps is not None and ps.has_section("guideway"):
        length = ps["guideway.span_count"] * ps["guideway.span_length"]
    else:
        return -front, None
    body = ps.get("vehicle.carbody_length", 0.0) if ps is not None else 0.0
    rear = min((c.offset - 0.5 * c.length for c in model.magnets), default=0.0)
    extent = (front - rear) * (1.0 + 1e-9)  # every load must have left the last span
    return -front, length + max(body, extent)


def _simulator(model, integrator, dt, compile):
    key = (id(model), integrator, dt, compile)
    sim = _SIMULATOR_CACHE.get(key)
    if sim is None or sim[0] is not model:
        if integrator == "rk4":
            step = rk4_step(model, dt)
            s = Simulator(step, model.function("outputs"), compile=compile, crossing=True)
        else:
            step = cvodes_step(model, dt)
            s = Simulator(step, model.function("outputs"), compile=False)
        sim = (model, s)
        _SIMULATOR_CACHE[key] = sim
        trim(_SIMULATOR_CACHE, 16)
    return sim[1]


# ---------------------------------------------------------------------------
# Checks and the run plan (all before anything big is allocated)
# ---------------------------------------------------------------------------


def _check_options(integrator, record, chunk_steps) -> None:
    if integrator not in ("rk4", "cvodes"):
        raise ParameterError(f"integrator = {integrator!r} is not one of rk4, cvodes")
    if record not in ("full", "peaks"):
        raise ParameterError(f"record = {record!r} is not one of full, peaks")
    if isinstance(chunk_steps, bool) or not isinstance(chunk_steps, numbers.Integral) \
            or chunk_steps < 1:
        raise ParameterError(f"chunk_steps = {chunk_steps!r} must be an integer >= 1")


def _check_speed(speed) -> SpeedProfile:
    """The run's speed profile from a constant speed [m/s] or a :class:`SpeedProfile`."""
    if isinstance(speed, SpeedProfile):
        top = speed.max_speed
        if top > MAX_SPEED:
            raise ParameterError(
                f"speed profile reaches {top:.4g} m/s ({3.6 * top:.4g} km/h), above the "
                f"physical bound {MAX_SPEED:.0f} m/s ({3.6 * MAX_SPEED:.0f} km/h)")
        return speed
    if not (isinstance(speed, numbers.Real) and math.isfinite(speed) and speed >= 0):
        raise ParameterError(f"speed = {speed!r} m/s must be a finite number >= 0 "
                             f"(or a SpeedProfile)")
    if speed > MAX_SPEED:
        raise ParameterError(
            f"speed = {speed:.4g} m/s ({3.6 * speed:.4g} km/h) is above the physical bound "
            f"{MAX_SPEED:.0f} m/s ({3.6 * MAX_SPEED:.0f} km/h): at the circular orbital speed "
            f"sqrt(g R_earth) a vehicle following the Earth's surface weighs nothing, and the "
            f"model (magnets carrying the vehicle's weight) has no meaning")
    return SpeedProfile.constant(float(speed))


def _start_state(model, p, profile, x0) -> np.ndarray:
    """Initial state: ``x0``, else the equilibrium at the profile's start speed.

    The zero state is the equilibrium on the ideal track, beam at rest, at the model's
    reference speed: for an SC-EDS model ``run.speed`` (set to the profile's largest
    speed), for the others any speed.  When an EDS run starts at another speed
    (e.g. from rest, on the landing wheels) the vehicle starts from its equilibrium
    at that speed instead (:func:`~hldesign.simulation.equilibrium.vehicle_equilibrium`:
    loads off the beam, beam at rest), so it does not drop at ``t = 0``.
    """
    from hldesign.model.eds import RUN_SPEED, SPEED_INPUT

    if x0 is not None or SPEED_INPUT not in model.input_names:
        return _initial_state(model, x0)
    v0 = float(profile.speed(0.0))
    if RUN_SPEED in model.parameter_names and v0 == float(p[model.parameter_index(RUN_SPEED)]):
        return _initial_state(model, None)
    from hldesign.simulation.equilibrium import vehicle_equilibrium

    return vehicle_equilibrium(model, p, v0)


def _run_length(model, profile, distance, duration, start_position):
    """Start position [m] and duration [s] of the run.

    Default: a constant speed crosses the whole guideway (:func:`default_run`); a
    varying profile runs to its last knot (e.g. until it has stopped).
    """
    start_default, dist_default = default_run(model)
    X0 = start_default if start_position is None else float(start_position)
    if duration is None and distance is None and not profile.is_constant:
        duration = profile.duration
    if duration is None:
        dist = dist_default if distance is None else distance
        if dist is None:
            raise ParameterError("the model has no guideway length: give distance= or duration=")
        if not (isinstance(dist, numbers.Real) and math.isfinite(dist) and dist > 0):
            raise ParameterError(f"distance = {distance!r} m must be a positive number")
        if profile.is_constant:
            speed = profile.max_speed
            if speed == 0:
                raise ParameterError("speed = 0: give duration= instead of a distance")
            duration = float(dist) / speed
        else:
            duration = profile.time_at(float(dist))
    elif distance is not None:
        raise ParameterError("give either distance= or duration=, not both")
    if not (isinstance(duration, numbers.Real) and duration > 0 and math.isfinite(duration)):
        raise ParameterError(f"duration = {duration!r} s must be a positive number")
    return X0, float(duration)


def fade_start(model, start_position: float) -> float:
    """Where the default fade-in begins [m]: 1 m ahead of the frontmost magnet at ``t = 0``.

    Every magnet is behind this point at the start, so the faded profile is
    exactly zero under all of them when the run starts in equilibrium on the
    ideal track.
    """
    front = max((c.offset + 0.5 * c.length for c in model.magnets), default=0.0)
    return float(start_position) + front + 1.0


def faded_irregularity(model, irregularity, start_position: float, fade_in=None, x0=None):
    """The irregularity a run sees, and the fade-in length [m] applied (0: none).

    Parameters
    ----------
    model : Model
        The run's model (its frontmost magnet sets :func:`fade_start`).
    irregularity : TrackIrregularity or None
        The track; other objects are returned unchanged.
    start_position : float
        Car-body centre at ``t = 0`` [m].
    fade_in : float, optional
        Fade length [m]; default :data:`DEFAULT_FADE_IN` without ``x0``, 0 with it or
        when the track is already faded (:attr:`TrackIrregularity.is_faded`).
    x0 : array_like, optional
        The run's initial state, if the caller gives one.

    Returns
    -------
    (irregularity, float)
    """
    from hldesign.irregularity import TrackIrregularity

    if fade_in is None:  # default: fade a raw track in, unless the caller gave x0 or faded it
        already = getattr(irregularity, "is_faded", False)
        fade_in = DEFAULT_FADE_IN if (x0 is None and not already) else 0.0
    if not (isinstance(fade_in, numbers.Real) and math.isfinite(fade_in) and fade_in >= 0):
        raise ParameterError(f"fade_in = {fade_in!r} m must be a number >= 0 (0 disables it)")
    if (fade_in == 0 or not isinstance(irregularity, TrackIrregularity)
            or irregularity.is_zero):
        return irregularity, 0.0
    return (irregularity.faded(fade_start(model, start_position), float(fade_in)),
            float(fade_in))


def _probe_radius(model, p, speed, position) -> float:
    """Spectral radius [1/s] with the loads at ``position`` [m] (cached per model, p, speed).

    The probe's input column is kept beside the radii (``("inputs", speed, position)``),
    so a new parameter vector costs the eigenvalues only.
    """
    key = (np.asarray(p, dtype=float).tobytes(), float(speed), float(position))
    entry = _RADIUS_CACHE.get(id(model))
    if entry is None or entry[0]() is not model:
        # models are unhashable: keyed by id, dropped when the model is collected
        entry = (weakref.ref(model), {})
        _RADIUS_CACHE[id(model)] = entry
        weakref.finalize(model, _RADIUS_CACHE.pop, id(model), None)
    per_model = entry[1]
    rho = per_model.get(key)
    if rho is None:
        # the probe's inputs do not depend on p: built once per (speed, position)
        where = ("inputs", float(speed), float(position))
        u = per_model.pop(where, None)
        if u is None:
            u = build_schedule(model, speed, 1e-12, 1, position, None).u_start[:, 0].copy()
        rho = spectral_radius(model, p, u)
        per_model[key] = rho
        per_model[where] = u  # most recent last: kept by the trim below
        trim(per_model, 64)
    return rho


def _choose_dt(model, p, profile, duration, X0, irregularity, dt, integrator):
    """``(rho, dt)``: spectral radius [1/s] with the loads mid-run and the checked step [s].

    The speed limits of the step (wavelengths, window travel) use the profile's
    largest speed, so a run that starts or ends at rest gets the step of its
    fastest part (and none of them grows without bound as v -> 0).
    """
    speed = profile.max_speed
    rho = _probe_radius(model, p, speed, X0 + float(profile.distance(0.5 * duration)))
    if dt is None:
        mode_wavelength = (2.0 * model.beam.span_length / model.beam.n_modes
                           if model.beam is not None else None)
        dt = choose_step(rho, speed, shortest_wavelength(irregularity), mode_wavelength,
                         max_travel=window_slack(model) if model.beam is not None else None)
    if not (isinstance(dt, numbers.Real) and math.isfinite(dt) and dt > 0):
        raise StepSizeError(f"time step dt = {dt!r} s must be a positive number")
    if integrator == "rk4":
        check_step(model, dt, rho)
        check_accuracy(model, dt, rho)
    return rho, float(dt)


def _sampler_bytes(model, irregularity, X0, profile, t_end, block_time=None) -> float:
    """Memory [bytes] of the track samplers of a run to ``t_end`` [s].

    ``block_time``: the run samples its track block by block (``record="peaks"``),
    at most this long [s] each (the samplers of a block, at the profile's largest
    speed, with their margins).
    """
    from hldesign.simulation.schedule import WINDOW_MARGIN
    from hldesign.simulation.speed_profile import as_profile

    if irregularity is None:
        return 0.0
    profile = as_profile(profile)
    x_lo, x_hi = track_range(model, X0, X0 + float(profile.distance(t_end)))
    margin = 0
    if block_time is not None and block_time < t_end:
        x_lo, x_hi = track_range(model, X0, X0 + profile.max_speed * block_time)
        margin = 2 * WINDOW_MARGIN + 1
    h = grid_step(irregularity)
    points = sum(TrackSampler.grid_points(getattr(irregularity, c, None), x_lo, x_hi, h)
                 + margin for c in ("vertical", "lateral"))
    return 8.0 * 20 * points  # values, spline, antiderivative, slope, evaluation scratch


def _fused_bytes(model, n_steps, record, keep_states, chunk, n_hist=None) -> float:
    """Peak memory [bytes] of a run through the fused kernel, without the samplers.

    Full record: outputs, dropped span states, windows and times per output time,
    the state history only if kept (or needed for the spans), the span tables
    (5 per mode while the free-vibration table is built) and the span matrix.
    Peaks: the block buffers (states, dropped, outputs, windows, the statistics'
    copy of the outputs) and the comfort histories with the time axis (``n_hist``
    times, default every output time).
    """
    nx, ny = model.nx, len(model.output_names)
    beam = model.beam
    nd = 2 * beam.n_coords if beam is not None else 1
    n_t = n_steps + 1
    if record == "full":
        history = keep_states or (beam is not None and _midspan_rows(model) is None)
        per_t = ny + nd + 2 + (nx if history else 0)
        if beam is not None:
            per_t += 5 * beam.n_coords
            if beam.span_count * n_t <= MAX_SPAN_MATRIX:
                per_t += beam.span_count * len(beam.families)
        return 8.0 * per_t * n_t
    keep = sum(n.startswith(PEAKS_KEEP_PREFIXES) for n in model.output_names)
    n_hist = n_t if n_hist is None else n_hist
    return 8.0 * (nx + nd + 2 * ny + 1) * min(chunk, n_t) + 8.0 * (1 + keep) * n_hist


def _estimate_bytes(model, n_steps, record, keep_states, chunk, irr_bytes,
                    fused: bool = False, n_keep: int = 0, histories: bool = True) -> float:
    """Peak memory [bytes] of a run: schedule, states, outputs (and span history).

    ``fused``: the run goes through the fused kernel (:mod:`.crossing`), which
    keeps no schedule.  The :data:`MOTION_CHANNELS` and, with ``record="peaks"``,
    the ``n_keep`` extra kept channels count too (``histories=False``: a peaks run
    keeps none of them but their start and end).
    """
    n_hist = n_steps + 1 if (histories or record == "full") else 2
    irr_bytes = irr_bytes + 8.0 * (len(MOTION_CHANNELS)
                                   + (n_keep if record == "peaks" else 0)) * n_hist
    if fused:
        return _fused_bytes(model, n_steps, record, keep_states, chunk, n_hist) + irr_bytes
    nu, nx, ny = model.nu, model.nx, len(model.output_names)
    nd = 2 * model.beam.n_coords if model.beam is not None else 1
    per_step = 2 * nu + (3 * nu + 1) + 3 * nx + 2 * nd + nu + ny  # schedule, X, D, outputs
    n_t = n_steps + 1
    if record == "full":
        total = 8.0 * per_step * n_t + (8.0 * nx * n_t if keep_states else 0.0)
        if model.beam is not None and model.beam.span_count * n_t <= MAX_SPAN_MATRIX:
            total += 8.0 * model.beam.span_count * n_t * len(model.beam.families)
    else:
        keep = sum(n.startswith(PEAKS_KEEP_PREFIXES) for n in model.output_names)
        total = 8.0 * per_step * min(chunk, n_t) + 8.0 * (1 + keep) * n_hist
    return total + irr_bytes


def _budget_and_simulator(model, plan, duration, track, compile):
    """Check the memory budget (before anything big), then get the run's simulator.

    The budget assumes the fused kernel when it will be used; if compiling it
    fails, the schedule path's larger estimate is checked again.
    """
    budget = (model, plan.profile, plan.dt, plan.spectral_radius, plan.n_steps, duration,
              plan.record, plan.keep_states, plan.chunk,
              _sampler_bytes(model, track, plan.start_position, plan.profile,
                             plan.dt * plan.n_steps,
                             plan.dt * plan.chunk if plan.record == "peaks" else None),
              len(plan.keep_channels), plan.histories)
    fused = _expect_fused(plan.integrator, compile, track)
    _check_budget(*budget, fused=fused)
    sim = _simulator(model, plan.integrator, plan.dt, compile)
    if fused and not sim.has_cross:  # the compile failed: the schedule path needs more
        _check_budget(*budget)
    return sim


def _expect_fused(integrator, compile, irregularity) -> bool:
    """Whether the run will go through the fused kernel (checked again once compiled)."""
    from hldesign.simulation.compiled import have_compiler

    return (integrator == "rk4" and compile is not False and crossing.enabled()
            and have_compiler() is not None and crossing.smooth_track(irregularity))


def _check_budget(model, profile, dt, rho, n_steps, duration, record, keep_states, chunk,
                  irr_bytes, n_keep=0, histories=True, fused=False):
    est = _estimate_bytes(model, n_steps, record, keep_states, chunk, irr_bytes, fused, n_keep,
                          histories)
    limit = memory_limit_bytes()
    if est <= limit:
        return
    fixed = irr_bytes + (0.0 if record == "full" else _estimate_bytes(
        model, min(chunk, n_steps), "full", False, chunk, 0.0, fused))
    ratio = max(1.0, (est - fixed) / max(limit - fixed, 1.0))
    dist = float(profile.distance(duration))
    speed = profile.max_speed
    what = (f"a run of {dist:.4g} m at {'up to ' * (not profile.is_constant)}"
            f"{3.6 * speed:.4g} km/h with dt = {dt:.3g} s "
            f"({n_steps:.3g} steps x {model.nx} states, record={record!r})")
    dt_max = RK4_STABILITY_LIMIT / rho if rho > 0 else math.inf
    shorter = (f"--distance <= {dist / ratio:.3g} m" if speed > 0 and profile.is_constant
               else f"a duration <= {duration / ratio:.3g} s")
    knob = (f"use --dt >= {dt * ratio:.2g} s or {shorter}" if dt * ratio < dt_max
            else f"use {shorter} (a step of {dt * ratio:.2g} s would be unstable)")
    if record == "full" and _estimate_bytes(model, n_steps, "peaks", False, chunk,
                                            irr_bytes, fused) <= limit:
        knob += " (or record='peaks', which keeps only peaks and statistics, and fits)"
    check_memory(est, what, knob)


# ---------------------------------------------------------------------------
# Integration
# ---------------------------------------------------------------------------


def _advance(sim, x, U, p, model, integrator, t_end, dt):
    """Integrate one block of steps; refuse a blown-up state."""
    Xc, Dc = sim.run(x, U, p)
    if not np.all(np.isfinite(Xc[:, -1])):
        raise SolverError(
            f"the {integrator} run of {model.name!r} blew up (non-finite state) near "
            f"t = {t_end:.4g} s with dt = {dt:g} s; reduce dt")
    check_interrupt()
    return Xc, Dc


def _outputs(sim, model, X, U0, p):
    Y = sim.evaluate_outputs(X, U0, p)
    if not np.all(np.isfinite(Y)):
        raise SolverError(f"non-finite outputs in the run of {model.name!r}; reduce dt")
    return Y


def _samplers(model, plan, irregularity):
    """Track samplers covering the whole run (reused for the same track and range)."""
    x_lo, x_hi = track_range(model, plan.start_position, _position(plan, plan.n_steps))
    return reusable_samplers(irregularity, x_lo, x_hi, grid_step(irregularity))


def _fused_plan(model, sim, plan, samplers, reuse: bool = False):
    """The :class:`~hldesign.simulation.crossing.CrossingPlan` of an rk4 run, or ``None``.

    ``reuse``: the samplers are the reused ones of :func:`_samplers`, so the plan may be
    kept for the next crossing with new parameters (:func:`.crossing.plan_for`).
    """
    if plan.integrator != "rk4":
        return None
    return crossing.plan_for(sim, model, plan.profile, plan.dt, plan.start_position, samplers,
                             reuse=reuse)


def _position(plan, step: int) -> float:
    """Car-body centre [m] at the end of step ``step`` (time ``dt * step``)."""
    return plan.start_position + float(plan.profile.distance(plan.dt * step))


def _motion_channels(plan, t):
    """The :data:`MOTION_CHANNELS` at the output times ``t`` [s]."""
    from hldesign.simulation.schedule import knot_tolerance

    s, v, a = plan.profile.motion(t, "start", knot_tolerance(plan.dt))
    return {"speed": np.asarray(v, dtype=float), "distance": np.asarray(s, dtype=float),
            "acceleration_longitudinal": np.asarray(a, dtype=float)}


def _chunk_full(plan, progress):
    """Steps per block of a ``record="full"`` run (one block unless progress is shown)."""
    n_steps = plan.n_steps
    if progress is None and plan.integrator == "rk4":
        return n_steps
    return max(1, min(n_steps, 20000 if plan.integrator == "rk4" else 500))


def _span_results(model, p, plan, n0, X, D, x_last, mids=None):
    """``{family: (full, peak)}`` span mid-span values of a whole run (``{}`` on a rigid track).

    ``X``: the state history, or ``None`` with ``mids`` (``{family: [mid-span value of
    each window slot at every output time]}``).
    """
    if model.beam is None:
        return {}
    n_t = n0.size
    spans = SpanTrackers(model, p, plan.dt, n_t,
                         model.beam.span_count * n_t <= MAX_SPAN_MATRIX)
    spans.add_times(0, n0, X, mids)
    spans.add_steps(0, n0[:-1], np.diff(n0).astype(float), D)
    return spans.finish(int(n0[-1]), _position(plan, n_t - 1), x_last)


def _midspan_rows(model):
    """``{family: output rows of its mid-span value of every window slot}``, or ``None``.

    The per-slot outputs are ``deflection_midspan_slot<s>`` (vertical),
    ``deflection_lateral_midspan_slot<s>``, ``twist_midspan_slot<s>``
    (:data:`~hldesign.simulation.spans.MIDSPAN_PREFIX`); ``None`` if one is missing
    (the spans then read the state history).
    """
    if model.beam is None:
        return None
    index = {n: i for i, n in enumerate(model.outputs)}
    rows = {}
    for fam in model.beam.families:
        names = [f"{MIDSPAN_PREFIX[fam]}{s}" for s in range(model.beam.n_slots)]
        if not all(n in index for n in names):
            return None
        rows[fam] = [index[n] for n in names]
    return rows


def _is_slot_output(name: str) -> bool:
    """Whether output ``name`` is a per-slot mid-span value (not a result channel)."""
    return name.startswith(tuple(MIDSPAN_PREFIX.values()) + tuple(ACCELERATION_KEYS.values()))


def _acceleration_rows(model) -> dict:
    """``{tracker key: output rows of the deck acceleration of every window slot}``."""
    if model.beam is None:
        return {}
    index = {n: i for i, n in enumerate(model.output_names)}
    return {k: [index[n] for n in names] for k, names in acceleration_outputs(model).items()}


def _mids(rows, Y, model=None):
    """``{key: [output history of each slot]}`` from the rows of :func:`_midspan_rows`,
    with ``model`` also the deck accelerations (:func:`_acceleration_rows`); ``None``
    when there is nothing to read from the outputs."""
    out = {} if rows is None else {f: [Y[r] for r in r_f] for f, r_f in rows.items()}
    if model is not None:
        out.update({k: [Y[r] for r in r_k] for k, r_k in _acceleration_rows(model).items()})
    return out or None


def _state_buffer(model, n_steps, keep_states):
    """``(X, history)``: where the kernel writes states (``(nx, N + 1)``, or a zero-stride
    view of one column that keeps only the current state) and whether it is a history."""
    if keep_states or _midspan_rows(model) is None:
        return np.empty((model.nx, n_steps + 1)), True
    one = np.empty((model.nx, 1))
    return np.lib.stride_tricks.as_strided(one, (model.nx, n_steps + 1), (8, 0)), False


def _run_fused_full(model, sim, p, plan, cplan, x, progress, t_inputs):
    """Whole-history run through the fused crossing kernel.

    The state history is kept only if asked for (``keep_states``) or if the span
    deflections need it (a model without ``deflection_midspan_slot<s>`` outputs).
    """
    n_steps, dt = plan.n_steps, plan.dt
    chunk = _chunk_full(plan, progress)
    X, history = _state_buffer(model, n_steps, plan.keep_states)
    X[:, 0] = x
    D = np.empty((max(sim.nd, 1), n_steps))
    Y = np.empty((sim.ny, n_steps + 1))
    n0 = np.empty(n_steps + 1, dtype=np.int64)
    t_int = time.perf_counter()
    for a in range(0, n_steps, chunk):
        b = min(n_steps, a + chunk)
        lo = 0 if a == 0 else 1
        rc = crossing.run_crossing(sim, cplan, X[:, a].copy(), p, a, X[:, a + 1:b + 1],
                                   D[:, a:b], n0[a:], Y[:, a + lo:b + 1], with_start=a == 0)
        crossing.check_rc(rc, model, plan.integrator, dt, dt * b)
        check_interrupt()
        if progress is not None:
            progress(b / n_steps)
    t_int = time.perf_counter() - t_int
    rows = None if history else _midspan_rows(model)
    spans = _span_results(model, p, plan, n0, X if history else None, D[: sim.nd],
                          X[:, -1].copy(), _mids(rows, Y, model))
    names = model.output_names
    channels = {n: Y[i] for i, n in enumerate(names) if not _is_slot_output(n)}
    return RunOutput(dt * np.arange(n_steps + 1), channels, None, spans,
                     X if history else None, {"inputs": t_inputs, "integration": t_int})


def _run_full(model, sim, p, plan, irregularity, x, progress):
    """Whole-history run (``record="full"``)."""
    t0 = time.perf_counter()
    samplers = _samplers(model, plan, irregularity)
    cplan = _fused_plan(model, sim, plan, samplers, reuse=True)
    if cplan is not None:
        return _run_fused_full(model, sim, p, plan, cplan, x, progress,
                               time.perf_counter() - t0)
    return _run_full_schedule(model, sim, p, plan, samplers, x, progress)


def _run_full_schedule(model, sim, p, plan, samplers, x, progress):
    """Whole-history run on an input schedule (cvodes, no compiler, non-smooth tracks)."""
    n_steps, dt = plan.n_steps, plan.dt
    t0 = time.perf_counter()
    sched = build_schedule(model, plan.profile, dt, n_steps, plan.start_position, samplers=samplers)
    t_inputs = time.perf_counter() - t0
    U = sched.packed()
    chunk = _chunk_full(plan, progress)
    # states stored time-major, (n_t, nx): the layout the compiled output loop reads
    XT = np.empty((n_steps + 1, model.nx))
    XT[0] = x
    Ds = []
    t_int = time.perf_counter()
    for a in range(0, n_steps, chunk):
        b = min(n_steps, a + chunk)
        Xc, Dc = _advance(sim, x, U[:, a:b], p, model, plan.integrator, sched.t[b], dt)
        XT[a + 1:b + 1] = Xc.T
        Ds.append(Dc)
        x = Xc[:, -1]
        if progress is not None:
            progress(b / n_steps)
    t_int = time.perf_counter() - t_int
    X = XT.T
    D = np.hstack(Ds) if Ds else np.zeros((0, 0))
    Y = _outputs(sim, model, X, sched.u_start, p)
    result = {}
    if model.beam is not None:
        spans = SpanTrackers(model, p, dt, sched.t.size,
                             model.beam.span_count * sched.t.size <= MAX_SPAN_MATRIX)
        spans.add_times(0, sched.n0, X, _mids(None, Y, model))
        spans.add_steps(0, sched.n0[:-1], sched.shift, D)
        result = spans.finish(int(sched.n0[-1]), float(sched.position[-1]), X[:, -1])
    names = model.output_names
    channels = {n: Y[i] for i, n in enumerate(names) if not _is_slot_output(n)}
    return RunOutput(sched.t, channels, None, result, X,
                     {"inputs": t_inputs, "integration": t_int})


class _Peaks:
    """What ``record="peaks"`` keeps of a run, fed block by block."""

    def __init__(self, model, p, plan):
        n_steps, dt = plan.n_steps, plan.dt
        names = [n for n in model.output_names if not _is_slot_output(n)]
        self.model, self.names = model, names
        self.rows = [model.output_names.index(n) for n in names]
        extra = tuple(plan.keep_channels)
        self.keep = [i for i, n in zip(self.rows, names)
                     if n.startswith(PEAKS_KEEP_PREFIXES) or n in extra]
        self.histories, self.dt, self.n_steps = plan.histories, dt, n_steps
        if not self.histories:  # statistics and span peaks only: nothing grows with the run
            self.keep = []
        self.stats = ChannelStatistics(names)
        self.t = dt * np.arange(n_steps + 1) if self.histories else None
        self.kept = np.empty((len(self.keep), n_steps + 1 if self.histories else 0))
        self.spans = (SpanTrackers(model, p, dt, n_steps + 1, False)
                      if model.beam is not None else None)

    def add(self, a, lo, b, n0, shift, X, Y, D):
        """Times ``a + lo .. b`` (states ``X``, outputs ``Y``, windows ``n0``); steps ``a ..``."""
        # dt k: the numbers of the whole time axis, without holding it
        t = self.t[a + lo:b + 1] if self.histories else self.dt * np.arange(a + lo, b + 1)
        self.stats.add(t, Y[self.rows])
        if self.keep:
            self.kept[:, a + lo:b + 1] = Y[self.keep]
        if self.spans is not None:
            mids = _mids(None if X is not None else _midspan_rows(self.model), Y, self.model)
            self.spans.add_times(a + lo, n0[lo:], X, mids)
            self.spans.add_steps(a, n0[:-1], shift, D)

    def finish(self, n0_last, position_last, x_last, timing) -> RunOutput:
        """The run's :class:`RunOutput` (``timing``: its wall times [s])."""
        spans = {}
        if self.spans is not None:
            spans = {f: (None, peak) for f, (_, peak) in self.spans.finish(
                int(n0_last), float(position_last), x_last).items()}
        channels = {self.model.output_names[i]: self.kept[j] for j, i in enumerate(self.keep)}
        t = self.t if self.histories else self.dt * np.array([0, self.n_steps])
        return RunOutput(t, channels, self.stats.to_dict(), spans, None, timing)


def _peaks_schedule_block(model, sim, p, plan, samplers, x, a, b):
    """One block on an input schedule: ``(x_end, n0, shift, X, Y, D, t_inputs)``."""
    t0 = time.perf_counter()
    sched = build_schedule(model, plan.profile, plan.dt, b - a, plan.start_position,
                           samplers=samplers, first_step=a)
    t_inputs = time.perf_counter() - t0
    Xc, Dc = _advance(sim, x, sched.packed(), p, model, plan.integrator, sched.t[-1],
                      plan.dt)
    X = np.hstack([x.reshape(-1, 1), Xc]) if a == 0 else Xc
    lo = 0 if a == 0 else 1
    Y = _outputs(sim, model, X, sched.u_start[:, lo:], p)
    return Xc[:, -1], sched.n0, sched.shift, X, Y, Dc, t_inputs


class _FusedBlocks:
    """Reused buffers of ``record="peaks"`` blocks through the fused kernel.

    ``cplan``: the :class:`~hldesign.simulation.crossing.CrossingPlan` of the next
    block (its samplers cover that block's track).
    """

    def __init__(self, model, sim, plan, cplan):
        m = min(plan.chunk, plan.n_steps)
        self.model, self.sim, self.plan, self.cplan = model, sim, plan, cplan
        # the spans read the mid-span outputs: only the current state is kept
        self.X, self.history = _state_buffer(model, m, False)
        self.D = np.empty((max(sim.nd, 1), m))
        self.Y = np.empty((sim.ny, m + 1))
        self.n0 = np.empty(m + 1, dtype=np.int64)

    def __call__(self, model, sim, p, plan, samplers, x, a, b):
        m, lo = b - a, 0 if a == 0 else 1
        X, Y, n0 = self.X[:, :m + 1], self.Y[:, :m + 1], self.n0[:m + 1]
        X[:, 0] = x
        rc = crossing.run_crossing(sim, self.cplan, x, p, a, X[:, 1:], self.D, n0, Y)
        crossing.check_rc(rc, model, plan.integrator, plan.dt, plan.dt * b)
        check_interrupt()
        return (X[:, m].copy(), n0, np.diff(n0).astype(float),
                X[:, lo:] if self.history else None, Y[:, lo:], self.D[: sim.nd, :m], 0.0)


class _BlockSamplers:
    """Track samplers of the blocks of a ``record="peaks"`` run.

    A run of one block samples its whole range (:func:`_samplers`, reused across
    parameter sets); a longer run samples, per block, only the part of the run's grid
    that block reads (:class:`~hldesign.simulation.schedule.TrackSampler` ``within``),
    so the samplers' memory is that of a block, not of the run, and the values are
    those of the whole-range samplers to round-off.
    """

    def __init__(self, model, plan, irregularity):
        self.model, self.plan, self.irregularity = model, plan, irregularity
        self.whole = plan.n_steps <= plan.chunk
        self.x_lo, self.x_hi = track_range(model, plan.start_position,
                                           _position(plan, plan.n_steps))
        self.h = grid_step(irregularity)

    def __call__(self, a: int, b: int):
        """``(vertical, lateral)`` samplers covering steps ``a .. b - 1``."""
        if self.whole:
            return _samplers(self.model, self.plan, self.irregularity)
        within = track_range(self.model, _position(self.plan, a), _position(self.plan, b))
        return make_samplers(self.irregularity, self.x_lo, self.x_hi, self.h, within)


def _run_peaks(model, sim, p, plan, irregularity, x, progress):
    """Chunked run keeping only per-channel statistics and the comfort channels.

    The track samplers are built per block (:class:`_BlockSamplers`): the memory of
    the run, but for the kept histories, does not grow with its length.
    """
    n_steps, chunk = plan.n_steps, plan.chunk
    blocks = _BlockSamplers(model, plan, irregularity)
    acc = _Peaks(model, p, plan)
    t_inputs, block = 0.0, None
    t_int = time.perf_counter()
    for a in range(0, n_steps, chunk):
        b = min(n_steps, a + chunk)
        t0 = time.perf_counter()
        samplers = blocks(a, b)
        cplan = _fused_plan(model, sim, plan, samplers, reuse=blocks.whole)
        if block is None:
            block = (_FusedBlocks(model, sim, plan, cplan) if cplan is not None
                     else _peaks_schedule_block)
        elif cplan is not None:
            block.cplan = cplan
        t_inputs += time.perf_counter() - t0
        x, n0, shift, X, Y, D, ti = block(model, sim, p, plan, samplers, x, a, b)
        if cplan is not None:  # the block's samplers go before the next block's are built
            block.cplan = None
        del samplers, cplan
        acc.add(a, 0 if a == 0 else 1, b, n0, shift, X, Y, D)
        t_inputs += ti
        if progress is not None:
            progress(b / n_steps)
    t_int = time.perf_counter() - t_int - t_inputs
    return acc.finish(n0[-1], _position(plan, n_steps), x,
                      {"inputs": t_inputs, "integration": t_int})


# ---------------------------------------------------------------------------
# The entry point
# ---------------------------------------------------------------------------


def _metadata(model, p, plan, sim, irregularity, seed, timing):
    irr_meta = irregularity.to_dict() if hasattr(irregularity, "to_dict") else (
        None if irregularity is None else repr(irregularity))
    ps = model.parameter_set
    return {
        "model": model.name,
        "options": dict(model.options),
        "parameter_set": getattr(ps, "name", None),
        "parameter_source": getattr(ps, "source", None),
        "parameters": {n: float(v) for n, v in zip(model.parameter_names, p)},
        "structural": {k: v for k, v in (ps.flat().items() if ps else [])
                       if k not in model.parameter_names},
        "speed_m_s": plan.speed,
        "speed_kmh": plan.speed * 3.6,
        "speed_profile": None if plan.profile.is_constant else plan.profile.to_dict(),
        "start_position_m": plan.start_position,
        "duration_s": float(plan.dt * plan.n_steps),
        "dt_s": plan.dt,
        "n_steps": int(plan.n_steps),
        "spectral_radius_1_s": plan.spectral_radius,
        "integrator": plan.integrator,
        "backend": sim.backend,
        "irregularity": irr_meta,
        "fade_in_m": plan.fade_in,
        "fade_start_m": fade_start(model, plan.start_position) if plan.fade_in else None,
        "record": plan.record,
        "seed": seed,
        "timing_s": timing,
        "versions": versions(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def _check_keep(model, names) -> tuple:
    """The ``keep_channels`` of a run: model outputs, checked."""
    if isinstance(names, str):
        names = (names,)
    names = tuple(names)
    bad = [n for n in names if n not in model.output_names]
    if bad:
        raise ParameterError(f"keep_channels: no output {', '.join(map(repr, bad))} in model "
                             f"{model.name!r}")
    return names


def _initial_state(model, x0) -> np.ndarray:
    x = np.zeros(model.nx) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    if x.size != model.nx:
        raise ParameterError(f"x0 has {x.size} entries, model {model.name!r} has {model.nx} states")
    if not np.all(np.isfinite(x)):
        raise ParameterError("x0 must be finite")
    return x


def simulate(model: Model, speed, irregularity=None, *, distance: float | None = None,
             duration: float | None = None, start_position: float | None = None,
             dt: float | None = None, integrator: str = "rk4", compile: bool | None = None,
             parameters: dict | None = None, x0=None, keep_states: bool = False,
             progress=None, seed=None, fade_in: float | None = None, record: str = "full",
             chunk_steps: int = 20000, keep_channels=(),
             histories: bool = True) -> SimulationResult:
    """Simulate the vehicle crossing the guideway at constant or varying speed.

    Parameters
    ----------
    model : Model
        From :func:`hldesign.model.build_capsule_model`.
    speed : float or SpeedProfile
        Vehicle speed [m/s] (:func:`kmh` converts km/h), at most :data:`MAX_SPEED`, or a
        :class:`~hldesign.simulation.speed_profile.SpeedProfile` (start, accelerate,
        cruise, brake: positions, span changes, shape-function and irregularity
        rates follow its exact ``s(t)``, ``v(t)``; its ``a(t)`` drives the model's
        ``acceleration_longitudinal`` input, the pitch load transfer).  Every result
        has the channels ``speed`` [m/s], ``distance`` [m] (travelled since
        ``t = 0``) and ``acceleration_longitudinal`` [m/s^2].
    irregularity : TrackIrregularity, optional
        Vertical and lateral track profiles (:mod:`hldesign.irregularity`); default none.
    distance, duration : float, optional
        Run length [m] or [s]; default :func:`default_run` (the whole guideway) at a
        constant speed, the profile's duration (to its last knot) otherwise.
    start_position : float, optional
        Car-body centre at t = 0 [m]; the guideway begins at x = 0.
    dt : float, optional
        Time step [s]; default from the fastest mode and the shortest wavelength
        (at the profile's largest speed).
        Unstable: refused; stable but ``|lambda| dt > 1``: a logged warning.
    integrator : {"rk4", "cvodes"}
        Fixed-step RK4 (fast, default) or CVODES (reference, tight tolerances).
    compile : bool, optional
        Compile the RK4 loop to C (default: when a compiler is available).
    parameters : dict, optional
        Parameter overrides ``{"primary.vertical_stiffness": ...}``.
    x0 : array_like, optional
        Initial state (default: static equilibrium on the ideal track, beam at rest; an
        SC-EDS model at the profile's start speed, its circuits following the speed
        input ``speed`` = v(t), the zero state being the equilibrium at ``run.speed`` =
        the profile's largest speed).
    keep_states : bool
        Store the state history (``record="full"`` only).
    progress, seed : callable, int, optional
        Called with the fraction done (0..1); recorded in the metadata.
    fade_in : float, optional
        Fade-in length [m] of a TrackIrregularity (half-cosine ramp from 1 m ahead
        of the frontmost magnet, :func:`fade_start`), so the run starts without
        the jolt of the ideal-track equilibrium on an irregular track.  Default
        :data:`DEFAULT_FADE_IN` (50 m) without ``x0``, 0 with ``x0`` or on a track
        that is already faded (``TrackIrregularity.faded``); 0 disables it.
    record : {"full", "peaks"}
        Every channel's history, or (``"peaks"``: chunks of ``chunk_steps``) only
        ``result.statistics`` per channel, span peaks and the car-body
        accelerations (comfort figures): bounded memory for long runs.
    chunk_steps : int
        Steps per chunk with ``record="peaks"``.
    keep_channels : sequence of str
        With ``record="peaks"``: further model outputs whose whole history is kept
        (e.g. the gaps, for a figure along a long run).
    histories : bool
        With ``record="peaks"``: ``False`` keeps no history at all (neither the car-body
        accelerations nor ``keep_channels``): ``result.t`` is ``[0, t_end]`` and the
        motion channels hold their start and end values, so that the run's memory does
        not depend on its length (statistics and span peaks only).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ParameterError
        Invalid speed (< 0 or > :data:`MAX_SPEED`), run length, ``x0``, options.
    StepSizeError
        Unstable or invalid ``dt``.
    ResourceLimitError
        Estimated memory above the budget; names the ``dt`` / distance that fit.
    """
    p, plan, x, track, sim = _prepare(
        model, speed, irregularity, distance=distance, duration=duration,
        start_position=start_position, dt=dt, integrator=integrator, compile=compile,
        parameters=parameters, x0=x0, keep_states=keep_states, fade_in=fade_in,
        record=record, chunk_steps=chunk_steps, keep_channels=keep_channels,
        histories=histories)
    run = (_run_full if record == "full" else _run_peaks)(model, sim, p, plan, track, x,
                                                           progress)
    return _result(model, p, plan, sim, irregularity, seed, run, keep_states, record)


def _prepare(model, speed, irregularity, *, distance, duration, start_position, dt,
             integrator, compile, parameters, x0, keep_states, fade_in, record, chunk_steps,
             keep_channels, histories, budget: bool = True):
    """Checks and the run plan of :func:`simulate`: ``(p, plan, x0, track, simulator)``
    (``plan``: a :class:`RunPlan`).

    ``budget=False``: no memory check and no simulator (``None``; the caller checks).
    """
    from hldesign.simulation._inputs import check_inputs

    check_inputs(model, speed, irregularity, start_position, MAX_SPEED)  # one-line refusals
    _check_options(integrator, record, chunk_steps)
    profile = _check_speed(speed)
    keep_channels = _check_keep(model, keep_channels)
    p = model.parameter_vector(parameters)
    p = set_run_speed(model, p, profile.max_speed, parameters)
    X0, duration = _run_length(model, profile, distance, duration, start_position)
    x = _start_state(model, p, profile, x0)
    track, faded = faded_irregularity(model, irregularity, X0, fade_in, x0)
    rho, dt = _choose_dt(model, p, profile, duration, X0, track, dt, integrator)
    n_steps = max(1, int(math.ceil(duration / dt - 1e-9)))
    plan = RunPlan(speed=profile.max_speed, profile=profile, start_position=X0, dt=dt,
                   n_steps=n_steps, spectral_radius=rho, integrator=integrator,
                   fade_in=faded, record=record, chunk=int(chunk_steps),
                   keep_states=bool(keep_states), keep_channels=keep_channels,
                   histories=bool(histories) or record == "full", duration=duration)
    sim = _budget_and_simulator(model, plan, duration, track, compile) if budget else None
    return p, plan, x, track, sim


def _result(model, p, plan, sim, irregularity, seed, run, keep_states, record):
    """The :class:`SimulationResult` of a run (``run``: the :class:`RunOutput` of
    ``_run_full`` / ``_run_peaks``, or a dict of its fields)."""
    run = RunOutput.of(run)
    metadata = _metadata(model, p, plan, sim, irregularity, seed, run.timing)
    keep = keep_states and record == "full"
    spans = run.spans
    none = (None, None)
    units = {n: model.output_units[n] for n in (*run.channels, *(run.statistics or {}))
             if n in model.output_units}
    channels = {**run.channels, **_motion_channels(plan, run.t)}
    units.update(MOTION_CHANNELS)
    return SimulationResult(
        t=run.t, channels=channels, units=units,
        metadata=metadata, span_midspan_deflection=spans.get("vertical", none)[0],
        span_peak_deflection=spans.get("vertical", none)[1],
        span_midspan_lateral=spans.get("lateral", none)[0],
        span_peak_lateral=spans.get("lateral", none)[1],
        span_midspan_twist=spans.get("torsion", none)[0],
        span_peak_twist=spans.get("torsion", none)[1],
        span_peak_acceleration=spans.get("vertical_acceleration", none)[1],
        span_peak_lateral_acceleration=spans.get("lateral_acceleration", none)[1],
        states=run.states if keep else None,
        state_names=list(model.state_names) if keep else [], statistics=run.statistics,
    )
