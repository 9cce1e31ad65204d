"""Constraint formulations of a tuning NLP: one class per way of posing the clearance question.

The NLP (:class:`hldesign.design.nlp.TuningNLP`) owns the variables, the objective and
IPOPT; a :class:`ConstraintFormulation` says which crossings to simulate
(:meth:`~ConstraintFormulation.run_specs`) and which constraint rows to impose on
their outputs (:meth:`~ConstraintFormulation.build`), may refine its rows between
rounds (constraint generation, :meth:`~ConstraintFormulation.refine`), measures the
true worst violation (:meth:`~ConstraintFormulation.violation`) and reports its rows
with their multipliers (:meth:`~ConstraintFormulation.report`).  What sets a
formulation apart in the rest of the design layer is a class attribute
(:attr:`~ConstraintFormulation.name`, :attr:`~ConstraintFormulation.statistical`,
:attr:`~ConstraintFormulation.margin_in_bounds`, ...); the formulation sees the NLP's
crossings as frozen :class:`RunInfo` records.  A new formulation is a new class and
its :func:`hldesign.design.registry.register_formulation` call; nothing else changes.

This module is the base of the formulation modules: it imports none of them
(:mod:`hldesign.design.registry` imports them all).

* :class:`PathFormulation` (``"path"``) - every sample of fixed realisations
  (the nominal problem; exact for those tracks, by constraint generation);
* :class:`KSFormulation` (``"ks"``) - one Kreisselmeier-Steinhauser aggregate per
  channel of fixed realisations;
* :class:`~hldesign.design.sample.SampleFormulation` (``"sample"``, default) - robust,
  over sampled realisations of a statistical case;
* :class:`~hldesign.design.spectral_formulation.SpectralFormulation` (``"spectral"``) -
  the same question from the gap spectra (:mod:`hldesign.design.spectral`).

:class:`DesignLimits` adds the designer's deterministic limits (static deflection,
car-body ride band) from the parameter set to every formulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hldesign.design.runs import RunSpec

__all__ = ["ConstraintBlock", "RunInfo", "ConstraintFormulation", "PathFormulation",
           "KSFormulation", "DesignLimits", "row_entry"]


@dataclass
class ConstraintBlock:
    """Constraint rows ``lbg <= g(z) <= ubg`` and what each row is.

    ``rows[i]`` is a dict with at least ``case``, ``channel``, ``kind`` and ``limit``
    (the physical limit [SI] that ``g`` is scaled by, for ``dJ*/dL``).
    """

    g: object
    lbg: np.ndarray
    ubg: np.ndarray
    rows: list = field(default_factory=list)

    @staticmethod
    def join(blocks):
        """One block of the rows of ``blocks`` in order (``None`` and empty blocks skipped)."""
        blocks = [b for b in blocks if b is not None and b.lbg.size]
        if not blocks:
            return ConstraintBlock(ca.MX(0, 1), np.zeros(0), np.zeros(0), [])
        return ConstraintBlock(ca.vertcat(*[b.g for b in blocks]),
                               np.concatenate([b.lbg for b in blocks]),
                               np.concatenate([b.ubg for b in blocks]),
                               [r for b in blocks for r in b.rows])


@dataclass(frozen=True)
class RunInfo:
    """One crossing of the NLP as a formulation sees it (built by the NLP, read-only).

    Attributes
    ----------
    index : int
        Index of the crossing in the NLP's :class:`~hldesign.design.runs.RunSet`
        (``nlp.runs``).
    label : str
        Label of its :class:`~hldesign.design.runs.RunSpec`.
    case_index : int
        Index of its load case in ``nlp.cases``.
    callback : TrajectoryCallback
        ``z -> Y`` with its exact Jacobian (``callback.evaluate(z)`` gives NumPy values).
    Y : casadi.MX
        ``callback(nlp.z)``: every kept output (rows :attr:`outputs`) at every sample.
    channels : tuple of str
        The clearance channels (the first rows of ``Y``).
    limits : numpy.ndarray
        Their limits [m].
    comfort : dict
        ``{comfort output: weighting}`` (the rows after the clearance channels).
    outputs : tuple of str
        Every output kept for the crossing, in the row order of ``Y``.
    scaled : casadi.MX
        ``vec(Y[:n, :] / limits)`` of the clearance channels (``n = len(channels)``,
        column-major: row ``k n + i`` is channel ``i`` at sample ``k``).
    info : dict
        ``{"speed_kmh", "seed", "variant"}`` of the crossing (for the report).
    """

    index: int
    label: str
    case_index: int
    callback: object
    Y: object
    channels: tuple
    limits: np.ndarray
    comfort: dict
    outputs: tuple
    scaled: object
    info: dict

    @property
    def n_limits(self) -> int:
        """Number of clearance channels."""
        return len(self.channels)


def row_entry(nlp, row, value, lam, bound, extra=None) -> dict:
    """One reported constraint: value, limit, margin, active flag and ``dJ*/dL``."""
    L = float(row["limit"])
    eff = bound * L
    if row.get("lower"):  # a lower limit L / value <= 1, reported as the value itself
        g = value / L
        value = L / g if g > 0 else float("inf")
        margin, active = value - L, bool(g >= 1 - nlp.problem.solver.active_tol)
    else:
        margin, active = eff - value, bool(value >= eff * (1 - nlp.problem.solver.active_tol))
    d = {"case": row["case"], "channel": row["channel"], "kind": row["kind"],
         "peak": float(value), "limit": L, "effective_limit": eff, "margin": margin,
         "margin_fraction": margin / L, "active": active,
         "multiplier": float(lam), "d_objective_d_limit": -bound / L * nlp.J0 * float(lam)}
    d.update(row.get("info", {}))
    d.update(extra or {})
    return d


class ConstraintFormulation:
    """Base class: a way of constraining the clearance (and designer limits).

    Subclasses set :attr:`name` and implement :meth:`build`; the defaults of the
    other methods suit a formulation whose rows are final after one round.  The class
    attributes are all the rest of the design layer knows of a formulation:
    :class:`~hldesign.design.problem.TuningProblem` takes its choices and validation from
    the registry (:mod:`hldesign.design.registry`) and its load cases from
    :attr:`statistical`; :class:`~hldesign.design.nlp.TuningNLP` its row bounds, progress
    and comfort crossings from the others.
    """

    #: the name of the formulation (``TuningProblem(constraint=name)``) and the ``kind``
    #: of its clearance rows
    name = "base"
    #: the load cases are spectra, each standing for every track of it (the formulation
    #: draws its own realisations), not the fixed realisations of ``TuningProblem.seeds``
    statistical = False
    #: the safety margin enters the bounds of its rows (``|g| <= 1 - margin``) rather
    #: than their scaled values (:meth:`~hldesign.design.nlp.TuningNLP.bound_of`)
    margin_in_bounds = False
    #: whether rounds of constraint generation are needed
    generates_rows = False
    #: one progress line per design evaluated (every crossing simulated again)
    report_evaluations = False
    #: crossings per case in the comfort objective (None: all)
    comfort_runs = None

    @classmethod
    def check_problem(cls, problem) -> None:
        """Refuse a :class:`~hldesign.design.problem.TuningProblem` the formulation cannot
        pose (raise :class:`~hldesign.errors.ParameterError`); called when the problem is
        made.  Default: accept every problem."""

    def run_specs(self, nlp) -> list:
        """Crossings to simulate: one per realisation case (default)."""
        return [RunSpec(c.variant, c.speed_kmh, c.seed, c.label, i)
                for i, c in enumerate(nlp.cases)]

    def extra_outputs(self, nlp, model) -> list:
        """Model outputs the formulation needs beyond the gap and comfort channels."""
        return []

    def start(self, nlp, z) -> None:
        """Called once with the start design before the first :meth:`build`."""

    def reduction(self, nlp, run: RunInfo):
        """What to compute from crossing ``run`` where it runs (in the worker), or None.

        ``(fn, args, keep)``: ``fn(Y, dY, *args)`` (``dY`` as ``(sample, output,
        variable)``) is returned with the crossing; ``keep=False`` drops the trajectory
        itself (then ``run.callback`` cannot be evaluated).  Asked once per crossing
        after :meth:`start`.
        """
        return None

    def build(self, nlp) -> ConstraintBlock:  # pragma: no cover - abstract
        """The constraint rows of the NLP ``nlp`` at its current screening (a block of
        ``g(z)`` with its bounds)."""
        raise NotImplementedError

    def refine(self, nlp, z) -> bool:
        """Add rows that came close at ``z``; True when the rows changed."""
        return False

    def violation(self, nlp, z) -> float:
        """Worst violation over everything the formulation guards (scaled; <= 0: ok)."""
        return nlp.block_violation(z)

    def report(self, nlp, z, lam) -> list:
        """One entry per row (see :func:`row_entry`)."""
        g = nlp.block_values(z)
        return [row_entry(nlp, r, gv * r["limit"], lm, nlp.bound_of(r))
                for r, gv, lm in zip(nlp.block.rows, g, np.abs(lam))]


class PathFormulation(ConstraintFormulation):
    """``-(1-m) L <= gap_k <= (1-m) L`` at every sample of the ``seeds`` realisations.

    Constraint generation: rows with ``|gap| >= screen_fraction (1-m) L`` (and every
    channel's peak, with neighbours) enter the NLP; after each solve every sample is
    checked and the rows that came close are added.  A subset-optimal design that
    meets all constraints is optimal for the full problem.
    """

    name = "path"
    margin_in_bounds = True
    generates_rows = True

    def __init__(self):
        self.selection = None

    def start(self, nlp, z):
        self.selection = self._screen(nlp, z)

    def _screen(self, nlp, z, previous=None):
        sel = []
        bound = 1.0 - nlp.problem.question.margin
        for ri, run in enumerate(nlp.runs_info):
            g = np.abs(run.callback.evaluate(z)[0][:run.n_limits] / run.limits[:, None])
            keep = g >= nlp.problem.formulation.screen_fraction * bound
            keep |= g >= g.max(axis=1, keepdims=True) * 0.999  # every channel's peak
            keep[:, 1:] |= keep[:, :-1].copy()  # a peak moves by a sample between iterates
            keep[:, :-1] |= keep[:, 1:].copy()
            rows = np.nonzero(keep.T.ravel())[0]  # vec order: k * nl + i
            if previous is not None:
                rows = np.union1d(rows, previous[ri])
            sel.append(rows)
        return sel

    def build(self, nlp):
        bound = 1.0 - nlp.problem.question.margin
        blocks = []
        for ri, run in enumerate(nlp.runs_info):
            rows = self.selection[ri]
            nl = run.n_limits
            blocks.append(ConstraintBlock(
                run.scaled[rows.tolist()], -bound * np.ones(rows.size),
                bound * np.ones(rows.size),
                [{"case": run.label, "channel": run.channels[k % nl], "kind": "path",
                  "limit": run.limits[k % nl], "run": ri, "sample": int(k // nl)}
                 for k in rows]))
        return ConstraintBlock.join(blocks)

    def refine(self, nlp, z):
        new = self._screen(nlp, z, self.selection)
        changed = any(a.size != b.size for a, b in zip(new, self.selection))
        self.selection = new
        return changed

    def violation(self, nlp, z):
        bound = 1.0 - nlp.problem.question.margin
        worst = -1.0
        for run in nlp.runs_info:
            g = np.abs(run.callback.evaluate(z)[0][:run.n_limits] / run.limits[:, None])
            worst = max(worst, float(g.max()) - bound)
        return max(worst, nlp.block_violation(z, kinds=("design",)))

    def report(self, nlp, z, lam):
        bound = 1.0 - nlp.problem.question.margin
        lam_ch = {}
        other = []
        for r, lm in zip(nlp.block.rows, np.abs(lam)):
            if r["kind"] == "path":
                key = (r["run"], r["channel"])
                lam_ch[key] = lam_ch.get(key, 0.0) + float(lm)
        out = []
        for ri, run in enumerate(nlp.runs_info):
            Y = run.callback.evaluate(z)[0]
            Y0 = run.callback.evaluate(nlp.z_start)[0]
            t = nlp.runs.times(ri)
            for i, ch in enumerate(run.channels):
                peak = float(np.max(np.abs(Y[i])))
                row = {"case": run.label, "channel": ch, "kind": "path",
                       "limit": run.limits[i], "info": run.info}
                out.append(row_entry(nlp, row, peak, lam_ch.get((ri, ch), 0.0), bound, {
                    "peak_initial": float(np.max(np.abs(Y0[i]))),
                    "time_of_peak": float(t[int(np.argmax(np.abs(Y[i])))])}))
        for r, gv, lm in zip(nlp.block.rows, nlp.block_values(z), np.abs(lam)):
            if r["kind"] != "path":
                other.append(row_entry(nlp, r, gv * r["limit"], lm, nlp.bound_of(r)))
        return out + other


class KSFormulation(PathFormulation):
    """One Kreisselmeier-Steinhauser aggregate per channel and realisation case.

    ``KS = ln(sum exp(rho u)) / rho >= max u`` over ``u = +-gap/L``, so KS is
    conservative: it never lets a sample through.
    """

    name = "ks"
    generates_rows = False

    def start(self, nlp, z):
        pass

    def build(self, nlp):
        rho = nlp.problem.formulation.ks_rho
        bound = 1.0 - nlp.problem.question.margin
        blocks = []
        for run in nlp.runs_info:
            nl = run.n_limits
            sc = ca.reshape(run.scaled, nl, -1)
            ks = [ca.logsumexp(rho * ca.horzcat(sc[i, :], -sc[i, :]).T) / rho
                  for i in range(nl)]
            blocks.append(ConstraintBlock(
                ca.vertcat(*ks), -np.inf * np.ones(nl), bound * np.ones(nl),
                [{"case": run.label, "channel": ch, "kind": "ks", "limit": run.limits[i],
                  "info": run.info} for i, ch in enumerate(run.channels)]))
        return ConstraintBlock.join(blocks)

    def refine(self, nlp, z):
        return False


class DesignLimits:
    """The designer's deterministic limits from the parameter set's ``[design]`` section.

    * ``design.secondary_static_deflection``: ``(m_c g / n_frames) / k_s`` [m] at most;
    * ``design.carbody_frequency_min`` / ``_max``: the car-body rigid-mode frequencies
      [Hz] within the band: bounce ``sqrt(K_z / m)``, pitch ``sqrt(K_z x^2 / I_pitch)``,
      yaw ``sqrt(K_y x^2 / I_yaw)``, and the coupled sway-roll pair (the 2 x 2 eigenproblem
      of ``K = [[K_y, K_y h], [K_y h, K_y h^2 + K_z b^2]]``, ``M = diag(m, I_roll)``, ``h``
      the centre of gravity above the secondary, ``b`` its half track), each with the frame
      springs ``K = n k_s k_p / (k_s + k_p)`` (secondary in series with primary), the frames
      at ``+-x``.  Frames held still: checked against the modal analysis of the linearised
      3-D model (``tests/test_design_limits.py``);
    * ``design.carbody_damping_min``: the damping ratio of each car-body mode at least
      this, the modal damping ratio of the linearised model (:mod:`hldesign.design.modal`:
      the modes ``hldesign linear`` gives, frames and guideway coupled, tracked by their
      car-body shape, exact eigenvalue-sensitivity gradient), so the car body decays
      after a track event (ride / handling requirement, see ``docs/tuning.md``).

    Rows are ``value / limit <= 1`` (lower limits as ``limit / value <= 1``), in the
    design variables' symbols (the damping ratios through a callback), so their gradients
    are exact.
    """

    def __init__(self, nlp):
        self.nlp = nlp

    def _sym(self, name, values):
        nlp = self.nlp
        if name in nlp.names:
            return nlp.p[nlp.names.index(name)]
        return values.get(name)

    def _series(self, axis, values, n):
        ks = self._sym(f"secondary.{axis}_stiffness", values)
        kp = self._sym(f"primary.{axis}_stiffness", values)
        if ks is None:
            return None
        return n * (ks if kp is None else ks * kp / (ks + kp))

    def frequencies(self, values, n_frames, x) -> dict:
        """``{mode: frequency [Hz] expression}`` of the car-body rigid modes."""
        mc = values.get("vehicle.carbody_mass")
        out = {}
        kz, ky = self._series("vertical", values, n_frames), self._series("lateral", values,
                                                                           n_frames)
        two_pi = 2 * math.pi
        if kz is not None and mc:
            out["bounce"] = ca.sqrt(kz / mc) / two_pi
            if values.get("vehicle.carbody_pitch_inertia") and x > 0:
                out["pitch"] = ca.sqrt(kz * x**2 / values["vehicle.carbody_pitch_inertia"]) / two_pi
        if ky is not None and mc:
            if values.get("vehicle.carbody_yaw_inertia") and x > 0:
                out["yaw"] = ca.sqrt(ky * x**2 / values["vehicle.carbody_yaw_inertia"]) / two_pi
            h = values.get("vehicle.carbody_cg_height", 0.0)
            b = values.get("secondary.half_track", 0.0)
            iroll = values.get("vehicle.carbody_roll_inertia")
            if iroll and kz is not None and b > 0:
                a11, a12, a22 = ky / mc, ky * h / math.sqrt(mc * iroll), \
                    (ky * h**2 + kz * b**2) / iroll
                tr, det = a11 + a22, a11 * a22 - a12**2
                root = ca.sqrt(tr**2 / 4 - det)
                out["sway-roll (lower)"] = ca.sqrt(tr / 2 - root) / two_pi
                out["roll-sway (upper)"] = ca.sqrt(tr / 2 + root) / two_pi
            else:
                out["sway"] = ca.sqrt(ky / mc) / two_pi
        return out

    def damping_ratios(self, values) -> dict:
        """``{mode: damping ratio expression}`` of the car-body modes of the linearised
        model (:class:`~hldesign.design.modal.CarbodyDamping`), in the design variables.

        Only the design variables that are parameters of the model enter (none: the
        ratios of the fixed design, constants); the modes are tracked from the start
        design (``nlp.z_start`` when the NLP has one, else the nominal values).
        """
        from hldesign.design.modal import CarbodyDamping

        nlp = self.nlp
        m = nlp.models[0]
        names = [n for n in nlp.names if n in m.parameter_names]
        start = None
        if hasattr(nlp, "z_start") and hasattr(nlp, "values"):
            start = {n: v for n, v in nlp.values(nlp.z_start).items() if n in names}
        self.modal = CarbodyDamping(m, names, start)
        if not self.modal.labels:
            return {}
        ref = np.array([abs(values[n]) or 1.0 for n in names])
        if names:
            s = ca.vertcat(*[nlp.p[nlp.names.index(n)] / r for n, r in zip(names, ref)])
            self.callback = self.modal.callback(reference=ref)
            zeta = self.callback(s)
        else:
            zeta = ca.DM(self.modal.evaluate(np.zeros(0))[0])
        return {lab: zeta[i] for i, lab in enumerate(self.modal.labels)}

    def build(self) -> ConstraintBlock:
        """The designer-limit rows (static deflection, ride band, car-body damping) of the
        parameter set's ``[design]`` section."""
        nlp = self.nlp
        m = nlp.models[0]
        data = _design_section(m.parameter_set) if nlp.problem.question.design_limits else {}
        values = dict(zip(m.parameter_names, np.asarray(m.parameter_values, dtype=float)))
        offsets = {}
        for c in m.magnets:
            offsets.setdefault(c.name.split("_")[0], []).append(c.offset)
        n_frames = max(1, len(offsets))
        x = float(np.mean([abs(np.mean(v)) for v in offsets.values()])) if offsets else 0.0
        exprs, rows = [], []
        if nlp.problem.question.max_static_deflection is not None:
            data["secondary_static_deflection"] = nlp.problem.question.max_static_deflection
        ks = self._sym("secondary.vertical_stiffness", values)
        mc, g = values.get("vehicle.carbody_mass"), values.get("environment.gravity", 9.81)
        if "secondary_static_deflection" in data and ks is not None and mc:
            lim = float(data["secondary_static_deflection"])
            exprs.append(mc * g / n_frames / ks / lim)
            rows.append({"case": "static", "channel": "secondary static deflection",
                         "kind": "design", "limit": lim})
        if "carbody_frequency_min" in data or "carbody_frequency_max" in data:
            _append_frequency_rows(data, self.frequencies(values, n_frames, x), exprs, rows)
        if "carbody_damping_min" in data:
            lim = float(data["carbody_damping_min"])
            for mode, z in self.damping_ratios(values).items():
                exprs.append(lim / z)
                rows.append({"case": "modes", "channel": f"car-body {mode} damping >= min [-]",
                             "kind": "design", "limit": lim, "lower": True})
        if not exprs:
            return ConstraintBlock.join([])
        n = len(exprs)
        return ConstraintBlock(ca.vertcat(*exprs), -np.inf * np.ones(n), np.ones(n), rows)


def _append_frequency_rows(data, frequencies, exprs, rows) -> None:
    """Append the ride-band rows ``f / f_max <= 1`` and ``f_min / f <= 1`` of each car-body
    mode (``frequencies``: ``{mode: f [Hz]}``) to ``exprs`` / ``rows``."""
    for mode, f in frequencies.items():
        if "carbody_frequency_max" in data:
            lim = float(data["carbody_frequency_max"])
            exprs.append(f / lim)
            rows.append({"case": "modes", "channel": f"car-body {mode} <= max [Hz]",
                         "kind": "design", "limit": lim})
        if "carbody_frequency_min" in data:
            lim = float(data["carbody_frequency_min"])
            exprs.append(lim / f)
            rows.append({"case": "modes", "channel": f"car-body {mode} >= min [Hz]",
                         "kind": "design", "limit": lim, "lower": True})


def _design_section(ps) -> dict:
    """``{field: value}`` of the parameter set's ``[design]`` section (may be empty)."""
    if ps is None:
        return {}
    out = {}
    for key in ("secondary_static_deflection", "carbody_frequency_min", "carbody_frequency_max",
                "secondary_vertical_stroke", "secondary_lateral_stroke",
                "magnet_dynamic_force_fraction", "magnet_force_capacity",
                "carbody_damping_min"):
        try:
            out[key] = float(ps[f"design.{key}"])
        except (KeyError, TypeError, ValueError):
            continue
    return out
