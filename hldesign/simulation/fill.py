"""Compiled evaluation of the input schedule (shape functions and track averages).

The schedule needs, at every half step, the mean of each beam mode shape over
each magnet group and of each track profile over each magnet, with their rates
(:mod:`hldesign.simulation.schedule`).  The numpy version makes ~40 passes over
the arrays per input; this module does the same arithmetic in one C loop per
input (compiled once per cache, :func:`hldesign.simulation.ccache.compile_cached`),
which makes the schedule cheaper than the integration itself.  The formulas are
those of :func:`hldesign.model.guideway.magnet_mode_shape`,
:func:`~hldesign.model.guideway.magnet_mode_shape_slope` and of scipy's piecewise
polynomial evaluation (interval search on the knots, then the powers summed in
scipy's order; the multiples ``k theta`` of the mode shapes by Chebyshev
recurrences), so the values agree with the numpy path to ~1e-15.  Without a C compiler (or with
``HLDESIGN_NO_COMPILED_FILL=1``) :func:`library` returns ``None`` and the numpy
path is used.  The same C (``SOURCE``) is compiled into the fused crossing
driver (:mod:`hldesign.simulation.crossing`), and ``hl_spline`` builds the
track splines (:func:`hldesign.simulation.schedule.TrackSampler`).
"""

from __future__ import annotations

import ctypes
import logging
import math
import os

import numpy as np

__all__ = ["SOURCE", "library", "rigid_inputs", "shape_inputs", "shape_parameters",
           "track_inputs", "usable"]

log = logging.getLogger(__name__)

