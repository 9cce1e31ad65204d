"""Benchmark of issue 2: the seed-000 crossing at 2000 km/h, hldesign vs scipy vs numba.

Case: ``kisilowski2020`` 3d capsule, flexible guideway of 24 x 25 m spans with 3
modes per span, laterally rigid (``transverse_modes_per_span=0``: the model the
hand-written numba loop codes; ``bench_guideway3d.py`` times the 3-D guideway),
linear magnets, German low-interference irregularity (seed 1),
2000 km/h, dt = 1e-4 s, the default run (front magnet at the first support to
the last magnet off the last span: 625 m, 11 250 steps).  Rows:

1. ``simulate`` with the default compiled path: the fused kernel
   (``metadata["timing_s"]["integration"]``: stage inputs, steps and outputs in
   one C loop), the track samplers (``["inputs"]``), the bare compiled step loop
   on a ready input schedule (``Simulator.run``, the like-for-like comparison
   with the numba loop that reads the same schedule) and the whole ``simulate``
   wall time; first call with an empty disk cache (C compilation) and with a
   warm cache (code generation + load of the cached library).
2. ``simulate(compile=False)``: the same step in CasADi's virtual machine
   (``mapaccum``).
3. ``scipy.integrate.solve_ivp`` (LSODA, RK45) on ``model.function("rhs")``
   at matched accuracy (see :func:`solve_ivp_run`).
4. The hand-written numba RK4 of ``benchmarks/handwritten_numba.py``, verified
   against hldesign before it is timed.

Then the time per step for 6, 24 and 240 spans (the sliding window keeps it
constant).  Timings are the minimum over repeats (``--repeats``, default 5).
Run ``python benchmarks/bench_simulate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate
from hldesign.simulation.integrators import shift_matrix
from hldesign.simulation.schedule import build_schedule

sys.path.insert(0, str(Path(__file__).resolve().parent))
try:
    import handwritten_numba as hw
except ImportError as exc:  # numba is the optional ``bench`` extra
    hw = None
    NUMBA_MISSING = f"numba not importable ({exc}); install the 'bench' extra"
else:
    NUMBA_MISSING = None

SPEED = kmh(2000.0)
DT = 1e-4


def best_of(fn, repeats):
    """Minimum wall time of ``fn()`` over ``repeats`` calls [s] and the last result."""
    best, out = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def gap_names(model):
    """The vertical and lateral gap outputs (the accuracy measure)."""
    return [n for n in model.output_names if n.startswith(("gap_vertical_", "gap_lateral_"))]


def gap_error(channels, ref, names, step=1):
    """max over gap channels of max|y - y_ref| / max|y_ref| (reference sampled every ``step``)."""
    return max(np.max(np.abs(channels[n] - ref[n][::step])) / np.max(np.abs(ref[n]))
               for n in names)


def machine():
    """CPU count and model string."""
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return os.cpu_count(), cpu


class IvpRhs:
    """``model.function("rhs")`` for solve_ivp, inputs quadratic through the stage values.

    Within step ``k`` (``t_k <= t <= t_k + dt``) every input is the quadratic through
    its schedule values at the start, middle and end of the step (the interpolation
    hldesign's CVODES reference uses); the function is called through a CasADi
    ``FunctionBuffer`` (a few microseconds per call instead of ~100 us through the
    generic call).
    """

    def __init__(self, model, sched, p, dt):
        self.f = model.function("rhs")
        self.buf, self.trigger = self.f.buffer()
        self.x = np.zeros(model.nx)
        self.u = np.zeros(model.nu)
        self.p = np.array(p, dtype=float)
        self.out = np.zeros(model.nx)
        for i, a in enumerate((self.x, self.u, self.p)):
            self.buf.set_arg(i, memoryview(a))
        self.buf.set_res(0, memoryview(self.out))
        self.U0 = np.ascontiguousarray(sched.u_start.T)
        self.Um = np.ascontiguousarray(sched.u_mid.T)
        self.U1 = np.ascontiguousarray(sched.u_end.T)
        self.dt = dt
        self.lo = 0
        self.hi = 0

    def __call__(self, t, x):
        k = min(max(int(t / self.dt), self.lo), self.hi)
        th = t / self.dt - k
        self.u[:] = (self.U0[k] * ((2 * th - 1) * (th - 1)) + self.Um[k] * (4 * th * (1 - th))
                     + self.U1[k] * (th * (2 * th - 1)))
        self.x[:] = x
        self.trigger()
        return self.out.copy()


def solve_ivp_run(model, sched, p, method, rtol, atol_scale=1e-3):
    """Integrate the schedule's run with ``solve_ivp``, segment by segment.

    The beam window is constant between span switches, so the run is split at the
    steps after which the window moves on: each segment is one ``solve_ivp`` call
    (adaptive steps, ``t_eval`` on the output grid), then the window shift
    (``shift_matrix``) maps the end state into the next window, exactly as the
    RK4 loop does after that step.  ``atol = atol_scale * rtol`` (states are
    displacements of mm and modal amplitudes of ~1e-3 m).

    Returns
    -------
    channels : dict
        All model outputs on the output grid.
    nfev : int
        Right-hand-side evaluations.
    """
    N = sched.n_steps
    dt = sched.t[1] - sched.t[0]
    rhs = IvpRhs(model, sched, p, dt)
    S = shift_matrix(model)
    x = np.zeros(model.nx)
    Xout = np.empty((N + 1, model.nx))
    Xout[0] = x
    cuts = [int(i) + 1 for i in np.nonzero(sched.shift > 0.5)[0]] + [N]
    a, nfev = 0, 0
    for b in cuts:
        if b <= a:
            continue
        rhs.lo, rhs.hi = a, b - 1
        te = sched.t[a:b + 1]
        sol = solve_ivp(rhs, (te[0], te[-1]), x, method=method, rtol=rtol,
                        atol=atol_scale * rtol, t_eval=te)
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed: {sol.message}")
        nfev += sol.nfev
        Xout[a + 1:b + 1] = sol.y[:, 1:].T
        x = sol.y[:, -1]
        if b < N:
            x = S @ x
            Xout[b] = x
        a = b
    Y = np.asarray(model.function("outputs").map(N + 1)(Xout.T, sched.u_start, p))
    return {n: Y[i] for i, n in enumerate(model.output_names)}, nfev


def match_tolerance(model, sched, p, method, target, ref, names, rtols):
    """The rtol of ``rtols`` (decreasing) whose gap error is closest to ``target``.

    The scan stops at the first rtol with error <= ``target``; of it and the one
    before, the one nearer the target (ratio of errors) is taken.
    """
    tried = []
    for rtol in rtols:
        t0 = time.perf_counter()
        ch, nfev = solve_ivp_run(model, sched, p, method, rtol)
        el = time.perf_counter() - t0
        e = gap_error(ch, ref, names, 4)
        tried.append((rtol, e, el, nfev))
        print(f"    {method:5s} rtol {rtol:.0e}: gap error {e:.2e}, {el:.2f} s, "
              f"{nfev} rhs calls", flush=True)
        if e <= target:
            break
    best = min(tried[-2:], key=lambda r: abs(math.log(r[1] / target)))
    return best, tried


@contextlib.contextmanager
def _compile_cache(folder):
    """``$HLDESIGN_CACHE`` set to ``folder`` inside, restored after."""
    old_cache = os.environ.get("HLDESIGN_CACHE")
    os.environ["HLDESIGN_CACHE"] = folder
    try:
        yield
    finally:
        if old_cache is None:
            os.environ.pop("HLDESIGN_CACHE", None)
        else:
            os.environ["HLDESIGN_CACHE"] = old_cache


def bench_compiled(ps, irr, fast_reps: int):
    """1. the compiled C loop: first calls (empty and warm disk cache), repeated runs and
    the bare loop; returns ``(model, result, rows, bare-loop seconds)``."""
    print("1. hldesign simulate (compiled C loop)", flush=True)
    with tempfile.TemporaryDirectory() as cold, _compile_cache(cold):
        model = build_capsule_model(ps, layout="3d", transverse_modes_per_span=0)
        t0 = time.perf_counter()
        simulate(model, SPEED, irr, dt=DT, fade_in=0.0)
        first_cold = time.perf_counter() - t0
        model = build_capsule_model(ps, layout="3d", transverse_modes_per_span=0)  # new object
        t0 = time.perf_counter()
        res = simulate(model, SPEED, irr, dt=DT, fade_in=0.0)
        first_warm = time.perf_counter() - t0
        walls, ints, inps = [], [], []
        for _ in range(fast_reps):
            t0 = time.perf_counter()
            res = simulate(model, SPEED, irr, dt=DT, fade_in=0.0)
            walls.append(time.perf_counter() - t0)
            ints.append(res.metadata["timing_s"]["integration"])
            inps.append(res.metadata["timing_s"]["inputs"])
    N = res.metadata["n_steps"]
    X0 = res.metadata["start_position_m"]
    print(f"   {N} steps of {DT:g} s, backend {res.metadata['backend']}")
    sched = build_schedule(model, SPEED, DT, N, X0, irr)
    sim = sys.modules["hldesign.simulation.simulate"]._simulator(model, "rk4", DT, None)
    U, pv = sched.packed(), model.parameter_vector(None)
    t_c_int, _ = best_of(lambda: sim.run(np.zeros(model.nx), U, pv), fast_reps)
    rows = [("hldesign compiled C: bare loop", t_c_int, "Simulator.run on a ready schedule"),
            ("hldesign compiled C: fused kernel", min(ints),
             "timing_s.integration: inputs + steps + outputs"),
            ("hldesign compiled C: track samplers", min(inps), "metadata timing_s.inputs"),
            ("hldesign compiled C: simulate() wall", min(walls), "samplers + kernel + spans"),
            ("hldesign first call, empty disk cache", first_cold, "codegen + C compile + run"),
            ("hldesign first call, warm disk cache", first_warm, "codegen + load .so + run")]
    return model, res, rows, t_c_int


def bench_vm(model, res, irr, reps: int, quick: bool) -> list:
    """2. the CasADi VM (``compile=False``): its rows, with its difference to the C loop."""
    print("2. hldesign simulate(compile=False) (CasADi VM mapaccum)", flush=True)
    simulate(model, SPEED, irr, dt=DT, compile=False, fade_in=0.0)
    vm_walls, vm_ints = [], []
    for _ in range(max(1, reps if not quick else 1)):
        t0 = time.perf_counter()
        r_vm = simulate(model, SPEED, irr, dt=DT, compile=False, fade_in=0.0)
        vm_walls.append(time.perf_counter() - t0)
        vm_ints.append(r_vm.metadata["timing_s"]["integration"])
    vm_diff = gap_error(r_vm.channels, res.channels, gap_names(model))
    return [("hldesign CasADi VM: integration", min(vm_ints), f"same result to {vm_diff:.0e}"),
            ("hldesign CasADi VM: simulate() wall", min(vm_walls), "")]


def rk4_reference(model, res, irr):
    """RK4 at dt/4 (the reference) and dt/2: ``(reference channels, RK4's gap error at dt,
    the reference's own error estimate)``."""
    print("   reference: hldesign RK4 at dt/4 and dt/2", flush=True)
    names = gap_names(model)
    ref = simulate(model, SPEED, irr, dt=DT / 4, fade_in=0.0).channels
    half = simulate(model, SPEED, irr, dt=DT / 2, fade_in=0.0).channels
    err_rk4 = gap_error(res.channels, ref, names, 4)
    err_half = gap_error(half, ref, names, 2)
    ref_err = err_half / 15.0  # RK4: e(dt/2) - e(dt/4) = 15 e(dt/4)
    print(f"   RK4 dt = 1e-4 gap error {err_rk4:.2e}; reference error ~ {ref_err:.1e}")
    return ref, err_rk4, ref_err


def bench_ivp(model, res, irr, err_rk4: float, ref, reps: int, quick: bool):
    """3. solve_ivp (LSODA, RK45) at the tolerance that matches RK4's gap error:
    ``({method: (seconds, rtol, error, rhs calls)}, rows)``."""
    print("3. scipy solve_ivp at matched accuracy (target: RK4's gap error)", flush=True)
    names = gap_names(model)
    sched = build_schedule(model, SPEED, DT, res.metadata["n_steps"],
                           res.metadata["start_position_m"], irr)
    p = model.parameter_vector()
    ivp, rows = {}, []
    for method in ("LSODA", "RK45"):
        start = 7 if quick else 6
        rtols = [10.0 ** (-start - 0.5 * i) for i in range(0, 12)]
        (rtol, e, el, nfev), _ = match_tolerance(model, sched, p, method, err_rk4, ref, names,
                                                rtols)
        t_ivp, _ = best_of(lambda m=method, r=rtol: solve_ivp_run(model, sched, p, m, r), reps)
        ivp[method] = (t_ivp, rtol, e, nfev)
        rows.append((f"solve_ivp {method} (rtol {rtol:.0e}, atol 1e-3 rtol)", t_ivp,
                     f"gap error {e:.1e} vs RK4 {err_rk4:.1e}, {nfev} rhs calls"))
    return ivp, rows


def _verify_numba(h, Xs, n0s, model, res, sched) -> dict:
    """The numba run ``(Xs, n0s)`` against hldesign: the worst relative channel errors
    (printed)."""
    same_window = bool(np.array_equal(n0s, sched.n0))
    ch = h.outputs(Xs, n0s, True)
    check = [n for n in ch if n in res.channels]
    verify = {n: float(np.max(np.abs(ch[n] - res[n])) / np.max(np.abs(res[n])))
              for n in check}
    out = {"verify": verify, "gap": max(verify[n] for n in gap_names(model)),
           "acc": max(v for n, v in verify.items() if n.startswith("acc_carbody")),
           "all": max(verify.values()), "name": max(verify, key=verify.get)}
    print(f"   verification vs hldesign ({len(check)} channels, window starts equal: "
          f"{same_window}): gaps {out['gap']:.1e}, car-body accelerations {out['acc']:.1e}, "
          f"worst {out['all']:.1e} ({out['name']})")
    if not (same_window and out["gap"] < 1e-9 and out["acc"] < 1e-9):
        print("   VERIFICATION FAILED: the numba loop does not reproduce hldesign; "
              "its timing is not comparable")
    return out


def bench_numba(model, res, irr, fast_reps: int):
    """4. the hand-written numba loop (verified first): ``(seconds or None, verification
    or None, rows)``."""
    print("4. hand-written numba RK4 (2-slot window)", flush=True)
    if hw is None:
        print(f"   skipped: {NUMBA_MISSING}")
        return None, None, [("hand-written numba RK4", None, f"skipped: {NUMBA_MISSING}")]
    X0 = res.metadata["start_position_m"]
    sched = build_schedule(model, SPEED, DT, res.metadata["n_steps"], X0, irr)
    h = hw.HandwrittenCapsule(model, sched, SPEED, DT, X0)
    t0 = time.perf_counter()
    Xs, n0s = h.run(True)
    nb_first = time.perf_counter() - t0
    verified = _verify_numba(h, Xs, n0s, model, res, sched)
    h.run(False)
    t_nb, _ = best_of(lambda: h.run(False), fast_reps)
    t_nb_inl, _ = best_of(lambda: h.run(True), fast_reps)
    return t_nb, verified, [
        ("hand-written numba RK4, schedule inputs", t_nb, "reads the same inputs as the C loop"),
        ("hand-written numba RK4, inline shapes", t_nb_inl,
         "computes shape functions + window inside"),
        ("numba first call (JIT or numba cache)", nb_first, "")]


def bench_scaling(ps, irr, reps: int, fast_reps: int, quick: bool) -> list:
    """5. time per step against the guideway length: ``[(spans, steps, C s/step,
    numba s/step or None, simulate wall s)]``."""
    print("5. time per step vs guideway length", flush=True)
    scaling = []
    for n_spans in ((6, 24) if quick else (6, 24, 240)):
        m_n = build_capsule_model(ps.updated({"guideway.span_count": n_spans}), layout="3d",
                                  transverse_modes_per_span=0)
        simulate(m_n, SPEED, irr, dt=DT, fade_in=0.0)
        ts, walls = [], []
        for _ in range(fast_reps if n_spans <= 24 else reps):
            t0 = time.perf_counter()
            r_n = simulate(m_n, SPEED, irr, dt=DT, fade_in=0.0)
            walls.append(time.perf_counter() - t0)
            ts.append(r_n.metadata["timing_s"]["integration"])
        n_n = r_n.metadata["n_steps"]
        nb_step = None
        if hw is not None:
            s_n = build_schedule(m_n, SPEED, DT, n_n, r_n.metadata["start_position_m"], irr)
            h_n = hw.HandwrittenCapsule(m_n, s_n, SPEED, DT, r_n.metadata["start_position_m"])
            t_n, _ = best_of(lambda h_n=h_n: h_n.run(False), fast_reps)
            nb_step = t_n / n_n
        scaling.append((n_spans, n_n, min(ts) / n_n, nb_step, min(walls)))
        print(f"   {n_spans:4d} spans: {n_n} steps", flush=True)
    return scaling


def print_rows(rows, t_nb, lsoda: float) -> None:
    """The timing table: seconds, ratio to the numba loop and to LSODA, note."""
    w = 44
    print(f"{'row':<{w}} {'time [s]':>10} {'/numba':>8} {'/LSODA':>8}  note")
    for label, t, note in rows:
        if t is None:
            print(f"{label:<{w}} {'-':>10} {'':>8} {'':>8}  {note}")
            continue
        rn = f"{t / t_nb:8.2f}" if t_nb else f"{'-':>8}"
        print(f"{label:<{w}} {t:10.4f} {rn} {t / lsoda:8.3f}  {note}")


def print_accuracy(err_rk4: float, ref_err: float, ivp: dict, verified, t_nb,
                   t_c_int: float) -> None:
    """Gap errors against the reference, the numba check and the 2x goal."""
    print(f"accuracy (gap outputs, max error / max amplitude vs RK4 dt = {DT / 4:g} s, "
          f"itself ~{ref_err:.0e}):")
    print(f"  hldesign RK4 dt = {DT:g} s: {err_rk4:.2e}")
    for method, (_t, rtol, e, nfev) in ivp.items():
        print(f"  solve_ivp {method} rtol {rtol:.0e}: {e:.2e} ({nfev} rhs calls)")
    if verified is not None:
        print(f"numba vs hldesign (same dt): gaps {verified['gap']:.1e}, car-body "
              f"accelerations {verified['acc']:.1e}, all {len(verified['verify'])} channels "
              f"{verified['all']:.1e} ({verified['name']})")
    if t_nb:
        print(f"goal: hldesign bare loop within 2x of the hand-written loop: "
              f"{t_c_int / t_nb:.2f}x -> {'met' if t_c_int <= 2 * t_nb else 'NOT met'}")


def print_scaling(scaling: list) -> None:
    """Per guideway length: steps, C and numba microseconds per step, simulate wall."""
    print(f"{'spans':>6} {'steps':>8} {'C kernel us/st':>15} {'numba us/step':>14} "
          f"{'simulate wall s':>16}")
    for n_spans, n_n, c_step, nb_step, wall in scaling:
        nb = f"{nb_step * 1e6:14.3f}" if nb_step else f"{'-':>14}"
        print(f"{n_spans:6d} {n_n:8d} {c_step * 1e6:15.3f} {nb} {wall:16.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats, no 240-span run, coarser tolerance search")
    ap.add_argument("--repeats", type=int, default=None, help="timing repeats (default 5, quick 3)")
    args = ap.parse_args(argv)
    reps = args.repeats or (3 if args.quick else 5)
    fast_reps = max(reps, 15)  # sub-second timings: more repeats on a shared machine

    ps = load_parameter_set("kisilowski2020")
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    model, res, rows, t_c_int = bench_compiled(ps, irr, fast_reps)
    rows += bench_vm(model, res, irr, reps, args.quick)
    ref, err_rk4, ref_err = rk4_reference(model, res, irr)
    ivp, ivp_rows = bench_ivp(model, res, irr, err_rk4, ref, reps, args.quick)
    t_nb, verified, nb_rows = bench_numba(model, res, irr, fast_reps)
    rows += ivp_rows + nb_rows
    scaling = bench_scaling(ps, irr, reps, fast_reps, args.quick)

    nproc, cpu = machine()
    print()
    print(f"hldesign simulation benchmark, {datetime.date.today()}, {nproc} CPUs, {cpu}")
    print(f"kisilowski2020 3d, 24 x 25 m spans x 3 modes, linear magnets, German low seed 1, "
          f"2000 km/h, dt = {DT:g} s, {res.metadata['n_steps']} steps; min of {reps} repeats "
          f"({fast_reps} for the C and numba loops)")
    print_rows(rows, t_nb, ivp["LSODA"][0])
    print()
    print_accuracy(err_rk4, ref_err, ivp, verified, t_nb, t_c_int)
    print()
    print_scaling(scaling)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
