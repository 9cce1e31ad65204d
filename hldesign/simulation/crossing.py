"""The fused compiled crossing: inputs, RK4 steps and outputs in one C loop.

:func:`~hldesign.simulation.schedule.build_schedule` evaluates every model
input on the half-step grid into a ``(2N + 1) x nu`` array, packs it for the
compiled loop (:class:`~hldesign.simulation.compiled.Simulator`) and the
outputs are evaluated in a second pass.  For the constant-speed crossings of
:func:`~hldesign.simulation.simulate` the driver ``hl_cross`` (compiled with
the model's step and output Functions) does all three per step instead:

* positions ``X_k = X0 + s(dt k)`` and ``X0 + s(dt k + dt/2)`` and speeds from
  the speed profile's closed form (one segment of constant acceleration, or
  several: ``s = s_i + v_i tau + a_i tau^2 / 2``), the window
  ``n0_k = floor((X_k - rear_extent) / L)`` (the arithmetic of the schedule);
* the stage inputs with the C code of :mod:`hldesign.simulation.fill` (mode
  shapes of the beam window, magnet means of the cubic-spline track, their rates
  at ``v(t)``, the acceleration ``a(t)``, the speed ``v(t)`` of SC-EDS
  models): start and middle of step ``k`` and its
  end in the *old* window ``n0_k`` with the acceleration before a profile knot
  (as the schedule does after a window shift); the start of step ``k + 1`` is
  the end of step ``k`` unless the window moves or a knot is passed, then it is
  evaluated anew;
* the CasADi RK4 step and, optionally, the outputs at every output time,
  written straight into state-major ``X``, ``D`` and output-major ``Y``.

The numbers are those of the schedule path (same formulas, same operations;
tests compare the two).  Non-smooth profiles (piecewise linear samplers) are
not handled here: :func:`plan_for` returns ``None`` and the caller uses the
schedule (as with ``HLDESIGN_NO_COMPILED_FILL=1``, :func:`enabled`).
"""

from __future__ import annotations

import ctypes
import os
import weakref

import numpy as np

from hldesign._cache import registered, trim
from hldesign.simulation import fill

__all__ = ["DRIVER", "CrossingPlan", "check_rc", "enabled", "plan_for", "run_crossing",
           "smooth_track"]

#: Plans of recent constant-speed crossings on reused samplers (:func:`plan_for`).
_PLAN_CACHE: dict = registered("simulation.crossing._PLAN_CACHE")

