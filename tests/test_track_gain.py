"""The track-quality factor of the tuning load cases (``TuningProblem.track_gain``).

A gain g scales the German spectrum's amplitudes (PSD x g^2): the realisation of a
case is g times the published one, point by point, and the omitted-band sigma scales
with it; refusals are clear.
"""

import numpy as np
import pytest

from hldesign.design import TuningProblem
from hldesign.design.cases import realisation_irregularity
from hldesign.errors import ParameterError


def _case(problem):
    return problem.cases()[0]


def test_gain_scales_the_realisation_amplitudes():
    x = np.linspace(0.0, 600.0, 3001)
    full = TuningProblem(speeds_kmh=(1000.0,))
    half = TuningProblem(speeds_kmh=(1000.0,), track_gain=0.5)
    assert _case(half).track_gain == 0.5 and "amplitudes x 0.5" in _case(half).describe()
    a = realisation_irregularity(full, _case(full), 1_000_000)
    b = realisation_irregularity(half, _case(half), 1_000_000)
    for nm in ("vertical", "lateral"):
        za, zb = getattr(a, nm)(x), getattr(b, nm)(x)
        assert np.std(za) > 0
        np.testing.assert_allclose(zb, 0.5 * za, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("gain", [0.0, -1.0, 11.0])
def test_gain_out_of_range_is_refused(gain):
    with pytest.raises(ParameterError, match="track_gain"):
        TuningProblem(track_gain=gain)


def test_spectral_formulation_refuses_a_gain():
    from hldesign.design.spectral_formulation import SpectralFormulation

    class _NLP:
        problem = TuningProblem(constraint="spectral", track_gain=0.5)
        cases = problem.cases()

    with pytest.raises(ParameterError, match="spectral"):
        SpectralFormulation().run_specs(_NLP())
