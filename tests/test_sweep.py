"""Sweeps: records equal the study path, serial == LocalCluster bit for bit, killed
workers and interrupts leave only complete records, resume == uninterrupted run, and the
envelope statistics (Clopper-Pearson, admissible speed)."""

from __future__ import annotations

import json
import math
import os
import signal
import textwrap

import numpy as np
import pytest
import xarray as xr
from scipy.stats import binom

from hldesign.errors import OutputExistsError, ParameterError, ResourceLimitError
from hldesign.execution import make_executor
from hldesign.sweep import SweepDefinition, load_sweep_file, open_sweep, plan_sweep, run_sweep
from hldesign.sweep.envelope import (
    admissible_speeds,
    clopper_pearson,
    contact_probability,
    envelope_figure,
    envelope_table,
    min_realisations,
    upper_bound,
)
from hldesign.sweep.task import STATUS, VARIABLES, run_task

#: A small but real sweep: 4 spans, 1 mode per span, 60 m runs, 100-cosine tracks.
SMALL = dict(overrides={"guideway.span_count": 4}, modes=1, components=100, distance=60.0)
REPRODUCIBLE = [v for v in VARIABLES if v != "task_seconds"] + ["status"]


def small(**kw) -> SweepDefinition:
    base = dict(speeds_kmh=(900.0, 1800.0), tracks=("german-low", "fra-5"), realisations=3,
                **SMALL)
    base.update(kw)
    return SweepDefinition(**base).validated()


def assert_same_records(a: xr.Dataset, b: xr.Dataset) -> None:
    for name in REPRODUCIBLE:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small sweep run serially (the bit-for-bit reference)."""
    path = tmp_path_factory.mktemp("ref") / "ref.zarr"
    out = run_sweep(small(), path, executor="serial")
    assert out.n_run == out.n_tasks == 12 and out.n_failed == 0
    return out.dataset


@pytest.fixture(scope="module")
def cluster():
    ex = make_executor("dask", workers=2)
    yield ex
    ex.close()


# -- the record of one crossing -----------------------------------------------------------
def test_record_equals_the_clearance_study_path():
    """A sweep record equals simulate + the study's initial state and clearance report."""
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set
    from hldesign.simulation import kmh, simulate
    from hldesign.study.clearance import initial_state, make_irregularity
    from hldesign.study.summary import clearance_report, evaluate_result

    d = small(speeds_kmh=(1500.0,), tracks=("fra-5",), realisations=1, seed=7)
    plan = plan_sweep(d)
    rec = run_task(plan.tasks[0])
    assert rec["status"] == STATUS["done"]
    ps = load_parameter_set("kisilowski2020", {"guideway.span_count": 4})
    model = build_capsule_model(ps, modes_per_span=1)
    irr = make_irregularity("fra-5", 7, n_components=100)
    res = simulate(model, kmh(1500.0), irr, distance=60.0, x0=initial_state(model, irr))
    rep = clearance_report(res)
    v = rec["values"]
    for i, m in enumerate(plan.magnets):
        for dirn in ("vertical", "lateral"):
            c = rep.channels[f"gap_{dirn}_{m}"]
            assert v[f"peak_gap_{dirn}"][i] == c.peak
            assert v[f"contact_{dirn}"][i] == c.contact
            assert v[f"margin_{dirn}"][i] == c.margin_percent
    assert v["contact"] == rep.any_contact
    comfort = evaluate_result(res)["comfort"]["centre"]
    assert v["sperling_wz_vertical"] == comfort["sperling_wz_vertical"]
    assert v["iso_aw_lateral"] == comfort["iso2631_wd_lateral_m_s2"]
    assert v["peak_deflection"] == np.max(res.span_peak_deflection)
    assert v["n_steps"] == res.metadata["n_steps"]


def test_store_layout_and_attributes(reference):
    ds = reference
    assert ds["peak_gap_vertical"].dims == ("speed", "track", "span_length", "realisation",
                                            "magnet")
    assert list(ds["speed"].values) == [900.0, 1800.0]
    assert [str(t) for t in ds["track"].values] == ["german-low", "fra-5"]
    assert list(ds["seed"].values) == [1, 2, 3]
    assert np.all(ds["status"].values == STATUS["done"])
    d = SweepDefinition(**json.loads(ds.attrs["definition"])).validated()
    assert d.fingerprint() == ds.attrs["fingerprint"] == plan_sweep(small()).definition \
        .fingerprint()
    assert "casadi" in ds.attrs["versions"]
    # contact flag is the OR of the per-magnet flags; margins < 0 exactly when in contact
    any_mag = (ds["contact_vertical"] | ds["contact_lateral"]).any("magnet")
    assert np.array_equal(any_mag.values, ds["contact"].values)
    assert np.array_equal((ds["margin_lateral"] <= 0).values, ds["contact_lateral"].values)
    # rougher track, higher speed: larger lateral gaps (physics sanity on every realisation)
    lat = ds["peak_gap_lateral"].max("magnet")
    assert np.all(lat.sel(track="fra-5").values > lat.sel(track="german-low").values)
    assert np.all(lat.sel(speed=1800.0).values > lat.sel(speed=900.0).values)


