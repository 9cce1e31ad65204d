"""One sweep task: one crossing, reduced to the record stored in the sweep.

:func:`run_task` is the module-level function the executor ships to workers.
Each worker builds (and compiles) a model once per distinct parameter set
and option set (:func:`hldesign.execution.worker_cache`), synthesises each
irregularity once per track and seed, simulates the crossing
(:func:`hldesign.simulation.simulate`) and evaluates it with the analysis
library (:func:`hldesign.analysis.check_clearance`,
:func:`~hldesign.analysis.sperling_wz`,
:func:`~hldesign.analysis.iso2631_weighted_rms`).  Only the record — a few
numbers per magnet and per crossing — travels back.
"""

from __future__ import annotations

import collections
import copy
import hashlib
import json
import time
from dataclasses import dataclass

import numpy as np

from hldesign.analysis import check_clearance, iso2631_weighted_rms, sperling_wz
from hldesign.errors import HLDesignError, ParameterError
from hldesign.execution import worker_cache
from hldesign.model import build_capsule_model
from hldesign.model.eds import RUN_SPEED
from hldesign.parameters import load_parameter_set
from hldesign.parameters.parameter_set import ParameterSet
from hldesign.simulation import kmh, simulate
from hldesign.simulation.batch import LANES
from hldesign.simulation.equilibrium import static_equilibrium
from hldesign.simulation.simulate import default_run
from hldesign.sweep.definition import make_irregularity

__all__ = ["Task", "run_task", "run_tasks", "warm_worker", "build_model", "load_sweep_parameters",
           "parameters_key", "VARIABLES", "STATUS"]

#: Task status codes stored per record.
STATUS = {"pending": 0, "done": 1, "failed": 2}

#: Stored variables: name -> (per magnet?, dtype, unit, description).
VARIABLES = {
    "peak_gap_vertical": (True, "f8", "m", "largest |vertical gap excursion| of the magnet set"),
    "peak_gap_lateral": (True, "f8", "m", "largest |lateral gap excursion| of the magnet set"),
    "margin_vertical": (True, "f8", "%", "100 (1 - peak / vertical clearance)"),
    "margin_lateral": (True, "f8", "%", "100 (1 - peak / lateral clearance)"),
    "contact_vertical": (True, "b1", "1", "vertical gap reached its clearance"),
    "contact_lateral": (True, "b1", "1", "lateral gap reached its clearance"),
    "contact": (False, "b1", "1", "any gap reached its clearance during the crossing"),
    "worst_usage": (False, "f8", "1", "largest peak / clearance over all gaps"),
    "contact_duration": (False, "f8", "s", "longest time one gap spent at its clearance"),
    "sperling_wz_vertical": (False, "f8", "1", "Sperling Wz, car-body centre, vertical "
                             "(r.m.s. form, 0.5-30 Hz)"),
    "sperling_wz_lateral": (False, "f8", "1", "Sperling Wz, car-body centre, lateral"),
    "iso_aw_vertical": (False, "f8", "m/s^2", "ISO 2631-1 Wk-weighted r.m.s., centre, "
                        "vertical"),
    "iso_aw_lateral": (False, "f8", "m/s^2", "ISO 2631-1 Wd-weighted r.m.s., centre, lateral"),
    "peak_acc_vertical": (False, "f8", "m/s^2", "largest |car-body vertical acceleration|"),
    "peak_acc_lateral": (False, "f8", "m/s^2", "largest |car-body lateral acceleration|"),
    "peak_deflection": (False, "f8", "m", "largest downward mid-span deflection of any span"),
    "dt": (False, "f8", "s", "time step of the crossing"),
    "n_steps": (False, "i8", "1", "time steps of the crossing"),
    "task_seconds": (False, "f8", "s", "wall time of the task (not reproducible)"),
}


@dataclass(frozen=True)
class Task:
    """One crossing of a sweep.

    Attributes
    ----------
    index : int
        Flat index in the grid (C order over speed, track, value, realisation).
    speed_kmh : float
        Speed [km/h].
    track : str
        Irregularity name.
    seed : int
        Irregularity seed.
    parameters : dict
        :meth:`ParameterSet.to_dict` of the parameters with the fixed and varied
        overrides applied (self-contained: workers need no parameter file).
    parameters_key : str
        Hash of ``parameters`` (the worker's cache key).
    model_options : tuple
        ``(("guideway", ...), ("magnets", ...), ("modes", n), ("transverse_modes", n or
        None))``.
    magnets : tuple of str
        Magnet-set names in the store's order.
    distance, dt : float or None
        Run length [m] and time step [s].
    start : str
        ``"track-equilibrium"`` or ``"ideal"``.
    components : int
        Cosines per synthesised track profile.
    """

    index: int
    speed_kmh: float
    track: str
    seed: int
    parameters: dict
    parameters_key: str
    model_options: tuple
    magnets: tuple
    distance: float | None = None
    dt: float | None = None
    start: str = "track-equilibrium"
    components: int = 2000


