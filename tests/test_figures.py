"""Study figures (issue 25, item 4): every axis labelled with its unit, the clearance
lines on the gap figures, spectra on a logarithmic frequency axis with plain-number
ticks (a 5.92 Hz line reads as 5.92 Hz), readable legends, and SVG / PDF output."""

from __future__ import annotations

import re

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
