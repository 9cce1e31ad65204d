"""Linear analysis with python-control: linearisation, modes, frequency responses,
EMS gap-controller design and stochastic r.m.s. responses (see ``docs/linear.md``)."""

from hldesign.linear.ems_control import (
    GapControllerDesign,
    MagnetData,
    StepComparison,
    design_gap_controller,
    ems_magnet_plant,
    gain_stability_range,
    gap_reference_step,
    loop_transfer,
    magnet_data,
    open_loop_pole,
)
from hldesign.linear.frequency import (
    FrequencyResponse,
    bode_figure,
    irregularity_frequency_response,
    track_frequency_response,
)
from hldesign.linear.linearize import (
    OperatingPoint,
    irregularity_system,
    linearize,
    operating_point,
)
from hldesign.linear.lqg import LQGDesign, LQGWeights, design_lqg, loop_margins
from hldesign.linear.modes import Mode, modal_analysis, modal_table
from hldesign.linear.stochastic import StochasticResponse, stochastic_response

__all__ = [
    "FrequencyResponse", "GapControllerDesign", "LQGDesign", "LQGWeights", "MagnetData",
    "Mode", "OperatingPoint", "StepComparison", "StochasticResponse", "bode_figure",
    "design_gap_controller", "design_lqg", "ems_magnet_plant", "gain_stability_range",
    "gap_reference_step", "irregularity_frequency_response", "irregularity_system",
    "linearize", "loop_margins", "loop_transfer", "magnet_data", "modal_analysis",
    "modal_table", "open_loop_pole", "operating_point", "stochastic_response",
    "track_frequency_response",
]