SOURCE = r"""
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <math.h>
typedef long long ll;

typedef struct { const double* grid; ll n; double g0, inv_h; } knots;

static ll interval(const knots* g, double x) {
  /* index k of the knot interval [grid[k], grid[k+1]) holding x, clamped to 0..n-2
     (scipy's search: the last interval is closed, outside points extrapolate) */
  double f = (x - g->g0) * g->inv_h;
  ll k = f < 0 ? 0 : (f > (double)(g->n - 2) ? g->n - 2 : (ll)f);
  while (k > 0 && x < g->grid[k]) --k;
  while (k < g->n - 2 && x >= g->grid[k + 1]) ++k;
  return k;
}

static double ppoly(const double* c, int order, ll ostr, ll kstr, ll k, double s) {
  /* sum_m c[order-1-m, k] s^m, accumulated from the lowest power (scipy's order); the
     coefficient of power order-1-m of interval k is c[m * ostr + k * kstr] (scipy's
     layout: ostr = intervals, kstr = 1; interleaved per interval: ostr = 1) */
  double res = 0.0, z = 1.0;
  int m;
  for (m = 0; m < order; ++m) {
    res = res + c[(ll)(order - 1 - m) * ostr + k * kstr] * z;
    if (m < order - 1) z *= s;
  }
  return res;
}

int hl_shapes(ll npts, const double* X, const ll* win, const double* V, double L, ll nspan,
              ll ngs, const double* par, ll nmodes, const ll* rows, ll rs, ll ps,
              double* out) {
  /* for each point (outer) and each load group / window slot (inner): the means over the
     magnet of sin(k pi x / L), k = 1..nmodes, and their rates at the speeds V[j].  Points
     outer: with a point-major out (ps = nu, rs = 1) every row of out is written in one sweep.  The
     multiples k theta come from the Chebyshev recurrences
     cos(k t) = 2 cos t cos((k-1) t) - cos((k-2) t) (likewise sin), one sincos per end. */
  ll g, j, k;
  double a = M_PI / L;
  for (j = 0; j < npts; ++j) {
    for (g = 0; g < ngs; ++g) {
      double offset = par[5 * g], len = par[5 * g + 1];
      ll span = win[j] + (ll)par[5 * g + 2];
      const ll* r = rows + 2 * nmodes * g;
      double local = X[j] + offset - (double)span * L;
      double ea = local - 0.5 * len, eb = local + 0.5 * len;
      if (span < 0 || span >= nspan || eb <= 0 || ea >= L) {  /* off the window / span */
        for (k = 0; k < nmodes; ++k) { out[r[2 * k] * rs + j * ps] = 0.0;
                                       out[r[2 * k + 1] * rs + j * ps] = 0.0; }
        continue;
      }
      double lo = fmin(fmax(ea, 0.0), L), hi = fmin(fmax(eb, 0.0), L);
      double s1l, c1l, s1h, c1h;          /* sin, cos of a lo and a hi (mode 1) */
      /* the rate uses the ends that lie on the span: those equal lo / hi when inside */
      double on_a = (ea > 0 && ea < L) ? 1.0 : 0.0, on_b = (eb > 0 && eb < L) ? 1.0 : 0.0;
      sincos(a * lo, &s1l, &c1l);
      if (on_a != 0.0 && on_b != 0.0) {  /* hi = lo + len: rotate by a len (cos, sin given) */
        double cr = par[5 * g + 3], sr = par[5 * g + 4];
        s1h = s1l * cr + c1l * sr;
        c1h = c1l * cr - s1l * sr;
      } else {
        sincos(a * hi, &s1h, &c1h);
      }
      double cl_prev = 1.0, sl_prev = 0.0, ch_prev = 1.0, sh_prev = 0.0;  /* k = 0 */
      double cl = c1l, sl = s1l, ch = c1h, sh = s1h;                       /* k = 1 */
      for (k = 1; k <= nmodes; ++k) {
        double ak = a * (double)k;
        out[r[2 * (k - 1)] * rs + j * ps] = (cl - ch) / (ak * len);
        out[r[2 * (k - 1) + 1] * rs + j * ps] = V[j] * ((on_b * sh - on_a * sl) / len);
        double cl_next = 2.0 * c1l * cl - cl_prev, sl_next = 2.0 * c1l * sl - sl_prev;
        double ch_next = 2.0 * c1h * ch - ch_prev, sh_next = 2.0 * c1h * sh - sh_prev;
        cl_prev = cl; sl_prev = sl; ch_prev = ch; sh_prev = sh;
        cl = cl_next; sl = sl_next; ch = ch_next; sh = sh_next;
      }
    }
  }
  return 0;
}

int hl_rigid(ll npts, const double* X, const ll* win, const double* V, double L, ll nspan,
             ll ngs, const double* par, const ll* rows, ll rs, ll ps, double* out) {
  /* spans on elastic bearings: for each point and load group / window slot the magnet
     means of 1 and x / L on the slot's span and their rates at V[j] (rows per group:
     r0, r0 rate, r1, r1 rate), the formulas of guideway.magnet_rigid_shapes; zero where
     the slot is no real span.  par: as hl_shapes (offset, length, slot, ...). */
  ll g, j, i;
  for (j = 0; j < npts; ++j) {
    for (g = 0; g < ngs; ++g) {
      double offset = par[5 * g], len = par[5 * g + 1];
      ll span = win[j] + (ll)par[5 * g + 2];
      const ll* r = rows + 4 * g;
      double v[4] = {0.0, 0.0, 0.0, 0.0};
      if (span >= 0 && span < nspan) {
        double local = X[j] + offset - (double)span * L;
        double ea = local - 0.5 * len, eb = local + 0.5 * len;
        double lo = fmin(fmax(ea, 0.0), L), hi = fmin(fmax(eb, 0.0), L);
        double on_a = (ea > 0 && ea < L) ? 1.0 : 0.0, on_b = (eb > 0 && eb < L) ? 1.0 : 0.0;
        v[0] = (hi - lo) / len;
        v[1] = V[j] * (on_b - on_a) / len;
        v[2] = (hi * hi - lo * lo) / (2.0 * L * len);
        v[3] = V[j] * (on_b * hi - on_a * lo) / (L * len);
      }
      for (i = 0; i < 4; ++i) out[r[i] * rs + j * ps] = v[i];
    }
  }
  return 0;
}

int hl_spline(ll n, const double* x, const double* y, double* w, double* out) {
  /* not-a-knot cubic spline through (x, y), n >= 4, as schedule.cubic_spline computes it
     (CubicSpline's tridiagonal system, eliminated without pivoting as LAPACK gtsv does
     when no row interchange is needed; here it never is: |pivot| >= |sub-diagonal|),
     written per interval k as out[12 k ..] = [spline c0..c3 | antiderivative 5 | slope 3],
     highest power first.  w: 4 n scratch.  Returns 1 if a pivot would be needed. */
  ll i, m = n - 1;
  double *d = w, *du = w + n, *b = w + 2 * n, *dx = w + 3 * n;  /* dx: m, slope in out */
  for (i = 0; i < m; ++i) { dx[i] = x[i + 1] - x[i]; out[12 * i] = (y[i + 1] - y[i]) / dx[i]; }
#define SL(i) out[12 * (i)]
  for (i = 1; i < m; ++i) {
    d[i] = 2 * (dx[i - 1] + dx[i]);
    du[i] = dx[i - 1];
    b[i] = 3 * (dx[i] * SL(i - 1) + dx[i - 1] * SL(i));
  }
  double dd = x[2] - x[0];
  d[0] = dx[1]; du[0] = dd;
  b[0] = ((dx[0] + 2 * dd) * dx[1] * SL(0) + dx[0] * dx[0] * SL(1)) / dd;
  dd = x[n - 1] - x[n - 3];
  d[m] = dx[m - 2];
  double dl_last = dd;
  b[m] = (dx[m - 1] * dx[m - 1] * SL(m - 2) + (2 * dd + dx[m - 1]) * dx[m - 2] * SL(m - 1)) / dd;
  for (i = 0; i < m; ++i) {  /* forward elimination; sub-diagonal dl[i] = A[i+1, i] */
    double dl = (i == m - 1) ? dl_last : dx[i + 1];
    if (fabs(d[i]) < fabs(dl)) return 1;
    double fact = dl / d[i];
    d[i + 1] = d[i + 1] - fact * du[i];
    b[i + 1] = b[i + 1] - fact * b[i];
  }
  b[m] = b[m] / d[m];
  for (i = m - 1; i >= 0; --i) b[i] = (b[i] - du[i] * b[i + 1]) / d[i];  /* slopes s = b */
  double acc = 0.0;
  for (i = 0; i < m; ++i) {
    double h = dx[i], sl = SL(i), t = (b[i] + b[i + 1] - 2 * sl) / h;
    double* o = out + 12 * i;
    o[0] = t / h; o[1] = (sl - b[i]) / h - t; o[2] = b[i]; o[3] = y[i];
    o[4] = o[0] / 4; o[5] = o[1] / 3; o[6] = o[2] / 2; o[7] = o[3]; o[8] = acc;
    acc = acc + h * (o[7] + h * (o[6] + h * (o[5] + h * o[4])));
    o[9] = 3 * o[0]; o[10] = 2 * o[1]; o[11] = o[2];
  }
#undef SL
  return 0;
}

int hl_track(ll npts, const double* X, const double* V, ll ngrid, const double* grid,
             const double* c, const double* ca, const double* cd, ll ostr, ll kstr,
             ll ntask, const double* par, const ll* rows, ll rs, ll ps, double* out) {
  knots g = {grid, ngrid, grid[0], (double)(ngrid - 1) / (grid[ngrid - 1] - grid[0])};
  ll t, j;
  for (j = 0; j < npts; ++j) {
    for (t = 0; t < ntask; ++t) {
      double offset = par[2 * t], len = par[2 * t + 1];
      double* mean = out + rows[2 * t] * rs + j * ps;
      double* rate = out + rows[2 * t + 1] * rs + j * ps;
      double x = X[j] + offset;
      if (len <= 0) {
        ll k = interval(&g, x);
        *mean = ppoly(c, 4, ostr, kstr, k, x - grid[k]);
        *rate = V[j] * ppoly(cd, 3, ostr, kstr, k, x - grid[k]);
        continue;
      }
      double xa = x - 0.5 * len, xb = x + 0.5 * len;
      ll ka = interval(&g, xa), kb = interval(&g, xb);
      double sa = xa - grid[ka], sb = xb - grid[kb];
      *mean = (ppoly(ca, 5, ostr, kstr, kb, sb) - ppoly(ca, 5, ostr, kstr, ka, sa)) / len;
      *rate = V[j] * (ppoly(c, 4, ostr, kstr, kb, sb) - ppoly(c, 4, ostr, kstr, ka, sa)) / len;
    }
  }
  return 0;
}
"""

