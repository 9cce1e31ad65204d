"""Reproduce the seed-000 clearance figure set (Kisilowski & Kowalik 2020, Figs. 6-29).

Runs two cases with the library and writes each to its own directory:

* ``seed-case``: the seed's own MBS assumptions -- rigid guideway, no
  irregularity ("inequalities in the guideway are ignored", section 5).  With
  a smooth rigid track the gaps do not move at all (zero excursion), which is
  what our linear model must give; it is kept as the check of that claim.
* ``flexible-smooth``: flexible spans, no irregularity -- the guideway's own
  excitation (span passing frequency v / L_span and the spans' deflection).
* ``design-case``: the toolkit's default study -- flexible 24 x 25 m spans,
  German low-interference irregularity, seed 1 -- the case the figures of
  ``docs/study.md`` discuss.

Usage::

    .venv/bin/python studies/seed000_clearance.py [OUTPUT_DIR] [--force]

(default ``hldesign-out/seed000``).  Prints which file reproduces which seed figure.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from hldesign.study import clearance_table, run_clearance_study
from hldesign.study.report import write_study

SEED_FIGURES = {
    "gap_levitation": "Figs. 6-7 (1000 km/h), 10-11 (2000 km/h)",
    "gap_guidance": "Figs. 8-9 (1000 km/h), 12-13 (2000 km/h)",
    "capsule_displacement": "Figs. 14-17",
    "capsule_displacement_spectra": "Figs. 18-21",
    "frame_acceleration": "Figs. 22-25",
    "frame_acceleration_spectra": "Figs. 26-29",
}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    force = "--force" in argv
    argv = [a for a in argv if a != "--force"]
    root = Path(argv[0]) if argv else Path("hldesign-out/seed000")
    cases = {
        "seed-case": dict(guideway="rigid", irregularity="none"),
        "flexible-smooth": dict(guideway="flexible", irregularity="none"),
        "design-case": dict(guideway="flexible", irregularity="german-low", seed=1),
    }
    for name, kw in cases.items():
        t0 = time.perf_counter()
        study = run_clearance_study(speeds_kmh=(1000, 2000), **kw,
                                    progress=lambda i, n, s: print(f"  [{i}/{n}] {s}",
                                                                   file=sys.stderr))
        paths = write_study(study, root / name, force=force)
        print(f"== {name}: {kw} ({time.perf_counter() - t0:.1f} s)")
        print(clearance_table(study.summary))
        for v, figs in paths["figures"].items():
            if v == "comparison":
                continue
            for stem, seed_fig in SEED_FIGURES.items():
                if stem in figs:
                    print(f"  seed {seed_fig:<40} {v:g} km/h -> {figs[stem]}")
        print(f"  report: {paths['report']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
