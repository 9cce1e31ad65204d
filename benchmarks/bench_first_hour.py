"""The first-hour figures of issue 23, each measured in a fresh process.

Targets: ``hldesign --help`` and ``hldesign --version`` under 0.3 s of CPU; the first
``simulate()`` of a fresh process with a warm compile cache under 1 s.

Rows (the minimum over ``--repeats`` fresh processes; the machine is shared):

* ``python -c pass``: the interpreter alone (the floor of every row).
* ``hldesign --version`` / ``--help``: CPU (user + system) of the whole process.
* ``hldesign <command> --help``: the same, with that command's module imported.
* ``first simulate(), warm cache``: the ``simulate()`` call alone (CPU, judged against
  the target, and wall, which on a shared machine includes the other jobs) in a
  fresh process whose compile cache holds the model (a first run warms it): the
  default crossing, kisilowski2020 3-D, flexible 24 x 25 m guideway, 3 modes, German
  low-interference track, 2000 km/h.  Also the imports before it and the process.
* ``hldesign simulate --speeds 2000``: the whole command, CPU of the process.

Usage::

    PYTHONPATH=. python benchmarks/bench_first_hour.py [--repeats 3]

Exit code 0 when both targets are met.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
HELP_CPU_TARGET_S = 0.3
FIRST_SIMULATE_TARGET_S = 1.0

_FIRST_SIMULATE = """
import json, time
t0 = time.perf_counter(); c0 = time.process_time()
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate
t1 = time.perf_counter(); c1 = time.process_time()
model = build_capsule_model(load_parameter_set("kisilowski2020"), layout="3d",
                            guideway="flexible", modes_per_span=3)
track = TrackIrregularity.from_psd("low", seed=1)
t2 = time.perf_counter(); c2 = time.process_time()
res = simulate(model, kmh(2000), track)
t3 = time.perf_counter(); c3 = time.process_time()
print(json.dumps({"imports_wall": t1 - t0, "imports_cpu": c1 - c0, "build_wall": t2 - t1,
                  "simulate_wall": t3 - t2, "simulate_cpu": c3 - c2,
                  "backend": res.metadata["backend"], "steps": res.metadata["n_steps"]}))
"""


def cpu_of(args) -> tuple[float, str]:
    """CPU seconds (user + system) of ``python args`` in a fresh process, and its stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([sys.executable, *args], cwd=ROOT, env=ENV, capture_output=True,
                       text=True, timeout=600)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(args)}: exit code {p.returncode}: {p.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, p.stdout


def main() -> int:
    """Measure and print the first-hour figures; 0 when the targets are met."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="fresh processes per row")
    ap.add_argument("--no-commands", action="store_true",
                    help="skip the per-command --help rows and the simulate command")
    a = ap.parse_args()
    n = max(1, a.repeats)
    rows = []

    def row(name, args, target=None):
        best = min(cpu_of(args)[0] for _ in range(n))
        rows.append((name, best, None, target))
        return best

    row("python -c pass", ["-c", "pass"])
    ok = row("hldesign --version", ["-m", "hldesign", "--version"], HELP_CPU_TARGET_S) \
        < HELP_CPU_TARGET_S
    ok &= row("hldesign --help", ["-m", "hldesign", "--help"], HELP_CPU_TARGET_S) \
        < HELP_CPU_TARGET_S
    if not a.no_commands:
        for cmd in ("simulate", "study", "linear", "tune", "rig", "identify", "sweep"):
            row(f"hldesign {cmd} --help", ["-m", "hldesign", cmd, "--help"])
    cpu_of(["-c", _FIRST_SIMULATE])   # warm the compile cache (a no-op when it is warm)
    runs = []
    for _ in range(n):
        cpu, out = cpu_of(["-c", _FIRST_SIMULATE])
        runs.append(dict(json.loads(out.strip().splitlines()[-1]), process_cpu=cpu))
    best = min(runs, key=lambda r: r["simulate_wall"])
    rows.append(("first simulate(), warm cache: the call", best["simulate_cpu"],
                 best["simulate_wall"], FIRST_SIMULATE_TARGET_S))
    rows.append(("  imports before it", best["imports_cpu"], best["imports_wall"], None))
    rows.append(("  the whole process", min(r["process_cpu"] for r in runs), None, None))
    # judged on CPU: on a shared machine the wall time measures the other jobs too
    ok &= best["simulate_cpu"] < FIRST_SIMULATE_TARGET_S
    if not a.no_commands:
        row("hldesign simulate --speeds 2000 (whole)",
            ["-m", "hldesign", "simulate", "--speeds", "2000", "--no-fail-on-contact",
             "--quiet"])
    load = os.getloadavg()[0]
    print(f"first-hour figures, fresh processes, minimum of {n} (backend {best['backend']}, "
          f"{best['steps']} steps; load average {load:.1f} on {os.cpu_count()} cores: the "
          "targets are judged on CPU time)")
    print(f"{'row':<44} {'CPU [s]':>8} {'wall [s]':>9} {'target':>8}")
    for name, cpu, wall, target in rows:
        w = f"{wall:9.3f}" if wall is not None else f"{'':9}"
        t = f"< {target:g}" if target is not None else ""
        print(f"{name:<44} {cpu:8.3f} {w} {t:>8}")
    print("targets met" if ok else "a target is missed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
