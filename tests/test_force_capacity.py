"""Magnet force capacity: derivation, the force demand of runs, flags and the tuning rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hldesign.analysis.forces import capacity_of_model, magnet_capacity
from hldesign.design import DesignVariable, TuningProblem
from hldesign.design.cases import build_models, realisation_irregularity
from hldesign.design.nlp import TuningNLP
from hldesign.errors import ParameterError
from hldesign.irregularity import SineProfile, TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.model.ems import MU0, ems_force
from hldesign.parameters import builtin_parameter_sets, load_parameter_set
from hldesign.simulation import simulate


def test_saturation_capacity_is_the_model_force_law_at_b_sat():
    ps = load_parameter_set("kisilowski2020")
    cap = magnet_capacity(ps.flat(), "ems", n_sides=2)
    B, A, N = (ps["capacity.saturation_flux_density"], ps["ems.pole_area"], ps["ems.turns"])
    d0 = ps["magnets.nominal_vertical_gap"]
    # two gaps in series: B = mu0 N i / (2 delta); the current giving B_sat at any gap
    for delta in (0.5 * d0, d0, 2 * d0):
        i_sat = 2 * delta * B / (MU0 * N)
        assert ems_force(i_sat, delta, N, A) == pytest.approx(
            cap.derivation["saturation_force_N"], rel=1e-12)
    f_i = ems_force(ps["ems.max_current"], d0, N, A)
    assert cap.derivation["current_limited_force_N"] == pytest.approx(f_i, rel=1e-12)
    assert cap.vertical == (0.0, pytest.approx(min(f_i, B**2 * A / MU0)))
    F0 = 9.81 * (7500 + 11000) / 2
    assert cap.static_load == pytest.approx(F0)
    # guidance magnet = levitation magnet at the same operating point: f in [-F0, cap - F0]
    assert cap.lateral == (pytest.approx(-F0), pytest.approx(cap.vertical[1] - F0))


@pytest.mark.parametrize("name", builtin_parameter_sets())
def test_every_builtin_set_has_a_capacity_and_the_tuning_limit(name):
    ps = load_parameter_set(name)
    cap = magnet_capacity(ps.flat(), "linear", 1)
    assert cap is not None and cap.vertical[1] > cap.static_load
    assert cap.lateral is not None and cap.lateral[0] < 0 < cap.lateral[1]
    assert ps["design.magnet_force_capacity"] == 1.0
    assert all(k in ps.assumptions for k in ps.flat() if k.startswith(("capacity.", "eds.")))


def test_capacity_fields_are_range_checked():
    with pytest.raises(ParameterError, match="saturation_flux_density"):
        load_parameter_set("kisilowski2020", {"capacity.saturation_flux_density": 50.0})
    with pytest.raises(ParameterError, match="wheel_gap"):
        load_parameter_set("krri2021_full", {"eds.wheel_gap": 0.06})


def test_eds_capacity_is_the_lift_at_the_wheel_gap():
    ps = load_parameter_set("krri2021_full")
    F0 = 9.81 * (5000 + 9000)
    for v in (100.0, 1000 / 3.6, 2000 / 3.6):
        cap = magnet_capacity(ps.flat(), "eds", 1, v)
        v_c, v_d = ps["eds.characteristic_speed"], ps["eds.design_speed"]
        s = v**2 / (v**2 + v_c**2) / (v_d**2 / (v_d**2 + v_c**2))
        k = ps["primary.vertical_stiffness"] / (2 * F0)
        assert cap.vertical[1] == pytest.approx(F0 * s * math.exp(2 * k * 0.04), rel=1e-12)
        assert cap.lateral[1] == pytest.approx(518400.0 * s * 0.04, rel=1e-12)


def _sine(amplitude=0.004, wavelength=25.0):
    return TrackIrregularity(vertical=SineProfile(amplitude, wavelength))


def test_ems_total_force_never_changes_sign_and_linear_is_flagged():
    # a large sine near the frame resonance: the linear magnet's total force goes negative,
    # the EMS current (and so its attraction) stops at zero
    irr = _sine(0.002, 10.0)
    out = {}
    for mag in ("linear", "ems"):
        m = build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid",
                                magnets=mag)
        r = simulate(m, 1000 / 3.6, irr, distance=800.0)
        rep = r.force_demand()
        out[mag] = (r, rep)
        for mset, d in rep.sets.items():
            f = r[f"force_vertical_{mset}"]
            v = d["vertical"]
            assert v["min_N"] == pytest.approx(f.min()) and v["max_N"] == pytest.approx(f.max())
            assert v["peak_over_capacity"] == pytest.approx(f.max() / rep.capacity.vertical[1])
    r, rep = out["ems"]
    assert min(np.min(r[n]) for n in r.channels if n.startswith("current_")) >= 0.0
    assert all(d["vertical"]["min_N"] >= 0.0 for d in rep.sets.values())
    assert not any(d["vertical"]["sign_change"] for d in rep.sets.values())
    r, rep = out["linear"]
    F0 = rep.capacity.static_load
    lows = [d["vertical"]["min_N"] for d in rep.sets.values()]
    assert min(lows) < 0.0  # the attractive linear magnet would have to push
    assert rep.any_exceedance
    for d in rep.sets.values():
        v = d["vertical"]
        assert v["sign_change"] == (v["min_N"] < 0.0)
        assert v["unloading"] == pytest.approx((F0 - v["min_N"]) / F0)


def test_summary_and_cli_flag_force_exceedance(tmp_path, capsys):
    from hldesign.cli.main import main

    rc = main(["simulate", "--speeds", "2000", "--guideway", "rigid", "--irregularity",
               "german-low"])
    text = capsys.readouterr().out
    assert "magnet force demand vs capacity" in text
    assert "MAGNET FORCE BEYOND CAPACITY" in text and rc == 1
    rc = main(["simulate", "--speeds", "2000", "--guideway", "rigid", "--irregularity",
               "german-low", "--no-fail-on-contact"])
    assert rc == 0


def test_tuning_rows_bound_the_force_of_every_realisation():
    pr = TuningProblem(layout="vertical", guideway="rigid", speeds_kmh=(1000.0,),
                       distance=300.0, realisations=3, comfort_realisations=1,
                       variables=[DesignVariable("primary.vertical_damping", 2e5, 5e6)])
    models = build_models(pr)
    nlp = TuningNLP(pr, models).build()
    rows = [r["channel"] for r in nlp.block.rows]
    assert "magnet capacity vertical" in rows
    i = rows.index("magnet capacity vertical")
    k = [j for j, r in enumerate(nlp.block.rows) if r["kind"] == "sample"].index(i)
    z = np.zeros(1)
    peaks = nlp.formulation.block_cb.peaks(z)[k]
    cap = capacity_of_model(models[0])
    lo, hi = cap.vertical
    case = nlp.cases[0]
    for spec, acc in zip(nlp.runs.specs, peaks):
        irr = realisation_irregularity(pr, case, spec.seed, model=models[0])
        r = simulate(models[0], 1000 / 3.6, irr, dt=pr.dt, distance=300.0, fade_in=0.0)
        f = np.concatenate([r[n] for n in r.channels if n.startswith("force_vertical_")])
        band = np.max(np.abs(f - 0.5 * (lo + hi))) / (0.5 * (hi - lo))
        assert band <= acc <= band * 1.05  # KS + interpolation bound: conservative, close


def test_capacity_groups_are_the_bands_and_can_be_switched_off():
    from hldesign.design.sample import SampleFormulation

    m = build_capsule_model("kisilowski2020", layout="3d", guideway="rigid")
    cap = capacity_of_model(m)
    on = dict(SampleFormulation()._designer_groups(m, True))
    off = dict(SampleFormulation()._designer_groups(m, False))
    assert "magnet capacity vertical" in on and "magnet capacity lateral" in on
    assert not any(g.startswith("magnet capacity") for g in off)
    for direction, (low, high) in (("vertical", cap.vertical), ("lateral", cap.lateral)):
        chans = on[f"magnet capacity {direction}"]
        assert len(chans) == 4  # every magnet set
        for name, comb, half, centre in chans:
            assert list(comb) == [name.split()[-1]] and name.split()[-1].startswith(
                f"force_{direction}_")
            assert centre - half == pytest.approx(low) and centre + half == pytest.approx(high)
