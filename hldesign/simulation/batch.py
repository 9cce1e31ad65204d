"""Batched crossings: R realisations (or parameter sets) advanced together in one C loop.

:func:`simulate_batch` runs crossings that differ only in their track realisation
and / or their parameter vector (Monte Carlo verification, the sample-based
formulation) through one compiled loop, ``hl_cross_batch``, that advances
:data:`LANES` of them per step:

* the state, inputs, parameters and outputs are stored structure-of-arrays
  (entry ``i`` of lane ``l`` at ``i * R + l``);
* the model's RK4 step with the outputs at its start (the Function of the fused
  kernel, :func:`hldesign.simulation.compiled._step_and_outputs`) is CasADi's own
  generated C, its body wrapped in a loop over the lanes (:func:`lane_function`): one
  straight-line body per lane, which the compiler vectorises across lanes
  (``-O3 -march=native``; ``-ffp-contract=off`` keeps every operation the scalar
  one, so each lane computes the numbers of the one-at-a-time kernel);
* the work the lanes share is done once per step: positions and speeds from the speed
  profile, the beam window and the mode-shape (and rigid-span) means of every magnet
  group, the knot interval of every magnet end on the track grid; only the spline
  averages of the track (their coefficients differ per realisation) are evaluated
  per lane, on coefficients interleaved over the lanes (one contiguous read per
  knot interval, which the compiler vectorises too).

The numbers are those of :func:`~hldesign.simulation.simulate` run one at a time
(the same operations in the same order; ``tests/test_batch.py`` checks it bit for
bit).  Crossings the batch cannot share (another step, start or run length, a
non-smooth track, a model without mid-span outputs, no C compiler, ``record="peaks"``)
run one at a time through :func:`~hldesign.simulation.simulate`.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import platform
import re
import subprocess
import tempfile
import time
import weakref

import numpy as np

from hldesign._cache import registered, registered_function, trim
from hldesign.errors import ParameterError

__all__ = ["LANES", "BatchKernel", "batch_flags", "flops_per_step", "interleaved_coefficients",
           "lane_function", "simulate_batch"]

log = logging.getLogger(__name__)

#: Crossings per batch (lanes of the compiled loop): 8 doubles fill one AVX-512 register.
LANES = 8
#: Steps per kernel call (between two interrupt checks: well under 2 s of 8 lanes).
CHUNK_STEPS = 50000
#: Compiled batch kernels: ``(id(model), dt, lanes) -> (weakref to model, BatchKernel)``.
_KERNEL_CACHE: dict = registered("simulation.batch._KERNEL_CACHE")
_BASE_FLAGS = ("-O3", "-fno-math-errno", "-ffp-contract=off")


@functools.lru_cache(maxsize=4)
def _native_target(cc: str) -> str:
    """What ``-march=native`` means to ``cc`` here (its cc1 options; empty if unknown).

    Part of the library's cache key (through the source): a cache shared by machines
    with different CPUs must not hand one's library to the other.
    """
    try:
        proc = subprocess.run([cc, "-march=native", "-E", "-v", "-x", "c", os.devnull],
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return ""
    for line in proc.stderr.splitlines():
        if "cc1" in line and "-march=" in line:
            words = line.split()
            start = next(i for i, w in enumerate(words) if w.startswith("-march="))
            return " ".join(words[start:])  # -march, -m flags, --param cache sizes, -mtune
    return ""


def batch_flags(cc: str | None) -> tuple[tuple, str]:
    """``(flags, target)``: the compiler flags of the batch kernel and the CPU they target.

    ``-march=native`` when the compiler resolves it (``target`` then names the
    instruction set, e.g. ``-march=znver4 ...``), else the portable flags.
    ``$HLDESIGN_BATCH_NATIVE=0`` leaves ``-march=native`` out.
    """
    target = _native_target(cc) if cc and os.environ.get("HLDESIGN_BATCH_NATIVE") != "0" else ""
    flags = _BASE_FLAGS + (("-march=native",) if target else ())
    if "-mavx512f" in target.split():  # 8 lanes in one register (gcc's tuning prefers 4)
        flags += ("-mprefer-vector-width=512",)
    return flags, target or platform.machine()


_ARG = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_RES = re.compile(r"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=")


def lane_function(source: str, export: str, name: str, n_in: int, n_out: int) -> str | None:
    """C of a lane loop over the body of the generated CasADi Function ``export``.

    ``source`` is CasADi's generated C holding ``export``; the result defines
    ``static void name(in0, .., out0, ..)`` whose arguments are structure-of-arrays
    blocks of ``HL_R`` lanes (entry ``k`` of lane ``l`` at ``k * HL_R + l``).  The body
    is CasADi's, statement for statement (only the argument reads and result writes are
    re-addressed), so each lane computes exactly what the scalar Function computes.
    ``None`` if the body is not plain straight-line code (work vectors, calls).
    """
    m = re.search(r"CASADI_SYMBOL_EXPORT int " + re.escape(export)
                  + r"\(const casadi_real\*\* arg[^{]*\{\s*return (casadi_f\d+)\(", source)
    if m is None:
        return None
    head = f"static int {m.group(1)}(const casadi_real** arg"
    start = source.find(head)
    if start < 0:
        return None
    body_start = source.index("{\n", start) + 2
    end = source.find("\n  return 0;\n}\n", body_start)
    if end < 0:
        return None
    body = source[body_start:end]
    body = _ARG.sub(lambda a: f"in{a.group(1)}[{a.group(2)} * HL_R + l]", body)
    body = _RES.sub(lambda r: f"out{r.group(1)}[{r.group(2)} * HL_R + l]=", body)
    if re.search(r"\b(arg|res|w|iw)\[|casadi_f\d|\breturn\b", body):
        return None
    ins = ", ".join(f"const casadi_real* restrict in{i}" for i in range(n_in))
    outs = ", ".join(f"casadi_real* restrict out{i}" for i in range(n_out))
    body = "\n".join("    " + line for line in body.splitlines())
    return (f"static void {name}({ins}, {outs}) {{\n  ll l;\n#pragma GCC ivdep\n"
            f"  for (l = 0; l < HL_R; ++l) {{\n{body}\n  }}\n}}\n")


def flops_per_step(fn) -> int:
    """Floating-point operations of one evaluation of the SX Function ``fn``.

    Counted from its instruction list: ``+ - * /``, negation, square (one multiply),
    twice (one multiply), ``sqrt`` and the elementary functions each count one;
    inputs, outputs, constants and copies count zero.
    """
    import casadi as ca

    free = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER, ca.OP_ASSIGN}
    return sum(fn.instruction_id(k) not in free for k in range(fn.n_instructions()))


DRIVER = r"""
#include <stdlib.h>
#define HLB_BLOCK 32

