"""Wall time of the README main job (`hldesign study clearance`), two source trees interleaved.

Usage::

    python benchmarks/bench_study_cli.py OLD_TREE NEW_TREE [REPEATS]

Each repeat runs the study once from each tree (warm compile cache, fresh output
directory) and prints wall and CPU (user + sys) times; load changes on a shared
machine hit both alike, and the CPU time is the less load-sensitive number.
"""

import os
import subprocess
import sys
import tempfile
import time


def run(tree: str, out: str) -> tuple[float, float]:
    """(wall, CPU) time [s] of one study run; CPU = user + sys of the child."""
    import resource

    env = dict(os.environ, PYTHONPATH=tree)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    # cwd outside both trees: ``python -m`` puts the working directory first on sys.path
    subprocess.run([sys.executable, "-m", "hldesign.cli", "study", "clearance", "--output-dir",
                    out, "--quiet"], env=env, check=False, capture_output=True,
                   cwd=os.path.dirname(out))
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return time.perf_counter() - t0, cpu


def main() -> None:
    old, new = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    print(os.popen("uptime").read().strip())
    times: dict = {old: [], new: []}
    with tempfile.TemporaryDirectory() as d:
        for tree in (old, new):  # warm-up (compile cache, page cache)
            run(tree, os.path.join(d, f"warm{len(tree)}"))
        for i in range(n):
            for tree in (old, new):
                times[tree].append(run(tree, os.path.join(d, f"{i}-{len(tree)}-{hash(tree)}")))
    for tree, ts in times.items():
        print(f"{tree}: wall " + " ".join(f"{w:.2f}" for w, _ in ts)
              + f" (min {min(w for w, _ in ts):.2f} s); CPU " + " ".join(f"{c:.2f}" for _, c in ts)
              + f" (min {min(c for _, c in ts):.2f} s)")
    print(os.popen("uptime").read().strip())


if __name__ == "__main__":
    main()
