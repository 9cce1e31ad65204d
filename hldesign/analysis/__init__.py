"""Analysis of time histories: spectra, ride comfort and clearance checks.

Everything here works on plain numpy arrays sampled at a constant time step
and is independent of the capsule model.
"""

from hldesign.analysis.clearance import ChannelClearance, ClearanceReport, check_clearance
from hldesign.analysis.comfort import (
    ISO2631_PARAMETERS,
    iso2631_vdv,
    iso2631_weighted_rms,
    iso2631_weighted_signal,
    iso2631_weighting,
    sperling_weighting,
    sperling_wz,
    weighting_magnitude,
)
from hldesign.analysis.deck import DeckAccelerationReport, deck_acceleration_report
from hldesign.analysis.forces import ForceCapacity, ForceReport, force_report, magnet_capacity
from hldesign.analysis.spectra import (
    SpectralPeak,
    amplitude_spectrum,
    spectral_peaks,
    welch_psd,
)

__all__ = [
    "DeckAccelerationReport", "deck_acceleration_report",
    "ForceCapacity", "ForceReport", "force_report", "magnet_capacity",
    "ISO2631_PARAMETERS",
    "ChannelClearance",
    "ClearanceReport",
    "SpectralPeak",
    "amplitude_spectrum",
    "check_clearance",
    "iso2631_vdv",
    "iso2631_weighted_rms",
    "iso2631_weighted_signal",
    "iso2631_weighting",
    "sperling_weighting",
    "sperling_wz",
    "spectral_peaks",
    "weighting_magnitude",
    "welch_psd",
]
