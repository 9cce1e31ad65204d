"""CPU time of the study figures: an older ``figures.py`` against the current one, one process.

Usage::

    PYTHONPATH=. python benchmarks/bench_figures.py OLD_FIGURES_PY [REPEATS]

Runs the default clearance study once, then writes its 17 figures with the module at
OLD_FIGURES_PY (e.g. main's ``hldesign/study/figures.py``) and with the current
``hldesign.study.figures``, alternately, and prints the process CPU time of each.
"""

import importlib.util
import os
import sys
import tempfile
import time

from hldesign.study import figures as new
from hldesign.study.clearance import run_clearance_study


def load(path):
    spec = importlib.util.spec_from_file_location("old_figures", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main():
    old = load(sys.argv[1])
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    print(os.popen("uptime").read().strip())
    study = run_clearance_study()
    times = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as d:
        for mod, key in ((old, "old"), (new, "new")):  # warm-up (fonts, caches)
            os.makedirs(f"{d}/w{key}")
            mod.plot_study(study, f"{d}/w{key}")
        for i in range(n):
            for mod, key in ((old, "old"), (new, "new")):
                out = f"{d}/{key}{i}"
                os.makedirs(out)
                t0 = time.process_time()
                mod.plot_study(study, out)
                times[key].append(time.process_time() - t0)
    for key, ts in times.items():
        print(f"{key}: " + " ".join(f"{t:.2f}" for t in ts) + f" s CPU (min {min(ts):.2f})")
    print(os.popen("uptime").read().strip())


if __name__ == "__main__":
    main()
