"""Stochastic response to a random track profile from the frequency domain.

For a one-sided spatial PSD ``S(Omega)`` [m^2/(rad/m)] crossed at speed ``v``,
the temporal PSD is ``S_t(omega) = S(omega / v) / v`` [m^2/(rad/s)] and the
variance of a linear output with track transmissibility ``H(j omega)``
(:func:`hldesign.linear.frequency.track_frequency_response`: all magnets, their
delays and the magnet averaging) is

.. math::

    \\sigma^2 = \\int_{\\omega_1}^{\\omega_2} |H(j\\omega)|^2 S_t(\\omega)\\, d\\omega
             = \\int_{\\Omega_1}^{\\Omega_2} |H(j v \\Omega)|^2 S(\\Omega)\\, d\\Omega

over the synthesised band ``Omega in [2 pi / lambda_max, 2 pi / lambda_min]``.
The spectral moments ``lambda_k`` (``omega^k`` in the integrand, ``omega = v Omega``)
give Rice's zero up-crossing rate (:attr:`StochasticResponse.zero_crossing_rate`); the
symbolic version with exact parameter derivatives is
:func:`hldesign.design.spectral.spectral_moments_function`.
This is the r.m.s. that a time-domain run with
:meth:`hldesign.irregularity.TrackIrregularity.from_psd` (same band) gives in
steady state, at the cost of one linear solve per frequency.  The integral is
evaluated with the trapezoidal rule on a log-spaced grid of ``Omega``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hldesign.errors import ParameterError
from hldesign.irregularity import GermanHighSpeedPSD
from hldesign.linear.frequency import track_frequency_response

__all__ = ["StochasticResponse", "stochastic_response", "DEFAULT_OUTPUTS"]

#: Gaps and car-body accelerations.
DEFAULT_OUTPUTS = ("gap_vertical_", "acc_carbody_vertical")


@dataclass
class StochasticResponse:
    """R.m.s. outputs under a random track profile.

    Attributes
    ----------
    speed : float
        [m/s].
    rms : dict[str, float]
        Standard deviation of each output (model units).
    units : dict[str, str]
        Units.
    band : tuple of float
        Spatial band ``(Omega_1, Omega_2)`` [rad/m].
    psd : object
        The spectrum.
    moments : dict[str, tuple]
        One-sided spectral moments ``(lambda_0, lambda_1, lambda_2, lambda_4)`` of each
        output, ``lambda_k = int omega^k |H|^2 S_t d omega`` (``omega`` temporal [rad/s]).
    """

    speed: float
    rms: dict
    units: dict
    band: tuple
    psd: object
    moments: dict = field(default_factory=dict)

    @property
    def zero_crossing_rate(self) -> dict:
        """Rice's mean zero up-crossing rate ``sqrt(lambda_2 / lambda_0) / (2 pi)`` [1/s]."""
        return {k: math.sqrt(m[2] / m[0]) / (2 * math.pi) if m[0] > 0 else 0.0
                for k, m in self.moments.items()}

    def table(self) -> str:
        """Text table."""
        lines = [f"r.m.s. response at {self.speed:.1f} m/s ({3.6 * self.speed:.0f} km/h), "
                 f"band {self.band[0]:.4g}-{self.band[1]:.4g} rad/m, "
                 f"{getattr(self.psd, 'name', self.psd)}"]
        nu = self.zero_crossing_rate
        for k, v in self.rms.items():
            extra = f"   nu0+ {nu[k]:.3g} Hz" if k in nu else ""
            lines.append(f"  {k:<32}{v:>12.4g} {self.units.get(k, '')}{extra}")
        return "\n".join(lines)


def stochastic_response(model, speed: float, psd=None, outputs=None, *,
                        direction: str = "vertical", wavelength_min: float = 1.0,
                        wavelength_max: float = 300.0, n_points: int = 4000,
                        parameters=None, position=None, sys=None) -> StochasticResponse:
    """R.m.s. outputs of the linearised model under a track PSD at ``speed``.

    Parameters
    ----------
    model : Model
        Capsule model (rigid guideway, or the frozen flexible one).
    speed : float
        Vehicle speed [m/s] (> 0).
    psd : Spectrum, optional
        One-sided spatial PSD [m^2/(rad/m)] (default German low-interference,
        vertical profile or alignment by ``direction``).
    outputs : list of str, optional
        Outputs (default: all vertical gaps and car-body vertical accelerations).
    direction : {"vertical", "lateral"}
        Which track profile.
    wavelength_min, wavelength_max : float
        Band of the profile [m] (as the synthesis).
    n_points : int
        Integration points (log-spaced in Omega).
    parameters, position, sys
        As :func:`hldesign.linear.frequency.track_frequency_response`.

    Returns
    -------
    StochasticResponse
    """
    if not (np.isfinite(speed) and speed > 0):
        raise ParameterError(f"speed = {speed!r} m/s must be > 0")
    if not (0 < wavelength_min < wavelength_max):
        raise ParameterError("need 0 < wavelength_min < wavelength_max")
    if psd is None:
        psd = GermanHighSpeedPSD("low", "vertical" if direction == "vertical" else "alignment")
    if outputs is None:
        pre = DEFAULT_OUTPUTS if direction == "vertical" else ("gap_lateral_",
                                                                "acc_carbody_lateral")
        outputs = [n for n in model.output_names if any(n.startswith(p) for p in pre)]
    band = (2 * math.pi / wavelength_max, 2 * math.pi / wavelength_min)
    Omega = np.geomspace(*band, int(n_points))
    fr = track_frequency_response(model, speed, speed * Omega / (2 * math.pi), outputs,
                                  direction, position, parameters, sys)
    S = np.asarray(psd(Omega), dtype=float)
    g = np.abs(fr.response[:, 0, :]) ** 2 * S[None, :]
    w = speed * Omega
    lam = np.stack([np.trapezoid(g * w[None, :] ** k, Omega, axis=1) for k in (0, 1, 2, 4)],
                   axis=1)
    rms = {o: float(math.sqrt(v)) for o, v in zip(outputs, lam[:, 0])}
    moments = {o: tuple(float(x) for x in row) for o, row in zip(outputs, lam)}
    units = {o: model.output_units.get(o, "?") for o in outputs}
    return StochasticResponse(float(speed), rms, units, band, psd, moments)