static void hlb_broadcast(double* u, ll npts, ll bs, const ll* rows, ll nrows) {
  /* rows written for lane 0 (shared inputs) copied to every lane */
  ll j, g, l;
  for (j = 0; j < npts; ++j)
    for (g = 0; g < nrows; ++g) {
      double* r = u + j * bs + rows[g] * HL_R;
      for (l = 1; l < HL_R; ++l) r[l] = r[0];
    }
}

static void hlb_track(ll npts, const double* X, const double* V, ll ngrid, const double* grid,
                      const double* coef, ll ntask, const double* par, const ll* rows,
                      ll bs, double* u) {
  /* hl_track of every lane; the coefficients interleaved over the lanes (12 per interval:
     spline 4 | antiderivative 5 | slope 3; coefficient c of interval k, lane l at
     (k * 12 + c) * HL_R + l), so the knot intervals are shared and the lanes' reads are
     one contiguous block */
  knots g = {grid, ngrid, grid[0], (double)(ngrid - 1) / (grid[ngrid - 1] - grid[0])};
  const ll os = HL_R, ks = 12 * HL_R;
  ll t, j, l;
  for (j = 0; j < npts; ++j) {
    for (t = 0; t < ntask; ++t) {
      double offset = par[2 * t], len = par[2 * t + 1];
      double* restrict mean = u + j * bs + rows[2 * t] * HL_R;
      double* restrict rate = u + j * bs + rows[2 * t + 1] * HL_R;
      double x = X[j] + offset;
      if (len <= 0) {
        ll k = interval(&g, x);
        double s = x - grid[k];
        for (l = 0; l < HL_R; ++l) {
          mean[l] = ppoly(coef + l, 4, os, ks, k, s);
          rate[l] = V[j] * ppoly(coef + 9 * HL_R + l, 3, os, ks, k, s);
        }
        continue;
      }
      double xa = x - 0.5 * len, xb = x + 0.5 * len;
      ll ka = interval(&g, xa), kb = interval(&g, xb);
      double sa = xa - grid[ka], sb = xb - grid[kb];
      for (l = 0; l < HL_R; ++l) {
        const double* c = coef + l;
        mean[l] = (ppoly(c + 4 * HL_R, 5, os, ks, kb, sb)
                   - ppoly(c + 4 * HL_R, 5, os, ks, ka, sa)) / len;
        rate[l] = V[j] * (ppoly(c, 4, os, ks, kb, sb) - ppoly(c, 4, os, ks, ka, sa)) / len;
      }
    }
  }
}

static void hlb_inputs(const hl_plan* P, const double* const* coef, ll npts, const double* X,
                       const double* V, const double* A, const ll* win, double* u) {
  /* inputs of npts points into npts blocks of %(nu)d rows x HL_R lanes (hl_inputs of
     crossing.py per lane; the beam's inputs once, the track per lane) */
  const ll bs = %(nu)d * HL_R;
  ll s, j, i, l;
  if (P->beam) {
    hl_shapes(npts, X, win, V, P->L, P->nspan, P->ngs, P->gpar, P->nmodes, P->grows,
              HL_R, bs, u);
    hlb_broadcast(u, npts, bs, P->grows, 2 * P->nmodes * P->ngs);
  }
  if (P->nrig) {
    hl_rigid(npts, X, win, V, P->L, P->nspan, P->nrig, P->rpar, P->rrows, HL_R, bs, u);
    hlb_broadcast(u, npts, bs, P->rrows, 4 * P->nrig);
  }
  for (s = 0; s < 2; ++s)
    if (P->ntrack[s])
      hlb_track(npts, X, V, P->ngrid[s], P->grid[s], coef[s], P->ntrack[s],
                P->tpar[s], P->trows[s], bs, u);
  for (j = 0; j < npts; ++j)
    for (i = 0; i < P->ncopy; ++i) {
      double* dst = u + j * bs + P->copy[2 * i] * HL_R;
      const double* src = u + j * bs + P->copy[2 * i + 1] * HL_R;
      for (l = 0; l < HL_R; ++l) dst[l] = src[l];
    }
  if (P->arow >= 0)
    for (j = 0; j < npts; ++j) for (l = 0; l < HL_R; ++l) u[j * bs + P->arow * HL_R + l] = A[j];
  if (P->vrow >= 0)
    for (j = 0; j < npts; ++j) for (l = 0; l < HL_R; ++l) u[j * bs + P->vrow * HL_R + l] = V[j];
}

