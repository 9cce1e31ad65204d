"""The loop-model estimator (``model="loop"``): the whole HIL loop driven by ``zg``.

Output error of the hardware-in-the-loop rig as the example logs were generated,
IPOPT or numpy Gauss–Newton (:func:`hldesign.identification.loop_fit._identify_loop`).
``model="auto"`` tries it first and reports it when it explains every channel
to the spec sensor noise (:data:`LOOP_ACCEPT_RATIO`).
"""

from __future__ import annotations

from hldesign.errors import HLDesignError
from hldesign.identification.estimator import Estimator, FitOptions

__all__ = ["LoopEstimator", "LOOP_ACCEPT_RATIO", "AUTO_LOOP_MAX_ITER"]

#: ``model="auto"`` reports the loop fit only if every channel's residual r.m.s. over the
#: spec sensor noise lies in this range (the loop model then explains the log to the noise).
LOOP_ACCEPT_RATIO = (0.9, 1.05)
#: Iteration limit of that loop stage: a log of the loop model's structure converges in
#: 7-17 iterations (the example logs; lateral_1 needs 17 from the design damping, which
#: sits near the loop's stability limit); one that does not within this limit gets the
#: car-body model.
AUTO_LOOP_MAX_ITER = 25


class LoopEstimator(Estimator):
    """Output error of the whole HIL loop (``"ipopt"`` or ``"gauss-newton"``)."""

    name = "loop"
    summary = ("the whole hardware-in-the-loop rig driven by the commanded irregularity "
               "(IPOPT or numpy Gauss-Newton)")
    solvers = ("ipopt", "gauss-newton")
    auto_order = 0

    def eligible(self, logs, free, fixed) -> tuple[bool, str]:
        """Eligible unless a name is the car-body model's only, or the logs are not at the
        controller rate (the reason is the error :meth:`fit` would raise)."""
        from hldesign.identification.loop_fit import _check_loop_logs
        from hldesign.identification.result import EXTRA_NAMES, _check_request
        from hldesign.rig.parameters import RigParameters

        extra = [n for n in free if n in EXTRA_NAMES]
        if extra:
            return False, f"identify: {extra} only in the car-body model (model='carbody')"
        try:
            direction, _ = _check_request(logs, free)
            _check_loop_logs(logs, fixed or RigParameters.design(direction))
        except (HLDesignError, ValueError) as exc:
            return False, str(exc)
        return True, ""

    def fit(self, logs, free, fixed, options: FitOptions):
        """The loop fit (:func:`hldesign.identification.loop_fit._identify_loop`)."""
        from hldesign.identification.loop_fit import _identify_loop

        o = options
        return _identify_loop(logs, free, fixed, o.initial, o.sigma, o.scale_covariance,
                              o.max_iter, o.tol, o.solver or "ipopt", o.compile)

    def selection_options(self, options: FitOptions) -> FitOptions:
        """At most :data:`AUTO_LOOP_MAX_ITER` iterations when ``auto`` tries it."""
        return options.replace(max_iter=min(options.max_iter, AUTO_LOOP_MAX_ITER))

    def accept(self, result) -> tuple[bool, dict]:
        """Accepted when every channel's residual / noise lies in :data:`LOOP_ACCEPT_RATIO`;
        an accepted fit is marked adequate (it explains the log to the noise)."""
        ratio = result.residual_ratio
        lo, hi = LOOP_ACCEPT_RATIO
        record = {"loop_residual_ratio": dict(ratio)}
        ok = all(lo <= v <= hi for v in ratio.values())
        if ok:
            result.adequate = True
            result.ci95_fisher = dict(result.ci95)
            result.diagnostics = {"warnings": []}
        return ok, record

    def selection_defaults(self) -> dict:
        """The entries of ``diagnostics["model_selection"]`` before this estimator runs."""
        return {"loop_residual_ratio": None, "accept_ratio": list(LOOP_ACCEPT_RATIO)}
