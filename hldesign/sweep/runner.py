"""Run a sweep: budget, store, tasks through the executor, incremental commits, progress.

:func:`run_sweep` is the library entry point behind ``hldesign sweep``::

    from hldesign.sweep import SweepDefinition, run_sweep
    d = SweepDefinition(speeds_kmh=(1000, 2000), tracks=("german-low", "fra-5"),
                        realisations=8)
    out = run_sweep(d, "sweep.zarr", executor="dask")     # LocalCluster, one worker per core
    out.dataset.contact.mean("realisation")

Rerunning with the same definition and store skips every committed task.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hldesign.errors import ParameterError
from hldesign.execution import Executor, check_batch_size, make_executor
from hldesign.interrupts import interruptible
from hldesign.resources import check_memory, format_bytes
from hldesign.simulation import kmh
from hldesign.simulation.schedule import build_schedule, shortest_wavelength, window_slack
from hldesign.simulation.simulate import default_run, versions
from hldesign.simulation.stability import choose_step, spectral_radius
from hldesign.sweep.definition import SweepDefinition, make_irregularity
from hldesign.sweep.store import (
    SweepStore,
    check_disk,
    estimate_store_bytes,
    open_sweep,
    refuse_foreign,
)
from hldesign.sweep.task import (
    STATUS,
    Task,
    build_model,
    load_sweep_parameters,
    parameters_key,
    warm_worker,
)

__all__ = ["SweepOutcome", "run_sweep", "plan_sweep", "SweepPlan"]

log = logging.getLogger(__name__)

#: Bytes per time step per (state + input + 2 outputs + dropped) number in a crossing run
#: on an input schedule (no C compiler), with the analysis temporaries (10 km at 2000
#: km/h, 180 000 steps: such a task added 550 MiB to the RSS, this estimate gives 700 MiB).
_BYTES_PER_NUMBER = 8 * 2.5
#: The same per (2 outputs + dropped) number for the fused compiled kernel (the default
#: with a C compiler; sweep tracks are synthesised spectra, i.e. smooth): the 10 km task
#: traces 134 MiB (RSS +139 MiB), this estimate gives 187 MiB.
_BYTES_PER_NUMBER_FUSED = 8.0


def _task_bytes(model, n_steps: int) -> float:
    """Peak memory [bytes] of one crossing task of ``n_steps`` steps with its analysis."""
    from hldesign.simulation import crossing
    from hldesign.simulation.compiled import have_compiler

    ny, nd = len(model.output_names), 2 * (model.beam.n_coords if model.beam else 0)
    # the fused kernel's estimate only where it will run (a compiler here, not switched off;
    # Dask workers are assumed to be set up like the client)
    if have_compiler() is not None and crossing.enabled():
        return n_steps * (2 * ny + nd + 16) * _BYTES_PER_NUMBER_FUSED
    return n_steps * (model.nx + model.nu + 2 * ny + 16) * _BYTES_PER_NUMBER


@dataclass
class SweepPlan:
    """What a sweep will do, before it does it.

    Attributes
    ----------
    definition : SweepDefinition
        With the varied parameter's values filled in.
    tasks : list of Task
        Every task of the grid, by flat index.
    magnets : tuple of str
        Magnet sets of the model.
    task_bytes : float
        Estimated peak memory of the largest crossing [bytes].
    store_bytes : int
        Estimated store size [bytes].
    steps : int
        Estimated time steps of the longest crossing.
    """

    definition: SweepDefinition
    tasks: list
    magnets: tuple
    task_bytes: float
    store_bytes: int
    steps: int


@dataclass
class SweepOutcome:
    """Result of :func:`run_sweep`.

    Attributes
    ----------
    store : pathlib.Path
        The Zarr store.
    n_tasks, n_run, n_skipped : int
        Tasks in the grid, run now, already committed before.
    n_failed, n_contact : int
        Failed crossings and crossings in contact, over the whole store.
    seconds : float
        Wall time of this run [s].
    errors : list of str
        First messages of failed crossings run now.
    dataset : xarray.Dataset
        The store's content.
    """

    store: Path
    n_tasks: int
    n_run: int
    n_skipped: int
    n_failed: int
    n_contact: int
    seconds: float
    errors: list = field(default_factory=list)
    dataset: object = None


def _estimate_steps(model, definition: SweepDefinition) -> int:
    """Time steps of the slowest crossing (smallest speed sets the duration)."""
    start, dist = default_run(model)
    dist = definition.distance or dist
    v_min, v_max = kmh(min(definition.speeds_kmh)), kmh(max(definition.speeds_kmh))
    if definition.dt is not None:
        return int(math.ceil(dist / v_min / definition.dt))
    p = model.parameter_vector(None)
    steps = 0
    for v in {v_min, v_max}:
        probe = build_schedule(model, v, 1e-12, 1, start + 0.5 * dist, None)
        rho = spectral_radius(model, p, probe.u_start[:, 0])
        mode_wl = (2.0 * model.beam.span_length / model.beam.n_modes
                   if model.beam is not None else None)
        irr = make_irregularity(definition.tracks[0], 0, n_components=definition.components)
        dt = choose_step(rho, v, shortest_wavelength(irr), mode_wl,
                         max_travel=window_slack(model) if model.beam is not None else None)
        steps = max(steps, int(math.ceil(dist / v / dt)))
    return steps


def plan_sweep(definition: SweepDefinition) -> SweepPlan:
    """Fill in defaults, build every task and estimate memory and store size.

    Raises
    ------
    ParameterError
        Unknown parameter names or values (from the parameter set), or a model
        without gap channels.
    """
    d = definition.validated()
    if d.values is None:
        base = load_sweep_parameters(d, None)
        if d.vary not in base:
            raise ParameterError(f"{d.source}: parameter set {base.name!r} has no "
                                 f"{d.vary}; give values for it ([vary] / --vary)")
        d = d.with_values([base[d.vary]])
    options = (("guideway", d.guideway), ("magnets", d.magnets), ("modes", d.modes),
               ("transverse_modes", d.transverse_modes))
    per_value = []
    steps, task_bytes, magnets = 0, 0.0, None
    for value in d.values:
        ps = load_sweep_parameters(d, value)
        model = build_model(ps, options)
        mags = tuple(n[len("gap_vertical_"):] for n in model.output_names
                     if n.startswith("gap_vertical_"))
        if not mags:
            raise ParameterError(f"model {model.name!r} has no gap_vertical_* outputs")
        magnets = magnets or mags
        n = _estimate_steps(model, d)
        steps = max(steps, n)
        task_bytes = max(task_bytes, _task_bytes(model, n))
        per_value.append((ps.to_dict(), parameters_key(ps)))
    tasks = []
    for flat in range(d.n_tasks):
        i, j, k, r = np.unravel_index(flat, d.shape)
        raw, key = per_value[k]
        tasks.append(Task(index=int(flat), speed_kmh=d.speeds_kmh[i], track=d.tracks[j],
                          seed=d.seeds[r], parameters=raw, parameters_key=key,
                          model_options=options, magnets=magnets, distance=d.distance,
                          dt=d.dt, start=d.start, components=d.components))
    return SweepPlan(definition=d, tasks=tasks, magnets=magnets, task_bytes=task_bytes,
                     store_bytes=estimate_store_bytes(d, len(magnets)), steps=steps)


def _order(tasks: list) -> list:
    """Tasks sharing a model, track and seed next to each other (worker caches hit)."""
    return sorted(tasks, key=lambda t: (t.parameters_key, t.track, t.seed, t.speed_kmh))


class _Progress:
    """Done / total, throughput and ETA, at most once per ``every`` seconds."""

    def __init__(self, total: int, callback, every: float = 1.0):
        self.total, self.callback, self.every = total, callback, every
        self.t0 = self.last = time.perf_counter()
        self.done = 0
        self.shown = -1

    def step(self, final: bool = False) -> None:
        if not final:
            self.done += 1
        now = time.perf_counter()
        if self.callback is None or (not final and now - self.last < self.every
                                     and self.done < self.total):
            return
        if final and self.shown == self.done:
            return
        self.last, self.shown = now, self.done
        rate = self.done / max(now - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        self.callback(self.done, self.total, rate, eta)


def run_sweep(definition: SweepDefinition, store, executor: str | Executor = "serial",
              workers: int | None = None, scheduler: str | None = None,
              progress=None, force: bool = False, flush_every: int = 64,
              flush_seconds: float = 2.0, on_record=None, plan: SweepPlan | None = None,
              batch_size: int | str | None = None, warm: bool = True) -> SweepOutcome:
    """Run (or resume) a sweep into a Zarr store.

    Parameters
    ----------
    definition : SweepDefinition
        The grid and run options.
    store : path
        Zarr store (a folder; created if absent, resumed if it holds this sweep).
    executor : {"serial", "processes", "dask"} or Executor
        Where the crossings run (see :func:`hldesign.execution.make_executor`).
    workers : int, optional
        Local worker processes (default one per core).
    scheduler : str, optional
        Address of a running Dask scheduler.
    progress : callable, optional
        ``progress(done, total, crossings_per_s, eta_s)`` about once a second.
    force : bool
        Replace a store that holds a different sweep.
    flush_every, flush_seconds : int, float
        Commit finished records after this many records or seconds.
    on_record : callable, optional
        Called with each finished record before it is committed (tests, monitors).
    plan : SweepPlan, optional
        From :func:`plan_sweep` (computed if not given).
    batch_size : int or "auto", optional
        Crossings per worker task (default: the executor's, ``"auto"``: tasks of
        about :data:`hldesign.execution.TARGET_TASK_S`); progress, ``on_record``
        and commits stay per crossing.
    warm : bool
        Warm the workers before the first task (:meth:`~hldesign.execution.Executor.warm`
        with the first pending crossing: imports, the model built and compiled or read
        from the compile cache, once per worker), so no task waits for it; not for the
        serial executor.

    Returns
    -------
    SweepOutcome

    Raises
    ------
    ResourceLimitError
        A crossing times the local workers would exceed the memory limit, or
        the store would not fit on the disk (checked before any work).
    KeyboardInterrupt
        Ctrl-C / SIGTERM: finished records are committed first.
    """
    t0 = time.perf_counter()
    if batch_size is not None:
        check_batch_size(batch_size)
    plan = plan or plan_sweep(definition)
    d = plan.definition
    if executor == "serial" or scheduler is not None:
        n_local = 1     # one crossing here, or each on its own (remote) worker
    elif isinstance(executor, Executor):
        n_local = executor.workers
    else:
        n_local = workers or os.cpu_count() or 1
    check_memory(plan.task_bytes * n_local,
                 f"{n_local} concurrent crossing(s) of up to {plan.steps} steps",
                 "use a shorter distance, a larger dt or fewer --workers")
    check_disk(Path(store), plan.store_bytes)
    refuse_foreign(store)   # before any worker starts; --force never replaces a foreign folder
    log.info("sweep %s: %d tasks, store ~%s, ~%s per crossing", d.name, d.n_tasks,
             format_bytes(plan.store_bytes), format_bytes(plan.task_bytes))
    errors: list = []
    ex = None
    if _may_have_pending(Path(store), d):
        # connect / start workers before the store is created: an unreachable
        # scheduler leaves nothing behind
        ex = make_executor(executor, workers=workers, scheduler=scheduler)
    try:
        with SweepStore.create_or_resume(store, d, plan.magnets, versions(),
                                         force=force) as st:
            todo = _order([plan.tasks[i] for i in st.pending()])
            if todo and ex is None:
                ex = make_executor(executor, workers=workers, scheduler=scheduler)
            if todo and warm and ex.kind != "serial":
                ex.warm(warm_worker, todo[0])
            n_run = _execute(st, todo, ex, progress, (flush_every, flush_seconds), on_record,
                             errors, batch_size)
    finally:
        if ex is not None and not isinstance(executor, Executor):
            ex.close()
    ds = open_sweep(store)
    status = ds["status"].values
    contact = ds["contact"].values & (status == STATUS["done"])
    return SweepOutcome(store=Path(store), n_tasks=d.n_tasks, n_run=n_run,
                        n_skipped=d.n_tasks - len(todo),
                        n_failed=int(np.sum(status == STATUS["failed"])),
                        n_contact=int(np.sum(contact)), seconds=time.perf_counter() - t0,
                        errors=errors, dataset=ds)


def _may_have_pending(path: Path, d: SweepDefinition) -> bool:
    """False only for a store that holds this sweep with every task committed."""
    import zarr

    try:
        group = zarr.open_group(str(path), mode="r")
        if group.attrs.get("fingerprint") != d.fingerprint():
            return True
        return bool(np.any(np.asarray(group["status"][...]) == STATUS["pending"]))
    except Exception:  # noqa: BLE001 - no store (yet), or not a sweep store: decided later
        return True


def _execute(st: SweepStore, todo: list, ex: Executor, progress, flush: tuple,
             on_record, errors: list, batch_size) -> int:
    """Run ``todo`` through the executor, committing records in batches.

    ``flush`` is ``(records, seconds)``: commit after this many records or seconds.
    """
    if not todo:
        return 0
    flush_every, flush_seconds = flush
    from hldesign.sweep.task import run_tasks

    meter = _Progress(len(todo), progress)
    buffer: list = []
    seen: set = set()
    last = time.perf_counter()
    try:
        with interruptible():
            for _, rec in ex.as_completed(run_tasks, todo, batch_size=batch_size):
                if rec["index"] in seen:        # never twice (defensive)
                    continue
                seen.add(rec["index"])
                if rec["status"] == STATUS["failed"] and len(errors) < 10:
                    errors.append(rec["error"])
                if on_record is not None:
                    on_record(rec)
                buffer.append(rec)
                meter.step()
                if len(buffer) >= flush_every or time.perf_counter() - last > flush_seconds:
                    st.commit(buffer)
                    buffer, last = [], time.perf_counter()
    finally:
        # records in the buffer are complete: commit them, also on an interrupt
        st.commit(buffer)
    meter.step(final=True)
    return len(seen)