static void hlb_flush(double* const* Y, ll ys, ll col0, ll nb, const double* yb, double* chk) {
  /* nb times of lane-major outputs yb -> Y[l] of each lane; finiteness chains per lane */
  ll i, b, l;
  for (l = 0; l < HL_R; ++l)
    for (i = 0; i < %(ny_true)d; ++i)
      for (b = 0; b < nb; ++b) Y[l][i * ys + col0 + b] = yb[(b * %(ny)d + i) * HL_R + l];
  for (b = 0; b < nb * %(ny)d; ++b)
    for (l = 0; l < HL_R; ++l) chk[l] += yb[b * HL_R + l] * 0.0;
}

int hl_cross_batch(const hl_plan* P, const double* const* coef, double* x, const double* p,
                   double* D, ll dl, ll ds, double* const* Y, ll ys, ll with_start, ll* n0out,
                   ll* rc) {
  /* hl_cross of crossing.py for HL_R lanes: x (%(nx)d x HL_R, in: the start state, out:
     the last), p (parameters x HL_R), D[l * dl + i * ds + j], Y[l][i * ys + col],
     rc[l]: 0 or the failure code of hl_cross (3 blow-up, 4 non-finite output) */
  double U[(3 * %(nu)d + 1) * HL_R], xb0[%(nx)d * HL_R], xb1[%(nx)d * HL_R];
  double d[%(nd)d * HL_R], chk[HL_R];
  double* yb = (double*)calloc((size_t)(HLB_BLOCK + 1) * %(ny)d * HL_R, sizeof(double));
  double pos[2], vel[2], acc[2], xk, vk, ak, *xa = xb0, *xn = xb1, *tmp;
  ll win[2], n0, n1, j, i, l, col, col0 = 0, nb = 0, seg, seg_end, seg_next;
  const ll nuR = %(nu)d * HL_R;
  if (!yb) return -1;
  memset(U, 0, sizeof(U));
  memset(d, 0, sizeof(d));
  for (l = 0; l < HL_R; ++l) chk[l] = 0.0;
  memcpy(xa, x, sizeof(xb0));
  seg = hl_motion(P, P->dt * (double)P->first, 0, 0, &xk, &vk, &ak);
  n0 = hl_window(P, xk);
  hlb_inputs(P, coef, 1, &xk, &vk, &ak, &n0, U);
  n0out[0] = n0;
  for (j = 0; j < P->N; ++j) {
    double t = P->dt * (double)(P->first + j), t1 = P->dt * (double)(P->first + j + 1);
    seg = hl_motion(P, t + 0.5 * P->dt, 0, seg, pos, vel, acc);
    seg_end = hl_motion(P, t1, 1, seg, pos + 1, vel + 1, acc + 1);
    n1 = hl_window(P, pos[1]);
    win[0] = win[1] = n0;
    hlb_inputs(P, coef, 2, pos, vel, acc, win, U + nuR);
    for (l = 0; l < HL_R; ++l) U[3 * nuR + l] = (double)(n1 - n0);
    col = with_start ? j : j - 1;
    hl_lanes_step(xa, U, p, xn, d, yb + nb * %(ny)d * HL_R);
    if (Y && col >= 0) {
      if (nb == 0) col0 = col;
      if (++nb == HLB_BLOCK) { hlb_flush(Y, ys, col0, nb, yb, chk); nb = 0; }
    }
    for (l = 0; l < HL_R; ++l)
      for (i = 0; i < %(nd_true)d; ++i) D[l * dl + i * ds + j] = d[i * HL_R + l];
    seg_next = P->nprof > 1 ? hl_motion(P, t1, 0, seg_end, &xk, &vk, &ak) : seg_end;
    if (n1 == n0 && seg_next == seg_end) memcpy(U, U + 2 * nuR, sizeof(double) * nuR);
    else {  /* the window moved or a profile knot was passed: start anew */
      if (seg_next == seg_end) { xk = pos[1]; vk = vel[1]; ak = acc[1]; }
      hlb_inputs(P, coef, 1, &xk, &vk, &ak, &n1, U);
    }
    seg = seg_next;
    tmp = xa; xa = xn; xn = tmp;
    n0 = n1;
    n0out[j + 1] = n1;
  }
  col = with_start ? P->N : P->N - 1;
  if (Y && col >= 0) {  /* outputs at the last time */
    hl_lanes_out(xa, U, p, yb + nb * %(ny)d * HL_R);
    if (nb == 0) col0 = col;
    ++nb;
  }
  if (Y && nb) hlb_flush(Y, ys, col0, nb, yb, chk);
  free(yb);
  memcpy(x, xa, sizeof(xb0));
  for (l = 0; l < HL_R; ++l) {
    rc[l] = chk[l] == 0.0 ? 0 : 4;
    for (i = 0; i < %(nx)d; ++i) if (!(xa[i * HL_R + l] - xa[i * HL_R + l] == 0.0)) rc[l] = 3;
  }
  return 0;
}
"""


class BatchKernel:
    """The compiled ``hl_cross_batch`` of a model at a step (``lanes`` crossings at once).

    Parameters
    ----------
    model : Model
        The model (its RK4 step and outputs, as the fused kernel compiles them).
    dt : float
        RK4 step [s].
    lanes : int
        Crossings per call (:data:`LANES`).

    Attributes
    ----------
    ok : bool
        Whether the kernel compiled (else ``why`` says why not).
    vectorised : bool
        Whether the step body was wrapped in a lane loop (else each lane calls the
        scalar Function: the same numbers, no SIMD).
    flops : int
        Floating-point operations of one lane's step with its outputs
        (:func:`flops_per_step`).
    flags : tuple of str
        Compiler flags (part of the cache key, with the CPU target).
    """

    def __init__(self, model, dt: float, lanes: int = LANES):
        import casadi as ca

        from hldesign.simulation import compiled, crossing, fill
        from hldesign.simulation.integrators import rk4_step

        self.lanes = int(lanes)
        self.ok, self.why, self.vectorised, self._lib = False, None, False, None
        step = rk4_step(model, dt)
        out = model.function("outputs")
        self.nx, self.nu = step.size1_in(0), out.size1_in(1)
        self.nd, self.ny, self.np = step.size1_out(1), out.size1_out(0), step.size1_in(2)
        both = compiled._step_and_outputs(step, out, self.nu)
        self.flops = flops_per_step(both) if both.is_a("SXFunction") else 0
        cc = compiled.have_compiler()
        if cc is None:
            self.why = "no C compiler found"
            return
        self.flags, self.target = batch_flags(cc)
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator("hlbatch.c", {"with_header": False, "casadi_real": "double",
                                                "casadi_int": "long long"})
            cg.add(both)
            cg.add(out)
            cg.generate(tmp + os.sep)
            source = open(os.path.join(tmp, "hlbatch.c")).read()
        source = source.replace("\ncasadi_real casadi_sq(", "\nstatic casadi_real casadi_sq(")
        dense = all(f.sparsity_out(i).is_dense() for f in (both, out) for i in range(f.n_out()))
        lane_step = lane_function(source, both.name(), "hl_lanes_step", 3, 3) if dense else None
        lane_out = lane_function(source, out.name(), "hl_lanes_out", 3, 1) if dense else None
        self.vectorised = lane_step is not None and lane_out is not None
        if not self.vectorised:
            lane_step, lane_out = self._scalar_lanes(both, out)
        sizes = {"nx": self.nx, "nu": self.nu, "nd": max(self.nd, 1), "nd_true": self.nd,
                 "ny": max(self.ny, 1), "ny_true": self.ny}
        # hl_plan, hl_motion and hl_window of the scalar driver (its hl_inputs is dropped)
        plan_c = crossing.DRIVER.split("#define HL_BLOCK")[0].replace("%(nu)d", str(self.nu))
        header = (f"/* hldesign batch kernel, {self.lanes} lanes, target {self.target} */\n"
                  f"#define _GNU_SOURCE\n#define HL_R {self.lanes}\n")
        source = (header + source + "\n#include <string.h>\n"
                  + fill.SOURCE.replace("\nint hl_", "\nstatic int hl_")
                  + plan_c.replace("static void hl_inputs(", "static inline void hl_inputs_(")
                  + lane_step + lane_out + DRIVER % sizes)
        source = _drop_function(source, "static inline void hl_inputs_(")
        self.source = source
        try:
            lib = compiled.compile_cached(source, "hlbatch", cc, flags=self.flags,
                                          symbols=("hl_cross_batch",))
            self._lib = ctypes.CDLL(str(lib))
        except (OSError, compiled.CompileError) as exc:
            self.why = str(exc)
            return
        f = self._lib.hl_cross_batch
        f.restype = ctypes.c_int
        vp, ll = ctypes.c_void_p, ctypes.c_longlong
        f.argtypes = [vp, vp, vp, vp, vp, ll, ll, vp, ll, ll, vp, vp]
        self.ok = True

    def _scalar_lanes(self, both, out):
        """Lane loops calling the scalar Functions (bodies that are not straight-line)."""
        def wrap(fn, name, n_out):
            ins = [f"const casadi_real* in{i}" for i in range(3)]
            outs = [f"casadi_real* out{i}" for i in range(n_out)]
            sizes = [fn.size1_in(i) for i in range(3)]
            osz = [max(fn.size1_out(i), 1) for i in range(n_out)]
            lines = [f"static void {name}({', '.join(ins + outs)}) {{",
                     f"  casadi_real w[{max(fn.sz_w(), 1)}]; casadi_int iw[{max(fn.sz_iw(), 1)}];",
                     f"  const casadi_real* arg[{fn.sz_arg()}]; casadi_real* res[{fn.sz_res()}];",
                     "  ll l, k;"]
            lines += [f"  casadi_real a{i}[{max(s, 1)}];" for i, s in enumerate(sizes)]
            lines += [f"  casadi_real r{i}[{s}];" for i, s in enumerate(osz)]
            lines.append("  for (l = 0; l < HL_R; ++l) {")
            for i, s in enumerate(sizes):
                lines.append(f"    for (k = 0; k < {s}; ++k) a{i}[k] = in{i}[k * HL_R + l];")
                lines.append(f"    arg[{i}] = a{i};")
            for i in range(n_out):
                lines.append(f"    res[{i}] = r{i};")
            lines.append(f"    {fn.name()}(arg, res, iw, w, 0);")
            for i in range(n_out):
                lines.append(f"    for (k = 0; k < {fn.size1_out(i)}; ++k) "
                             f"out{i}[k * HL_R + l] = r{i}[k];")
            lines += ["  }", "}", ""]
            return "\n".join(lines)

        return wrap(both, "hl_lanes_step", 3), wrap(out, "hl_lanes_out", 1)

    def run(self, plan, coefs, x0, p, n_steps: int, D, Y, n0, first: int = 0,
            with_start: bool = True):
        """Run steps ``first .. first + n_steps - 1`` of every lane (a run in chunks: the
        same arrays for every chunk, ``with_start`` only for the first).

        Parameters
        ----------
        plan : CrossingPlan
            The shared geometry (:class:`~hldesign.simulation.crossing.CrossingPlan` of
            lane 0; its track coefficients are not read).
        coefs : numpy.ndarray
            ``(2,)`` addresses of the lanes' track coefficients, vertical then lateral,
            interleaved over the lanes (:func:`interleaved_coefficients`; 0 where the
            profiles are zero).
        x0 : numpy.ndarray
            ``(nx, lanes)`` C-contiguous start states; overwritten with the last states.
        p : numpy.ndarray
            ``(n_p, lanes)`` C-contiguous parameter vectors.
        n_steps : int
            Steps.
        D : numpy.ndarray
            ``(lanes, nd >= 1, >= first + n_steps)`` C-contiguous: dropped span state
            after each step of the run.
        Y : numpy.ndarray or sequence of numpy.ndarray
            Outputs at each time of the run: one ``(ny, >= first + n_steps + 1)``
            C-contiguous array per lane, all of one shape (or a ``(lanes, ny, ...)`` array).
        n0 : numpy.ndarray
            ``(>= first + n_steps + 1,)`` int64: window start spans at each time.
        first : int
            First step.
        with_start : bool
            Whether ``Y`` gets the outputs at time ``first``.

        Returns
        -------
        numpy.ndarray
            ``(lanes,)`` int64 return codes (0, or those of
            :func:`~hldesign.simulation.crossing.check_rc`).
        """
        from hldesign.simulation.crossing import _Plan

        first, n_steps = int(first), int(n_steps)
        self._check_run_arrays(x0, p, D, Y, n0, first + n_steps)
        st = _Plan.from_buffer_copy(plan.struct)
        st.first, st.N = first, n_steps
        rc = np.zeros(self.lanes, dtype=np.int64)
        y0 = first + (0 if with_start else 1)  # Y's column of the kernel's first output
        rows = np.array([y.ctypes.data + 8 * y0 for y in Y], dtype=np.uintp)
        code = self._lib.hl_cross_batch(
            ctypes.byref(st), coefs.ctypes.data, x0.ctypes.data, p.ctypes.data,
            D.ctypes.data + 8 * first, D.shape[1] * D.shape[2], D.shape[2],
            rows.ctypes.data, Y[0].shape[1], int(with_start),
            n0.ctypes.data + 8 * first, rc.ctypes.data)
        if code:
            raise MemoryError("hl_cross_batch could not allocate its output buffer")
        return rc

    def _check_run_arrays(self, x0, p, D, Y, n0, end: int) -> None:
        """Refuse arrays of :meth:`run` with the wrong type, layout or size (``end``: the
        last step of the call)."""
        R = self.lanes
        for a, shape in ((x0, (self.nx, R)), (p, (self.np, R))):
            if a.dtype != np.float64 or a.shape != shape or not a.flags.c_contiguous:
                raise ValueError(f"BatchKernel.run: an array is not {shape} C-contiguous")
        if D.dtype != np.float64 or D.ndim != 3 or D.shape[0] != R or \
                not D.flags.c_contiguous or D.shape[2] < end:
            raise ValueError("BatchKernel.run: D has the wrong layout or is too small")
        if len(Y) != R or any(y.dtype != np.float64 or y.shape != Y[0].shape or
                              not y.flags.c_contiguous for y in Y) or \
                Y[0].shape[0] != self.ny or Y[0].shape[1] < end + 1:
            raise ValueError("BatchKernel.run: Y has the wrong layout or is too small")
        if n0.dtype != np.int64 or not n0.flags.c_contiguous or n0.size < end + 1:
            raise ValueError("BatchKernel.run: n0 has the wrong type or is too small")


def _drop_function(source: str, head: str) -> str:
    """``source`` without the C function that starts with ``head`` (braces balanced)."""
    i = source.find(head)
    if i < 0:
        return source
    j = source.index("{", i)
    depth = 0
    for k in range(j, len(source)):
        depth += {"{": 1, "}": -1}.get(source[k], 0)
        if depth == 0:
            return source[:i] + source[k + 1:]
    return source


def kernel(model, dt: float, lanes: int = LANES) -> BatchKernel:
    """The :class:`BatchKernel` of ``model`` at ``dt`` (built once, kept per model)."""
    key = (id(model), float(dt), int(lanes))
    hit = _KERNEL_CACHE.get(key)
    if hit is None or hit[0]() is not model:
        hit = (weakref.ref(model), BatchKernel(model, dt, lanes))
        _KERNEL_CACHE[key] = hit
        trim(_KERNEL_CACHE, 8)
    return hit[1]


def _shareable(model, plans, samplers) -> bool:
    """Whether crossings with these plans and samplers can run as lanes of one batch."""
    first = plans[0]
    if first["integrator"] != "rk4" or first["record"] != "full" or first["keep_states"]:
        return False
    if model.beam is not None and _simulate_module()._midspan_rows(model) is None:
        return False
    return _same_runs(plans) and all(_same_grids([smp[s] for smp in samplers])
                                     for s in range(2))


def _same_runs(plans) -> bool:
    """Whether the plans share the step, run length, start, integrator and speed profile."""
    keys = ("dt", "n_steps", "X0", "integrator", "record")
    first = plans[0]
    profile = first["profile"].to_dict()
    return all(all(plan[k] == first[k] for k in keys) and plan["profile"].to_dict() == profile
               for plan in plans[1:])


def _same_grids(samplers) -> bool:
    """Whether one side's samplers are all zero, or all smooth splines on the same grid."""
    ref = samplers[0]
    if any((smp.profile is None) != (ref.profile is None) for smp in samplers):
        return False
    if ref.profile is None:
        return True
    if not all(smp.smooth and getattr(smp, "_spline", None) is not None for smp in samplers):
        return False
    return all(np.array_equal(smp._spline.x, ref._spline.x) for smp in samplers)


