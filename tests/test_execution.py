"""The executor layer: same results everywhere, workers that die, Ctrl-C, bad schedulers."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from hldesign.errors import HLDesignError, ParameterError
from hldesign.execution import (
    MAX_BATCH,
    ExecutionError,
    Executor,
    _Batcher,
    make_executor,
    worker_cache,
)
from hldesign.executors import executor_kinds, register_executor, unregister_executor

_BUILDS = {"n": 0}


def square(x):
    return x * x


def environment(_):
    return os.getpid(), os.environ.get("OPENBLAS_NUM_THREADS"), os.environ.get("OMP_NUM_THREADS")


def cached_build(_):
    def factory():
        _BUILDS["n"] += 1
        return object()

    obj = worker_cache(("test_execution", "model"), factory)
    return os.getpid(), _BUILDS["n"], id(obj)


def die_once(args):
    """Kill this worker process the first time (marker file), then return ``x + 1``."""
    x, marker = args
    if x == 3 and not os.path.exists(marker):
        Path(marker).write_text("died")
        os.kill(os.getpid(), signal.SIGKILL)
    return x + 1


def always_die(x):
    os.kill(os.getpid(), signal.SIGKILL)


def slow_marked(args):
    x, folder = args
    time.sleep(0.3)
    Path(folder, f"{x}.done").write_text("")
    return x


@pytest.fixture(scope="module")
def dask2():
    ex = make_executor("dask", workers=2)
    yield ex
    ex.close()


@pytest.fixture(scope="module")
def procs2():
    ex = make_executor("processes", workers=2)
    yield ex
    ex.close()


def malloc_tuned(_):
    import hldesign.executors.worker

    return os.getpid(), hldesign._malloc._MALLOC_TUNED    # set before the batch ran


@pytest.mark.parametrize("kind, batch", [("serial", "auto"), ("processes", "auto"),
                                         ("processes", 5), ("dask", "auto"), ("dask", 1),
                                         ("dask", 7)])
def test_map_is_ordered_and_equals_the_loop(kind, batch, dask2, procs2):
    ex = {"serial": make_executor("serial"), "processes": procs2, "dask": dask2}[kind]
    items = list(range(-20, 37))
    seen = []
    assert ex.map(square, items, progress=lambda d, n: seen.append((d, n)),
                  batch_size=batch) == [x * x for x in items]
    # progress per item, also when items travel in batches
    assert seen == [(k, len(items)) for k in range(1, len(items) + 1)]
    # as_completed: every index exactly once, with its own value
    pairs = list(ex.as_completed(square, iter(items), batch_size=batch))
    assert sorted(i for i, _ in pairs) == list(range(len(items)))
    assert all(v == items[i] ** 2 for i, v in pairs)


@pytest.mark.parametrize("kind", ["processes", "dask"])
def test_workers_have_one_blas_thread_and_build_once(kind, dask2, procs2):
    ex = {"processes": procs2, "dask": dask2}[kind]
    env = ex.map(environment, range(8))
    assert all(e[1] == "1" and e[2] == "1" for e in env)
    assert {e[0] for e in env} <= set(ex.worker_pids())
    assert os.getpid() not in {e[0] for e in env}
    builds = ex.map(cached_build, range(40))
    per_worker: dict = {}
    for pid, n, ident in builds:
        per_worker.setdefault(pid, set()).add((n, ident))
    # one build per worker process, the same object for every task of that worker
    assert all(len(v) == 1 for v in per_worker.values())


def test_a_batch_runs_on_one_worker(dask2):
    """One batch of all items is one task: every item on the same worker process."""
    pids = dask2.map(environment, range(10), batch_size=10)
    assert len({p for p, *_ in pids}) == 1
    assert {p for p, *_ in pids} <= set(dask2.worker_pids())


def test_automatic_batch_size_follows_the_measured_task_time():
    b = _Batcher(range(10_000), "auto", target_seconds=0.3, workers=2)
    assert b.size() == 1                      # nothing measured yet
    b.record(1, 2.0)                          # a first task that built the model
    assert b.size() == 1
    b.record(1, 0.02)
    b.record(1, 0.02)                         # the median forgets the build
    assert b.size() == 15                     # 0.3 s / 0.02 s
    for _ in range(4):
        b.record(15, 15 * 1e-6)               # much faster tasks: capped
    assert b.size() == MAX_BATCH
    # near the end at most a 1 / (2 workers) share of what is left
    b = _Batcher(list(range(40)), "auto", target_seconds=0.3, workers=2)
    for _ in range(3):
        b.record(10, 0.001)
    sizes = []
    while batch := b.next():
        sizes.append(len(batch))
    assert sum(sizes) == 40 and sizes[:3] == [10, 8, 6] and sizes[-1] == 1
    fixed = _Batcher(range(10), 4, target_seconds=0.3, workers=2)
    assert [[i for i, _ in fixed.next()] for _ in range(4)] == \
        [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9], []]


@pytest.mark.skipif(not hasattr(os, "confstr") or not os.confstr("CS_GNU_LIBC_VERSION"),
                    reason="glibc only")
def test_dask_workers_get_glibc_dynamic_allocation_back(dask2):
    """The nanny's fixed MALLOC_TRIM_THRESHOLD_ is undone in the workers, not here."""
    tuned = dask2.map(malloc_tuned, range(4), batch_size=1)
    assert all(t for _, t in tuned)
    assert os.getpid() not in {p for p, _ in tuned}


