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
   ``m + kappa(p_g) s``, ``kappa = sqrt(6)/pi (-ln(-ln(1 - p_g)) - 0.5772)``; for the
   finite ``N`` the factor is the one-sided Gumbel tolerance factor
   (:func:`quantile_factor`: ``m + k s`` covers the true quantile with probability
   ``confidence``), and ``p_g = p / (number of gap groups)`` (union bound: P(any gap
   reaches its clearance) <= p); each designer limit gets ``p`` of its own.
4. **Band margin.**  The tuning runs resolve wavelengths >= ``10 v dt`` only; the
   magnet-averaged variance of the omitted band (down to ``wavelength_min``) is added
   as ``kappa sigma_omitted`` (at those frequencies the frame does not follow the track,
   so the gap transfer is ~1).

The comfort objective is the mean over the first ``comfort_realisations`` tracks of each
case (the r.m.s. over a route varies little between realisations; the extremes do).

The constraint per case and group is ``Q / (1 - margin) <= 1``; everything is a CasADi
expression of the crossings' outputs, whose exact sensitivities the NLP has, so the
gradient is exact.
"""

from __future__ import annotations

import math

import numpy as np

from hldesign.design.callbacks import DenseCallback
from hldesign.design.cases import realisation_seeds
from hldesign.design.formulation import (
    ConstraintBlock,
    ConstraintFormulation,
    _design_section,
    row_entry,
)
from hldesign.design.runs import RunSpec

__all__ = ["SampleFormulation", "gumbel_factor", "quantile_factor", "omitted_band_sigma"]

EULER_GAMMA = 0.5772156649015329


def gumbel_factor(p: float) -> float:
    """``kappa`` with ``P(X > mean + kappa std) = p`` for a Gumbel (max) variable."""
    return math.sqrt(6.0) / math.pi * (-math.log(-math.log1p(-p)) - EULER_GAMMA)


def quantile_factor(n: int, p: float, confidence: float, trials: int = 20000) -> float:
    """``k`` such that ``mean + k s`` of ``n`` Gumbel samples covers their ``1 - p`` quantile.

    A one-sided tolerance factor: ``P(mean + k s >= q_{1-p}) = confidence`` for samples
    of any Gumbel (location-scale) distribution, ``s`` the sample standard deviation.
    The pivot ``(q_{1-p} - mean) / s`` does not depend on the location and scale, so its
    ``confidence`` quantile is found once by Monte Carlo of standard Gumbel samples
    (fixed seed: deterministic).
    """
    from scipy import stats

    rng = np.random.default_rng(20261215)
    x = stats.gumbel_r.rvs(size=(trials, int(n)), random_state=rng)
    pivot = (stats.gumbel_r.isf(p) - x.mean(axis=1)) / x.std(axis=1, ddof=1)
    return float(np.quantile(pivot, confidence))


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
    statistical = True
    report_evaluations = True
    smoothing = 1e-4  # of |second difference| (scaled units): keeps the bound differentiable

    def run_specs(self, nlp):
        fs = nlp.problem.formulation
        self.comfort_runs = max(1, min(fs.comfort_realisations, fs.realisations))
        specs = []
        for ci, case in enumerate(nlp.cases):
            for j, seed in enumerate(realisation_seeds(ci, fs.realisations, fs.sample_seed)):
                specs.append(RunSpec(case.variant, case.speed_kmh, seed,
                                     f"{case.label}_r{j}", ci))
        return specs

    # ---- limit groups -----------------------------------------------------------------
    def _groups(self, nlp, model, lim, speed=None):
        """``[(group, [(channel, {output: coefficient}, limit)])]`` of a model at ``speed``
        [m/s] (the SC-EDS force capacity depends on it; default ``eds.design_speed``)."""
        groups = []
        for kind in ("vertical", "lateral"):
            ch = [(n, {n: 1.0}, L) for n, L in lim.items() if n.startswith(f"gap_{kind}")]
            if ch:
                groups.append((f"gap {kind}", ch))
        other = [n for n in lim if not n.startswith(("gap_vertical", "gap_lateral"))]
        if other:
            groups.append(("gap", [(n, {n: 1.0}, lim[n]) for n in other]))
        if nlp.problem.question.design_limits:
            groups += self._designer_groups(model, nlp.problem.question.force_capacity, speed)
        return groups

    def _designer_groups(self, model, force_capacity=True, speed=None):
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
        groups += _actuator_groups(model)
        if force_capacity and data.get("magnet_force_capacity", 0.0) > 0.0:
            groups += _capacity_groups(model, [n for n in model.output_names if n in names],
                                       speed)
        return [g for g in groups if g[1]]

    def extra_outputs(self, nlp, model):
        lim, _ = nlp.channels(model)
        outs = []
        for _g, ch in self._groups(nlp, model, lim):
            for c in ch:
                outs += [o for o in c[1] if o not in lim and o not in outs]
        return outs

    # ---- build ------------------------------------------------------------------------
    def start(self, nlp, z):
        pr = nlp.problem
        self.groups = {}  # per (variant, speed): an SC-EDS capacity follows the case speed
        for case in nlp.cases:
            key = (case.variant, case.speed_kmh)
            if key not in self.groups:
                m = nlp.models[case.variant]
                lim, _ = nlp.channels(m)
                self.groups[key] = self._groups(nlp, m, lim, case.speed_kmh / 3.6)
        n_gap = max(sum(g.startswith("gap") for g, _c in v) for v in self.groups.values())
        self.p_group = pr.question.probability / max(1, n_gap)  # P(any gap) <= p: union bound
        fs = pr.formulation
        self.k = quantile_factor(fs.realisations, self.p_group, fs.confidence)
        self.k_design = quantile_factor(fs.realisations, pr.question.probability, fs.confidence)
        self._specs, self.rows = self._row_specs(nlp)

    def reduction(self, nlp, run):
        """The run's KS peaks per limit group, computed in the worker; the trajectory is
        kept for the first ``comfort_runs`` crossings of each case only."""
        rank = sum(r.case_index == run.case_index for r in nlp.runs_info[:run.index + 1])
        chans = [sp["channels"] for sp in self._specs if run.index in sp["runs"]]
        return (_run_peaks, (chans, nlp.problem.formulation.ks_rho, self.smoothing),
                rank <= self.comfort_runs)

    def _band_margin(self, nlp, case, group, channels):
        if not group.startswith("gap"):
            return 0.0
        pr = nlp.problem
        m = nlp.models[case.variant]
        lam_tune = max(case.wavelength_min, 10.0 * case.speed_kmh / 3.6 * pr.question.dt)
        direction = "alignment" if "lateral" in group else "vertical"
        length = max((c.length for c in m.magnets), default=0.0)
        sigma = case.track_gain * omitted_band_sigma(case.level, direction, case.wavelength_min,
                                                     lam_tune, length)
        L = min(ch[2] for ch in channels)
        return gumbel_factor(self.p_group) * sigma / L

    def _row_specs(self, nlp):
        pr = nlp.problem
        specs, rows = [], []
        for ci, case in enumerate(nlp.cases):
            runs = [r.index for r in nlp.runs_info if r.case_index == ci]
            outs = nlp.runs_info[runs[0]].outputs
            for group, channels in self.groups[case.variant, case.speed_kmh]:
                chans = [([(outs.index(o), c) for o, c in ch[1].items()], ch[2],
                          ch[3] if len(ch) > 3 else "force" in group) for ch in channels]
                bound = 1.0 - pr.question.margin if group.startswith("gap") else 1.0
                band = self._band_margin(nlp, case, group, channels)
                gap = group.startswith("gap")
                specs.append({"runs": runs, "channels": chans, "offset": band,
                              "scale": 1.0 / bound, "k": self.k if gap else self.k_design})
                rows.append({"case": case.label, "channel": group, "kind": "sample",
                             "limit": min(ch[2] for ch in channels), "bound": bound,
                             "band_margin": band,
                             "info": {"speed_kmh": case.speed_kmh, "seed": None,
                                      "variant": case.variant}})
        return specs, rows

    def build(self, nlp):
        self.block_cb = SampleQuantiles("sample_quantiles", nlp.runs, self._specs, self.k)
        n = len(self.rows)
        return ConstraintBlock(self.block_cb(nlp.z), -np.inf * np.ones(n), np.ones(n),
                               self.rows)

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
            peaks = self.block_cb.peaks(z)[k]
            mean, std = float(np.mean(peaks)), float(np.std(peaks, ddof=1))
            k += 1
            bound = r["bound"]
            L = r["limit"]
            out.append(row_entry(nlp, r, gv * bound * L, lm, bound, {
                "quantile": float(gv * bound), "peak_initial": float(g0v * bound * L),
                "probability": self.p_group if r["channel"].startswith("gap") else
                nlp.problem.question.probability, "realisation_peaks": [float(x) for x in peaks],
                "mean_peak_fraction": mean, "std_peak_fraction": std,
                "max_sampled_peak": float(np.max(peaks)) * L,
                "multiplier": float(lm), "d_objective_d_limit": -nlp.J0 * float(lm) / L}))
        return out


def _capacity_groups(model, names, speed=None):
    """Force demand <= capacity per magnet set and direction (``design.magnet_force_capacity``).

    Each channel is the band ``low <= F <= high`` of :func:`~hldesign.analysis.forces.
    capacity_of_model` written as ``|F - centre| <= half-width`` (both signs enter the KS
    peak): vertical on the total magnet force (static + dynamic, without an EDS run's
    landing-wheel force; ``low = 0``: an attractive EMS magnet cannot push, a repulsive EDS
    magnet cannot pull), lateral on the dynamic guidance force.  The EDS capacity is taken
    at ``speed`` [m/s] (the case's speed; default ``eds.design_speed``).
    """
    from hldesign.analysis.forces import capacity_of_model

    cap = capacity_of_model(model, speed)
    if cap is None:
        return []
    groups = []
    for direction, band in (("vertical", cap.vertical), ("lateral", cap.lateral)):
        if band is None:
            continue
        low, high = band
        centre, half = 0.5 * (low + high), 0.5 * (high - low)
        ch = []
        for n in names:
            if not n.startswith(f"force_{direction}_"):
                continue
            comb = {n: 1.0}
            wheel = f"force_wheel_{n[len(f'force_{direction}_'):]}"
            if direction == "vertical" and wheel in names:
                comb[wheel] = -1.0
            ch.append((f"magnet capacity {direction} {n}", comb, half, centre))
        if ch:
            groups.append((f"magnet capacity {direction}", ch))
    return groups


def _actuator_groups(model):
    """Limit groups of the active secondary's forces (``actuator.force_limit`` [N] per
    actuator, from zero: the actuators carry no static load), one per direction."""
    ps = model.parameter_set
    if ps is None or "actuator.force_limit" not in ps:
        return []
    groups = []
    for kind in ("vertical", "lateral"):
        ch = [(n, {n: 1.0}, float(ps["actuator.force_limit"]), False)
              for n in model.output_names if n.startswith(f"force_actuator_{kind}_")]
        if ch:
            groups.append((f"actuator force {kind}", ch))
    return groups


def _run_peaks(Y, dY, groups, rho, eps):
    """``[(KS peak, gradient)]`` of one run for each group's channels (worker side)."""
    return [_run_peak(Y, dY, ch, rho, eps) for ch in groups]