def interleaved_coefficients(samplers, lanes: int):
    """``(coefs, keep)``: the track coefficients of the lanes in the batch kernel's layout.

    Parameters
    ----------
    samplers : sequence of (TrackSampler, TrackSampler)
        ``(vertical, lateral)`` samplers of each lane (``lanes`` of them), smooth splines
        on one grid per side, or zero on that side in every lane.
    lanes : int
        Lanes of the kernel.

    Returns
    -------
    coefs : numpy.ndarray
        ``(2,)`` addresses (uintp) of the vertical and lateral blocks (0 for a zero side).
    keep : list of numpy.ndarray
        The blocks, ``(intervals, 12, lanes)`` C-contiguous (coefficient ``c`` of interval
        ``k`` of lane ``l`` at ``(k * 12 + c) * lanes + l``); hold them while the kernel runs.
    """
    from hldesign.simulation import crossing

    coefs = np.zeros(2, dtype=np.uintp)
    keep = []
    for s in range(2):
        if samplers[0][s].profile is None:
            continue
        first = crossing._packed_coefficients(samplers[0][s])[1]
        block = np.empty(first.shape + (lanes,))
        for lane, smp in enumerate(samplers[:lanes]):
            block[:, :, lane] = crossing._packed_coefficients(smp[s])[1]
        keep.append(block)
        coefs[s] = block.ctypes.data
    return coefs, keep