def test_store_opens_with_plain_xarray_and_carries_cf_names(tmp_path):
    """Consolidated metadata: ``xr.open_zarr`` without arguments, no warning; CF
    ``long_name`` and ``units`` on every variable, so plots label themselves."""
    import warnings

    path = tmp_path / "s.zarr"
    run_sweep(small(speeds_kmh=(900.0,), tracks=("german-low",), realisations=1,
                    values=(25.0,)), path, executor="serial")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = xr.open_zarr(str(path))
    # (zarr 3.1.0 also warns that its string codec is not in the v3 spec: not ours)
    assert not [w for w in caught if "consolidated" in str(w.message).lower()], \
        [str(w.message) for w in caught]
    for name in ("peak_gap_lateral", "contact", "status"):
        assert ds[name].attrs["long_name"], name
    assert ds["peak_gap_lateral"].attrs["units"] == "m"
    assert int(ds["status"].values.min()) == STATUS["done"]   # records are in the store
    assert not [p for p in path.iterdir() if p.name.endswith(".lock")]  # the lock is beside


# -- execution: same numbers everywhere, workers that die, interrupts, resume ----------
@pytest.mark.parametrize("batch", ["auto", 1, 5])
def test_localcluster_of_two_workers_equals_serial_bit_for_bit(reference, cluster, tmp_path,
                                                               batch):
    seen: list = []
    out = run_sweep(small(), tmp_path / "dask.zarr", executor=cluster, batch_size=batch,
                    on_record=lambda rec: seen.append(rec["index"]),
                    progress=lambda done, *_: seen.append(-done), flush_every=2)
    assert out.n_run == 12
    assert sorted(i for i in seen if i >= 0) == list(range(12))
    # progress per crossing, also when crossings travel in batches: the last call says 12
    assert [-i for i in seen if i < 0][-1] == 12
    assert_same_records(out.dataset, reference)


@pytest.mark.parametrize("batch", ["auto", 4])
def test_killed_worker_mid_sweep_loses_nothing_and_duplicates_nothing(reference, tmp_path,
                                                                      batch):
    seen: list = []
    killed: list = []
    with make_executor("dask", workers=2, batch_size=batch) as ex:
        def kill_after_two(rec):
            seen.append(rec["index"])
            if len(seen) == 2 and not killed:
                victim = ex.worker_pids()[0]
                os.kill(victim, signal.SIGKILL)
                killed.append(victim)

        out = run_sweep(small(), tmp_path / "kill.zarr", executor=ex, on_record=kill_after_two,
                        flush_every=1)
    assert killed
    assert sorted(seen) == list(range(12))          # every task exactly once
    assert_same_records(out.dataset, reference)      # no partial or stale record


def test_interrupt_then_resume_equals_uninterrupted(reference, tmp_path):
    path = tmp_path / "resume.zarr"
    calls = []

    def interrupt(rec):
        calls.append(rec["index"])
        if len(calls) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(small(), path, executor="serial", on_record=interrupt, flush_every=3)
    part = open_sweep(path)
    done = part["status"].values == STATUS["done"]
    assert done.sum() == 4          # the 4 finished records, not the interrupted one
    # committed records are complete and right, the rest untouched
    for name in REPRODUCIBLE:
        a, b = part[name].values, reference[name].values
        np.testing.assert_array_equal(a[done], b[done], err_msg=name)
    assert np.all(np.isnan(part["worst_usage"].values[~done]))
    again = run_sweep(small(), path, executor="serial")
    assert (again.n_run, again.n_skipped) == (8, 4)
    assert_same_records(again.dataset, reference)
    third = run_sweep(small(), path, executor="serial")           # idempotent
    assert (third.n_run, third.n_skipped) == (0, 12)
    assert_same_records(third.dataset, reference)