#: C driver, formatted with the model's sizes and the Function names (see compiled.py).
DRIVER = r"""
typedef struct {
  double X0, dt, rear, L, tol;
  ll first, N, beam, nspan, ngs, nmodes;
  const double* gpar; const ll* grows;
  ll ntrack[2]; const double* tpar[2]; const ll* trows[2];
  ll ngrid[2]; const double* grid[2]; const double* c[2]; const double* ca[2];
  const double* cd[2]; ll ostr[2]; ll kstr[2];
  ll ncopy; const ll* copy;
  ll nprof; const double *pt, *ps, *pv, *pa; ll arow, vrow;
  ll nrig; const double* rpar; const ll* rrows;
} hl_plan;

static void hl_inputs(const hl_plan* P, ll npts, const double* X, const double* V,
                      const double* A, const ll* win, double* u) {
  /* inputs of npts points (point-major, rows of %(nu)d) in windows win, speeds V */
  ll s, j, i;
  if (P->beam)
    hl_shapes(npts, X, win, V, P->L, P->nspan, P->ngs, P->gpar, P->nmodes, P->grows,
              1, %(nu)d, u);
  if (P->nrig)  /* spans on elastic bearings: the means of 1 and x / L */
    hl_rigid(npts, X, win, V, P->L, P->nspan, P->nrig, P->rpar, P->rrows, 1, %(nu)d, u);
  for (s = 0; s < 2; ++s)
    if (P->ntrack[s])
      hl_track(npts, X, V, P->ngrid[s], P->grid[s], P->c[s], P->ca[s], P->cd[s],
               P->ostr[s], P->kstr[s], P->ntrack[s], P->tpar[s], P->trows[s], 1, %(nu)d, u);
  for (j = 0; j < npts; ++j)
    for (i = 0; i < P->ncopy; ++i)
      u[j * %(nu)d + P->copy[2 * i]] = u[j * %(nu)d + P->copy[2 * i + 1]];
  if (P->arow >= 0)
    for (j = 0; j < npts; ++j) u[j * %(nu)d + P->arow] = A[j];
  if (P->vrow >= 0)
    for (j = 0; j < npts; ++j) u[j * %(nu)d + P->vrow] = V[j];
}

static ll hl_motion(const hl_plan* P, double t, int end, ll k, double* x, double* v,
                    double* a) {
  /* position, speed, acceleration at t on the profile segment holding t (end: the
     segment before a knot within tol of t; else the one after); k: a first guess */
  double te = end ? t - P->tol : t + P->tol, tau;
  if (end) {
    while (k + 1 < P->nprof && P->pt[k + 1] < te) ++k;
    while (k > 0 && !(P->pt[k] < te)) --k;
  } else {
    while (k + 1 < P->nprof && P->pt[k + 1] <= te) ++k;
    while (k > 0 && P->pt[k] > te) --k;
  }
  tau = t - P->pt[k];
  *x = P->X0 + (P->ps[k] + P->pv[k] * tau + 0.5 * P->pa[k] * tau * tau);
  *v = P->pv[k] + P->pa[k] * tau;
  *a = P->pa[k];
  return k;
}

static ll hl_window(const hl_plan* P, double x) {
  return P->beam ? (ll)floor((x - P->rear) / P->L) : 0;
}

#define HL_BLOCK 32

static void hl_flush(double* Y, ll ys, ll yc, ll col0, ll nb, const double* yb, double* c4) {
  /* nb times of outputs (time-major yb) -> output-major Y; finiteness chains */
  ll i, b;
  for (i = 0; i < %(ny_true)d; ++i)
    for (b = 0; b < nb; ++b) Y[i * ys + (col0 + b) * yc] = yb[b * %(ny)d + i];
  double c0 = c4[0], c1 = c4[1], c2 = c4[2], c3 = c4[3];
  for (b = 0; b < nb * %(ny)d; b += 4) {  /* NaN once an output is NaN or infinite */
    c0 += yb[b] * 0.0; c1 += yb[b + 1] * 0.0; c2 += yb[b + 2] * 0.0; c3 += yb[b + 3] * 0.0;
  }
  c4[0] = c0; c4[1] = c1; c4[2] = c2; c4[3] = c3;
}

int hl_cross(const hl_plan* P, const double* x0, const double* p, double* X, ll xs, ll xc,
             double* D, ll ds, double* Y, ll ys, ll yc, ll with_start, ll* n0out) {
  casadi_real w[%(step_w)d]; casadi_int iw[%(step_iw)d];
  const casadi_real* arg[%(step_arg)d]; casadi_real* res[%(step_res)d];
  casadi_real wo[%(out_w)d]; casadi_int iwo[%(out_iw)d];
  const casadi_real* argo[%(out_arg)d]; casadi_real* reso[%(out_res)d];
  casadi_real ws[%(so_w)d]; casadi_int iws[%(so_iw)d];
  const casadi_real* args[%(so_arg)d]; casadi_real* ress[%(so_res)d];
  /* U = [u_start; u_mid; u_end; shift]; U[0 .. nu) is also the start of the next step */
  double U[3 * %(nu)d + 1], xb0[%(nx)d], xb1[%(nx)d], d[%(nd)d];
  double yb[HL_BLOCK * %(ny)d + 4];  /* outputs of up to HL_BLOCK times, time-major */
  double c4[4] = {0.0, 0.0, 0.0, 0.0};
  double pos[2], vel[2], acc[2], xk, vk, ak, *xa = xb0, *xn = xb1, *tmp;
  ll win[2], n0, n1, j, i, col, col0 = 0, nb = 0, seg, seg_end, seg_next;
  casadi_real pe[%(npe)d];  /* [p; its hoisted parameter-only subexpressions] */
  if (hl_params(p, pe)) return 1;
  memset(U, 0, sizeof(U));
  memset(yb, 0, sizeof(yb));
  memset(d, 0, sizeof(d));
  for (i = 0; i < %(nx)d; ++i) xa[i] = x0[i];
  seg = hl_motion(P, P->dt * (double)P->first, 0, 0, &xk, &vk, &ak);
  n0 = hl_window(P, xk);
  hl_inputs(P, 1, &xk, &vk, &ak, &n0, U);
  n0out[0] = n0;
  for (j = 0; j < P->N; ++j) {
    double t = P->dt * (double)(P->first + j), t1 = P->dt * (double)(P->first + j + 1);
    seg = hl_motion(P, t + 0.5 * P->dt, 0, seg, pos, vel, acc);
    seg_end = hl_motion(P, t1, 1, seg, pos + 1, vel + 1, acc + 1);
    n1 = hl_window(P, pos[1]);
    win[0] = win[1] = n0;
    hl_inputs(P, 2, pos, vel, acc, win, U + %(nu)d);
    U[3 * %(nu)d] = (double)(n1 - n0);
    col = with_start ? j : j - 1;
    if (Y && col >= 0) {  /* the step and the outputs at its start (time first + j) */
      args[0] = xa; args[1] = U; args[2] = pe;
      ress[0] = xn; ress[1] = d; ress[2] = yb + nb * %(ny)d;
      if (%(so)s(args, ress, iws, ws, 0)) return 1;
      if (nb == 0) col0 = col;
      if (++nb == HL_BLOCK) { hl_flush(Y, ys, yc, col0, nb, yb, c4); nb = 0; }
    } else {
      arg[0] = xa; arg[1] = U; arg[2] = pe; res[0] = xn; res[1] = d;
      if (%(step)s(arg, res, iw, w, 0)) return 1;
    }
    for (i = 0; i < %(nx)d; ++i) X[i * xs + j * xc] = xn[i];
    for (i = 0; i < %(nd_true)d; ++i) D[i * ds + j] = d[i];
    seg_next = P->nprof > 1 ? hl_motion(P, t1, 0, seg_end, &xk, &vk, &ak) : seg_end;
    if (n1 == n0 && seg_next == seg_end) for (i = 0; i < %(nu)d; ++i) U[i] = U[2 * %(nu)d + i];
    else {  /* the window moved or a profile knot was passed: start anew */
      if (seg_next == seg_end) { xk = pos[1]; vk = vel[1]; ak = acc[1]; }
      hl_inputs(P, 1, &xk, &vk, &ak, &n1, U);
    }
    seg = seg_next;
    tmp = xa; xa = xn; xn = tmp;
    n0 = n1;
    n0out[j + 1] = n1;
  }
  col = with_start ? P->N : P->N - 1;
  if (Y && col >= 0) {  /* outputs at the last time */
    argo[0] = xa; argo[1] = U; argo[2] = pe; reso[0] = yb + nb * %(ny)d;
    if (%(out)s(argo, reso, iwo, wo, 0)) return 2;
    if (nb == 0) col0 = col;
    ++nb;
  }
  if (Y && nb) hl_flush(Y, ys, yc, col0, nb, yb, c4);
  for (i = 0; i < %(nx)d; ++i) if (!(xa[i] - xa[i] == 0.0)) return 3;  /* a blow-up */
  return c4[0] + c4[1] + c4[2] + c4[3] == 0.0 ? 0 : 4;
}
"""

