"""Time the generated real-time C steps of the rig controller against the Python step.

``hldesign rig codegen`` C (design rig, vertical; sampled skyhook, and ``--law lqg``:
the similarity-scaled LQG step with coil saturation) compiled with the
README's flags (``cc -O2 -std=c99 -ffp-contract=off``); its harness times 10 000
calls of each step (``--bench``: ``clock_gettime`` around every call, so the times
include the timer's own ~20-30 ns; it also counts the calls over 1 us).  The same
steps as CasADi Functions called from Python (numpy in, DM out: what a Python
controller would pay per tick) are timed the
same way with ``time.perf_counter_ns``.  Mean and worst call (and the median of the
Python calls, which the shared machine's preemptions do not move); the 1 kHz tick is
1 000 000 ns.  The machine is shared: the worst call includes whatever preempted it.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_codegen.py [--calls N] [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from hldesign.rig.active_control import lqg_codegen_steps
from hldesign.rig.actuators import build_active_rig
from hldesign.rig.codegen import generate, step_functions
from hldesign.rig.codegen_c import C_FLAGS, C_SOURCES, HARNESS
from hldesign.rig.from_set import rig_parameters_from_set


def _python_times(step, calls: int):
    args = [np.full(len(v[1]), 1e-3) for v in step.inputs[:-1]] + [step.parameter_values]
    f = step.function
    t = np.empty(calls)
    for k in range(calls):
        t0 = time.perf_counter_ns()
        f(*args)
        t[k] = time.perf_counter_ns() - t0
    return t.mean(), np.median(t), t.max()


def _c_rows(folder: Path, rig, steps, calls: int, repeats: int, cc: str) -> None:
    generate(rig, folder, steps=steps)
    srcs = [str(folder / s) for s in C_SOURCES] + [str(folder / f"{s.name}.c") for s in steps]
    exe = folder / HARNESS
    subprocess.run([cc, *C_FLAGS, "-o", str(exe), *srcs, "-lm"], check=True)
    for _ in range(repeats):
        out = subprocess.run([str(exe), "--bench", str(calls)], check=True,
                             capture_output=True, text=True).stdout
        for line in out.splitlines():
            name, _, mean, _, worst, _, _, _, over = line.split()
            print(f"{name:<8} {'compiled C':<16} {float(mean):>10.1f} {'-':>10} "
                  f"{float(worst):>10.1f} {float(worst) / 1e6:>11.2e}  "
                  f"({over} calls > 1 us)")


def _python_rows(steps, calls: int, repeats: int) -> None:
    for _ in range(repeats):
        for s in steps:
            mean, median, worst = _python_times(s, calls)
            name = s.name.removeprefix("hl_rig_").removesuffix("_step")
            print(f"{name:<8} {'Python/CasADi':<16} {mean:>10.1f} {median:>10.1f} "
                  f"{worst:>10.1f} {worst / 1e6:>11.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cc = shutil.which("cc")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"{args.calls} calls per row, {args.repeats} repeats; tick at 1 kHz = 1e6 ns")
    rig = build_active_rig()
    params = rig_parameters_from_set("krri2021_reduced", "vertical")
    lqg_rig, lqg_steps = lqg_codegen_steps(params)
    sets = [("skyhook", rig, step_functions(rig)), ("lqg", lqg_rig, lqg_steps)]
    print(f"{'step':<8} {'backend':<16} {'mean ns':>10} {'median ns':>10} {'max ns':>10} "
          f"{'max / tick':>11}")
    for law, r, steps in sets:
        print(f"-- law {law}")
        if cc is None:
            print("no system C compiler (cc): C rows skipped")
        else:
            with tempfile.TemporaryDirectory() as tmp:
                _c_rows(Path(tmp), r, steps, args.calls, args.repeats, cc)
        _python_rows(steps, args.calls, args.repeats)


if __name__ == "__main__":
    main()