def parameters_key(ps) -> str:
    """Hash of a parameter set's values (identifies the model a task needs)."""
    text = json.dumps(ps.to_dict(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _parameter_set(task: Task):
    def load():
        raw = copy.deepcopy(task.parameters)
        return ParameterSet.from_dict(raw, source=str(raw.get("meta", {}).get("source", "sweep")))

    return worker_cache(("sweep-parameters", task.parameters_key), load)


def _model(task: Task, guideway: str | None = None):
    key = ("sweep-model", task.parameters_key, task.model_options, guideway)
    return worker_cache(key, lambda: build_model(_parameter_set(task), task.model_options,
                                                 guideway))


def build_model(ps, options: tuple, guideway: str | None = None):
    """Build the capsule model of ``ps`` with ``options`` (no caching)."""
    opts = dict(options)
    return build_capsule_model(ps, layout="3d", guideway=guideway or opts["guideway"],
                               magnets=opts["magnets"], modes_per_span=opts["modes"],
                               transverse_modes_per_span=opts.get("transverse_modes"))


def _initial_state(task: Task, model):
    """Vehicle at rest on the irregular track at the start position, beam undeformed.

    The same state as :func:`hldesign.study.clearance.initial_state`, with the
    rigid-guideway model built once per worker.
    """
    if task.start == "ideal":
        return None
    irr = _irregularity(task)
    rigid = _model(task, guideway="rigid")
    # an SC-EDS model's zero state is the equilibrium at run.speed, which simulate() sets to
    # the task's speed: the start is solved at it (the circuits see the track at that speed)
    speed = {RUN_SPEED: kmh(task.speed_kmh)} if RUN_SPEED in rigid.parameter_names else None

    def solve():
        xr, _ = static_equilibrium(rigid, float(default_run(model)[0]), parameters=speed,
                                   irregularity=irr)
        x0 = np.zeros(model.nx)
        index = {n: i for i, n in enumerate(model.state_names)}
        for n, v in zip(rigid.state_names, xr):
            x0[index[n]] = v
        return x0

    key = ("sweep-x0", task.parameters_key, task.model_options, task.track, task.seed,
           task.components, speed and speed[RUN_SPEED])
    return _STARTS.get(key, solve)


class _LRU:
    """A small per-process cache for cheap-to-rebuild objects (tracks, start states).

    Kept apart from :func:`~hldesign.execution.worker_cache` so that thousands of
    realisations never evict the compiled models.
    """

    def __init__(self, size: int):
        self.size = size
        self.data: collections.OrderedDict = collections.OrderedDict()

    def get(self, key, factory):
        if key in self.data:
            self.data.move_to_end(key)
            return self.data[key]
        value = self.data[key] = factory()
        while len(self.data) > self.size:
            self.data.popitem(last=False)
        return value


_TRACKS = _LRU(16)
_STARTS = _LRU(64)


def _irregularity(task: Task):
    key = (task.track, task.seed, task.components)
    return _TRACKS.get(key, lambda: make_irregularity(task.track, task.seed,
                                                      n_components=task.components))


def _clearance(result, magnets) -> dict:
    md = result.metadata
    lim_v = md["parameters"].get("magnets.vertical_clearance",
                                 (md.get("structural") or {}).get("magnets.vertical_clearance"))
    lim_l = md["parameters"].get("magnets.lateral_clearance",
                                 (md.get("structural") or {}).get("magnets.lateral_clearance"))
    exc, lim = {}, {}
    for m in magnets:
        for d, limit in (("vertical", lim_v), ("lateral", lim_l)):
            name = f"gap_{d}_{m}"
            if name not in result.channels:
                raise ParameterError(f"the crossing has no channel {name!r}")
            exc[name], lim[name] = result.channels[name], limit
    rep = check_clearance(result.t, exc, lim)
    out: dict = {}
    for d in ("vertical", "lateral"):
        ch = [rep.channels[f"gap_{d}_{m}"] for m in magnets]
        out[f"peak_gap_{d}"] = np.array([c.peak for c in ch])
        out[f"margin_{d}"] = np.array([c.margin_percent for c in ch])
        out[f"contact_{d}"] = np.array([c.contact for c in ch])
    out["contact"] = rep.any_contact
    out["worst_usage"] = rep.worst.usage
    out["contact_duration"] = max(c.contact_duration for c in rep.channels.values())
    return out


def _comfort(result) -> dict:
    dt = result.dt
    z, y = result["acc_carbody_vertical"], result["acc_carbody_lateral"]
    return {
        "sperling_wz_vertical": float(sperling_wz(z, dt, "vertical", method="rms")),
        "sperling_wz_lateral": float(sperling_wz(y, dt, "lateral", method="rms")),
        "iso_aw_vertical": float(iso2631_weighted_rms(z, dt, "Wk")),
        "iso_aw_lateral": float(iso2631_weighted_rms(y, dt, "Wd")),
        "peak_acc_vertical": float(np.max(np.abs(z))),
        "peak_acc_lateral": float(np.max(np.abs(y))),
    }


def run_task(task: Task) -> dict:
    """Simulate one crossing and reduce it to its record.

    Returns
    -------
    dict
        ``{"index", "status", "error", "values"}``; ``values`` maps every name
        of :data:`VARIABLES` to a number (per-magnet ones to an array in the
        order of ``task.magnets``).  A crossing the solver cannot complete
        (an :class:`~hldesign.errors.HLDesignError`, e.g. a blow-up) gives
        ``status = STATUS["failed"]``, NaN values and the one-line message.
    """
    t0 = time.perf_counter()
    model = _model(task)
    try:
        irr = _irregularity(task)
        x0 = _initial_state(task, model)
        res = simulate(model, kmh(task.speed_kmh), irr, distance=task.distance, dt=task.dt,
                       x0=x0, seed=task.seed)
        values = _clearance(res, task.magnets) | _comfort(res)
    except HLDesignError as exc:
        return _failed(task, exc, time.perf_counter() - t0)
    return _record(task, res, values, time.perf_counter() - t0)


def _failed(task: Task, exc, seconds: float) -> dict:
    """The record of a crossing that failed: NaN values and the one-line message."""
    values = {k: (np.full(len(task.magnets), np.nan) if per else np.nan)
              for k, (per, *_rest) in VARIABLES.items()}
    values.update(task_seconds=seconds, n_steps=-1)
    return {"index": task.index, "status": STATUS["failed"], "error": str(exc),
            "values": values}


def _record(task: Task, res, values: dict, seconds: float) -> dict:
    """The record of a finished crossing (``values``: its clearance and comfort)."""
    peak = res.span_peak_deflection
    values["peak_deflection"] = float(np.max(peak)) if peak is not None else np.nan
    values["dt"] = float(res.metadata["dt_s"])
    values["n_steps"] = int(res.metadata["n_steps"])
    values["task_seconds"] = seconds
    return {"index": task.index, "status": STATUS["done"], "error": None, "values": values}


def run_tasks(tasks: list) -> list:
    """:func:`run_task` of every task, the crossings of one model, speed, run and step
    batched (:func:`~hldesign.simulation.batch.simulate_batch`: the same records).

    Marked ``batched``: an executor hands it a whole batch of tasks at once.  A group
    with a failing crossing runs again one task at a time (each failure its own record).

    Returns
    -------
    list of dict
        The records, in the order of ``tasks`` (``task_seconds``: the group's time shared).
    """
    groups: dict = {}
    for i, t in enumerate(tasks):
        key = (t.parameters_key, t.model_options, t.speed_kmh, t.distance, t.dt, t.start)
        groups.setdefault(key, []).append(i)
    out: list = [None] * len(tasks)
    for idx in groups.values():
        for i, rec in zip(idx, _run_group([tasks[i] for i in idx])):
            out[i] = rec
    return out


run_tasks.batched = True
run_tasks.batch_items = LANES  # the serial executor's group size


def _run_group(tasks: list) -> list:
    """Records of tasks that differ only in their track and seed (one batch)."""
    from hldesign.simulation.batch import simulate_batch

    if len(tasks) < 2:
        return [run_task(t) for t in tasks]
    t0 = time.perf_counter()
    task = tasks[0]
    model = _model(task)
    try:
        irrs = [_irregularity(t) for t in tasks]
        starts = [_initial_state(t, model) for t in tasks]
        runs = simulate_batch(model, kmh(task.speed_kmh), irrs, distance=task.distance,
                              dt=task.dt, x0=starts, seeds=[t.seed for t in tasks])
        values = [_clearance(r, t.magnets) | _comfort(r) for r, t in zip(runs, tasks)]
    except HLDesignError:
        return [run_task(t) for t in tasks]
    share = (time.perf_counter() - t0) / len(tasks)
    return [_record(t, r, v, share) for t, r, v in zip(tasks, runs, values)]


def warm_worker(task: Task) -> None:
    """Warm a worker for a sweep: the crossing of ``task`` run, its record dropped.

    Imports the simulation and analysis code, builds the model into
    :func:`~hldesign.execution.worker_cache`, compiles it or reads it from the compile
    cache, and runs one crossing (the first-call costs of the fused kernel and the
    analysis), so that the worker's first real task runs at the warm rate.  The
    record is computed again when the task itself runs (the same numbers).  The crossing
    runs twice as two lanes of the batch kernel (:func:`run_tasks`), which loads (or
    compiles) that kernel too.
    """
    run_tasks([task, task])


def load_sweep_parameters(definition, value: float | None):
    """The parameter set of one point of the varied axis (fixed and varied overrides)."""
    overrides = dict(definition.overrides)
    if value is not None:
        overrides[definition.vary] = float(value)
    return load_parameter_set(definition.parameters, overrides)