_ll = ctypes.c_longlong
_dp = ctypes.POINTER(ctypes.c_double)
_lp = ctypes.POINTER(ctypes.c_longlong)


class _Plan(ctypes.Structure):
    _fields_ = [("X0", ctypes.c_double), ("dt", ctypes.c_double),
                ("rear", ctypes.c_double), ("L", ctypes.c_double), ("tol", ctypes.c_double),
                ("first", _ll), ("N", _ll), ("beam", _ll), ("nspan", _ll), ("ngs", _ll),
                ("nmodes", _ll), ("gpar", _dp), ("grows", _lp),
                ("ntrack", _ll * 2), ("tpar", _dp * 2), ("trows", _lp * 2),
                ("ngrid", _ll * 2), ("grid", _dp * 2), ("c", _dp * 2), ("ca", _dp * 2),
                ("cd", _dp * 2), ("ostr", _ll * 2), ("kstr", _ll * 2), ("ncopy", _ll),
                ("copy", _lp), ("nprof", _ll), ("pt", _dp), ("ps", _dp), ("pv", _dp),
                ("pa", _dp), ("arow", _ll), ("vrow", _ll), ("nrig", _ll), ("rpar", _dp),
                ("rrows", _lp)]


def _d(a):
    return a.ctypes.data_as(_dp)


