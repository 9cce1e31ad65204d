"""Exact forward sensitivities of a crossing, and the normalised sensitivity report.

:class:`SensitivityRun` augments the RK4 step of a model with its forward
sensitivity equations, ``S_{k+1} = dF/dx S_k + dF/dp P`` (CasADi algorithmic
differentiation of the step, :func:`casadi.jtimes`), so one pass of the
compiled C loop returns every output and its exact derivative with respect to
the chosen parameters: the input schedule and the loop of
:mod:`hldesign.simulation.compiled` (default), or with ``fused=True`` the fused crossing
kernel (:mod:`hldesign.simulation.crossing`: stage inputs, the step with its
Jacobian-vector products and the outputs with theirs in one generated function per step,
only the current state kept).  Derivatives
are with respect to ``ln p`` (log-scaled parameters) or ``p / p0`` (linear).

:func:`sensitivity_report` gives, at any design, ``d ln y / d ln p`` of the
peak gap of every clearance channel and of the ride comfort, for every
parameter of the model.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hldesign._cache import registered
from hldesign.errors import ParameterError
from hldesign.model.eds import set_run_speed
from hldesign.simulation import crossing
from hldesign.simulation.compiled import Simulator
from hldesign.simulation.integrators import rk4_step
from hldesign.simulation.schedule import (
    build_schedule,
    grid_step,
    knot_tolerance,
    make_samplers,
    track_range,
)
from hldesign.simulation.simulate import default_run
from hldesign.simulation.speed_profile import as_profile
from hldesign.simulation.stability import check_step, spectral_radius

__all__ = ["SensitivityRun", "sensitivity_report"]

_SIM_CACHE: dict = registered("design.sensitivity._SIM_CACHE")


def _sens_simulator(model, dt, idx, log, p0, outputs, compile, fused=False):
    key = (id(model), float(dt), tuple(idx), tuple(log), tuple(np.round(p0, 12)), tuple(outputs),
           compile, bool(fused))
    hit = _SIM_CACHE.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    nx, npar, nth = model.nx, model.p.numel(), len(idx)
    step = rk4_step(model, dt)
    xa = ca.SX.sym("xa", nx * (1 + nth))
    U = ca.SX.sym("U", step.size1_in(1))
    p = ca.SX.sym("p", npar)
    x = xa[:nx]
    S = ca.reshape(xa[nx:], nx, nth)
    x_next, dropped = step(x, U, p)
    P = ca.SX.zeros(npar, nth)
    for j, (i, lg) in enumerate(zip(idx, log)):
        P[i, j] = p[i] if lg else p0[j]
    V = ca.vertcat(S, P)
    arg = ca.vertcat(x, p)
    S_next = ca.jtimes(x_next, arg, V) if nth else ca.SX(nx, 0)
    # one common-subexpression pass over the state, its sensitivities and the dropped
    # span state: apart, ``dropped`` repeats the whole (un-shared) RK4 step
    fstep = ca.Function("hl_sens_step", [xa, U, p],
                        ca.cse([ca.vertcat(x_next, ca.vec(S_next)), dropped]))
    rows = [model.output_names.index(n) for n in outputs]
    u = ca.SX.sym("u", model.nu)
    y = model.function("outputs")(x, u, p)[rows]
    dy = ca.jtimes(y, arg, V) if nth else ca.SX(len(rows), 0)
    fout = ca.Function("hl_sens_out", [xa, u, p], [ca.cse(ca.vertcat(y, ca.vec(dy)))])
    # fused: the fused kernel (stage inputs, step with its sensitivities and the outputs
    # with theirs in one generated function per step, no stored state history)
    sim = (Simulator(fstep, fout, compile=compile, crossing=True, step_from_outputs=True)
           if fused else Simulator(fstep, fout, compile=compile))
    _SIM_CACHE[key] = (model, sim)
    if len(_SIM_CACHE) > 32:
        _SIM_CACHE.pop(next(iter(_SIM_CACHE)))
    return sim


class SensitivityRun:
    """One crossing with exact output sensitivities.

    Parameters
    ----------
    model : Model
        The model.
    speed : float
        [m/s]
    irregularity : TrackIrregularity or None
        Track profiles.
    dt : float
        RK4 step [s] (refused if unstable).
    parameters : list[str]
        Parameters to differentiate with respect to.
    outputs : list[str]
        Output names to keep.
    log : list[bool], optional
        Per parameter: derivative w.r.t. ``ln p`` (default) or ``p / p0``.
    p0 : array_like, optional
        Reference values for linear scaling (default nominal).
    distance, start_position : float, optional
        Run length and start [m] (default :func:`default_run`).
    compile : bool, optional
        Compiled C loop (default when a compiler exists).
    fused : bool
        Run through the fused crossing kernel (:mod:`hldesign.simulation.crossing`): the
        stage inputs in C, one generated function per step for the step, its
        Jacobian-vector products and the outputs with theirs, only the current state
        kept (no ``nx (1 + n) x N`` history).  Up to ~20 % faster (benchmarks/README.md),
        the same numbers to 1e-12 but not bit for bit: the default, the input schedule
        and the compiled loop, is what the tuning's regression results were made with.
    """

    def __init__(self, model, speed, irregularity, dt, parameters, outputs, log=None, p0=None,
                 distance=None, start_position=None, compile=None, fused: bool = False):
        self.model = model
        self.speed = float(speed)
        self.dt = float(dt)
        self.parameters = list(parameters)
        self.idx = [model.parameter_index(n) for n in self.parameters]
        self.log = list(log) if log is not None else [True] * len(self.idx)
        nominal = model.parameter_values
        self.p0 = (np.asarray(p0, dtype=float) if p0 is not None
                   else np.array([nominal[i] for i in self.idx]))
        self.outputs = list(outputs)
        start, dist = default_run(model)
        start = start if start_position is None else start_position
        dist = dist if distance is None else distance
        if dist is None:
            raise ParameterError(f"model {model.name!r} has no guideway length: give distance=")
        self.n_steps = max(1, int(np.ceil(dist / (self.speed * dt) - 1e-9)))
        rho = spectral_radius(model, set_run_speed(model, model.parameter_values, self.speed),
                              build_schedule(model, self.speed, 1e-6, 1,
                                             start + 0.5 * dist, None).u_start[:, 0])
        check_step(model, dt, rho)
        self._sim = _sens_simulator(model, dt, self.idx, self.log, self.p0, self.outputs, compile,
                                    fused)
        self.t = dt * np.arange(self.n_steps + 1)
        # the samplers of build_schedule's run: the fused kernel reads the same track
        s_ends = as_profile(self.speed).motion(self.t[[0, -1]], "start", knot_tolerance(dt))[0]
        samplers = make_samplers(irregularity, *track_range(model, *(start + s_ends)),
                                 grid_step(irregularity))
        self._plan = (crossing.plan_for(self._sim, model, self.speed, dt, start, samplers)
                      if fused else None)
        self.schedule = None if self._plan is not None else build_schedule(
            model, self.speed, dt, self.n_steps, start, irregularity, samplers=samplers)
        self._U = None if self.schedule is None else self.schedule.packed()
        self.n_evaluations = 0

    def run(self, p):
        """Outputs ``Y (ny, N+1)`` and sensitivities ``dY (ny, N+1, n_par)`` at parameters ``p``.

        ``p`` is the full model parameter vector; ``dY[..., j]`` is
        ``dY / d ln p_j`` (log) or ``dY / d (p_j / p0_j)`` (linear).
        """
        p = set_run_speed(self.model, np.asarray(p, dtype=float), self.speed)
        nx, nth, ny = self.model.nx, len(self.idx), len(self.outputs)
        x0 = np.zeros(nx * (1 + nth))
        if self._plan is not None:  # the fused kernel: outputs only, the current state kept
            sim, N = self._sim, self.n_steps
            X = np.lib.stride_tricks.as_strided(np.empty((x0.size, 1)), (x0.size, N), (8, 0))
            Ya = np.empty((sim.ny, N + 1))
            rc = crossing.run_crossing(sim, self._plan, x0, p, 0, X,
                                       np.empty((max(sim.nd, 1), N)),
                                       np.empty(N + 1, dtype=np.int64), Ya)
        else:  # the schedule path (no compiler, non-smooth track)
            X, _ = self._sim.run(x0, self._U, p)
            X = np.hstack([x0[:, None], X])
            Ya = self._sim.evaluate_outputs(X, self.schedule.u_start, p)
            rc = 0
        self.n_evaluations += 1
        if rc or not np.all(np.isfinite(Ya)):
            raise ParameterError("non-finite trajectory: the design is unstable at this dt")
        Y = Ya[:ny]
        dY = Ya[ny:].reshape(nth, ny, Ya.shape[1]).transpose(1, 2, 0)  # vec(dy): column-major
        return Y, dY


def _peak_and_grad(y, dy):
    k = int(np.argmax(np.abs(y)))
    s = np.sign(y[k]) or 1.0
    return abs(y[k]), s * dy[k]


def sensitivity_report(model, speed, irregularity=None, dt=5e-4, parameters=None,
                       design=None, limits=None, comfort=None, lateral_factor=1.0,
                       distance=None):
    """Normalised sensitivities ``d ln y / d ln p`` at a design.

    Parameters
    ----------
    model : Model
        The model.
    speed : float
        [m/s]
    irregularity : TrackIrregularity, optional
        Track.
    dt : float
        RK4 step [s].
    parameters : list[str], optional
        Parameters (default: every model parameter with a non-zero value).
    design : dict, optional
        Parameter overrides ``{name: value}`` (the design to analyse).
    limits, comfort : dict, optional
        Clearance and comfort channels (defaults as in :class:`TuningProblem`).
    lateral_factor : float
        ``k`` of lateral channels in the comfort value.
    distance : float, optional
        Run length [m].

    Returns
    -------
    dict
        ``{"parameters": [...], "peak_gap": {channel: {"value": m, "d_ln": {p: s}}},
        "comfort": {"value": m/s^2, "d_ln": {p: s}}}``.
    """
    from hldesign.design.channels import default_channels
    from hldesign.design.comfort_filter import weighting_filter

    pvec = model.parameter_vector(design)
    if parameters is None:
        parameters = [n for n, v in zip(model.parameter_names, pvec) if v != 0.0]
    lim, com = default_channels(model, limits, comfort)
    outs = list(lim) + list(com)
    idx = [model.parameter_index(n) for n in parameters]
    run = SensitivityRun(model, speed, irregularity, dt, parameters, outs,
                         p0=pvec[idx], distance=distance)
    Y, dY = run.run(pvec)
    rep = {"parameters": list(parameters), "speed_m_s": float(speed), "dt_s": dt,
           "peak_gap": {}, "comfort": {}}
    for i, name in enumerate(lim):
        v, g = _peak_and_grad(Y[i], dY[i])
        rep["peak_gap"][name] = {"value": v, "d_ln": dict(zip(parameters, (g / v).tolist()))}
    # comfort: c^2 = sum_i w_i r_i^2 / n_points, r_i^2 = mean(W a_i)^2, W linear
    c2, dc2 = 0.0, np.zeros(len(parameters))
    n_pts = max(1, sum(1 for w in com.values() if w != "Wd")) if com else 1
    for j, (_name, wname) in enumerate(com.items()):
        i = len(lim) + j
        filt = weighting_filter(wname, dt)
        aw = filt.apply(Y[i])
        daw = filt.apply(dY[i], axis=0)
        wgt = lateral_factor**2 if wname == "Wd" else 1.0
        c2 += wgt * np.mean(aw**2) / n_pts
        dc2 += wgt * 2.0 * (aw @ daw) / aw.size / n_pts
    c = float(np.sqrt(c2))
    rep["comfort"] = {"value": c, "d_ln": dict(zip(parameters, (0.5 * dc2 / c2).tolist()))}
    return rep