def test_uncommitted_values_without_status_are_recomputed(reference, tmp_path):
    """Values written but status not (a crash between the two steps) count as pending."""
    import zarr

    path = tmp_path / "torn.zarr"
    run_sweep(small(), path, executor="serial")
    g = zarr.open_group(str(path), mode="r+")
    status = g["status"][...]
    status[0, 0, 0, :2] = STATUS["pending"]
    g["status"][...] = status
    wu = g["worst_usage"][...]
    wu[0, 0, 0, :2] = 99.0              # garbage that must not survive
    g["worst_usage"][...] = wu
    out = run_sweep(small(), path, executor="serial")
    assert out.n_run == 2
    assert_same_records(out.dataset, reference)


def test_store_holds_one_sweep(reference, tmp_path):
    path = tmp_path / "one.zarr"
    run_sweep(small(realisations=1), path)
    with pytest.raises(OutputExistsError, match="holds a different sweep.*realisations"):
        run_sweep(small(realisations=2), path)
    out = run_sweep(small(realisations=2), path, force=True)
    assert out.n_run == 8
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "keep.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="not a sweep store"):
        run_sweep(small(realisations=1), tmp_path / "notes")
    assert (tmp_path / "notes" / "keep.txt").read_text() == "mine"


def test_a_second_driver_on_the_same_store_is_refused(tmp_path):
    from hldesign.sweep.store import SweepStore

    d = plan_sweep(small(realisations=1))
    with SweepStore.create_or_resume(tmp_path / "s.zarr", d.definition, d.magnets, {}):
        with pytest.raises(ParameterError, match="another hldesign sweep"):
            run_sweep(small(realisations=1), tmp_path / "s.zarr")


def test_failed_crossing_is_a_complete_record_with_its_message(tmp_path):
    d = small(speeds_kmh=(900.0,), tracks=("none",), realisations=1, dt=0.05)
    out = run_sweep(d, tmp_path / "fail.zarr")
    assert out.n_failed == 1 and "dt" in out.errors[0]
    assert out.dataset["status"].values.item() == STATUS["failed"]
    assert np.isnan(out.dataset["worst_usage"].values.item())


def test_budget_is_checked_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setenv("HLDESIGN_MEMORY_LIMIT", "1M")
    with pytest.raises(ResourceLimitError, match="concurrent crossing"):
        run_sweep(small(), tmp_path / "big.zarr")
    assert not (tmp_path / "big.zarr").exists()


def test_bad_batch_size_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ParameterError, match="batch_size = 0"):
        run_sweep(small(), tmp_path / "b.zarr", batch_size=0)
    assert not (tmp_path / "b.zarr").exists()


def test_span_length_axis_changes_the_guideway(tmp_path):
    d = small(speeds_kmh=(1200.0,), tracks=("none",), realisations=1, distance=None,
              values=(20.0, 30.0), vary="guideway.span_length", start="ideal")
    out = run_sweep(d, tmp_path / "span.zarr")
    ds = out.dataset
    assert list(ds["span_length"].values) == [20.0, 30.0]
    defl = ds["peak_deflection"].values.reshape(-1)
    # a longer span of the same section deflects more (static deflection ~ L^3..L^4)
    assert defl[1] > 2 * defl[0]
    assert ds["n_steps"].values.reshape(-1)[1] > ds["n_steps"].values.reshape(-1)[0]


# -- definitions ----------------------------------------------------------------------------
def test_sweep_file_round_trip(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent("""
        name = "spans"
        speeds = [1000, 2000]
        tracks = ["german-low", "FRA-5"]
        realisations = 4
        seed = 3
        modes = 2
        distance = 120.0
        [vary]
        "guideway.span_length" = [20, 25]
        [set]
        "guideway.span_count" = 6
    """))
    d = load_sweep_file(f)
    assert d.shape == (2, 2, 2, 4) and d.n_tasks == 32
    assert d.tracks == ("german-low", "fra-5") and d.seeds == (3, 4, 5, 6)
    assert d.overrides == {"guideway.span_count": 6.0} and d.vary_dim == "span_length"
    assert SweepDefinition(**d.to_dict()).validated() == d


