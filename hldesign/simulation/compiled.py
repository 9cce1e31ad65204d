"""Compiled simulation loops: CasADi-generated C for one step, driven by a C loop.

CasADi generates C for the step Function ``(x, U, p) -> (x_next, dropped)`` and
for the output Function ``(x, u, p) -> y``; a small hand-written driver loops
over the horizon in C and is called once through :mod:`ctypes`.  (A
``mapaccum`` of an ``external`` runs the same arithmetic ~30x slower because
of per-call bookkeeping.)  Without a C compiler the same Functions run in the
CasADi virtual machine (``mapaccum`` / ``map``).

The libraries come from the on-disk cache of :mod:`hldesign.simulation.ccache` (shared by
every process of the machine, published only complete and checked).

Compiler failures raise :class:`CompileError` (an
:class:`~hldesign.errors.SolverError`, i.e. one line on the command line);
:class:`Simulator` falls back to the virtual machine instead.
"""

from __future__ import annotations

import ctypes
import logging
import os
import re
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from hldesign.errors import SolverError
from hldesign.simulation import crossing, fill
from hldesign.simulation.ccache import (  # noqa: F401  (public here too, as before)
    CompileError,
    cache_dir,
    cache_key,
    compile_cached,
    have_compiler,
)

__all__ = ["CompileError", "Simulator", "cache_dir", "cache_key", "compile_cached",
           "have_compiler", "hoist_parameters"]

log = logging.getLogger(__name__)

_DRIVER = r"""
#include <string.h>
static int hl_params(const casadi_real* p, casadi_real* pe) {
  /* pe = [p; the parameter-only subexpressions of the step and output Functions] */
  casadi_real w[%(pre_w)d]; casadi_int iw[%(pre_iw)d];
  const casadi_real* arg[%(pre_arg)d]; casadi_real* res[%(pre_res)d];
  arg[0] = p; res[0] = pe;
  return %(pre)s(arg, res, iw, w, 0);
}
int hl_run(const casadi_real* x0, const casadi_real* U, const casadi_real* p, long long N,
           casadi_real* X, casadi_real* D) {
  casadi_real w[%(step_w)d]; casadi_int iw[%(step_iw)d];
  const casadi_real* arg[%(step_arg)d]; casadi_real* res[%(step_res)d];
  casadi_real xa[%(nx)d], pe[%(npe)d];
  long long k;
  if (hl_params(p, pe)) return 1;
  memcpy(xa, x0, sizeof(casadi_real) * %(nx)d);
  for (k = 0; k < N; ++k) {
    arg[0] = xa; arg[1] = U + k * %(nU)d; arg[2] = pe;
    res[0] = X + k * %(nx)d; res[1] = D + k * %(nd)d;
    if (%(step)s(arg, res, iw, w, 0)) return 1;
    memcpy(xa, X + k * %(nx)d, sizeof(casadi_real) * %(nx)d);
  }
  return 0;
}
int hl_outputs(const casadi_real* X, const casadi_real* U, const casadi_real* p, long long N,
               casadi_real* Y) {
  casadi_real w[%(out_w)d]; casadi_int iw[%(out_iw)d];
  const casadi_real* arg[%(out_arg)d]; casadi_real* res[%(out_res)d];
  casadi_real pe[%(npe)d];
  long long k;
  if (hl_params(p, pe)) return 1;
  for (k = 0; k < N; ++k) {
    arg[0] = X + k * %(nx)d; arg[1] = U + k * %(nu)d; arg[2] = pe;
    res[0] = Y + k * %(ny)d;
    if (%(out)s(arg, res, iw, w, 0)) return 1;
  }
  return 0;
}
"""


_STEP_VIA_SO = r"""
static int hl_step_so(const casadi_real** arg, casadi_real** res, casadi_int* iw,
                      casadi_real* w, int mem) {
  casadi_real y_[%(ny)d];
  const casadi_real* a_[%(so_arg)d]; casadi_real* r_[%(so_res)d];
  a_[0] = arg[0]; a_[1] = arg[1]; a_[2] = arg[2]; r_[0] = res[0]; r_[1] = res[1]; r_[2] = y_;
  return %(so)s(a_, r_, iw, w, mem);
}
"""