@pytest.mark.skipif(not hasattr(os, "confstr") or not os.confstr("CS_GNU_LIBC_VERSION"),
                    reason="glibc only")
def test_process_workers_keep_freed_heap_for_the_next_crossing(procs2):
    """Local process workers set glibc's thresholds too (no nanny variable there): a
    crossing that frees ~15 MB would otherwise fault it back in on the next one."""
    tuned = procs2.map(malloc_tuned, range(4), batch_size=1)
    assert all(t for _, t in tuned)
    assert os.getpid() not in {p for p, _ in tuned}


def test_parent_environment_is_left_alone(procs2):
    assert procs2.workers == 2
    before = os.environ.get("OPENBLAS_NUM_THREADS")
    ex = make_executor("processes", workers=1)
    ex.close()
    assert os.environ.get("OPENBLAS_NUM_THREADS") == before


@pytest.mark.parametrize("kind, batch", [("processes", 1), ("processes", 4), ("dask", 1),
                                         ("dask", 4)])
def test_a_killed_worker_loses_no_task_and_duplicates_none(kind, batch, tmp_path):
    marker = str(tmp_path / "died")
    with make_executor(kind, workers=2, batch_size=batch) as ex:
        pairs = list(ex.as_completed(die_once, [(x, marker) for x in range(12)]))
    assert Path(marker).exists()             # a worker really died mid-run
    assert sorted(i for i, _ in pairs) == list(range(12))
    assert all(v == i + 1 for i, v in pairs)


def test_a_task_that_always_kills_its_worker_ends_in_one_error():
    ex = make_executor("processes", workers=1)
    ex.max_restarts = 1
    with ex, pytest.raises(ExecutionError, match="died 2 times"):
        list(ex.as_completed(always_die, range(3)))


@pytest.mark.parametrize("kind, batch", [("processes", "auto"), ("dask", "auto"), ("dask", 2)])
def test_interrupt_cancels_pending_tasks_and_stops_workers(kind, batch, tmp_path):
    ex = make_executor(kind, workers=2, batch_size=batch)
    pids = ex.worker_pids()
    items = [(x, str(tmp_path)) for x in range(40)]
    with pytest.raises(KeyboardInterrupt):
        with ex:
            for _ in ex.as_completed(slow_marked, items):
                raise KeyboardInterrupt
    ran = len(list(tmp_path.glob("*.done")))
    assert ran < len(items)
    time.sleep(0.5)
    assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != "zombie"
                   for p in pids)
    # nothing keeps running after the interrupt
    time.sleep(0.7)
    assert len(list(tmp_path.glob("*.done"))) == ran


def test_abandon_stops_the_workers_of_a_running_map(tmp_path):
    ex = make_executor("processes", workers=2, batch_size=1)
    pids = ex.worker_pids()
    stream = ex.as_completed(slow_marked, [(x, str(tmp_path)) for x in range(20)])
    next(stream)                         # tasks are running
    t0 = time.monotonic()
    ex.abandon()
    assert time.monotonic() - t0 < 5.0
    time.sleep(0.5)
    assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != "zombie"
                   for p in pids)
    ex.close()                           # a second stop does nothing


def test_unreachable_scheduler_is_one_line_parameter_error():
    with pytest.raises(ParameterError) as err:
        make_executor(scheduler="tcp://127.0.0.1:9", timeout=1.0)
    msg = str(err.value)
    assert "tcp://127.0.0.1:9" in msg and "\n" not in msg
    with pytest.raises(ParameterError, match="cannot reach"):
        make_executor("dask", scheduler="not an address", timeout=1.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"kind": "threads"}, "not one of serial, processes, dask"),
    ({"kind": "processes", "workers": 0}, "positive integer"),
    ({"kind": "processes", "workers": 1.5}, "positive integer"),
    ({"kind": "processes", "scheduler": "tcp://127.0.0.1:9"}, "cannot use a scheduler"),
    ({"kind": "serial", "batch_size": 0}, "batch_size = 0 must be a positive integer"),
    ({"kind": "serial", "batch_size": "big"}, "or 'auto'"),
])
def test_bad_executor_options(kwargs, match):
    with pytest.raises(HLDesignError, match=match):
        make_executor(**kwargs)