def simulate_batch(model, speed, irregularities, *, parameters=None, dt: float | None = None,
                   distance: float | None = None, start_position: float | None = None,
                   fade_in: float | None = None, x0=None, seeds=None,
                   lanes: int = LANES) -> list:
    """Crossings of ``model`` on several tracks (and / or designs), batched.

    The same as ``[simulate(model, speed, irr, parameters=..., dt=dt, ...) for irr in
    irregularities]`` (``record="full"``, RK4): the same results, bit for bit, but
    crossings that share the step, start, run length and track grid advance together,
    ``lanes`` at a time, in one compiled loop (module docstring).

    Parameters
    ----------
    model : Model
        The model.
    speed : float or SpeedProfile
        Speed [m/s] (or profile) of every crossing.
    irregularities : sequence of TrackIrregularity or None
        One track per crossing.
    parameters : dict or sequence of dict, optional
        Parameter overrides for every crossing, or one dict (or ``None``) per crossing.
    dt : float, optional
        RK4 step [s] (default per crossing, as :func:`simulate` chooses it).
    distance, start_position, fade_in
        As :func:`~hldesign.simulation.simulate` (the same for every crossing).
    x0 : array_like or sequence, optional
        As :func:`~hldesign.simulation.simulate`: one start state for every crossing, or
        a list of one per crossing (each a 1-D state or ``None``).
    seeds : sequence of int, optional
        Recorded in each result's metadata.
    lanes : int
        Crossings per compiled call (:data:`LANES`).

    Returns
    -------
    list of SimulationResult
        In the order of ``irregularities``; ``metadata["batch_lanes"]`` is the number of
        lanes of the call that ran it (1: run alone).

    Raises
    ------
    ParameterError, StepSizeError, ResourceLimitError, SolverError
        As :func:`~hldesign.simulation.simulate`, for the first crossing that raises it.
    """
    irregularities = list(irregularities)
    n = len(irregularities)
    designs, seeds = _check_batch_arguments(n, parameters, seeds, lanes)
    starts = _per_crossing_x0(x0, n)
    common = {"distance": distance, "start_position": start_position, "dt": dt,
              "fade_in": fade_in}
    out: list = [None] * n
    for lo in range(0, n, lanes):
        idx = list(range(lo, min(n, lo + lanes)))
        done = None
        if len(idx) >= 2:
            done = _run_group(model, speed, [irregularities[i] for i in idx],
                              [designs[i] for i in idx], [seeds[i] for i in idx],
                              [starts[i] for i in idx], common, lanes)
        if done is None:
            done = [_alone(model, speed, irregularities[i], designs[i], seeds[i], starts[i],
                           common) for i in idx]
        for i, r in zip(idx, done):
            out[i] = r
    return out