def _generate(step: ca.Function, out: ca.Function, nx, nU, nd, nu, ny, fused=False,
              step_from_outputs=False, hoist=True) -> str:
    """C source of the step and output Functions plus the ``hl_run``/``hl_outputs`` driver
    (and, with ``fused``, the ``hl_cross`` crossing driver).

    ``step_from_outputs`` (with ``fused``): no separate step Function; the loops call the
    step-and-outputs Function and drop its outputs (about half the C of a large step,
    e.g. one with sensitivities, and half its compile time).

    With ``hoist`` the parameter-only subexpressions of the Functions are hoisted out of
    them (:func:`hoist_parameters`): every driver call evaluates them once, not every step
    (without it ``hl_params`` only copies ``p``: the reference formulation).
    """
    both = _step_and_outputs(step, out, nu) if fused else None
    light = bool(fused and step_from_outputs)
    fns = [step, out] + ([both] if fused else [])
    fns, pre = hoist_parameters(fns) if hoist else (fns, _identity_pre(fns[0]))
    step, out = fns[0], fns[1]
    both = fns[2] if fused else None
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("hlsim.c", {"with_header": False, "casadi_real": "double",
                                          "casadi_int": "long long"})
        cg.add(pre)
        if not light:
            cg.add(step)
        cg.add(out)
        if fused:
            cg.add(both)
        cg.generate(tmp + os.sep)
        source = Path(tmp, "hlsim.c").read_text()
    sizes = {
        "step": step.name(), "out": out.name(), "nx": nx, "nU": nU, "nd": max(nd, 1),
        "nu": nu, "ny": max(ny, 1), "nd_true": nd, "ny_true": ny,
        "step_w": max(step.sz_w(), 1), "step_iw": max(step.sz_iw(), 1),
        "step_arg": step.sz_arg(), "step_res": step.sz_res(),
        "out_w": max(out.sz_w(), 1), "out_iw": max(out.sz_iw(), 1),
        "out_arg": out.sz_arg(), "out_res": out.sz_res(),
        "pre": pre.name(), "npe": max(pre.size1_out(0), 1),
        "pre_w": max(pre.sz_w(), 1), "pre_iw": max(pre.sz_iw(), 1),
        "pre_arg": pre.sz_arg(), "pre_res": pre.sz_res(),
    }
    if fused:
        sizes.update({"so": both.name(), "so_w": max(both.sz_w(), 1),
                      "so_iw": max(both.sz_iw(), 1), "so_arg": both.sz_arg(),
                      "so_res": both.sz_res()})
    if light:
        sizes.update({"step": "hl_step_so", "step_w": sizes["so_w"],
                      "step_iw": sizes["so_iw"], "step_arg": sizes["so_arg"],
                      "step_res": sizes["so_res"]})
    source = _static_helpers(source)
    source = ("#define _GNU_SOURCE\n" + source + (_STEP_VIA_SO % sizes if light else "")
              + _DRIVER % sizes)
    if fused:  # the crossing driver (stage inputs in C): U = [u0; um; u1; shift]
        source += fill.SOURCE.replace("\nint hl_", "\nstatic int hl_") + crossing.DRIVER % sizes
    return source


def _static_helpers(source: str) -> str:
    """CasADi's scalar helpers (``casadi_sq``, ``casadi_fabs``, ``casadi_fmax``,
    ``casadi_log1p``, ...) made static: exported, they are called through the PLT; static,
    they are inlined (the same arithmetic)."""
    return re.sub(r"\ncasadi_real (casadi_\w+)\(", r"\nstatic casadi_real \1(", source)


def _identity_pre(f: ca.Function) -> ca.Function:
    p = ca.SX.sym("p", f.size1_in(2))
    return ca.Function("hl_pre", [p], [p], ["p"], ["pe"])