@pytest.mark.parametrize("text, match", [
    ("speeds = [1000]\ncolour = 1\n", "unknown key 'colour'"),
    ("tracks = ['german-low']\n", "missing key 'speeds'"),
    ("speeds = [1000]\ntracks = ['fra-9']\n", "unknown track 'fra-9'"),
    ("speeds = [1000, -5]\n", r"speeds: -5 must be > 0"),
    ("speeds = [1000, 1000]\n", "repeats a value"),
    ("speeds = [1000]\nrealisations = 0\n", "realisations = 0 must be an integer >= 1"),
    ("speeds = [1000]\n[vary]\n'a.b' = [1]\n'c.d' = [2]\n", "exactly one parameter"),
    ("speeds = [1000]\n[set]\n'guideway.span_count' = 'x'\n", "is not a finite number"),
    ("speeds = [1000\n", "not valid TOML"),
])
def test_bad_sweep_files_name_file_and_field(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=match) as err:
        load_sweep_file(f)
    assert str(f) in str(err.value) and "\n" not in str(err.value)


def test_unknown_parameter_names_are_refused_before_running(tmp_path):
    d = small(overrides={"guideway.span_count": 4, "primary.colour": 1.0})
    with pytest.raises(ParameterError, match="primary.colour"):
        run_sweep(d, tmp_path / "x.zarr")
    assert not (tmp_path / "x.zarr").exists()


# -- the envelope statistics ------------------------------------------------------------------
def _cp_by_bisection(k, n, conf):
    """Independent Clopper-Pearson: invert the binomial tails by bisection."""
    a = 1 - conf

    def solve(f, target):
        lo, hi = 0.0, 1.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if f(mid) > target:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    # P(X >= k | p) increases with p: solve in q = 1 - p, where it decreases
    lower = 0.0 if k == 0 else 1 - solve(lambda q: binom.sf(k - 1, n, 1 - q), a / 2)
    upper = 1.0 if k == n else solve(lambda p: binom.cdf(k, n, p), a / 2)
    return lower, upper


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (1, 50), (17, 40)])
def test_clopper_pearson_matches_binomial_tail_inversion(k, n):
    lo, hi = clopper_pearson(k, n, 0.95)
    lo2, hi2 = _cp_by_bisection(k, n, 0.95)
    assert lo == pytest.approx(lo2, abs=1e-9) and hi == pytest.approx(hi2, abs=1e-9)
    if k == 0:
        assert hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-12)
    if k == n:
        assert lo == pytest.approx(0.025 ** (1 / n), rel=1e-12)


def test_clopper_pearson_covers_at_least_its_confidence():
    rng = np.random.default_rng(11)
    for p in (0.05, 0.3, 0.8):
        k = rng.binomial(20, p, size=4000)
        lo, hi = clopper_pearson(k, np.full_like(k, 20), 0.95)
        assert np.mean((lo <= p) & (p <= hi)) >= 0.95


def test_zero_contacts_needed_for_a_probability_bound():
    n = min_realisations(0.1, 0.95)
    assert upper_bound(0, n, 0.95) <= 0.1 < upper_bound(0, n - 1, 0.95)
    assert n == math.ceil(math.log(0.05) / math.log(0.9))


def _synthetic(contacts: dict, n: int = 30):
    """A sweep-shaped dataset: contacts[track] = number in contact at each speed."""
    speeds = [300.0, 600.0, 900.0, 1200.0]
    tracks = list(contacts)
    c = np.zeros((len(speeds), len(tracks), 1, n), dtype=bool)
    for j, t in enumerate(tracks):
        for i, k in enumerate(contacts[t]):
            c[i, j, 0, :k] = True
    dims = ("speed", "track", "span_length", "realisation")
    return xr.Dataset({"contact": (dims, c), "status": (dims, np.ones(c.shape, "i1"))},
                      coords={"speed": speeds, "track": tracks, "span_length": [25.0],
                              "realisation": np.arange(n)})


def test_admissible_speed_is_the_last_speed_before_the_bound_fails():
    ds = _synthetic({"good": [0, 0, 0, 0], "edge": [0, 0, 1, 30], "dip": [0, 5, 0, 0],
                     "bad": [30, 30, 30, 30]})
    v = admissible_speeds(ds, p_max=0.1)
    assert v.sel(track="good").item() == 1200.0          # 0/30: bound 0.095 <= 0.1
    assert v.sel(track="edge").item() == 600.0           # 1/30: bound 0.150 > 0.1
    assert v.sel(track="dip").item() == 300.0            # a failure blocks faster speeds
    assert np.isnan(v.sel(track="bad").item())
    cp = contact_probability(ds)
    assert cp["p"].sel(track="dip", speed=600.0).item() == pytest.approx(5 / 30)
    table = envelope_table(ds, p_max=0.1)
    assert "1200" in table and "< 300" in table
    fig = envelope_figure(ds)
    assert len(fig.axes[0].lines) == 5     # four tracks and the p_max line
