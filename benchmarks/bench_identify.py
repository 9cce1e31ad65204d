"""Time three-parameter fits of a 10 s, 1 kHz synthetic vertical rig log (goal < 10 s).

First the default physical car-body model (on a log of the independent generator,
with and without the split-half check), printed with ``uptime`` and against a
baseline measured in the same process (a numpy matrix product loop), so runs on
a loaded machine can be compared.  Then the loop model's two solvers of
:func:`hldesign.identification.identify.identify`: IPOPT on the CasADi residuals (default)
and the numpy damped Gauss–Newton.  For IPOPT the first
call generates and compiles the C code (into a fresh temporary cache
directory here), the second reuses the loaded library (same process), the
third reloads it from the disk cache (as a new process would).
"""

import os

# one BLAS thread (before numpy loads), as the CLI and the executor's workers have: the
# small matrices of the identification only contend for threads (docs/identification.md)
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
import tempfile  # noqa: E402
import time  # noqa: E402

from hldesign.identification import identify as ident  # noqa: E402
from hldesign.rig.hil import synthetic_log  # noqa: E402
from hldesign.rig.parameters import RigParameters  # noqa: E402


def _fit(log, label, **kw):
    t0 = time.perf_counter()
    res = ident.identify([log], **kw)
    dt = time.perf_counter() - t0
    print(f"{label:<42} {dt:6.2f} s  {res.solver:<12} [{res.backend}] {res.status}, "
          f"{res.iterations} iterations, {res.evaluations} residual+Jacobian evaluations")
    return res


def _baseline() -> float:
    """Seconds of a fixed numpy workload (to compare runs under different load)."""
    import numpy as np

    a = np.random.default_rng(0).normal(size=(200, 200))
    t0 = time.perf_counter()
    for _ in range(200):
        a = np.tanh(a @ a / 200.0)
    return time.perf_counter() - t0


def carbody() -> None:
    """Default model on a generator log: full (split halves) and --no-split-half."""
    import subprocess

    from hldesign.rig.generator import RigTruth, generate_log

    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(f"baseline workload: {_baseline():.2f} s")
    log = generate_log(RigTruth(platform=((30.0, 0.6),), force_delay=2e-3), "vertical",
                       duration=10.0, seed=1)
    log = generate_log(RigTruth(platform=((30.0, 0.6),), force_delay=2e-3), "vertical",
                       duration=10.0, seed=1)  # second call: numba compiled
    _fit(log, "auto (default: loop stage + carbody, with split halves)")
    _fit(log, "carbody, with split halves", model="carbody")
    _fit(log, "carbody, split_half=False", split_half=False, model="carbody")
    res = _fit(log, "carbody, split_half=False, no prediction error", split_half=False,
               model="carbody", prediction_error=False)
    pe = _fit(log, "carbody, split_half=False (prediction error)", split_half=False,
              model="carbody").diagnostics["prediction_error"]
    print(f"  prediction-error stage alone: {pe.get('time_s', float('nan')):.2f} s, "
          f"{pe.get('iterations')} scoring iterations ({pe.get('status')}); output error "
          f"{res.fit_time_s:.2f} s")
    print(f"baseline workload: {_baseline():.2f} s")


def friction() -> None:
    """Friction logs (10 s, 1 kHz, generator): a stuck 1 N rig, a 0.2 N rig with the
    default request (linear fit flagged, friction refit) and with friction free.  The
    first friction fit in a process compiles the numba kernels (timed separately)."""
    import numpy as np

    from hldesign.identification.carbody import (
        CarBodyInput,
        simulate,
        simulate_friction_sensitivity,
    )
    from hldesign.rig.generator import RigTruth, generate_log

    t0 = time.perf_counter()
    z = np.zeros(10)
    inp = CarBodyInput(z, z, z, z, 1e-3, 0.9)
    simulate(inp, 10.0, 5.6, 12500.0, 200.0, 0.1)
    simulate_friction_sensitivity(inp, 10.0, 5.6, 12500.0, 200.0, 0.1)
    print(f"{'numba compile of the friction kernels':<42} {time.perf_counter() - t0:6.2f} s")
    free = ("c_secondary", "k_secondary", "loadcell_gain", "friction_secondary")
    for fr in (1.0, 0.2):
        log = generate_log(RigTruth(friction=fr), "vertical", duration=10.0, seed=8)
        _fit(log, f"friction {fr:g} N, default request")
        _fit(log, f"friction {fr:g} N, --free ...,friction_secondary", free=free)


def main() -> None:
    """Generate the log, fit c_secondary, k_secondary, loadcell_gain, print the timings."""
    carbody()
    friction()
    truth = RigParameters.design("vertical", c_secondary=200.0)
    t0 = time.perf_counter()
    log = synthetic_log(truth, "vertical", duration=10.0, seed=1, irregularity_gain=0.06)
    t1 = time.perf_counter()
    print(f"log generation (incl. CasADi model set-up): {t1 - t0:.2f} s "
          f"({log.n_samples} samples)")
    with tempfile.TemporaryDirectory() as cache:
        old = os.environ.get("HLDESIGN_CACHE")
        os.environ["HLDESIGN_CACHE"] = cache
        try:
            ident._CHUNK_FUNCS.clear()
            _fit(log, "ipopt, 1st call (codegen + gcc compile)", model="loop")
            res = _fit(log, "ipopt, 2nd call (library loaded)", model="loop")
            ident._CHUNK_FUNCS.clear()
            _fit(log, "ipopt, 3rd call (from disk cache)", model="loop")
        finally:
            if old is None:
                os.environ.pop("HLDESIGN_CACHE", None)
            else:
                os.environ["HLDESIGN_CACHE"] = old
    _fit(log, "ipopt, CasADi virtual machine", compile=False, model="loop")
    _fit(log, "gauss-newton (numpy), 1st call", solver="gauss-newton", model="loop")
    gn = _fit(log, "gauss-newton (numpy), 2nd call", solver="gauss-newton", model="loop")
    print("goal: < 10 s")
    for n in res.names:
        print(f"  {n:<14} ipopt {res.estimates[n]:.8g} +- {res.stderr[n]:.3g}   "
              f"gauss-newton {gn.estimates[n]:.8g} +- {gn.stderr[n]:.3g}   "
              f"(truth {getattr(truth, n)})")


if __name__ == "__main__":
    main()