_LIB: list = []  # [handle or None], filled on first use


def library():
    """The compiled fill library (``ctypes.CDLL``), or ``None`` (numpy fallback)."""
    if _LIB:
        return _LIB[0]
    lib = None
    if not os.environ.get("HLDESIGN_NO_COMPILED_FILL"):
        from hldesign.simulation.ccache import compile_cached, have_compiler

        if have_compiler():
            try:
                lib = ctypes.CDLL(str(compile_cached(SOURCE, "hlfill")))
                for name in ("hl_shapes", "hl_rigid", "hl_track", "hl_spline"):
                    getattr(lib, name).restype = ctypes.c_int
            except (OSError, RuntimeError, AttributeError) as exc:
                log.warning("compiled schedule unavailable (%s); using numpy", exc)
                lib = None
    _LIB.append(lib)
    return lib


def _p(a: np.ndarray):
    return a.ctypes.data_as(ctypes.c_void_p)


def usable(out: np.ndarray) -> bool:
    """Whether ``out`` (inputs x points) is a float64 view the C code can write."""
    return (out.dtype == np.float64 and out.ndim == 2 and out.strides[0] % 8 == 0
            and out.strides[1] % 8 == 0 and out.strides[0] > 0 and out.strides[1] > 0
            and (out.flags.c_contiguous or out.flags.f_contiguous))


