"""Operating envelope of the seed-000 capsule: P(contact per crossing) against speed.

For the ``kisilowski2020`` capsule (24 x 25 m flexible spans, 3 modes per
span, linear magnets, clearances 8 mm vertical / 2 mm lateral) the study
runs the ``envelope`` sweep preset -- 300 to 2000 km/h every 100 km/h on
German low/high-interference and FRA class 3-6 track, ``--realisations``
independent track realisations per point -- through the executor layer
(default: a Dask LocalCluster, one worker per core) into a resumable Zarr
store, then writes

* ``envelope.md`` -- P(contact) with 95 % Clopper-Pearson intervals per
  speed and track, and the maximum admissible speed per track class;
* ``envelope.png`` -- the same as a figure;
* ``envelope.nc`` -- the whole sweep as netCDF.

Usage::

    python studies/operating_envelope.py [--realisations N] [--speeds ...]
        [--tracks ...] [--p-max P] [--output-dir DIR] [--workers N]
        [--executor serial|processes|dask] [--scheduler ADDRESS]

Rerunning resumes the store (``DIR/envelope.zarr``); a different size
(``--realisations``) needs another ``--output-dir``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from hldesign.errors import HLDesignError
from hldesign.sweep import run_sweep
from hldesign.sweep.envelope import admissible_speeds, envelope_figure, envelope_table
from hldesign.sweep.presets import ENVELOPE_SPEEDS, ENVELOPE_TRACKS, envelope_definition
from hldesign.sweep.store import export_netcdf


def parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--realisations", type=int, default=20,
                   help="track realisations per (speed, track) point (default 20)")
    p.add_argument("--speeds", nargs="+", type=float, default=list(ENVELOPE_SPEEDS),
                   metavar="KMH")
    p.add_argument("--tracks", nargs="+", default=list(ENVELOPE_TRACKS), metavar="NAME")
    p.add_argument("--seed", type=int, default=1000,
                   help="first irregularity seed (default 1000: unseen by the design studies)")
    p.add_argument("--p-max", type=float, default=0.1,
                   help="admissible P(contact per crossing) (default 0.1)")
    p.add_argument("--output-dir", type=Path, default=Path("hldesign-out/envelope"))
    p.add_argument("--executor", choices=("serial", "processes", "dask"), default="dask")
    p.add_argument("--workers", type=int)
    p.add_argument("--scheduler")
    return p.parse_args(argv)


def progress(done, total, rate, eta):
    print(f"envelope: {done}/{total} crossings, {rate:.2f}/s, ETA {eta:.0f} s",
          file=sys.stderr, flush=True)


def main(argv=None) -> int:
    args = parse(argv)
    try:
        d = envelope_definition(realisations=args.realisations, seed=args.seed,
                                speeds_kmh=args.speeds, tracks=args.tracks)
        args.output_dir.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        out = run_sweep(d, args.output_dir / "envelope.zarr", executor=args.executor,
                        workers=args.workers, scheduler=args.scheduler, progress=progress)
        wall = time.perf_counter() - t0
        table = envelope_table(out.dataset, p_max=args.p_max, markdown=True)
        vmax = admissible_speeds(out.dataset, p_max=args.p_max)
        head = (f"# Operating envelope, kisilowski2020\n\n{out.n_tasks} crossings "
                f"({args.realisations} realisations per point, seeds {d.seeds[0]}.."
                f"{d.seeds[-1]}); {out.n_run} run now in {wall:.0f} s, {out.n_failed} "
                f"failed.\n\n")
        (args.output_dir / "envelope.md").write_text(head + table)
        fig = envelope_figure(out.dataset, p_max=args.p_max)
        fig.savefig(args.output_dir / "envelope.png", dpi=130)
        nc = args.output_dir / "envelope.nc"
        nc.unlink(missing_ok=True)
        export_netcdf(out.dataset, nc)
    except HLDesignError as exc:
        print(f"operating_envelope: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("operating_envelope: interrupted (rerun to resume)", file=sys.stderr)
        return 130
    print(table)
    for t in vmax["track"].values:
        print(f"v_max({t}) = {float(vmax.sel(track=t).values[0]):g} km/h")
    print(f"wrote {args.output_dir}/envelope.md, envelope.png, envelope.nc")
    return 0


if __name__ == "__main__":
    sys.exit(main())
