"""Physics checks of studies/seed001_table4_fit.py (seed 001 Table 4 / Fig. 11)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from hldesign.rig.parameters import RigParameters

_PATH = Path(__file__).resolve().parents[1] / "studies" / "seed001_table4_fit.py"
_spec = importlib.util.spec_from_file_location("seed001_table4_fit", _PATH)
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)


@pytest.fixture(scope="module")
def result():
    return study.run_study()


def test_ac_over_load_is_two_over_mass_times_gain():
    """Newton for the car body in symmetric motion: |ac| / |F_meas| = 2 / (m_c g), any c, f."""
    for d in ("vertical", "lateral"):
        for c, g in ((5.0, 0.6), (300.0, 1.4)):
            p = RigParameters.design(d, c_secondary=c, loadcell_gain=g)
            s = study.spectra(p, d, np.array([2.0, 4.5, 7.0]))
            np.testing.assert_allclose(s["ac"] / s["F"], 2 / (p.m_carbody * g), rtol=1e-9)


def test_gain_from_table4(result):
    """The seed's own simulation column gives gain 1 (its model has none); the experiment < 1.

    That the experimental load cell reads less than the force accelerating the car body
    is the seed's friction-loss explanation (section 3.2).
    """
    for d, r in result.items():
        assert r["loadcell_gain_simulation"] == pytest.approx(1.0, abs=0.02), d
        assert r["loadcell_gain_experiment"] < 1.0, d


def _ac_over_zb(p: RigParameters, f: float, c: float) -> float:
    """Independent reference: base-excited car body on two units, symmetric motion.

    ``m zc'' = -2 (k (zc - zb) + c (zc' - zb'))`` gives
    ``|ac / zb| = w^2 |2 (k + i w c) / (2 (k + i w c) - m w^2)|``.
    """
    w = 2 * math.pi * f
    K = 2 * (p.k_secondary + 1j * w * c)
    return abs(w * w * K / (K - p.m_carbody * w * w))


def test_damping_from_table4_follows_transmissibility(result):
    """Below the car-body resonance damping lowers |ac/zb|, above it raises it.

    Vertical: 3.8 Hz is below sqrt(2k/m_c)/2pi (8.0 Hz), and the measured ac/zb exceeds the
    undamped value, so no c >= 0 reproduces it.  Lateral: 5.4 Hz is above resonance
    (3.0 Hz) and the measured ratio exceeds the value at 1 % of k, so the matching damping
    is larger than 1 % of k and reproduces the measured ratio.  Every branch is asserted
    (the seed's numbers decide which one applies) against the analytic transmissibility.
    """
    v, lat = result["vertical"], result["lateral"]
    pv, pl = RigParameters.design("vertical"), RigParameters.design("lateral")
    for r, p in ((v, pv), (lat, pl)):
        f = r["seed_table4"]["f_exp"]
        model = r["ac_over_zb_model_at_f_exp"]
        assert model["undamped"] == pytest.approx(_ac_over_zb(p, f, 0.0), rel=1e-2)
        assert model["seed_guess_1pct"] == pytest.approx(
            _ac_over_zb(p, f, 0.01 * p.k_secondary), rel=1e-2)
    f_v = v["seed_table4"]["f_exp"]
    assert f_v < math.sqrt(2 * pv.k_secondary / pv.m_carbody) / (2 * math.pi)
    assert v["ratios_experiment"]["ac_over_zb"] > _ac_over_zb(pv, f_v, 0.0)
    assert v["c_secondary_experiment"] is None
    f_l = lat["seed_table4"]["f_exp"]
    assert f_l > math.sqrt(2 * pl.k_secondary / pl.m_carbody) / (2 * math.pi)
    measured = lat["ratios_experiment"]["ac_over_zb"]
    assert measured > _ac_over_zb(pl, f_l, 0.01 * pl.k_secondary)
    c = lat["c_secondary_experiment"]
    assert c > 0.01 * pl.k_secondary
    assert _ac_over_zb(pl, f_l, c) == pytest.approx(measured, rel=2e-2)


def test_fig11_vertical_direction(result):
    """More load-cell force, lower vertical peak frequency (seed Fig. 11: 3.8 -> 3.67 Hz)."""
    f = [x["f_peak"] for x in result["vertical"]["loop"]["fig11_at_1pct"]]
    assert f[0] > f[1] > f[2]
    lat = [x["f_peak"] for x in result["lateral"]["loop"]["fig11_at_1pct"]]
    assert lat[0] < lat[1] < lat[2]  # and higher laterally (5.4 -> 5.53 Hz)


def test_cli_refuses_non_empty_dir(tmp_path, capsys):
    (tmp_path / "x").write_text("keep")
    assert study.main([str(tmp_path)]) == 2
    assert (tmp_path / "x").read_text() == "keep"