def _run_peak(Y, dY, channels, rho, eps):
    """KS of the interpolation-raised |signal| / limit of one run, and its gradient."""
    es, des = [], []
    for terms, L, relative in channels:
        sig = sum(c * Y[i] for i, c in terms) / L
        dsig = sum(c * dY[:, i, :] for i, c in terms) / L
        if relative is True:  # force: the excursion from the static load at t = 0
            sig, dsig = sig - sig[0], dsig - dsig[0]
        elif relative is not False:  # a band [centre - L, centre + L] (force capacity)
            sig = sig - float(relative) / L
        d2 = sig[2:] - 2 * sig[1:-1] + sig[:-2]
        dd2 = dsig[2:] - 2 * dsig[1:-1] + dsig[:-2]
        root = np.sqrt(d2**2 + eps**2)
        over, dover = root / 8.0, (d2 / (8.0 * root))[:, None] * dd2
        es += [sig[1:-1] + over, -sig[1:-1] + over]
        des += [dsig[1:-1] + dover, -dsig[1:-1] + dover]
    e = np.concatenate(es)
    de = np.vstack(des)
    top = float(e.max())
    w = np.exp(rho * (e - top))
    ks = top + math.log(w.sum()) / rho
    return ks, (w / w.sum()) @ de


class SampleQuantiles(DenseCallback):
    """``z -> q``: per (case, group) ``mean + k std + offset`` of the runs' KS peaks.

    Each run's peaks and their gradients are computed with NumPy where the run ran
    (:func:`_run_peaks`, in the worker); this callback combines them (a CasADi expression
    graph of the same aggregate costs seconds per evaluation at 10^5 samples per run).
    """

    def __init__(self, name, runs, specs, k):
        super().__init__(len(runs.names), len(specs))
        self.runs, self.specs, self.k = runs, specs, float(k)
        self.ng = len(specs)
        self._key, self._val = None, None
        self.construct(name, {})

    def value_and_jacobian(self, z):
        return self._compute(z)[:2]

    def _compute(self, z):
        z = np.asarray(z, dtype=float).ravel()
        if z.tobytes() == self._key:
            return self._val
        data = self.runs.evaluate(z)
        q, J, peaks = np.zeros(self.ng), np.zeros((self.ng, self.nz)), []
        used = {}
        for g, sp in enumerate(self.specs):
            P, dP = [], []
            for ri in sp["runs"]:
                k = used.get(ri, 0)  # the run's k-th group
                used[ri] = k + 1
                p, dp = data[ri][2][k]
                P.append(p)
                dP.append(dp)
            P, dP = np.array(P), np.array(dP)
            n = P.size
            mean, dmean = P.mean(), dP.mean(axis=0)
            std = math.sqrt(float(np.sum((P - mean) ** 2)) / (n - 1) + 1e-12)
            dstd = ((P - mean) @ (dP - dmean)) / ((n - 1) * std)
            q[g] = sp["scale"] * (mean + sp["k"] * std + sp["offset"])
            J[g] = sp["scale"] * (dmean + sp["k"] * dstd)
            peaks.append(P)
        self._key, self._val = z.tobytes(), (q, J, peaks)
        return self._val

    def peaks(self, z) -> list:
        """Per row: the KS peak (fraction of the limit) of every realisation."""
        return self._compute(z)[2]