def test_batch_options_validated_up_front():
    """A numpy integer is a batch size; a non-finite or non-positive task target is
    refused at construction (it used to fail after the first batch)."""
    from hldesign.execution import check_batch_size
    from hldesign.executors import ProcessExecutor, SerialExecutor

    check_batch_size(np.int64(4))
    for cls in (SerialExecutor, ProcessExecutor):
        for bad in (float("nan"), float("inf"), 0.0, -1.0):
            with pytest.raises(ParameterError, match="target_seconds"):
                cls(1, target_seconds=bad)      # refused before any worker starts


# ---- a backend defined in this file alone (plus its registration line) ------------------
class ThreadExecutor(Executor):
    """Tasks on a thread pool of this process: the whole backend (issue 24, item 4)."""

    kind = "test-threads"

    def __init__(self, workers, **options):
        import concurrent.futures as cf

        super().__init__(workers, **options)
        self.pool = cf.ThreadPoolExecutor(max_workers=self.workers)
        self.submitted = 0

    def submit(self, fn, *args):
        self.submitted += 1
        return self.pool.submit(fn, *args)

    def worker_pids(self):
        return [os.getpid()]

    def _warm_workers(self, fn, args):
        fn(*args)

    def _shutdown(self):
        self.pool.shutdown(wait=True, cancel_futures=True)


@pytest.fixture
def threads():
    register_executor(ThreadExecutor)                   # the registration line
    yield
    unregister_executor(ThreadExecutor.kind)


def test_a_backend_from_a_test_file_runs_maps_and_a_sweep(threads, tmp_path):
    import hldesign.execution
    from hldesign.cli.common import executor_choices

    assert hldesign.execution.EXECUTOR_KINDS[-1] == "test-threads" == executor_choices()[-1]
    warmed = []
    with make_executor("test-threads", workers=3, batch_size=4,
                       warm=(warmed.append, ("up",))) as ex:
        assert isinstance(ex, ThreadExecutor) and warmed == ["up"]
        seen = []
        items = list(range(-10, 31))
        assert ex.map(square, items, progress=lambda d, n: seen.append(d)) == \
            [x * x for x in items]
        assert seen == list(range(1, len(items) + 1))
        # batched by the base class: 41 items in batches of 4
        assert ex.submitted == ex.last_batches.n_batches == 11
        assert ex.last_batches.n_items == len(items)
        with pytest.raises(ZeroDivisionError):       # a task's exception reaches the caller
            ex.map(lambda x: 1 / x, [1, 0, 2])
    assert ex.pool._shutdown                         # close() shut the pool down
    # a sweep through it (one thread: CasADi functions are not shared between threads)
    # gives the serial executor's records bit for bit
    from test_sweep import assert_same_records, small

    from hldesign.sweep import run_sweep

    d = small(realisations=1)
    ref = run_sweep(d, tmp_path / "serial.zarr", executor="serial")
    out = run_sweep(d, tmp_path / "threads.zarr", executor="test-threads", workers=1,
                    batch_size=3)
    assert out.n_run == ref.n_run == 4 and out.n_failed == 0
    assert_same_records(out.dataset, ref.dataset)


def test_the_registry_refuses_what_is_not_a_backend():
    class NoKind(ThreadExecutor):
        pass

    NoKind.kind = None      # set on the class itself, but not a name
    for bad in (int, Executor, NoKind):
        with pytest.raises(ParameterError):
            register_executor(bad)

    class Other(ThreadExecutor):
        kind = "serial"

    with pytest.raises(ParameterError, match="taken by SerialExecutor"):
        register_executor(Other)
    assert executor_kinds() == ("serial", "processes", "dask")


def test_every_cli_executor_option_takes_its_choices_from_the_registry(threads):
    """Built after a registration, every ``--executor`` lists the registered kinds."""
    from _shared import parser_leaves

    from hldesign.cli.main import build_parser

    options = [a for leaf in parser_leaves(build_parser()) for a in leaf._actions
               if "--executor" in a.option_strings]
    assert len(options) >= 3        # tune, sweep, study guideway
    assert all(tuple(a.choices) == executor_kinds() for a in options)
    assert executor_kinds()[-1] == "test-threads"