def _l(a):
    return a.ctypes.data_as(_lp)


def _shape_groups(model, idx):
    beam = model.beam
    par, rows = [], []
    for group, offset, length in model.load_points:
        for s in range(beam.n_slots):
            par.append((offset, length, s))
            rows.append([r for k in range(1, beam.n_modes + 1)
                         for r in (idx[f"shape_{group}_s{s}_m{k}"],
                                   idx[f"shape_{group}_s{s}_m{k}_rate"])])
    return (fill.shape_parameters(par, beam.span_length),
            np.ascontiguousarray(rows, dtype=np.int64))


def _track_tasks(model, idx):
    """Per sampler (vertical, lateral): ``[(offset, length, [(row_mean, row_rate), ...])]``.

    Magnet sets reading the same track position (left and right of a frame) share
    one evaluation (the first rows); the others are copies, as in the schedule.
    """
    tasks: list[dict] = [{}, {}]
    for ch in model.magnets:
        for s, (kind, inp) in enumerate((("vertical", ch.vertical_input),
                                         ("lateral", ch.lateral_input))):
            if inp:
                rate = inp.replace(f"irr_{kind}", f"irr_{kind}_rate")
                tasks[s].setdefault((ch.offset, ch.length), []).append((idx[inp], idx[rate]))
    return tasks


def _packed_coefficients(sampler):
    """Grid and ``(intervals, 12)`` coefficients ``[spline 4 | antiderivative 5 | slope 3]``.

    Interleaved per interval, one magnet end reads one or two cache lines instead of
    twelve rows of the scipy layout (the values and their order of use are the same).
    """
    spl, anti, slope = sampler._spline, sampler._anti, sampler._slope
    grid = np.ascontiguousarray(spl.x, dtype=float)
    if getattr(sampler, "_packed", None) is not None:  # computed in this layout
        return grid, sampler._packed
    packed = np.empty((grid.size - 1, 12))
    packed[:, 0:4] = spl.c.T
    packed[:, 4:9] = anti.c.T
    packed[:, 9:12] = slope.c.T
    return grid, packed


