"""Warm workers (issue 26, item 4): a warm-up runs once in every worker before its tasks."""

from __future__ import annotations

import os

import pytest

from hldesign.execution import make_executor, worker_cache

_WARMED = {"n": 0}


def warm_up(tag):
    """Count the warm-ups of this process and leave an object in its worker cache."""
    _WARMED["n"] += 1
    worker_cache(("test_warm", tag), lambda: os.getpid())


def probe(_):
    built = []
    value = worker_cache(("test_warm", "model"), lambda: built.append(1) or -1)
    return os.getpid(), _WARMED["n"], value, bool(built)


@pytest.mark.parametrize("kind", ["serial", "processes", "dask"])
def test_warm_runs_once_per_worker_before_the_tasks(kind):
    ex = make_executor(kind, workers=2)
    try:
        seconds = ex.warm(warm_up, "model")
        assert seconds >= 0.0
        out = ex.map(probe, range(24), batch_size=1)
        pids = set(ex.worker_pids())
        for pid, n_warm, value, built in out:
            assert pid in pids
            assert n_warm == 1          # once per process, not per task
            assert value == pid         # the warm-up's object, not built by the task
            assert not built
    finally:
        ex.close()


def test_make_executor_warms_a_new_pool_once():
    ex = make_executor("processes", workers=2, warm=(warm_up, ("model",)))
    try:
        out = ex.map(probe, range(12), batch_size=1)
        assert {o[1] for o in out} == {1} and not any(o[3] for o in out)
    finally:
        ex.close()
