"""Sweeps: many crossings over speed x track x parameter x realisation, on any executor.

* :class:`SweepDefinition` / :func:`load_sweep_file` — the grid (command line or TOML);
* :func:`run_sweep` — runs it through :mod:`hldesign.execution` into a resumable
  Zarr store (:mod:`hldesign.sweep.store`), one atomic record per crossing;
* :func:`open_sweep` — the store as an :class:`xarray.Dataset`;
* :mod:`hldesign.sweep.envelope` — contact probabilities with Clopper–Pearson
  intervals and the maximum admissible speed (operating envelope);
* :mod:`hldesign.sweep.presets` — ready-made sweeps (``envelope``).

See ``docs/sweep.md``.
"""

from hldesign.sweep.definition import TRACK_NAMES, SweepDefinition, load_sweep_file
from hldesign.sweep.runner import SweepOutcome, SweepPlan, plan_sweep, run_sweep
from hldesign.sweep.store import open_sweep
from hldesign.sweep.task import VARIABLES, Task, run_task

__all__ = ["SweepDefinition", "SweepOutcome", "SweepPlan", "TRACK_NAMES", "Task",
           "VARIABLES", "load_sweep_file", "open_sweep", "plan_sweep", "run_sweep",
           "run_task"]
