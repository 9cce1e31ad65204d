"""Study figures (issue 25, item 4): every axis labelled with its unit, the clearance
lines on the gap figures, spectra on a logarithmic frequency axis with plain-number
ticks (a 5.92 Hz line reads as 5.92 Hz), readable legends, and SVG / PDF output."""

from __future__ import annotations

import re

import numpy as np
import pytest

from hldesign.study import run_clearance_study
from hldesign.study.figures import plot_study, speed_figures


@pytest.fixture(scope="module")
def study():
    return run_clearance_study(speeds_kmh=(2000,), overrides={"guideway.span_count": 4})


def test_every_axis_has_labels_with_units(study):
    result = next(iter(study.results.values()))
    for stem, fig in speed_figures(result, modes=study.summary.get("vehicle_modes")).items():
        drawn = [ax for ax in fig.axes if ax.get_visible() and (ax.lines or ax.collections)]
        for ax in drawn:
            label = ax.get_ylabel()
            assert re.search(r"\[.+\]", label) or label.endswith("index"), (stem, label)
        xlabels = [ax.get_xlabel() for ax in drawn if ax.get_xlabel()]
        assert xlabels and all(re.search(r"\[.+\]", x) for x in xlabels), (stem, xlabels)


def test_gap_figures_draw_the_clearance(study):
    result = next(iter(study.results.values()))
    figs = speed_figures(result)
    for stem, limit_mm in (("gap_levitation", 8.0), ("gap_guidance", 2.0)):
        ax = figs[stem].axes[0]
        ys = {round(abs(line.get_ydata()[0]), 6) for line in ax.lines
              if len(set(line.get_ydata())) == 1}
        assert limit_mm in ys, (stem, ys)


def test_spectra_are_on_a_log_frequency_axis_with_plain_ticks(study):
    result = next(iter(study.results.values()))
    fig = speed_figures(result)["gap_spectra"]
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    assert "10" in labels and "100" in labels, labels
    assert not any("^" in t or "e" in t for t in labels), labels
    # the first span mode is drawn where it is: 5.92 Hz for 25 m spans (docs/design-brief.md)
    f1 = [line.get_xdata()[0] for line in ax.lines if line.get_label().startswith("span bending")]
    assert f1 and f1[0] == pytest.approx(5.92, abs=0.01)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("air-gap" in t for t in legend) and not any(t.startswith("gap_") for t in legend)
    assert any("frame spacing" in t for t in legend)


