"""Physics checks of the clearance study (hldesign.study)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hldesign.analysis import iso2631_weighted_rms, sperling_wz
from hldesign.errors import OutputExistsError, ParameterError
from hldesign.irregularity import (
    SineProfile,
    TrackIrregularity,
    ZeroProfile,
)
from hldesign.model import build_capsule_model
from hldesign.parameters import load_parameter_set
from hldesign.study import make_irregularity, run_clearance_study
from hldesign.study.clearance import initial_state
from hldesign.study.report import prepare_output_dir, speed_paragraph
from hldesign.study.summary import clearance_table, static_deflection

SHORT = {"guideway.span_count": 6}  # 150 m of guideway keeps every run well below 1 s


def _top_peak(summary, v, channel):
    return summary["speeds"][f"{v:g}"]["spectral_peaks"][channel]["peaks"][0]


@pytest.fixture(scope="module")
def sine_study():
    """Rigid guideway, vertical sine of 20 m and lateral sine of 12.5 m, two speeds."""
    irr = TrackIrregularity(vertical=SineProfile(2e-3, 20.0), lateral=SineProfile(0.5e-3, 12.5))
    return run_clearance_study(speeds_kmh=(1000, 2000), guideway="rigid", irregularity=irr,
                               overrides={"guideway.span_count": 12})


def test_sine_irregularity_gives_gap_peak_at_v_over_wavelength(sine_study):
    for v in (1000, 2000):
        res = sine_study.result(v)
        df = sine_study.summary["speeds"][f"{v:g}"]["spectral_peaks"][
            "gap_vertical_front_left"]["resolution_hz"]
        fz = _top_peak(sine_study.summary, v, "gap_vertical_front_left")["frequency_hz"]
        fy = _top_peak(sine_study.summary, v, "gap_lateral_front_left")["frequency_hz"]
        speed = res.metadata["speed_m_s"]
        assert fz == pytest.approx(speed / 20.0, abs=0.5 * df)
        assert fy == pytest.approx(speed / 12.5, abs=0.5 * df)


def test_spectral_peak_moves_with_speed(sine_study):
    f1 = _top_peak(sine_study.summary, 1000, "gap_vertical_front_left")["frequency_hz"]
    f2 = _top_peak(sine_study.summary, 2000, "gap_vertical_front_left")["frequency_hz"]
    assert f2 / f1 == pytest.approx(2.0, rel=0.02)


def test_left_right_guidance_gaps_in_anti_phase(sine_study):
    res = sine_study.result(1000)
    left, right = res["gap_lateral_front_left"], res["gap_lateral_front_right"]
    assert np.max(np.abs(left)) > 1e-5
    np.testing.assert_allclose(left, -right, atol=1e-12)


def test_rigid_guideway_without_irregularity_has_no_gap_excursion():
    st = run_clearance_study(speeds_kmh=(1000,), guideway="rigid", irregularity="none",
                             overrides=SHORT)
    res = st.result(1000)
    for name in res.channels:
        if name.startswith(("gap_vertical", "gap_lateral")):
            assert np.max(np.abs(res[name])) < 1e-12, name
    for d in st.summary["speeds"]["1000"]["clearance"]["magnets"].values():
        for g in d.values():
            assert g["margin_percent"] == pytest.approx(100.0)
            assert g["contact"] is False


def test_flexible_guideway_passing_frequency_in_gap_spectrum():
    """Smooth flexible spans: the gaps are driven by the span period, f = k v / L_span."""
    st = run_clearance_study(speeds_kmh=(1000, 2000), irregularity="none",
                             overrides={"guideway.span_count": 12})
    for v in (1000, 2000):
        s = st.summary["speeds"][f"{v:g}"]
        f_span = s["passing_frequencies_hz"]["span"]
        assert f_span == pytest.approx(v / 3.6 / 25.0)
        d = s["spectral_peaks"]["gap_vertical_front_left"]
        f0 = d["peaks"][0]["frequency_hz"]
        k = round(f0 / f_span)
        assert k >= 1
        assert f0 == pytest.approx(k * f_span, abs=d["resolution_hz"])


def test_margin_arithmetic_uses_parameter_set_limits():
    over = SHORT | {"magnets.lateral_clearance": 0.003, "magnets.vertical_clearance": 0.007}
    irr = TrackIrregularity(vertical=SineProfile(1e-3, 30.0), lateral=SineProfile(1e-3, 40.0))
    st = run_clearance_study(speeds_kmh=(1000,), guideway="rigid", irregularity=irr,
                             overrides=over)
    res = st.result(1000)
    assert st.summary["limits_mm"] == {"vertical": 7.0, "lateral": 3.0}
    for mset, d in st.summary["speeds"]["1000"]["clearance"]["magnets"].items():
        for direction, lim in (("vertical", 7e-3), ("lateral", 3e-3)):
            peak = float(np.max(np.abs(res[f"gap_{direction}_{mset}"])))
            g = d[direction]
            assert g["limit_mm"] == pytest.approx(lim * 1e3)
            assert g["peak_mm"] == pytest.approx(peak * 1e3, rel=1e-12)
            assert g["margin_percent"] == pytest.approx(100 * (1 - peak / lim), rel=1e-12)
            assert g["contact"] is (peak >= lim)
    # the printed table, parsed back, against peaks taken from the time histories directly
    rows = clearance_table(st.summary).splitlines()[2:]
    assert len(rows) == 4
    for row in rows:
        speed, mset, vpk, vlim, vmar, lpk, llim, lmar, contact = row.split()
        assert speed == "1000"
        for direction, lim, pk, lim_txt, mar in (("vertical", 7e-3, vpk, vlim, vmar),
                                                 ("lateral", 3e-3, lpk, llim, lmar)):
            peak = float(np.max(np.abs(res[f"gap_{direction}_{mset}"])))
            assert float(pk) == pytest.approx(peak * 1e3, abs=5e-4)  # printed with 3 decimals
            assert float(lim_txt) == lim * 1e3
            assert float(mar) == pytest.approx(100 * (1 - peak / lim), abs=0.05)
        assert contact == "no"  # a 1 mm sine stays inside 7 mm / 3 mm


def test_contact_is_reported_when_the_gap_exceeds_its_limit():
    # 5 mm lateral sine of 10 m wavelength at 1000 km/h (27.8 Hz, above the 11.7 Hz frame
    # mode): the steady-state guidance gap is 5 mm |H(27.8 Hz)|, with H the transmissibility
    # of the linearised model from the alignment to the gap (frequency domain, including
    # the averaging over the 5 m magnet and the front/rear delays) - about 3 mm > 2 mm.
    from hldesign.linear import track_frequency_response

    irr = TrackIrregularity(vertical=ZeroProfile(), lateral=SineProfile(5e-3, 10.0))
    st = run_clearance_study(speeds_kmh=(1000,), guideway="rigid", irregularity=irr,
                             overrides=SHORT)
    s = st.summary["speeds"]["1000"]
    assert s["clearance"]["any_contact"] is True
    lat = s["clearance"]["magnets"]["front_left"]["lateral"]
    model = build_capsule_model(load_parameter_set("kisilowski2020", SHORT), guideway="rigid")
    v = 1000 / 3.6
    fr = track_frequency_response(model, v, frequencies_hz=[v / 10.0],
                                  outputs=["gap_lateral_front_left"], direction="lateral")
    steady = 5.0 * float(np.abs(np.asarray(fr.response).ravel()[0]))
    assert steady > 2.0
    # the run is the steady state plus a decaying start transient (zeta ~ 0.7): the last
    # third of the run is steady
    gap = st.result(1000)["gap_lateral_front_left"]
    tail = 1e3 * np.abs(gap[2 * gap.size // 3:]).max()
    assert tail == pytest.approx(steady, rel=0.01)
    assert lat["peak_mm"] >= tail
    assert lat["margin_percent"] == pytest.approx(100 * (1 - lat["peak_mm"] / 2.0))
    assert "not" in speed_paragraph(s)


def test_static_deflection_matches_closed_form_patch_load():
    """One frame's weight spread over a magnet centred on a span: closed-form beam sag."""
    ps = load_parameter_set("kisilowski2020")
    model = build_capsule_model(ps, modes_per_span=5)
    L, EI = ps["guideway.span_length"], ps["guideway.youngs_modulus"] * ps[
        "guideway.second_moment_of_area"]
    P = ps["environment.gravity"] * (0.5 * ps["vehicle.carbody_mass"] + ps["vehicle.frame_mass"])
    lm = ps["magnets.length"]
    # mid-span deflection of a point load at a (a <= L/2): P a (3L^2 - 4a^2) / (48 EI)
    a = np.linspace(0.5 * (L - lm), 0.5 * L, 20001)
    q = P / lm
    w = q * a * (3 * L**2 - 4 * a**2) / (48 * EI)
    exact = 2 * float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(a)))
    assert exact == pytest.approx(P * L**3 / (48 * EI), rel=0.03)  # close to the point load
    assert static_deflection(model) == pytest.approx(exact, rel=2e-3)


