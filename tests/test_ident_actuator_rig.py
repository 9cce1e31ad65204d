"""Issue 22: adding the actuator component to the rig needs no new physics code in
``hldesign/identification/``.

The rig with its voice coils is the shared rig model plus the shared
:class:`~hldesign.model.components.actuator.SecondaryActuators` component
(:func:`hldesign.rig.actuators.build_active_rig`); its log is simulated from that
model (:func:`hldesign.rig.hil.simulate_hil` with ``components=``) and identified by
the unchanged :func:`hldesign.identify`.  Physics checked:

* coils present but not commanded (open-loop, zero command: a passive coil in
  parallel with the spring): the passive secondary is recovered (c 5 %, k 2 %,
  gain 2 %, every truth covered by issue 22's rule) -- the identifier needs to know
  nothing about the component;
* coils running the sampled skyhook law: the load cells measure the coil force
  too (Newton's law on the car body still holds), so the load-cell gain from
  Newton's law is right; the secondary law ``F = k dz + c dv`` is not, and the
  fit is flagged inadequate instead of reporting a spring that is not there;
* no module of ``hldesign.identification`` imports the actuator component or
  names any actuator quantity (no special case).
"""

from __future__ import annotations

import ast
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import hldesign.identification as ident_pkg
from hldesign.identification.identify import identify
from hldesign.identification.newton_gain import newton_gain
from hldesign.model.components.actuator import SecondaryActuators
from hldesign.rig.actuators import build_active_rig, rig_actuator_parameters
from hldesign.rig.hil import NOISE_SIGMA, OUTPUTS, simulate_hil, synthetic_irregularity
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import RigParameters

FREE = ("c_secondary", "k_secondary", "loadcell_gain")
TOL = {"c_secondary": 0.05, "k_secondary": 0.02, "loadcell_gain": 0.02}


def _active_log(law: str, seed: int = 3) -> tuple[RigLog, RigParameters, np.ndarray]:
    """A 10 s vertical log of the design rig with the voice coils running ``law``, its
    rig, and the front coil's force [N]."""
    p = RigParameters.design("vertical")
    extra = rig_actuator_parameters("krri2021_reduced", "vertical", law)
    sampled = law != "open-loop"
    # the rig model these components make is the shared one (build_active_rig)
    rig = build_active_rig("krri2021_reduced", "vertical", law, sampled=sampled,
                           rig_parameters=p)
    assert any(n.startswith("force_actuator_") for n in rig.plant.output_names)
    acts = SecondaryActuators(law, directions=("vertical",), sampled=sampled)
    t, zg1, zg2 = synthetic_irregularity("vertical", 10.0, seed, 1.0, dt=p.controller_period)
    y = simulate_hil(p, t, zg1, zg2, components=[acts], extra_parameters=extra,
                     outputs=("force_actuator_vertical_front",))
    rng = np.random.default_rng(seed + 11)
    out = {n: y[n] + rng.normal(0.0, NOISE_SIGMA[n], t.size) for n in OUTPUTS}
    meta = {"format": "hldesign-rig-log 1", "direction": "vertical", "scale": "0.1",
            "sample_rate_hz": "1000", "speed_kmh_full_scale": "1000", "note": law}
    log = RigLog(t=t, zg1=zg1, zg2=zg2, direction="vertical", sample_rate_hz=1000.0,
                 metadata=meta, scale=0.1, speed_kmh_full_scale=1000.0, note=law, **out)
    return log, p, y["force_actuator_vertical_front"]


def test_coils_present_but_passive_the_secondary_is_recovered():
    log, p, f_act = _active_log("open-loop")
    assert np.max(np.abs(f_act)) == 0.0   # not commanded
    r = identify([log], free=FREE, model="carbody", split_half=False)
    assert r.adequate
    truth = p.canonical()
    for name in FREE:
        est, (lo, hi) = r.estimates[name], r.ci95[name]
        assert abs(est / truth[name] - 1) < TOL[name], (name, est, truth[name])
        # issue 22's coverage rule: inside the 95 % interval, or within a quarter of
        # the tolerance
        assert lo <= truth[name] <= hi or abs(est / truth[name] - 1) < TOL[name] / 4, (
            name, lo, hi, truth[name])


def test_skyhook_coils_gain_from_newton_and_the_fit_is_flagged():
    log, p, f_act = _active_log("skyhook")
    assert np.std(f_act) > 0.2 * np.std(log.F1)   # the coils carry a sizeable force
    g = newton_gain([log], p.m_carbody)["estimate"]
    assert g == pytest.approx(p.loadcell_gain, rel=0.02)
    r = identify([log], free=FREE, model="carbody", split_half=False)
    assert not r.adequate
    assert r.estimates["loadcell_gain"] == pytest.approx(p.loadcell_gain, rel=0.02)


_FORBIDDEN_IMPORTS = ("hldesign.model.components.actuator", "hldesign.rig.actuators")
_FORBIDDEN_NAMES = ("SecondaryActuators", "ActuatorLaw", "build_active_rig",
                    "rig_actuator_parameters", "force_actuator", "actuator_command",
                    "skyhook", "groundhook", "voice_coil")


def test_identification_never_imports_or_special_cases_the_actuator():
    root = Path(ident_pkg.__file__).parent
    mods = [root / f"{m.name}.py" for m in pkgutil.iter_modules([str(root)])]
    assert len(mods) > 10
    for path in mods:
        src = path.read_text(encoding="utf-8")
        tree = ast.parse(src)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert node.module not in _FORBIDDEN_IMPORTS, (path.name, node.module)
                if node.module == "hldesign.rig":
                    assert "actuators" not in [a.name for a in node.names], path.name
            elif isinstance(node, ast.Import):
                for a in node.names:
                    assert a.name not in _FORBIDDEN_IMPORTS, (path.name, a.name)
        for word in _FORBIDDEN_NAMES:
            assert word not in src, (path.name, word)