@pytest.mark.parametrize("fmt,magic", [("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_svg_and_pdf_output(study, tmp_path, fmt, magic):
    out = plot_study(study, tmp_path, fmt=fmt)
    paths = list(next(iter(out.values())).values())
    assert paths and all(p.suffix == f".{fmt}" for p in paths)
    assert all(p.read_bytes().startswith(magic) for p in paths)
    assert not list(tmp_path.glob("*.png"))


# --------------------------------------------------------------------------
# one figure style (hldesign.plotting.style) across study, tune, linear, sweep, identify
# --------------------------------------------------------------------------
def _limit_values(ax):
    from hldesign.plotting.style import limit_lines

    vals = set()
    for line in limit_lines(ax):
        x, y = line.get_xdata(), line.get_ydata()
        vals.add(round(float(y[0] if len(set(y)) == 1 else x[0]), 9))
    return vals


def test_style_labels_and_limit_lines():
    from hldesign.plotting.style import label, limit_line, limit_lines, missing_units, new_figure

    assert label("gap excursion", "mm") == "gap excursion [mm]"
    assert label("P(contact)", "") == "P(contact) [-]"
    fig, axes = new_figure(3.0)
    ax = axes[0, 0]
    ax.plot([0, 1], [0, 1])
    ax.set_ylabel("gap")
    assert missing_units(fig) and "gap" in missing_units(fig)[0]   # no unit: reported
    ax.set_ylabel(label("gap", "mm"))
    ax.set_xlabel(label("time", "s"))
    assert missing_units(fig) == []
    line = limit_line(ax, 2.0, "clearance 2 mm")
    assert limit_lines(ax) == [line] and line.get_label() == "clearance 2 mm"


def test_study_figures_have_units_everywhere_and_a_distance_axis(study):
    from hldesign.plotting.style import missing_units

    result = next(iter(study.results.values()))
    figs = speed_figures(result, modes=study.summary.get("vehicle_modes"))
    for stem, fig in figs.items():
        assert missing_units(fig) == [], stem
    for stem in ("gap_levitation", "gap_guidance"):
        ax = figs[stem].axes[0]
        assert {2.0, -2.0} <= _limit_values(ax) or {8.0, -8.0} <= _limit_values(ax)
        top = [c for c in ax.child_axes if "[m]" in c.get_xlabel()]
        assert top, stem                          # the car-body position along the guideway
        # the distance axis maps time to position at the run's speed
        v = result.metadata["speed_m_s"]
        x0 = result.metadata["start_position_m"]
        fwd = top[0]._functions[0]
        tm = float(result.t[len(result.t) // 2])
        assert fwd(np.array([tm]))[0] == pytest.approx(x0 + v * tm, rel=1e-9)


def _history(limit=0.02):
    t = np.linspace(0.0, 2.0, 401)
    initial = np.vstack([0.015 * np.sin(2 * np.pi * t), 0.012 * np.cos(2 * np.pi * t)])
    return {"t": t, "channels": ["gap_vertical_front", "gap_vertical_rear"],
            "initial": initial, "optimum": 0.5 * initial, "limits": [limit, limit]}


def test_tuning_gap_figure_draws_clearance_and_margin_in_words():
    from hldesign.design.plots import describe_run, gap_figure
    from hldesign.plotting.style import missing_units

    fig = gap_figure("v1000_s3_g0", _history(0.02), margin=0.1)
    ax = fig.axes[0]
    assert _limit_values(ax) == {20.0, 18.0}      # clearance and limit (1 - margin), in mm
    assert "1000 km/h" in ax.get_title() and "v1000" not in ax.get_title()
    assert missing_units(fig) == []
    # envelope over the magnets: the initial design's max |gap| is the larger amplitude
    env = [ln for ln in ax.lines if ln.get_label().startswith("initial")][0].get_ydata()
    assert env.max() == pytest.approx(15.0, rel=1e-3)
    assert describe_run("v2000_low_g1") == "2000 km/h, low-interference spectrum, variant 1"
    assert describe_run("custom") == "custom"


def test_verification_figure_draws_the_target_and_the_demonstrable_level():
    from hldesign.design.plots import peak_distribution_figure
    from hldesign.plotting.style import missing_units

    n = 200
    r = np.linspace(0.2, 0.9, n)
    mc = {"probability": 1e-3, "speeds": [{"label": "1000 km/h", "worst_ratio": list(r),
                                           "contacts": 0, "failures": 0,
                                           "p_upper95": 1 - 0.05 ** (1 / n)}]}
    fig = peak_distribution_figure(mc)
    ax = fig.axes[0]
    assert {1e-3, 1.0} <= _limit_values(ax)       # specified p and the clearance (ratio 1)
    best = 1 - 0.05 ** (1 / n)                    # 0 of n failed, 95 %: about 3 / n
    assert best == pytest.approx(3 / n, rel=0.01)
    legend = " ".join(t.get_text() for t in ax.get_legend().get_texts()).replace("\n", " ")
    assert f"P ≤ {best:.2g} (95 %, 0 of {n} failed; the best level" in legend
    assert missing_units(fig) == []
    # with failures, the level shown is above the best one and both are stated
    mc["speeds"][0].update(failures=2, p_upper95=0.0313)
    fig = peak_distribution_figure(mc)
    legend = " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert f"can show at best P ≤ {best:.2g}" in legend.replace("\n", " ")


@pytest.fixture(scope="module")
def bode_case():
    from hldesign.linear import linearize, modal_analysis, track_frequency_response
    from hldesign.model import build_capsule_model

    model = build_capsule_model("kisilowski2020", guideway="rigid")
    sys_ = linearize(model)
    gaps = [n for n in sys_.output_labels if n.startswith("gap_vertical_")]
    v = 2000 / 3.6
    fr = track_frequency_response(model, v, np.geomspace(0.1, 100.0, 300), gaps, "vertical",
                                  sys=sys_)
    return model, fr, gaps, modal_analysis(sys_), v


def test_bode_phase_without_transport_delay_modes_marked_all_lines_visible(bode_case):
    from hldesign.linear import bode_figure
    from hldesign.plotting.style import missing_units

    model, fr, gaps, modes, v = bode_case
    fig = bode_figure(fr, gaps, modes=modes)
    ax_m, ax_p = fig.axes[:2]
    assert missing_units(fig) == []
    # the rear magnets meet the profile (x_front - x_rear) / v later: that delay is removed
    off = {c.name: c.offset for c in model.magnets}
    delay_ms = 1e3 * (off["front_left"] - off["rear_left"]) / v
    labels = [ln.get_label() for ln in ax_p.lines if ln.get_gid() != "mode"]
    rear = [lab for lab in labels if "rear" in lab]
    assert rear and all(f"delay {delay_ms:.1f} ms removed" in lab for lab in rear), rear
    assert not any("delay" in lab for lab in labels if "front" in lab)
    phase = np.concatenate([ln.get_ydata() for ln in ax_p.lines if ln.get_gid() != "mode"])
    assert phase.min() > -360 and phase.max() < 360          # no -1000 degree wind-down
    # every gap line drawn with its own colour / line style pair (left solid, right dashed)
    drawn = [ln for ln in ax_m.lines if ln.get_gid() != "mode"]
    assert len(drawn) == 4
    assert len({(ln.get_color(), ln.get_linestyle()) for ln in drawn}) == 4
    # the oscillatory modes in range are marked at their natural frequency
    marks = {round(ln.get_xdata()[0], 6) for ln in ax_m.lines if ln.get_gid() == "mode"}
    osc = [m.frequency_hz for m in modes if m.oscillatory and 0.1 <= m.frequency_hz <= 100]
    assert osc and all(any(abs(f - mk) <= 0.011 * f for mk in marks) for f in osc)


def test_transport_delays_recover_a_pure_delay():
    from hldesign.linear.frequency import transport_delays

    w = 2 * np.pi * np.geomspace(0.1, 100.0, 400)
    h = 1.0 / (1 + 1j * w / 30.0)                # a first-order lag: no delay of its own
    d = transport_delays(w, [h, h * np.exp(-1j * w * 0.025)])
    assert d[0] == 0.0 and d[1] == pytest.approx(0.025, rel=1e-6)


def test_envelope_figure_draws_p_max_as_a_limit():
    import xarray as xr

    from hldesign.plotting.style import missing_units
    from hldesign.sweep.envelope import envelope_figure

    c = np.zeros((3, 2, 1, 20), dtype="i1")
    c[2, 1, 0, :5] = 1
    dims = ("speed", "track", "span_length", "realisation")
    ds = xr.Dataset({"contact": (dims, c), "status": (dims, np.ones(c.shape, "i1"))},
                    coords={"speed": [500.0, 1000.0, 2000.0], "track": ["a", "b"],
                            "span_length": [25.0], "realisation": np.arange(20)})
    fig = envelope_figure(ds, p_max=0.05)
    assert _limit_values(fig.axes[0]) == {0.05}
    assert missing_units(fig) == []


def test_identification_fit_figure_has_units():
    from types import SimpleNamespace

    from _shared import LOGS

    from hldesign.identification.identify import _fit_figure
    from hldesign.plotting.style import CHANNEL_COLOURS, missing_units
    from hldesign.rig.logs import read_rig_log

    log = read_rig_log(LOGS / "example_vertical_1.csv")
    fitted = {c: log.column(c) for c in ("zb1", "zb2", "F1", "F2", "ac")}
    res = SimpleNamespace(model="loop", adequate=True, estimates={"c_secondary": 200.0})
    fig = _fit_figure(log, fitted, res)
    assert missing_units(fig) == []
    model_lines = [ln for ln in fig.axes[0].lines if ln.get_label() == "fitted model"]
    assert model_lines[0].get_color() == CHANNEL_COLOURS["zb1"]


@pytest.mark.parametrize("fmt,magic", [("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_every_figure_module_writes_svg_and_pdf(tmp_path, fmt, magic):
    from hldesign.design.plots import gap_figure
    from hldesign.plotting.style import save_figure

    path = save_figure(gap_figure("v1000_s3_g0", _history()), tmp_path / f"g.{fmt}")
    assert path.read_bytes().startswith(magic)


class _Run(dict):
    """A stand-in for a varying-speed SimulationResult: channels by name, metadata."""

    channels = property(lambda self: list(self))
    metadata = {"model": "test"}


def test_speed_profile_figure_bins_the_gap_envelope_and_draws_the_clearance(tmp_path):
    from types import SimpleNamespace

    from hldesign.plotting.style import missing_units
    from hldesign.study.speed_profile import figure, speed_profile_figure

    x = np.linspace(0.0, 1000.0, 2001)
    gap = 1e-3 * np.sin(2 * np.pi * x / 100.0)            # peak 1 mm in every 50 m bin
    run = _Run(distance=x, speed=np.full(x.size, 100.0), gap_vertical_front_left=gap,
               gap_lateral_front_left=0.5 * gap)
    model = SimpleNamespace(parameter_set={"magnets.lateral_clearance": 0.002})
    fig = speed_profile_figure(run, model, bin_m=50.0)
    ax = fig.axes[0]
    assert _limit_values(ax) == {2.0}
    vert = [ln for ln in ax.lines if ln.get_label().startswith("vertical")][0].get_ydata()
    assert np.allclose(vert, 1.0, atol=1e-3)               # the envelope of a 1 mm sine
    assert missing_units(fig) == []
    out = figure(run, model, tmp_path / "run.svg")
    assert out.read_bytes().startswith(b"<?xml")


def test_pareto_figure_has_units():
    from hldesign.design.pareto import _pareto_figure
    from hldesign.plotting.style import missing_units

    fig = _pareto_figure({"which": "lateral", "limits_m": [0.0018, 0.002, 0.0022],
                          "objective": [0.3, 0.25, 0.22], "feasible": [False, True, True]})
    assert missing_units(fig) == []
    assert fig.axes[0].get_xlabel() == "lateral clearance limit [mm]"


def test_linear_and_identify_commands_write_the_chosen_format(tmp_path, capsys):
    from _shared import LOGS

    from hldesign.cli.main import main

    out = tmp_path / "lin"
    assert main(["linear", "--layout", "vertical", "--guideway", "rigid", "--output-dir",
                 str(out), "--format", "svg"]) == 0
    bode = sorted(out.glob("bode_*"))
    assert bode and all(p.suffix == ".svg" and p.read_bytes().startswith(b"<?xml")
                        for p in bode)
    plots = tmp_path / "fit"
    rc = main(["identify", str(LOGS / "example_vertical_1.csv"), "--no-split-half",
               "--plots", str(plots), "--format", "pdf"])
    assert rc in (0, 1)
    assert [p.name for p in plots.iterdir()] == ["example_vertical_1_fit.pdf"]
    assert (plots / "example_vertical_1_fit.pdf").read_bytes().startswith(b"%PDF")
    capsys.readouterr()
    assert main(["linear", "--output-dir", str(tmp_path / "x"), "--dpi", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dpi" in err[0] and "Traceback" not in err[0]