def _check_batch_arguments(n: int, parameters, seeds, lanes):
    """``(designs, seeds)``, one per crossing, or a one-line :class:`ParameterError`."""
    if isinstance(parameters, dict) or parameters is None:
        designs = [parameters] * n
    else:
        designs = list(parameters)
        if len(designs) != n:
            raise ParameterError(f"parameters: {len(designs)} designs for {n} tracks")
    seeds = [None] * n if seeds is None else list(seeds)
    if len(seeds) != n:
        raise ParameterError(f"seeds: {len(seeds)} seeds for {n} tracks")
    if isinstance(lanes, bool) or not isinstance(lanes, int) or not 1 <= lanes <= 64:
        raise ParameterError(f"lanes = {lanes!r} must be an integer in 1..64")
    return designs, seeds


def _per_crossing_x0(x0, n: int) -> list:
    """One start state (or ``None``) per crossing from ``simulate_batch``'s ``x0``."""
    if isinstance(x0, (list, tuple)) and x0 and \
            all(e is None or np.ndim(e) == 1 for e in x0):
        if len(x0) != n:
            raise ParameterError(f"x0: {len(x0)} start states for {n} tracks")
        return list(x0)
    return [x0] * n


def _alone(model, speed, irregularity, design, seed, x0, common):
    """One crossing through :func:`~hldesign.simulation.simulate` (``batch_lanes`` 1)."""
    from hldesign.simulation.simulate import simulate

    r = simulate(model, speed, irregularity, parameters=design, seed=seed, x0=x0, **common)
    r.metadata["batch_lanes"] = 1
    return r


