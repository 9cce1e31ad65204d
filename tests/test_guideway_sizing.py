"""Guideway sizing study: variants of the spans, the deck criterion, the CLI.

Physics checked: the stiffness factor multiplies EI at constant mass, so f1 grows
as sqrt(factor) and alpha = v / (2 f1 L) falls as 1 / sqrt(factor); the span's
quasi-static deflection under the moving loads falls with EI.
"""

import json
import math

import pytest

from hldesign.cli.main import main
from hldesign.errors import ParameterError
from hldesign.parameters import load_parameter_set
from hldesign.study.guideway_sizing import GuidewayVariant, variant_overrides


def test_variant_overrides_scale_bending_and_keep_the_route():
    ps = load_parameter_set("kisilowski2020")
    ov = variant_overrides(ps, GuidewayVariant(4.0, 12.5))
    assert ov["guideway.second_moment_of_area"] == pytest.approx(
        4 * ps["guideway.second_moment_of_area"])
    assert ov["guideway.lateral_second_moment_of_area"] == pytest.approx(
        4 * ps["guideway.lateral_second_moment_of_area"])
    assert "guideway.mass_per_length" not in ov
    assert ov["guideway.span_length"] * ov["guideway.span_count"] == pytest.approx(
        ps["guideway.span_length"] * ps["guideway.span_count"])
    with pytest.raises(ParameterError, match="whole spans"):
        variant_overrides(ps, GuidewayVariant(1.0, 7.0))
    with pytest.raises(ParameterError, match="> 0"):
        variant_overrides(ps, GuidewayVariant(0.0))


@pytest.mark.parametrize("bad", [["--track-gain", "0"], ["--factors", "-2"],
                                 ["--span-lengths", "7"], ["--seeds", "-1"],
                                 ["--tune-check", "--tune-realisations", "2"]])
def test_cli_study_guideway_refuses_bad_input_before_the_work(tmp_path, bad):
    assert main(["study", "guideway", "--output-dir", str(tmp_path / "o"), *bad]) == 2
    assert not (tmp_path / "o").exists()


def test_cli_study_guideway_writes_the_table(tmp_path, capsys):
    out = tmp_path / "gw"
    rc = main(["study", "guideway", "--factors", "1", "4", "--speeds", "500",
               "--executor", "processes", "--workers", "1", "--output-dir", str(out), "--quiet"])
    data = json.loads((out / "guideway_sizing.json").read_text())
    rows = {r["stiffness_factor"]: r for r in data["rows"]}
    assert rows[4.0]["f1_hz"] == pytest.approx(2 * rows[1.0]["f1_hz"], rel=1e-9)
    assert rows[4.0]["alpha"] == pytest.approx(rows[1.0]["alpha"] / 2, rel=1e-9)
    assert rows[4.0]["deflection_ideal_m"] < rows[1.0]["deflection_ideal_m"]
    for r in rows.values():
        assert r["deck_limit_m_s2"] == 5.0
        assert math.isfinite(r["deck_ideal_m_s2"]) and r["deck_ideal_m_s2"] > 0
    ok = [r["deck_ideal_m_s2"] < 5.0 for r in rows.values()]
    assert rc == (0 if any(ok) else 1)
    assert "deck criterion" in capsys.readouterr().out
    assert (out / "guideway_sizing.md").read_text().startswith("# Guideway sizing")


def test_tune_check_tries_deck_passing_variants_least_change_first(monkeypatch):
    """Only variants whose deck holds are tuned, in increasing change, until one is feasible."""
    import hldesign.design as design
    import hldesign.study.guideway_sizing as gs

    def fake_run(item):
        f = item["overrides"]["guideway.second_moment_of_area"] / 0.543244
        deck = 8.0 / f  # deck holds from factor 2 (8 / 2 = 4 < 5)
        return {"speed_kmh": item["speed_kmh"], "seed": item["seed"], "f1_hz": 1.0,
                "alpha": 1.0, "deck_ideal_m_s2": deck, "deflection_ideal_m": 1e-3,
                "peak_deflection_m": 1e-3, "deck_vertical_m_s2": deck,
                "deck_lateral_m_s2": None, "deck_limit_m_s2": 5.0, "gap_vertical_ratio": 0.5,
                "gap_lateral_ratio": 0.5, "force_usage": 0.5, "seconds": 0.0}

    tried = []

    class Res:
        def __init__(self, feasible):
            self.feasible, self.objective_initial, self.objective_optimum = feasible, 1.0, 0.5
            self.constraints, self.optimum = [{"peak": 1.0, "limit": 1.0}], {}

    def fake_tune(problem):
        f = problem.parameters["guideway.second_moment_of_area"] / 0.543244
        tried.append(round(f, 6))
        assert problem.track_gain == 0.5 and problem.realisations == 3
        return Res(f >= 4.0)

    monkeypatch.setattr(gs, "_run_one", fake_run)
    monkeypatch.setattr(design, "tune", fake_tune)
    res = gs.run_guideway_sizing(speeds_kmh=(1000.0,), stiffness_factors=(8, 1, 2, 4),
                                 track_gain=0.5, tune_check=True,
                                 tune_options={"realisations": 3})
    assert res.smallest_deck_ok == GuidewayVariant(2.0)
    assert tried == [2.0, 4.0]  # factor 1 fails the deck; 8 is not needed after 4
    assert res.smallest_buildable == GuidewayVariant(4.0)
    assert "| EI x 4 | yes |" in res.table()