def test_dynamic_amplification_is_peak_over_static():
    st = run_clearance_study(speeds_kmh=(1000,), irregularity="none", overrides=SHORT)
    res = st.result(1000)
    gw = st.summary["speeds"]["1000"]["guideway"]
    assert gw["peak_deflection_m"] == pytest.approx(float(np.max(res.span_peak_deflection)))
    assert gw["dynamic_amplification"] == pytest.approx(
        gw["peak_deflection_m"] / gw["static_deflection_m"])
    f1 = math.pi / (2 * 25.0**2) * math.sqrt(35.748e9 * 0.543244 / 3500.0)
    assert gw["first_frequency_hz"] == pytest.approx(f1, rel=1e-9)
    assert gw["speed_parameter_alpha"] == pytest.approx(1000 / 3.6 / (2 * f1 * 25.0))
    assert gw["dynamic_amplification"] > 1.0  # alpha ~ 0.94: well into the dynamic range


def test_initial_state_removes_the_start_step():
    """At rest on the irregular track: no gap step at t = 0.  From the ideal-track
    equilibrium with the irregularity present from t = 0 (``fade_in=0``): a step equal to
    the alignment under the magnet.  From the ideal-track equilibrium with simulate()'s
    default fade-in (the study's ``start="ideal"``): no step either."""
    from hldesign.simulation import kmh, simulate

    irr = TrackIrregularity(vertical=SineProfile(3e-3, 200.0, phase=1.0),
                            lateral=SineProfile(1e-3, 150.0, phase=0.7))
    model = build_capsule_model(load_parameter_set("kisilowski2020", SHORT), guideway="rigid")
    x0 = initial_state(model, irr)
    assert np.max(np.abs(x0)) > 1e-4

    def g0(res):
        return res["gap_lateral_front_left"][0]

    on = simulate(model, kmh(1000), irr, x0=x0)
    step = simulate(model, kmh(1000), irr, fade_in=0.0)
    ideal = run_clearance_study(speeds_kmh=(1000,), guideway="rigid", irregularity=irr,
                                overrides=SHORT, start="ideal")
    assert abs(g0(on)) < 1e-4 * abs(g0(step))  # (the magnet mean is taken on 401 points)
    assert abs(g0(ideal.result(1000))) < 1e-4 * abs(g0(step))
    # the step: the alignment under the front magnet at the start (mean over its 5 m)
    xs = on.metadata["start_position_m"] + 9.0 + np.linspace(-2.5, 2.5, 2001)
    assert abs(g0(step)) == pytest.approx(abs(np.mean(irr.lateral(xs))), rel=1e-3)