def _simulate_module():
    """The module :mod:`hldesign.simulation.simulate` (the package exports the function)."""
    import importlib

    return importlib.import_module("hldesign.simulation.simulate")


def _run_group(model, speed, tracks, designs, seeds, starts, common, lanes):
    """Up to ``lanes`` crossings through one kernel call, or ``None`` (run them alone)."""
    t0 = time.perf_counter()
    preps = _prepare_lanes(model, speed, tracks, designs, starts, common)
    ready = _group_kernel(model, preps, lanes)
    if ready is None:
        return None
    kern, sim, cplan, samplers = ready
    pad = list(range(len(tracks))) + [0] * (lanes - len(tracks))  # unused lanes: lane 0
    coefs, keep = interleaved_coefficients([samplers[i] for i in pad], lanes)
    N = preps[0][1]["n_steps"]
    X = np.ascontiguousarray(np.stack([preps[i][2] for i in pad], axis=1), dtype=float)
    P = np.ascontiguousarray(np.stack([preps[i][0] for i in pad], axis=1), dtype=float)
    D = np.empty((lanes, max(kern.nd, 1), N))
    # one block per lane, as one crossing alone allocates it: the allocator can recycle
    # blocks of this size, one (lanes, ny, N + 1) block would be fresh pages every time
    Y = [np.empty((kern.ny, N + 1)) for _ in range(lanes)]
    n0 = np.empty(N + 1, dtype=np.int64)
    t1 = time.perf_counter()
    rc = _integrate(kern, cplan, coefs, X, P, D, Y, n0)
    del keep
    timing = {"inputs": (t1 - t0) / len(tracks),
              "integration": (time.perf_counter() - t1) / len(tracks)}
    return _lane_results(model, sim, preps, tracks, seeds, (rc, X, D[:, : kern.nd], Y, n0),
                         timing, lanes)


def _prepare_lanes(model, speed, tracks, designs, starts, common):
    """``simulate``'s checks and run plan of each crossing (``(p, plan, x0, track, None)``)."""
    sm = _simulate_module()
    return [sm._prepare(model, speed, trk, distance=common["distance"], duration=None,
                        start_position=common["start_position"], dt=common["dt"],
                        integrator="rk4", compile=None, parameters=d, x0=x0,
                        keep_states=False, fade_in=common["fade_in"], record="full",
                        chunk_steps=20000, keep_channels=(), histories=True, budget=False)
            for trk, d, x0 in zip(tracks, designs, starts)]


def _group_kernel(model, preps, lanes):
    """``(kernel, simulator, crossing plan of lane 0, samplers)`` of a group, or ``None``
    when its crossings cannot share a kernel call (memory refused: an error)."""
    from hldesign.simulation import crossing

    sm = _simulate_module()
    plans = [pr[1] for pr in preps]
    if not crossing.enabled() or not all(crossing.smooth_track(pr[3]) for pr in preps):
        return None
    _check_group_memory(model, preps[0], lanes)
    kern = kernel(model, plans[0]["dt"], lanes)
    if not kern.ok:
        log.info("batch kernel unavailable (%s); crossings run one at a time", kern.why)
        return None
    sim = sm._simulator(model, "rk4", plans[0]["dt"], None)
    if not getattr(sim, "has_cross", False):
        return None
    samplers = _lane_samplers(model, plans, [pr[3] for pr in preps])
    if not _shareable(model, plans, samplers):
        return None
    plan0 = plans[0]
    cplan = crossing.plan_for(sim, model, plan0["profile"], plan0["dt"], plan0["X0"],
                              samplers[0])
    return None if cplan is None else (kern, sim, cplan, samplers)