def hoist_parameters(fns):
    """The parameter-only subexpressions of ``fns`` moved into one parameter Function.

    Parameters
    ----------
    fns : sequence of casadi.Function
        Functions ``(a, b, p) -> (...)`` of one model, the parameter vector ``p`` their
        third input (e.g. the RK4 step ``(x, U, p)`` and the outputs ``(x, u, p)``).

    Returns
    -------
    hoisted : list of casadi.Function
        The same Functions (names, inputs, outputs) with ``p`` replaced by the
        extended vector ``pe = [p; c]``: every subexpression that depends on ``p``
        alone (masses, frequencies, the SC-EDS equilibrium's Newton iterations, ...)
        is read from ``c`` instead of being evaluated at each call.
    pre : casadi.Function
        ``hl_pre: p -> pe`` (evaluated once per run).

    Notes
    -----
    Each hoisted value is computed by the same operations from the same operands
    (``casadi.extract_parametric``), only once, so the results are bit for bit those of
    the original Functions.  Functions that are not all SX are returned unchanged, with
    ``pre`` the identity.
    """
    fns = list(fns)
    n_p = fns[0].size1_in(2)
    p = ca.SX.sym("p", n_p)
    if not all(f.is_a("SXFunction") for f in fns):
        return fns, _identity_pre(fns[0])
    args, outs = [], []
    for f in fns:
        a = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
        a[2] = p
        args.append(a)
        outs.append(f.call(a))
    flat = [e for o in outs for e in o]
    flat = ca.cse(flat)
    ret, syms, parametric = ca.extract_parametric(flat, p)
    c = ca.vertcat(*syms) if syms else ca.SX(0, 1)
    pe = ca.vertcat(p, c)  # purely symbolic: the hoisted Functions' third input
    hoisted, k = [], 0
    for f, a in zip(fns, args):
        n = f.n_out()
        a = list(a)
        a[2] = pe
        hoisted.append(ca.Function(f.name(), a, ret[k:k + n],
                                   f.name_in(), f.name_out()))
        k += n
    par = ca.vertcat(*parametric) if parametric else ca.SX(0, 1)
    pre = ca.Function("hl_pre", [p], [ca.vertcat(p, par)], ["p"], ["pe"])
    return hoisted, pre


def _fused(nU: int, nu: int) -> bool:
    return nU == 3 * nu + 1


def _step_and_outputs(step: ca.Function, out: ca.Function, nu: int) -> ca.Function:
    """``(x, U, p) -> (x_next, dropped, y(x, u_start, p))`` with shared subexpressions.

    The outputs at the start of a step read the same state and inputs as the step's
    first RK stage; in one SX Function the common terms (gaps, forces) are computed
    once.  Each value is still computed by the same operations, so the numbers are
    those of the two Functions.
    """
    sym = ca.SX if step.is_a("SXFunction") and out.is_a("SXFunction") else ca.MX
    x = sym.sym("x", step.size1_in(0))
    U = sym.sym("U", step.size1_in(1))
    p = sym.sym("p", step.size1_in(2))
    x_next, dropped = step(x, U, p)
    y = out(x, U[:nu], p)
    res = [x_next, dropped, y]
    if sym is ca.SX:
        res = ca.cse(res)
    return ca.Function("step_out", [x, U, p], res, ["x", "U", "p"], ["x_next", "dropped", "y"])


