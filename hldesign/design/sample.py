"""Robust, sample-based constraint formulation (``constraint="sample"``, the default).

The design question: at speed ``v`` on track of a spectrum, over the route, the
probability that any gap reaches its clearance in one crossing stays below ``p``.

For each statistical load case the formulation simulates ``N = realisations``
independent tracks (seeds of :func:`~hldesign.design.cases.realisation_seeds`, never
the verification's) and, for each *limit group* (vertical gaps, lateral gaps, and the
designer's secondary working space and magnet force when the parameter set has them):

1. **Peak between samples.**  Every sample ``s_k`` (signal / limit) is raised by the
   local parabolic overshoot bound ``|s_{k+1} - 2 s_k + s_{k-1}| / 8``: the peak of the
   parabola through three samples whose maximum lies within half a step of ``t_k`` is at
   most that, so a finer re-simulation does not find a higher peak between samples.
2. **Smooth conservative peak over time.**  ``KS = ln(sum exp(rho e)) / rho >= max e``
   over all samples, channels of the group and both signs (Kreisselmeier-Steinhauser).
3. **Quantile over realisations.**  The peaks of a stationary Gaussian response over
   a long route are Gumbel-distributed in the limit (and lighter-tailed before it, so
   the Gumbel quantile is conservative).  With mean ``m`` and standard deviation ``s`` of
   the ``N`` peaks, the quantile exceeded with probability ``p_g`` is
   ``m + kappa(p_g) s``, ``kappa = sqrt(6)/pi (-ln(-ln(1 - p_g)) - 0.5772)``;
   ``m`` and ``s`` are replaced by their upper ``confidence`` bounds (Student t and
   chi-square) for the finite ``N``, and ``p_g = p / (number of groups)`` (union bound).
4. **Band margin.**  The tuning runs resolve wavelengths >= ``10 v dt`` only; the
   magnet-averaged variance of the omitted band (down to ``wavelength_min``) is added
   as ``kappa sigma_omitted`` (at those frequencies the frame does not follow the track,
   so the gap transfer is ~1).

The constraint per case and group is ``Q / (1 - margin) <= 1``; everything is a CasADi
expression of the crossings' outputs, whose exact sensitivities the NLP has, so the
gradient is exact.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy import stats

from hldesign.design.cases import realisation_seeds
from hldesign.design.formulation import (
    ConstraintBlock,
    ConstraintFormulation,
    _design_section,
    row_entry,
)
from hldesign.design.runs import RunSpec

__all__ = ["SampleFormulation", "gumbel_factor", "quantile_factors", "omitted_band_sigma"]

EULER_GAMMA = 0.5772156649015329


def gumbel_factor(p: float) -> float:
    """``kappa`` with ``P(X > mean + kappa std) = p`` for a Gumbel (max) variable."""
    return math.sqrt(6.0) / math.pi * (-math.log(-math.log1p(-p)) - EULER_GAMMA)


def quantile_factors(n: int, p: float, confidence: float) -> tuple[float, float]:
    """``(a, b)``: the conservative quantile is ``mean + a s + b s`` from ``n`` samples.

    ``a = t_{conf, n-1} / sqrt(n)`` (upper bound of the mean), ``b = kappa(p)
    sqrt((n - 1) / chi2_{1-conf, n-1})`` (upper bound of the standard deviation).
    """
    if confidence <= 0.5:
        return 0.0, gumbel_factor(p)
    a = float(stats.t.ppf(confidence, n - 1)) / math.sqrt(n)
    b = gumbel_factor(p) * math.sqrt((n - 1) / float(stats.chi2.ppf(1 - confidence, n - 1)))
    return a, b


def omitted_band_sigma(level, direction, lam_lo, lam_hi, magnet_length) -> float:
    """Std [m] of the magnet-averaged profile in the band ``lam_lo <= lambda <= lam_hi``."""
    from hldesign.irregularity import GermanHighSpeedPSD

    if lam_hi <= lam_lo:
        return 0.0
    S = GermanHighSpeedPSD(level, direction)
    W = np.linspace(2 * np.pi / lam_hi, 2 * np.pi / lam_lo, 4000)
    avg = np.sinc(W * magnet_length / (2 * np.pi)) ** 2
    return float(np.sqrt(np.trapezoid(S(W) * avg, W)))


def _frames(model):
    out = {}
    for c in model.magnets:
        out.setdefault(c.name.split("_")[0], []).append(c.offset)
    return {f: float(np.mean(v)) for f, v in out.items()}


class SampleFormulation(ConstraintFormulation):
    """Robust constraints from ``realisations`` sampled tracks per statistical case."""

    name = "sample"
    smoothing = 1e-4  # of |second difference| (scaled units): keeps the bound differentiable

    def run_specs(self, nlp):
        pr = nlp.problem
        specs = []
        for ci, case in enumerate(nlp.cases):
            for j, seed in enumerate(realisation_seeds(ci, pr.realisations, pr.sample_seed)):
                specs.append(RunSpec(case.variant, case.speed_kmh, seed,
                                     f"{case.label}_r{j}", ci))
        return specs

    # ---- limit groups -----------------------------------------------------------------
    def _groups(self, nlp, model, lim):
        """``[(group, [(channel, {output: coefficient}, limit)])]`` of a model."""
        groups = []
        for kind in ("vertical", "lateral"):
            ch = [(n, {n: 1.0}, L) for n, L in lim.items() if n.startswith(f"gap_{kind}")]
            if ch:
                groups.append((f"gap {kind}", ch))
        other = [n for n in lim if not n.startswith(("gap_vertical", "gap_lateral"))]
        if other:
            groups.append(("gap", [(n, {n: 1.0}, lim[n]) for n in other]))
        if nlp.problem.design_limits:
            groups += self._designer_groups(model)
        return groups

    def _designer_groups(self, model):
        data = _design_section(model.parameter_set)
        names = set(model.output_names)
        groups = []
        frames = _frames(model)
        if "secondary_vertical_stroke" in data and {"disp_carbody_vertical",
                                                    "disp_carbody_pitch"} <= names:
            ch = [(f"secondary stroke vertical {f}",
                   {f"disp_frame_vertical_{f}": 1.0, "disp_carbody_vertical": -1.0,
                    "disp_carbody_pitch": x}, data["secondary_vertical_stroke"])
                  for f, x in frames.items() if f"disp_frame_vertical_{f}" in names]
            groups.append(("secondary stroke vertical", ch))
        if "secondary_lateral_stroke" in data and {"disp_carbody_lateral",
                                                   "disp_carbody_yaw"} <= names:
            h = float(model.parameter_set.get("vehicle.carbody_cg_height", 0.0) or 0.0)
            ch = []
            for f, x in frames.items():
                if f"disp_frame_lateral_{f}" in names:
                    comb = {f"disp_frame_lateral_{f}": 1.0, "disp_carbody_lateral": -1.0,
                            "disp_carbody_yaw": -x}
                    if "disp_carbody_roll" in names:
                        comb["disp_carbody_roll"] = -h
                    ch.append((f"secondary stroke lateral {f}", comb,
                               data["secondary_lateral_stroke"]))
            groups.append(("secondary stroke lateral", ch))
        forces = [n for n in model.output_names if n.startswith("force_vertical_")]
        if "magnet_dynamic_force_fraction" in data and forces:
            ps = model.parameter_set
            mass = ps["vehicle.carbody_mass"] + len(frames) * ps["vehicle.frame_mass"]
            static = mass * ps["environment.gravity"] / len(forces)
            cap = data["magnet_dynamic_force_fraction"] * static
            groups.append(("magnet force vertical",
                           [(n, {n: 1.0}, cap) for n in forces]))
        return [g for g in groups if g[1]]

    def extra_outputs(self, nlp, model):
        lim, _ = nlp._channels(model)
        outs = []
        for _g, ch in self._groups(nlp, model, lim):
            for _n, comb, _L in ch:
                outs += [o for o in comb if o not in lim and o not in outs]
        return outs

    # ---- build ------------------------------------------------------------------------
    def start(self, nlp, z):
        pr = nlp.problem
        self.groups = {}
        for g, m in enumerate(nlp.models):
            lim, _ = nlp._channels(m)
            self.groups[g] = self._groups(nlp, m, lim)
        n_groups = max(len(v) for v in self.groups.values())
        self.p_group = pr.probability / n_groups
        self.factors = quantile_factors(pr.realisations, self.p_group, pr.confidence)

    def _signal(self, run, comb):
        outs = run["outputs"]
        return sum(c * run["Y"][outs.index(o), :] for o, c in comb.items())

    def _run_peak(self, run, channels, rho):
        """KS of the interpolation-raised |signal| / limit over channels and time."""
        parts = []
        eps = self.smoothing
        for _name, comb, L in channels:
            s = self._signal(run, comb) / L
            d2 = s[2:] - 2 * s[1:-1] + s[:-2]
            over = ca.sqrt(d2**2 + eps**2) / 8.0
            mid = s[1:-1]
            parts += [mid + over, -mid + over]
        e = ca.horzcat(*parts).T
        return ca.logsumexp(rho * e) / rho

    def _band_margin(self, nlp, case, group):
        if not group.startswith("gap"):
            return 0.0
        pr = nlp.problem
        m = nlp.models[case.variant]
        lam_tune = max(case.wavelength_min, 10.0 * case.speed_kmh / 3.6 * pr.dt)
        direction = "alignment" if "lateral" in group else "vertical"
        length = max((c.length for c in m.magnets), default=0.0)
        sigma = omitted_band_sigma(case.level, direction, case.wavelength_min, lam_tune, length)
        lim, _ = nlp._channels(m)
        L = min(v for n, v in lim.items() if direction[:3] in n or group == "gap") \
            if lim else 1.0
        return gumbel_factor(self.p_group) * sigma / L

    def build(self, nlp):
        pr = nlp.problem
        a, b = self.factors
        exprs, rows = [], []
        self.peak_fns = []
        for ci, case in enumerate(nlp.cases):
            runs = [r for r in nlp.runs_info if r["case_index"] == ci]
            for group, channels in self.groups[case.variant]:
                peaks = ca.vertcat(*[self._run_peak(r, channels, pr.ks_rho) for r in runs])
                n = len(runs)
                mean = ca.sum1(peaks) / n
                std = ca.sqrt(ca.sum1((peaks - mean) ** 2) / (n - 1) + 1e-12)
                band = self._band_margin(nlp, case, group)
                q = mean + (a + b) * std + band
                bound = 1.0 - pr.margin if group.startswith("gap") else 1.0
                exprs.append(q / bound)
                self.peak_fns.append(ca.Function("peaks", [nlp.z], [peaks, mean, std]))
                rows.append({"case": case.label, "channel": group, "kind": "sample",
                             "limit": min(L for _n, _c, L in channels), "bound": bound,
                             "band_margin": band,
                             "info": {"speed_kmh": case.speed_kmh, "seed": None,
                                      "variant": case.variant}})
        n = len(exprs)
        return ConstraintBlock(ca.vertcat(*exprs), -np.inf * np.ones(n), np.ones(n), rows)

    def violation(self, nlp, z):
        return nlp.block_violation(z)

    def report(self, nlp, z, lam):
        out = []
        g = nlp.block_values(z)
        g0 = nlp.block_values(nlp.z_start)
        k = 0
        for r, gv, g0v, lm in zip(nlp.block.rows, g, g0, np.abs(lam)):
            if r["kind"] != "sample":
                out.append(row_entry(nlp, r, gv * r["limit"], lm, nlp.bound_of(r)))
                continue
            peaks, mean, std = (np.asarray(v).ravel() for v in self.peak_fns[k](z))
            k += 1
            bound = r["bound"]
            L = r["limit"]
            out.append(row_entry(nlp, r, gv * bound * L, lm, bound, {
                "quantile": float(gv * bound), "peak_initial": float(g0v * bound * L),
                "probability": self.p_group, "realisation_peaks": [float(x) for x in peaks],
                "mean_peak_fraction": float(mean[0]), "std_peak_fraction": float(std[0]),
                "max_sampled_peak": float(np.max(peaks)) * L,
                "multiplier": float(lm), "d_objective_d_limit": -nlp.J0 * float(lm) / L}))
        return out
