"""Notebook views of results, models and parameter sets (issue 25, item 1): concise reprs,
``to_xarray()`` that round-trips through netCDF, ``plot()`` with the clearance lines, and
the top-level names."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import hldesign
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate


@pytest.fixture(scope="module")
def run():
    model = build_capsule_model("kisilowski2020", layout="vertical", guideway="flexible",
                                modes_per_span=2)
    track = TrackIrregularity.from_psd("low", seed=3)
    return simulate(model, kmh(1000), track, distance=200.0)


def test_repr_is_one_short_line_with_the_worst_gap_against_the_seed_clearance(run):
    text = repr(run)
    assert "\n" not in text and len(text) < 300
    assert "array(" not in text
    assert "1000 km/h" in text and run.metadata["model"] in text
    # the clearance is the seed's 8 mm (docs/design-brief.md), not a number the view invents
    assert "of 8 mm" in text
    html = run._repr_html_()
    assert html.startswith("<b>SimulationResult</b>") and "worst gap" in html


def test_to_xarray_carries_units_long_names_and_the_motion(run):
    ds = run.to_xarray()
    gap = ds["gap_vertical_front"]
    assert gap.dims == ("time",)
    assert gap.attrs["units"] == "m"
    assert "vertical air-gap excursion" in gap.attrs["long_name"]
    np.testing.assert_array_equal(gap.values, run["gap_vertical_front"])
    # constant speed: the distance coordinate grows as v t
    v = run.metadata["speed_m_s"]
    d = ds["distance"].values
    np.testing.assert_allclose(d - d[0], v * (ds["time"].values - ds["time"].values[0]),
                               rtol=1e-12, atol=1e-9)
    assert ds["span_peak_deflection"].dims == ("span",)
    assert ds["span_peak_deflection"].attrs["units"] == "m"


def test_to_xarray_round_trips_through_netcdf(run, tmp_path):
    import json

    import xarray as xr

    ds = run.to_xarray()
    path = tmp_path / "run.nc"
    ds.to_netcdf(path, engine="scipy")
    back = xr.open_dataset(path, engine="scipy").load()
    for name in ("gap_vertical_front", "acc_carbody_vertical", "span_peak_deflection"):
        np.testing.assert_array_equal(back[name].values, ds[name].values)
        assert back[name].attrs["units"] == ds[name].attrs["units"]
    meta = json.loads(back.attrs["metadata"])
    assert meta["parameters"] == run.metadata["parameters"]
    assert meta["seed"] == run.metadata["seed"]


def test_peaks_record_becomes_scalar_statistics():
    model = build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid")
    res = simulate(model, kmh(1000), TrackIrregularity.from_psd("low", seed=1), distance=150.0,
                   record="peaks")
    ds = res.to_xarray()
    name = "gap_vertical_front_abs_max"
    assert ds[name].dims == () and ds[name].attrs["units"] == "m"
    assert float(ds[name]) == pytest.approx(res.peak("gap_vertical_front"), rel=0)
    assert "SimulationResult(" in repr(res)


def test_plot_draws_the_gaps_in_mm_with_the_clearance_lines(run):
    from hldesign.plotting import style

    fig = run.plot()
    ax = fig.axes[0]
    assert "[mm]" in ax.get_ylabel()
    limits = sorted(line.get_ydata()[0] for line in style.limit_lines(ax))
    clearance_mm = 1e3 * load_parameter_set("kisilowski2020")["magnets.vertical_clearance"]
    assert limits == pytest.approx([-clearance_mm, clearance_mm])
    traces = [line for line in ax.lines if line.get_gid() != "limit"]
    peak_mm = max(np.max(np.abs(line.get_ydata())) for line in traces)
    worst = max(run.peak(n) for n in run.channels if n.startswith("gap_vertical_"))
    assert peak_mm == pytest.approx(1e3 * worst)
    fig2 = run.plot("acc_carbody_vertical", x="distance")
    assert fig2.axes[0].get_xlabel().startswith("distance")
    with pytest.raises(KeyError, match="no channel"):
        run.plot("no_such_channel")
    with pytest.raises(hldesign.errors.HLDesignError, match="x = 'speed'"):
        run.plot(x="speed")


def test_plot_is_in_the_project_figure_style(run, tmp_path):
    import matplotlib

    from hldesign.plotting import style

    before = dict(matplotlib.rcParams)
    fig = run.plot()
    assert style.missing_units(fig) == []
    ax = fig.axes[0]
    traces = [line for line in ax.lines if line.get_gid() != "limit"]
    # every trace distinguishable (colour or line style), none hidden under another's style
    looks = {(line.get_color(), line.get_linestyle()) for line in traces}
    assert len(looks) == len(traces) >= 2
    # the legend sits outside the data (right of the axes), and names the clearance
    legend = ax.get_legend()
    assert legend is not None
    fig.canvas.draw()
    assert legend.get_window_extent().x0 >= ax.get_window_extent().x1
    assert any("clearance" in t.get_text() and "mm" in t.get_text() for t in legend.get_texts())
    # the style's fonts are in force for this figure only, not left in the user's rcParams
    assert ax.title.get_fontsize() == style.FONT["title"]
    assert {k: matplotlib.rcParams[k] for k in style.RC if k in before} == \
        {k: before[k] for k in style.RC if k in before}
    for fmt, magic in (("svg", b"<?xml"), ("pdf", b"%PDF")):
        path = style.save_figure(fig, tmp_path / f"run.{fmt}")
        assert path.read_bytes()[:5].startswith(magic[:4])


def test_model_and_parameter_set_reprs_are_concise():
    model = build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid")
    text = repr(model)
    assert "SX(" not in text and len(text) < 400 and f"states={model.nx}" in text
    ps = load_parameter_set("kisilowski2020")
    assert repr(ps).startswith("ParameterSet('kisilowski2020'") and len(repr(ps)) < 300
    assert "vertical_clearance" in ps._repr_html_()


def test_top_level_names_resolve_lazily_and_are_documented():
    for name in hldesign.__all__:
        obj = getattr(hldesign, name)
        if name != "__version__":
            assert obj.__doc__ and obj.__doc__.strip(), name
    assert hldesign.simulate is simulate
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        hldesign.nope  # noqa: B018
    # importing the package alone imports none of the heavy libraries
    code = ("import sys, hldesign; heavy = [m for m in ('casadi', 'numpy', 'matplotlib', "
            "'scipy', 'xarray') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