def test_comfort_and_accelerations_present_and_ordered():
    irr = TrackIrregularity(vertical=SineProfile(2e-3, 40.0), lateral=SineProfile(1e-3, 40.0))
    st = run_clearance_study(speeds_kmh=(1000,), guideway="rigid", irregularity=irr,
                             overrides=SHORT)
    s = st.summary["speeds"]["1000"]
    res = st.result(1000)
    a = s["accelerations"]["acc_frame_vertical_front"]
    x = res["acc_frame_vertical_front"]
    assert a["peak"] == pytest.approx(np.max(np.abs(x)))
    assert a["rms"] == pytest.approx(np.sqrt(np.mean(x**2)))
    assert a["peak"] >= a["rms"] * math.sqrt(2) * 0.9  # a near-sinusoidal forced response
    # the secondary isolates the car body from the 6.9 Hz excitation
    assert s["accelerations"]["acc_carbody_vertical"]["rms"] < a["rms"]
    # the summary's comfort figures are the library's, applied to the car-body channels
    c = s["comfort"]["centre"]
    dt = res.t[1] - res.t[0]
    assert c["iso2631_wk_vertical_m_s2"] == pytest.approx(
        iso2631_weighted_rms(res["acc_carbody_vertical"], dt, "Wk"), rel=1e-9)
    assert c["sperling_wz_vertical"] == pytest.approx(
        sperling_wz(res["acc_carbody_vertical"], dt, "vertical", method="rms"), rel=1e-9)


