"""hldesign's 3d flexible-guideway model against an independent hand-written implementation.

``benchmarks/handwritten_numba.py`` codes the equations of ``docs/model.md``
(3d capsule, linear magnets, 2-slot span window, shape functions and window
index recomputed from the vehicle position) directly in numba, without the
CasADi builder.  Same RK4 scheme and step, so the histories must agree to
rounding.  The irregularity averages the engine feeds both are checked
separately against quadrature of the profile.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hldesign.irregularity import SineProfile, TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate
from hldesign.simulation.schedule import build_schedule

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
hw = pytest.importorskip("handwritten_numba", reason="numba (the 'bench' extra) not installed")


@pytest.fixture(scope="module")
def model():
    # the hand-written loop codes the laterally rigid spans (vertical bending only)
    return build_capsule_model("kisilowski2020", layout="3d", transverse_modes_per_span=0)


def _compare(model, speed, irr, distance, dt, parameters=None):
    res = simulate(model, speed, irr, distance=distance, dt=dt, parameters=parameters,
                   fade_in=0.0)
    X0 = res.metadata["start_position_m"]
    n = res.metadata["n_steps"]
    sched = build_schedule(model, speed, dt, n, X0, irr)
    h = hw.HandwrittenCapsule(model, sched, speed, dt, X0, parameters)
    Xs, n0s = h.run(inline_shapes=True)
    assert np.array_equal(n0s, sched.n0)
    assert sched.shift.sum() >= 2  # the run crosses span boundaries (window shifts)
    ch = h.outputs(Xs, n0s, inline_shapes=True)
    for name in ch:
        if name.startswith(("gap_", "acc_carbody")):
            ref = res[name]
            scale = np.max(np.abs(ref))
            assert scale > 0
            assert np.max(np.abs(ch[name] - ref)) <= 1e-9 * scale, name
    return res


def test_psd_irregularity_crossing_matches_hand_written(model):
    """100 m at 2000 km/h on German low irregularity: gaps and accelerations to 1e-9."""
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    res = _compare(model, kmh(2000.0), irr, 100.0, 1e-4)
    assert np.max(np.abs(res["gap_vertical_front_left"])) > 1e-4  # a non-trivial response


def test_sine_track_other_parameters_match_hand_written(model):
    """Slower run, a vertical sine and changed stiffnesses/damping ratio."""
    irr = TrackIrregularity(vertical=SineProfile(amplitude=2e-3, wavelength=20.0),
                            lateral=SineProfile(amplitude=1e-3, wavelength=33.0))
    over = {"primary.vertical_stiffness": 4.0e7, "secondary.lateral_damping": 6.0e4,
            "guideway.damping_ratio": 0.02}
    _compare(model, kmh(600.0), irr, 80.0, 2e-4, over)


def test_schedule_irregularity_is_the_magnet_average(model):
    """The irregularity inputs are the profile's mean over the magnet (Gauss quadrature)."""
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    v, dt, X0 = kmh(2000.0), 1e-4, -11.5
    sched = build_schedule(model, v, dt, 400, X0, irr)
    nodes, weights = np.polynomial.legendre.leggauss(200)
    idx = {n: i for i, n in enumerate(model.input_names)}
    for ch in model.magnets:
        for k in (0, 137, 400):
            x = X0 + v * dt * k + ch.offset
            pts = x + 0.5 * ch.length * nodes
            for prof, name in ((irr.vertical, ch.vertical_input), (irr.lateral, ch.lateral_input)):
                mean = 0.5 * np.sum(weights * prof(pts))
                got = sched.u_start[idx[name], k]
                assert math.isclose(got, mean, rel_tol=1e-5, abs_tol=1e-9), (name, k)