def _strides(out: np.ndarray) -> tuple[int, int]:
    return out.strides[0] // 8, out.strides[1] // 8


def shape_parameters(groups, L: float) -> np.ndarray:
    """``(n_groups, 5)`` per-group numbers of ``hl_shapes``: offset [m], length [m], slot,
    ``cos(pi l / L)``, ``sin(pi l / L)`` (``groups`` as in :func:`shape_inputs`)."""
    return np.ascontiguousarray(
        [(g[0], g[1], g[2], math.cos(math.pi / L * g[1]), math.sin(math.pi / L * g[1]))
         for g in groups], dtype=float)


def _speeds(speed, X: np.ndarray) -> np.ndarray:
    """Speed [m/s] at each point: a contiguous array the size of ``X``."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(speed, dtype=float), X.shape))


def _group_arrays(X, win, speed, L, groups, out):
    """The contiguous arrays and strides the C fillers of the magnet groups take:
    ``(X, win, V, par, rows, row stride, point stride)``."""
    X = np.ascontiguousarray(X, dtype=float)
    win = np.ascontiguousarray(win, dtype=np.int64)
    par = shape_parameters(groups, L)
    rows = np.ascontiguousarray([g[3] for g in groups], dtype=np.int64)
    rs, ps = _strides(out)
    return X, win, _speeds(speed, X), par, rows, rs, ps


def shape_inputs(lib, X, win, speed, L, n_spans, groups, n_modes, out) -> None:
    """Mode-shape means and rates into rows of ``out`` ``(nu, n)`` (see :func:`usable`).

    ``speed``: the speed [m/s], one number or one per point of ``X`` [m].

    ``groups``: ``[(offset [m], length [m], slot, [(row_shape, row_rate) per mode]), ...]``
    for modes 1..``n_modes``.
    """
    X, win, V, par, rows, rs, ps = _group_arrays(X, win, speed, L, groups, out)
    lib.hl_shapes(ctypes.c_longlong(X.size), _p(X), _p(win), _p(V),
                  ctypes.c_double(L), ctypes.c_longlong(n_spans), ctypes.c_longlong(len(groups)),
                  _p(par), ctypes.c_longlong(n_modes), _p(rows), ctypes.c_longlong(rs),
                  ctypes.c_longlong(ps), _p(out))


def rigid_inputs(lib, X, win, speed, L, n_spans, groups, out) -> None:
    """Means of 1 and x / L over each magnet on its slot's span (elastic bearings), with
    their rates, into rows of ``out`` ``(nu, n)`` (see :func:`usable`).

    ``groups``: ``[(offset [m], length [m], slot, [row_r0, row_r0_rate, row_r1,
    row_r1_rate]), ...]``; ``speed`` [m/s], one number or one per point of ``X`` [m].
    """
    X, win, V, par, rows, rs, ps = _group_arrays(X, win, speed, L, groups, out)
    lib.hl_rigid(ctypes.c_longlong(X.size), _p(X), _p(win), _p(V), ctypes.c_double(L),
                 ctypes.c_longlong(n_spans), ctypes.c_longlong(len(groups)), _p(par),
                 _p(rows), ctypes.c_longlong(rs), ctypes.c_longlong(ps), _p(out))


def track_inputs(lib, X, speed, spline, anti, slope, tasks, out) -> None:
    """Magnet means and rates of a cubic-spline profile into rows of ``out``.

    ``speed``: [m/s], one number or one per point of ``X``; ``spline``, ``anti``,
    ``slope``: scipy ``PPoly`` (value, antiderivative,
    derivative) on one grid; ``tasks``: ``[(row_mean, row_rate, offset [m],
    length [m]), ...]``.
    """
    X = np.ascontiguousarray(X, dtype=float)
    grid = np.ascontiguousarray(spline.x, dtype=float)
    c = np.ascontiguousarray(spline.c, dtype=float)
    ca = np.ascontiguousarray(anti.c, dtype=float)
    cd = np.ascontiguousarray(slope.c, dtype=float)
    par = np.ascontiguousarray([t[2:] for t in tasks], dtype=float)
    rows = np.ascontiguousarray([t[:2] for t in tasks], dtype=np.int64)
    rs, ps = _strides(out)
    V = _speeds(speed, X)
    lib.hl_track(ctypes.c_longlong(X.size), _p(X), _p(V),
                 ctypes.c_longlong(grid.size), _p(grid), _p(c), _p(ca), _p(cd),
                 ctypes.c_longlong(grid.size - 1), ctypes.c_longlong(1),
                 ctypes.c_longlong(len(tasks)), _p(par), _p(rows), ctypes.c_longlong(rs),
                 ctypes.c_longlong(ps), _p(out))