def _lane_samplers(model, plans, tracks):
    """Each lane's track samplers (:func:`~hldesign.simulation.simulate._samplers`), the
    realisations of one spectrum synthesised together
    (:func:`~hldesign.irregularity.harmonic.evaluated_together`: the same numbers)."""
    from hldesign.irregularity.harmonic import evaluated_together

    sm = _simulate_module()
    profiles = [getattr(t, side, None) for t in tracks for side in ("vertical", "lateral")]
    with evaluated_together([p for p in profiles if p is not None]):
        return [sm._samplers(model, plan, t) for plan, t in zip(plans, tracks)]


def _check_group_memory(model, prep, lanes: int) -> None:
    """Refuse a batch whose histories would not fit the memory budget."""
    from hldesign.resources import check_memory

    sm = _simulate_module()
    plan0 = prep[1]
    one = sm._estimate_bytes(model, plan0["n_steps"], "full", False, plan0["chunk"],
                             sm._sampler_bytes(model, prep[3], plan0["X0"], plan0["profile"],
                                               plan0["dt"] * plan0["n_steps"]), fused=True)
    check_memory(lanes * one, f"a batch of {lanes} crossings ({plan0['n_steps']:.3g} steps)",
                 "use fewer lanes or a shorter run")


def _integrate(kern, cplan, coefs, X, P, D, Y, n0):
    """The whole run in kernel calls of :data:`CHUNK_STEPS` (``X`` carries the states);
    each lane's return code (its first failure)."""
    from hldesign.interrupts import check_interrupt

    N = D.shape[2]
    rc = np.zeros(kern.lanes, dtype=np.int64)
    for a in range(0, N, CHUNK_STEPS):
        b = min(N, a + CHUNK_STEPS)
        rc_a = kern.run(cplan, coefs, X, P, b - a, D, Y, n0, first=a, with_start=a == 0)
        rc = np.where(rc == 0, rc_a, rc)
        check_interrupt()
    return rc


def _lane_results(model, sim, preps, tracks, seeds, arrays, timing, lanes):
    """The :class:`SimulationResult` of every used lane from the kernel's arrays
    ``(rc, X, D, Y, n0)`` (the failure of the first failed lane raised)."""
    from hldesign.simulation import crossing

    sm = _simulate_module()
    rc, X, D, Y, n0 = arrays
    m = len(tracks)
    for j in range(m):
        plan = preps[j][1]
        crossing.check_rc(int(rc[j]), model, "rk4", plan["dt"], plan["dt"] * plan["n_steps"])
    spans = _lane_spans(model, preps, X, D, Y, n0)
    names = model.output_names
    slot = [sm._is_slot_output(nm) for nm in names]
    results = []
    for j in range(m):
        p, plan, _x, _track, _ = preps[j]
        channels = {nm: Y[j][i] for i, nm in enumerate(names) if not slot[i]}
        run = {"t": plan["dt"] * np.arange(plan["n_steps"] + 1), "channels": channels,
               "statistics": None, "spans": spans[j], "states": None, "timing": dict(timing)}
        r = sm._result(model, p, plan, sim, tracks[j], seeds[j], run, False, "full")
        r.metadata["batch_lanes"] = lanes
        results.append(r)
    return results


def _lane_spans(model, preps, X, D, Y, n0):
    """Each used lane's ``{family: (full, peak)}`` span values: fed together
    (:class:`~hldesign.simulation.spans.LaneSpanTrackers`) when the lanes share their
    parameters, else one lane at a time (the same numbers either way)."""
    from hldesign.simulation.spans import MAX_SPAN_MATRIX, LaneSpanTrackers

    sm = _simulate_module()
    m = len(preps)
    p, plan = preps[0][0], preps[0][1]
    rows = sm._midspan_rows(model)
    shared = all(np.array_equal(pr[0], p) for pr in preps[1:])
    if model.beam is None or not shared or not LaneSpanTrackers.supports(model, n0):
        return [sm._span_results(model, pr[0], pr[1], n0, None, D[j], X[:, j].copy(),
                                 sm._mids(rows, Y[j], model)) for j, pr in enumerate(preps)]
    n_t = n0.size
    lanes = LaneSpanTrackers(model, p, plan["dt"], n_t,
                             model.beam.span_count * n_t <= MAX_SPAN_MATRIX, m)
    slot_rows = dict(rows)
    slot_rows.update(sm._acceleration_rows(model))
    lanes.add_times(n0, {key: [[y[r] for y in Y[:m]] for r in r_k]
                         for key, r_k in slot_rows.items()})
    lanes.add_steps(n0, D[:m])
    return lanes.finish(int(n0[-1]), sm._position(plan, n_t - 1), X[:, :m])


registered_function("simulation.batch._native_target", _native_target)