def test_carbody_acceleration_matches_the_linear_transmissibility():
    """Rigid track, 2 mm vertical sine of 40 m at 1000 km/h (6.94 Hz): once the start
    transient has gone, the car-body acceleration amplitude is 2 mm |H_acc(6.94 Hz)| of the
    linearised model (frequency domain, with magnet averaging and front/rear delay)."""
    from hldesign.linear import track_frequency_response

    irr = TrackIrregularity(vertical=SineProfile(2e-3, 40.0), lateral=ZeroProfile())
    over = {"guideway.span_count": 16}
    st = run_clearance_study(speeds_kmh=(1000,), guideway="rigid", irregularity=irr,
                             overrides=over)
    acc = st.result(1000)["acc_carbody_vertical_front"]
    tail = np.abs(acc[2 * acc.size // 3:]).max()
    model = build_capsule_model(load_parameter_set("kisilowski2020", over), guideway="rigid")
    v = 1000 / 3.6
    fr = track_frequency_response(model, v, frequencies_hz=[v / 40.0],
                                  outputs=["acc_carbody_vertical_front"], direction="vertical")
    expected = 2e-3 * float(np.abs(np.asarray(fr.response).ravel()[0]))
    assert tail == pytest.approx(expected, rel=0.03)


def test_make_irregularity_names():
    assert make_irregularity("none").vertical(np.array([3.0]))[0] == 0.0
    fra = make_irregularity("fra-4", seed=3)
    d = fra.to_dict()
    assert "fra-4-vertical" in str(d) and "fra-4-alignment" in str(d)
    g = make_irregularity("german-high", seed=2).to_dict()
    assert "german-high" in str(g)
    with pytest.raises(ParameterError, match="unknown irregularity"):
        make_irregularity("german-medium")
    with pytest.raises(ParameterError, match="seed"):
        make_irregularity("german-low", seed=-1)


def test_bad_study_options():
    with pytest.raises(ParameterError):
        run_clearance_study(speeds_kmh=(), overrides=SHORT)
    with pytest.raises(ParameterError):
        run_clearance_study(speeds_kmh=(-5,), overrides=SHORT)
    with pytest.raises(ParameterError):
        run_clearance_study(parameters="no-such-set")


def test_prepare_output_dir(tmp_path):
    d = prepare_output_dir(tmp_path / "a" / "b")
    assert d.is_dir()
    (d / "summary.json").write_text("{}")
    (d / "mine.txt").write_text("keep")
    with pytest.raises(OutputExistsError):
        prepare_output_dir(d)
    prepare_output_dir(d, force=True)
    assert not (d / "summary.json").exists()
    assert (d / "mine.txt").read_text() == "keep"  # only the study's own files are replaced


# --- figures: the OO API, decimation that keeps every peak, limit crossings marked -------
def test_importing_the_figures_leaves_the_users_backend_alone():
    import subprocess
    import sys

    code = ("import matplotlib; matplotlib.use('svg'); import hldesign.study.figures; "
            "import hldesign.study.report; print(matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "svg"


def test_decimate_keeps_extremes_in_time_order():
    from hldesign.study.figures import decimate

    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0, 50_001)
    y = np.cumsum(rng.standard_normal(t.size))
    td, yd = decimate(t, y, n=1000)
    assert yd.size <= 1100
    assert yd.max() == y.max() and yd.min() == y.min()
    assert np.all(np.diff(td) >= 0)
    # every kept sample is a sample of the original trace
    idx = np.searchsorted(t, td)
    assert np.array_equal(y[idx], yd)


def test_spans_beyond_the_limit_are_the_contact_intervals():
    from hldesign.study.figures import _spans_beyond

    t = np.linspace(0.0, 1.0, 1001)
    x = np.sin(2 * np.pi * 2 * t)  # two periods: |x| >= 0.5 on four runs
    spans = _spans_beyond(t, x, 0.5)
    # sin(4 pi t) >= 0.5 for t in [1/24, 5/24] + k/2, <= -0.5 for [7/24, 11/24] + k/2
    expected = [(a + k / 2, b + k / 2) for k in (0, 1) for a, b in
                ((1 / 24, 5 / 24), (7 / 24, 11 / 24))]
    assert len(spans) == 4
    for (a, b), (ea, eb) in zip(sorted(spans), sorted(expected)):
        assert a == pytest.approx(ea, abs=1.5e-3) and b == pytest.approx(eb, abs=1.5e-3)


def test_gap_figure_names_the_worst_magnet_and_the_case_in_words():
    from matplotlib.figure import Figure

    from hldesign.study.figures import case_label, gap_figure

    over = SHORT | {"magnets.lateral_clearance": 1e-4}
    st = run_clearance_study(speeds_kmh=(1000,), guideway="rigid", overrides=over)
    res = st.result(1000)
    fig = gap_figure(res, "lateral")
    assert isinstance(fig, Figure)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    worst = max((n for n in res.channels if n.startswith("gap_lateral_")),
                key=lambda n: np.max(np.abs(res[n])))
    name = worst.removeprefix("gap_lateral_").replace("_", " ")
    assert any(name in t and "beyond the limit" in t for t in texts)
    assert case_label(res) == "1000 km/h, realisation 1"
    assert "1000 km/h, realisation 1" in fig.axes[0].get_title()