class CrossingPlan:
    """What ``hl_cross`` needs for one run: geometry, window, track coefficients.

    Holds the numpy arrays the C structure points into.

    Parameters
    ----------
    model : Model
        The model.
    speed : float or SpeedProfile
        Speed [m/s] or the speed profile.
    dt : float
        Step [s].
    start_position : float
        Car-body centre at ``t = 0`` [m].
    samplers : (TrackSampler, TrackSampler)
        Smooth (spline) or empty samplers covering the run.
    """

    def __init__(self, model, speed, dt, start_position, samplers):
        from hldesign.simulation.schedule import ACCELERATION_INPUT, SPEED_INPUT, knot_tolerance
        from hldesign.simulation.speed_profile import as_profile

        idx = {n: i for i, n in enumerate(model.input_names)}
        st = self.struct = _Plan()
        keep = self._keep = []
        st.X0, st.dt, st.tol = float(start_position), float(dt), knot_tolerance(dt)
        profile = as_profile(speed)
        knots = [np.ascontiguousarray(k, dtype=float) for k in profile.knots]
        keep += knots
        st.nprof = knots[0].size
        st.pt, st.ps, st.pv, st.pa = (_d(k) for k in knots)
        st.arow = (idx[ACCELERATION_INPUT] if ACCELERATION_INPUT in idx
                   and not profile.is_constant else -1)
        st.vrow = idx.get(SPEED_INPUT, -1)  # the speed v(t) of SC-EDS models
        beam = model.beam
        if beam is not None:
            gpar, grows = _shape_groups(model, idx)
            keep += [gpar, grows]
            st.beam, st.rear, st.L = 1, float(beam.rear_extent), float(beam.span_length)
            st.nspan, st.ngs, st.nmodes = beam.span_count, gpar.shape[0], beam.n_modes
            st.gpar, st.grows = _d(gpar), _l(grows)
            if beam.bearings:
                from hldesign.simulation.schedule import _rigid_rows

                groups = _rigid_rows(model, idx)
                rpar = fill.shape_parameters(groups, beam.span_length)
                rrows = np.ascontiguousarray([g[3] for g in groups], dtype=np.int64)
                keep += [rpar, rrows]
                st.nrig, st.rpar, st.rrows = len(groups), _d(rpar), _l(rrows)
        else:
            st.beam, st.rear, st.L = 0, 0.0, 1.0
        copies = []
        for s, tasks in enumerate(_track_tasks(model, idx)):
            sampler = samplers[s]
            if sampler.profile is None or not tasks:
                continue  # a zero profile: its inputs stay 0
            tpar = np.ascontiguousarray([k for k in tasks], dtype=float)
            trows = np.ascontiguousarray([r[0] for r in tasks.values()], dtype=np.int64)
            copies += [(rm, r[0][0]) for r in tasks.values() for rm, _ in r[1:]]
            copies += [(rr, r[0][1]) for r in tasks.values() for _, rr in r[1:]]
            grid, packed = _packed_coefficients(sampler)
            keep += [tpar, trows, grid, packed]
            st.ntrack[s], st.tpar[s], st.trows[s] = len(tasks), _d(tpar), _l(trows)
            st.ngrid[s], st.grid[s] = grid.size, _d(grid)
            base = packed.ctypes.data
            st.c[s], st.ca[s], st.cd[s] = (ctypes.cast(base + 8 * off, _dp) for off in (0, 4, 9))
            st.ostr[s], st.kstr[s] = 1, packed.shape[1]
        copy = np.ascontiguousarray(copies, dtype=np.int64).reshape(-1)
        keep.append(copy)
        st.ncopy, st.copy = len(copies), _l(copy)


def enabled() -> bool:
    """Whether the fused path may be used (``HLDESIGN_NO_COMPILED_FILL=1`` switches it off
    with the compiled schedule fill: every input then comes from the numpy formulas)."""
    return not os.environ.get("HLDESIGN_NO_COMPILED_FILL")


def smooth_track(irregularity) -> bool:
    """Whether every profile of ``irregularity`` is zero or smooth (a spline sampler)."""
    from hldesign.simulation.schedule import profile_is_smooth

    return all(profile_is_smooth(getattr(irregularity, c, None))
               for c in ("vertical", "lateral")) if irregularity is not None else True


def plan_for(sim, model, speed, dt, start_position, samplers, reuse: bool = False):
    """A :class:`CrossingPlan`, or ``None`` if the run needs the schedule path.

    The fused path needs the compiled ``hl_cross`` of ``sim`` and samplers that
    are empty or smooth (cubic splines).  ``reuse``: keep the plan of a constant-speed
    run (:data:`_PLAN_CACHE`, 4 entries holding the simulator and samplers their keys name,
    the model weakly) and return
    it again for the same simulator, model, samplers, step and start: a plan does not
    depend on the parameters, and :func:`run_crossing` writes only its own copy.
    """
    from hldesign.simulation.schedule import check_step_travel
    from hldesign.simulation.speed_profile import as_profile

    check_step_travel(model, speed, dt)
    if not enabled() or getattr(sim, "_lib", None) is None or not getattr(sim, "has_cross",
                                                                          False):
        return None
    if any(s.profile is not None and not s.smooth for s in samplers):
        return None
    profile = as_profile(speed)
    if not (reuse and profile.is_constant):
        return CrossingPlan(model, speed, dt, start_position, samplers)
    key = (id(sim), id(model), id(samplers[0]), id(samplers[1]), float(dt),
           float(start_position), float(profile.max_speed))
    hit = _PLAN_CACHE.pop(key, None)
    if hit is None or hit[1]() is not model:  # the model held weakly: its id may be reused
        hit = (sim, weakref.ref(model), samplers,
               CrossingPlan(model, speed, dt, start_position, samplers))
    _PLAN_CACHE[key] = hit  # most recent last
    trim(_PLAN_CACHE, 4)
    return hit[3]


