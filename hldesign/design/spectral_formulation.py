"""Spectral constraint formulation (``constraint="spectral"``): the clearance question from spectra.

For every statistical load case, :func:`hldesign.design.spectral.spectral_peak_function`
gives a CasADi function ``p -> predicted peak [m]`` per gap channel: the value exceeded
with the per-channel probability over the route (variances from the gap spectra with
``H(jw; p)`` symbolic, the Rice / Vanmarcke extreme-value factor, plus the
deterministic span-passing peak on flexible guideways).  The rows are
``peak / ((1 - margin) L) <= 1``; their gradients are exact.  Only the comfort
objective needs time-domain crossings (one realisation per case, the tuning seed
stream).

What it neglects (see :mod:`hldesign.design.spectral`): the moving-load coupling of the
random part (the random response uses the rigid-guideway linearisation) and nonlinear
EMS; :func:`hldesign.design.verify.monte_carlo` measures that.
"""

from __future__ import annotations

import numpy as np

from hldesign.design.cases import realisation_seeds
from hldesign.design.formulation import ConstraintBlock, ConstraintFormulation, row_entry
from hldesign.design.runs import RunSpec

__all__ = ["SpectralFormulation"]


class SpectralFormulation(ConstraintFormulation):
    """Rows ``predicted peak / ((1 - m) L) <= 1`` per statistical case and gap channel."""

    name = "spectral"
    statistical = True

    def __init__(self, comfort_realisations: int = 1):
        self.comfort_realisations = int(comfort_realisations)

    def run_specs(self, nlp):
        pr = nlp.problem
        if pr.question.track_gain != 1.0:
            from hldesign.errors import ParameterError

            raise ParameterError(f"track_gain = {pr.question.track_gain:g}: the spectral "
                                 "formulation uses the published spectrum (gain 1: "
                                 "--track-gain 1); use constraint='sample' for another gain")
        return [RunSpec(c.variant, c.speed_kmh, s, f"{c.label}_r{j}", ci)
                for ci, c in enumerate(nlp.cases)
                for j, s in enumerate(realisation_seeds(ci, self.comfort_realisations,
                                                        pr.formulation.sample_seed))]

    def build(self, nlp):
        from hldesign.design.spectral import spectral_peak_function

        pr = nlp.problem
        bound = 1.0 - pr.question.margin
        exprs, rows = [], []
        self.functions = []
        for case in nlp.cases:
            m = nlp.models[case.variant]
            lim, _ = nlp.channels(m)
            n_ch = len(lim)
            f, chans = spectral_peak_function(m, case, nlp.names,
                                              probability=pr.question.probability / max(1, n_ch))
            peaks = f(nlp.p)
            for i, ch in enumerate(chans):
                if ch not in lim:
                    continue
                exprs.append(peaks[i] / (bound * lim[ch]))
                rows.append({"case": case.label, "channel": ch, "kind": "spectral",
                             "limit": lim[ch], "bound": bound,
                             "info": {"speed_kmh": case.speed_kmh, "seed": None,
                                      "variant": case.variant}})
            self.functions.append((case, f, chans))
        import casadi as ca

        n = len(exprs)
        return ConstraintBlock(ca.vertcat(*exprs), -np.inf * np.ones(n), np.ones(n), rows)

    def report(self, nlp, z, lam):
        g = nlp.block_values(z)
        out = []
        for r, gv, lm in zip(nlp.block.rows, g, np.abs(lam)):
            bound = r.get("bound", 1.0)
            out.append(row_entry(nlp, r, gv * bound * r["limit"], lm, bound,
                                 {"d_objective_d_limit": -nlp.J0 * float(lm) / r["limit"]}))
        return out