def _compile(step: ca.Function, out: ca.Function, nx, nU, nd, nu, ny, fused=False,
             step_from_outputs=False, hoist=True):
    cc = have_compiler()
    if cc is None:
        return None, "no C compiler found"
    source = _generate(step, out, nx, nU, nd, nu, ny, fused, step_from_outputs, hoist)
    symbols = ("hl_run", "hl_outputs") + (("hl_cross",) if fused else ())
    try:
        lib = compile_cached(source, "hlsim", cc, symbols=symbols)
        handle = ctypes.CDLL(str(lib))
    except (OSError, CompileError) as exc:  # unwritable cache, failed build, bad library
        return None, str(exc)
    ptr = ctypes.POINTER(ctypes.c_double)
    for name, n in (("hl_run", 6), ("hl_outputs", 5)):
        f = getattr(handle, name)
        f.restype = ctypes.c_int
        f.argtypes = [ptr, ptr, ptr, ctypes.c_longlong, ptr, ptr][:n]
    if fused:
        ll = ctypes.c_longlong
        handle.hl_cross.restype = ctypes.c_int
        handle.hl_cross.argtypes = [ctypes.c_void_p, ptr, ptr, ptr, ll, ll, ptr, ll, ptr, ll,
                                    ll, ll, ctypes.POINTER(ll)]
    return handle, None


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Simulator:
    """Run a step Function over a horizon, compiled when possible.

    Parameters
    ----------
    step : casadi.Function
        ``(x, U, p) -> (x_next, dropped)``.
    outputs : casadi.Function
        ``(x, u, p) -> y``.
    compile : bool or None
        ``True`` to require compiled code (warns and falls back if impossible),
        ``False`` for the CasADi virtual machine, ``None`` (default) compiles when
        a C compiler is available.
    crossing : bool
        Also compile the fused crossing driver ``hl_cross``
        (:mod:`hldesign.simulation.crossing`; needs ``U = [u0; um; u1; shift]``):
        ``has_cross`` tells whether it is there.
    step_from_outputs : bool
        With ``crossing``: compile no separate step Function, every loop steps with the
        step-and-outputs Function (half the C of a large step; for callers that always
        ask for the outputs, e.g. the sensitivities).
    hoist : bool or None
        Evaluate the parameter-only subexpressions of the Functions once per call of the
        compiled loop instead of at every step (:func:`hoist_parameters`; same numbers).
        ``None`` (default): yes unless ``$HLDESIGN_NO_HOIST`` is set (the reference
        formulation, for comparisons).  The virtual machine does not hoist;
        ``hoisted`` tells whether the compiled code does.
    """

    def __init__(self, step: ca.Function, outputs: ca.Function, compile: bool | None = None,
                 crossing: bool = False, step_from_outputs: bool = False,
                 hoist: bool | None = None):
        self.step = step
        self.outputs_fn = outputs
        self.nx = step.size1_in(0)
        self.nU = step.size1_in(1)
        self.nd = step.size1_out(1)
        self.nu = outputs.size1_in(1)
        self.ny = outputs.size1_out(0)
        self._lib = None
        self.has_cross = False  # the fused crossing driver (hldesign.simulation.crossing)
        self.backend = "casadi-vm"
        self.hoisted = False
        if hoist is None:
            hoist = not os.environ.get("HLDESIGN_NO_HOIST")
        if compile is None or compile:
            fused = bool(crossing) and _fused(self.nU, self.nu)
            lib, why = _compile(step, outputs, self.nx, self.nU, self.nd, self.nu, self.ny,
                                fused, step_from_outputs, hoist)
            if lib is None and fused:  # keep the plain compiled loop without hl_cross
                log.warning("fused crossing driver unavailable (%s); using the schedule", why)
                fused = False
                lib, why = _compile(step, outputs, self.nx, self.nU, self.nd, self.nu,
                                    self.ny, False, hoist=hoist)
            if lib is not None:
                self._lib = lib
                self.backend = "compiled-c"
                self.has_cross = fused
                self.hoisted = bool(hoist)
            elif compile:
                warnings.warn(f"running uncompiled ({why})", stacklevel=2)
            else:
                log.info("running uncompiled (%s)", why)

    def run(self, x0, U, p):
        """Integrate; ``U`` is ``(nU, N)``. Returns states ``(nx, N)`` after each step, dropped."""
        N = U.shape[1]
        if self._lib is not None:
            Uc = np.ascontiguousarray(U.T, dtype=float)
            X = np.empty((N, self.nx))
            D = np.empty((N, max(self.nd, 1)))
            x0c = np.ascontiguousarray(x0, dtype=float)
            pc = np.ascontiguousarray(p, dtype=float)
            if self._lib.hl_run(_ptr(x0c), _ptr(Uc), _ptr(pc), N, _ptr(X), _ptr(D)):
                raise SolverError("the compiled step function reported an evaluation error "
                                  "(NaN or failed operation in the model)")
            return X.T, D[:, : self.nd].T
        Xs, Ds = self.step.mapaccum(N)(x0, U, p)
        return np.asarray(Xs), np.asarray(Ds).reshape(self.nd, N)

    def evaluate_outputs(self, X, U0, p):
        """Outputs ``(ny, M)`` at states ``X (nx, M)`` and inputs ``U0 (nu, M)``."""
        M = X.shape[1]
        if self._lib is not None:
            Xc = np.ascontiguousarray(X.T, dtype=float)
            Uc = np.ascontiguousarray(U0.T, dtype=float)
            Y = np.empty((M, max(self.ny, 1)))
            pc = np.ascontiguousarray(p, dtype=float)
            if self._lib.hl_outputs(_ptr(Xc), _ptr(Uc), _ptr(pc), M, _ptr(Y)):
                raise SolverError("the compiled output function reported an evaluation error")
            return Y[:, : self.ny].T
        return np.asarray(self.outputs_fn.map(M)(X, U0, p))