def _view_ok(a, rows, cols):
    return (a.dtype == np.float64 and a.ndim == 2 and a.shape[0] == rows
            and a.shape[1] >= cols and a.strides[0] % 8 == 0 and a.strides[1] % 8 == 0
            and a.strides[0] >= 0 and a.strides[1] >= 0)


def run_crossing(sim, plan: CrossingPlan, x0, p, first: int, X, D, n0, Y=None,
                 with_start: bool = True) -> None:
    """Run steps ``first .. first + m - 1`` (``m = X.shape[1]``) of ``plan``.

    Parameters
    ----------
    sim : Simulator
        Compiled simulator of the model (``sim.has_cross``).
    plan : CrossingPlan
        The run.
    x0 : numpy.ndarray
        State at step ``first``.
    p : numpy.ndarray
        Parameter vector.
    first : int
        Index of the first step.
    X : numpy.ndarray
        ``(nx, m)`` view: receives the state after each step (a column stride of 0
        keeps only the last state).
    D : numpy.ndarray
        ``(nd, m)`` view (``nd >= 1`` rows): the dropped span state of each step.
    n0 : numpy.ndarray
        ``(m + 1,)`` int64: the window start span at times ``first .. first + m``.
    Y : numpy.ndarray, optional
        ``(ny, m + 1)`` (``with_start``) or ``(ny, m)``: outputs at times
        ``first .. first + m`` (or ``first + 1 ..``).
    with_start : bool
        Whether ``Y`` has the column of time ``first``.

    Returns
    -------
    int
        0, or the failure code that :func:`check_rc` turns into an error.
    """
    m = X.shape[1]
    if not (_view_ok(X, sim.nx, m) and _view_ok(D, max(sim.nd, 1), m) and D.strides[1] == 8
            and n0.dtype == np.int64 and n0.flags.c_contiguous and n0.size >= m + 1):
        raise ValueError("run_crossing: X, D or n0 has the wrong shape or layout")
    if Y is not None and not _view_ok(Y, sim.ny, m + int(with_start)):
        raise ValueError("run_crossing: Y has the wrong shape or layout")
    st = _Plan.from_buffer_copy(plan.struct)  # this call's copy: a plan may be shared
    st.first, st.N = int(first), int(m)
    x0 = np.ascontiguousarray(x0, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    yp = _d(Y) if Y is not None else None
    ys, yc = (Y.strides[0] // 8, Y.strides[1] // 8) if Y is not None else (0, 0)
    return sim._lib.hl_cross(ctypes.byref(st), _d(x0), _d(p), _d(X),
                             X.strides[0] // 8, X.strides[1] // 8, _d(D), D.strides[0] // 8,
                             yp, ys, yc, int(with_start), _l(n0))


def check_rc(rc: int, model, integrator: str, dt: float, t_end: float) -> None:
    """Turn a non-zero return code of ``hl_cross`` into a :class:`SolverError`.

    1 / 2: the step / output function failed; 3: the state at the end of the block
    is not finite (a blow-up); 4: an output is not finite.
    """
    from hldesign.errors import SolverError

    if rc == 1:
        raise SolverError("the compiled step function reported an evaluation error "
                          "(NaN or failed operation in the model)")
    if rc == 2:
        raise SolverError("the compiled output function reported an evaluation error")
    if rc == 3:
        raise SolverError(
            f"the {integrator} run of {model.name!r} blew up (non-finite state) near "
            f"t = {t_end:.4g} s with dt = {dt:g} s; reduce dt")
    if rc:
        raise SolverError(f"non-finite outputs in the run of {model.name!r}; reduce dt")
