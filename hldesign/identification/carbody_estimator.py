"""The car-body estimator (``model="carbody"``), the default for real rigs.

The physical car body and secondary driven by the measured (smoothed) platform
motion, output error by Levenberg–Marquardt, adequacy tests and the
prediction-error refinement on a commanded platform
(:func:`hldesign.identification.identify_physical.identify_carbody`).  It is
the fallback of ``model="auto"``.
"""

from __future__ import annotations

from hldesign.errors import HLDesignError, ParameterError
from hldesign.identification.estimator import Estimator, FitOptions

__all__ = ["CarBodyEstimator"]


class CarBodyEstimator(Estimator):
    """Car body + secondary on the measured platform motion (+ prediction-error refinement)."""

    name = "carbody"
    summary = ("the physical car body and secondary driven by the measured platform motion, "
               "tested for adequacy, refined by the prediction-error fit")
    solvers = ("levenberg-marquardt",)
    auto_order = 100

    def eligible(self, logs, free, fixed) -> tuple[bool, str]:
        """Eligible when the names are the car-body model's and each log has 200 samples."""
        from hldesign.identification.identify_physical import _check

        try:
            _check(logs, free, fixed)
        except (HLDesignError, ValueError) as exc:
            return False, str(exc)
        return True, ""

    def fit(self, logs, free, fixed, options: FitOptions):
        """The car-body fit (:func:`.identify_physical.identify_carbody`)."""
        from hldesign.identification.identify_physical import identify_carbody

        if options.solver not in (None,) + self.solvers:
            raise ParameterError(f"identify: solver {options.solver!r} is for model='loop'; "
                                 "the car-body model uses 'levenberg-marquardt'")
        return identify_carbody(logs, free=free, fixed=fixed, initial=options.initial,
                                max_iter=options.max_iter, split_half=options.split_half,
                                prediction_error=options.prediction_error)
