"""The outcome of a tuning run: :class:`TuningResult`, and writing it without losing it.

:func:`save_result` writes ``tuning_result.json`` (byte-reproducible: no timings or
timestamps; those go to ``provenance.json``), the optimum as a parameter set
(``tuned_parameters.toml``, readable by ``--parameters FILE``) and the gap figures.
:func:`check_writable` tests an output directory before the work; if writing fails
after the work, the result is saved in the temporary directory and the error says
where.
"""

from __future__ import annotations

import json
import logging
import math
import os
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from hldesign.atomic import write_atomic
from hldesign.design.channels import limit_key, objective_label
from hldesign.errors import OutputExistsError, ParameterError

__all__ = ["TuningResult", "build_result", "save_result", "check_writable",
           "tuned_parameter_set", "RESULT_FILE", "PARAMETERS_FILE", "PROVENANCE_FILE"]

log = logging.getLogger(__name__)

RESULT_FILE = "tuning_result.json"
PARAMETERS_FILE = "tuned_parameters.toml"
PROVENANCE_FILE = "provenance.json"


@dataclass
class TuningResult:
    """Outcome of :func:`hldesign.design.tune`.

    Attributes
    ----------
    success, feasible : bool
        IPOPT converged; the design meets every constraint (as the formulation sees it).
    status, message : str
        IPOPT return status; a human-readable summary (what to do if infeasible).
    variables : list[str]
        Design variable names.
    initial, optimum : dict
        Parameter values before / after [SI].
    objective_initial, objective_optimum : float
        Comfort [m/s²] (or Sperling Wz) before / after.
    case_comfort : dict
        ``{case: {"initial", "optimum"}}``.
    constraints : list[dict]
        Every constraint: value ``peak`` [SI], ``limit``, ``margin``, ``active``,
        ``multiplier`` and ``d_objective_d_limit`` [(objective unit) / (limit unit)].
    limit_multipliers : dict
        ``{limit: dJ*/dL per mm}`` summed over the gap channels sharing a clearance.
    bound_multipliers : dict
        ``{variable: dJ*/dz}`` of active variable bounds (``z = ln p``).
    active_bounds : dict
        ``{variable: "lower" | "upper"}``.
    explanations : list[dict]
        Per variable what sets it (:func:`hldesign.design.explain.explain_variables`).
    warnings : list[str]
        Variables on a bound without a stated physical reason (also logged).
    carbody_modes : dict
        ``{"initial": [...], "optimum": [...]}`` car-body modes (frequency [Hz], damping
        ratio) of the linearised model, and ``"set_by"``: the active modal design limits.
    design_basis : dict
        The parameter set and track quality the design is for
        (:func:`hldesign.design.problem.design_basis`; ``"text"``: in one line).
    iterations, timing : dict
        IPOPT history; timing and counts (also written to ``provenance.json``).
    problem, verification : dict

    Notes
    -----
    Like :class:`scipy.optimize.OptimizeResult` (and
    :class:`~hldesign.identification.identify.IdentificationResult`), a result answers
    ``x`` (the optimum in ``variables`` order), ``success``, ``status``, ``message``,
    ``nit`` (IPOPT iterations over all rounds) and ``nfev`` (crossing evaluations):
    :class:`hldesign.result_protocol.SolverResult`.
    """

    success: bool
    feasible: bool
    status: str
    message: str
    variables: list
    initial: dict
    optimum: dict
    objective_initial: float
    objective_optimum: float
    case_comfort: dict
    constraints: list
    limit_multipliers: dict
    bound_multipliers: dict
    iterations: dict
    timing: dict
    problem: dict = field(default_factory=dict)
    verification: dict = field(default_factory=dict)
    active_bounds: dict = field(default_factory=dict)
    explanations: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    carbody_modes: dict = field(default_factory=dict)
    design_basis: dict = field(default_factory=dict)
    histories: dict = field(default_factory=dict, repr=False)

    @property
    def x(self) -> np.ndarray:
        """The optimum design values [SI] in ``variables`` order (``OptimizeResult.x``)."""
        return np.array([self.optimum[n] for n in self.variables], dtype=float)

    @property
    def nit(self) -> int:
        """IPOPT iterations over every round (``OptimizeResult.nit``): the recorded
        objective values less each round's starting point."""
        obj = self.iterations.get("obj", [])
        return max(0, len(obj) - len(set(self.iterations.get("round", []))))

    @property
    def nfev(self) -> int:
        """Crossing evaluations of the run (``OptimizeResult.nfev``; ``timing``'s
        ``n_evaluations``, 0 when not recorded)."""
        return int(self.timing.get("n_evaluations", 0))

    @property
    def active_constraints(self) -> list:
        """The constraints at their limit at the optimum."""
        return [c for c in self.constraints if c["active"]]

    def to_dict(self, provenance: bool = True) -> dict:
        """JSON-ready dict; ``provenance=False`` drops timings (byte-reproducible)."""
        keys = ["success", "feasible", "status", "message", "variables", "initial", "optimum",
                "objective_initial", "objective_optimum", "case_comfort", "constraints",
                "limit_multipliers", "bound_multipliers", "active_bounds", "explanations",
                "warnings", "carbody_modes", "design_basis", "iterations", "problem",
                "verification"]
        d = {k: getattr(self, k) for k in keys}
        d["timing"] = self.timing if provenance else _counts(self.timing)
        if not provenance:
            d["verification"] = _strip_times(d["verification"])
        return json.loads(json.dumps(d, default=_jsonable))

    def __repr__(self) -> str:
        change = (100 * (self.objective_optimum / self.objective_initial - 1)
                  if self.objective_initial else float("nan"))
        return (f"TuningResult({'feasible' if self.feasible else 'INFEASIBLE'}, "
                f"status={self.status!r}, {len(self.variables)} variables, objective "
                f"{self.objective_initial:.4g} -> {self.objective_optimum:.4g} ({change:+.1f} %))")

    def _repr_html_(self) -> str:
        import html

        return f"<pre>{html.escape(self.summary())}</pre>"

    def summary(self) -> str:
        """Verdict, objective change, variables and constraints as a text table."""
        title, unit = objective_label(self.problem.get("objective", "iso2631"))
        lines = [self.message,
                 f"objective ({title}): {self.objective_initial:.5g} -> "
                 f"{self.objective_optimum:.5g} {unit} "
                 f"({100 * (self.objective_optimum / self.objective_initial - 1):+.1f} %)",
                 "parameter                          initial        optimum"]
        for n in self.variables:
            lines.append(f"  {n:32s} {self.initial[n]:12.5g} {self.optimum[n]:14.5g}")
        for c in self.constraints:
            lines.append(f"  {c['case'] + ' ' + c['channel']:48s} {c['peak']:10.4g} "
                         f"{c['limit']:10.4g} {'active' if c['active'] else ''}")
        return "\n".join(lines)


def _counts(timing):
    return {k: v for k, v in timing.items() if k not in ("build", "solve", "total", "rounds")} | {
        "rounds": [{k: v for k, v in r.items() if k != "seconds"}
                   for r in timing.get("rounds", [])]}


def _strip_times(v):
    if isinstance(v, dict):
        return {k: _strip_times(x) for k, x in v.items() if k not in ("seconds", "wall_s")}
    if isinstance(v, list):
        return [_strip_times(x) for x in v]
    return v


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)


def _message(nlp, state, viol, worst):
    status = state.status
    ph = state.phase1
    if state.feasible:
        return (f"optimal design found ({status})" if state.success else
                f"IPOPT stopped with {status}; the returned design is feasible")
    proven = ph is not None and ph["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    what = (f"least violation: {worst} (phase 1 converged: a local minimum of the worst "
            "violation)" if proven else f"least violation found: {worst}, not proven minimal "
            f"(phase 1 stopped: {ph['status'] if ph else 'not run'})")
    basis = _basis(nlp.problem)
    hint = ""
    if basis.get("basis") == "seed":
        from hldesign.design.problem import DESIGN_BASIS

        hint = (f" Design basis: the seed's ({basis['parameters']}, German "
                f"{basis['level']}-interference track x {basis['track_gain']:g}, "
                f"{basis['rms_vertical_mm']:.2f} mm r.m.s. vertical): on this track an "
                "attraction-only magnet cannot hold the default clearances at these speeds "
                "(docs/tuning.md, \"Design basis\"); the default basis "
                f"(--parameters {DESIGN_BASIS['parameters']} --track-gain "
                f"{DESIGN_BASIS['track_gain']:g}) has a feasible design.")
    return (f"no feasible design within the bounds: IPOPT reports {status}; returning the "
            f"least-violating design; {what}. Relax the limits, margin or probability, widen "
            "the variable bounds, or add design variables." + hint)


def _bounds(nlp, z, lam_x):
    active = {}
    for j, n in enumerate(nlp.names):
        if abs(z[j] - nlp.lbz[j]) < 1e-6:
            active[n] = "lower"
        elif abs(z[j] - nlp.ubz[j]) < 1e-6:
            active[n] = "upper"
    mult = {n: float(nlp.J0 * lam_x[j]) for j, n in enumerate(nlp.names)
            if abs(lam_x[j]) > nlp.problem.solver.multiplier_tol}
    return active, mult


def build_result(nlp, state, t0) -> TuningResult:
    """The :class:`TuningResult` of a solved :class:`~hldesign.design.nlp.TuningNLP`
    (``state``: its :class:`~hldesign.design.tune.SolveState`; ``t0``: the start time of
    the tune, :func:`time.perf_counter` [s])."""
    z = state.z
    Jopt, comf_opt = nlp.fJ(z)
    lam = state.lam_g if len(state.lam_g) == nlp.block.lbg.size else \
        np.zeros(nlp.block.lbg.size)
    constraints = nlp.formulation.report(nlp, z, lam)
    limit_mult = {}
    for c in constraints:
        if c["kind"] == nlp.formulation.name and c["channel"].startswith("gap"):
            key = limit_key(c["channel"])
            limit_mult[key] = limit_mult.get(key, 0.0) + c["d_objective_d_limit"] * 1e-3
    viol = nlp.violation(z)
    over = [c for c in constraints if c["margin"] < 0]
    worst = max(over, key=lambda c: -c["margin_fraction"], default=None)
    worst_txt = (f"{100 * -worst['margin_fraction']:.2f} % of the limit over "
                 f"({worst['case']} {worst['channel']})" if worst else f"{viol:.3g}")
    status = state.status + (f"; phase 1: {state.phase1['status']}"
                             if state.phase1 else "")
    state = replace(state, status=status)
    active, bmult = _bounds(nlp, z, state.lam_x)
    expl, warns, modes = _explain(nlp, z, lam, state.lam_x, active, constraints)
    histories = {}
    kept = [ri for ri in range(len(nlp.runs_info))
            if nlp.runs.reduce[ri] is None or nlp.runs.reduce[ri][2]]
    for ri in kept[:8]:  # figures of the first crossings whose trajectories are kept
        run = nlp.runs_info[ri]
        nl = run.n_limits
        histories[run.label] = {"t": nlp.runs.times(ri), "channels": list(run.channels),
                                "initial": run.callback.evaluate(nlp.z_start)[0][:nl],
                                "optimum": run.callback.evaluate(z)[0][:nl],
                                "limits": list(map(float, run.limits))}
    timing = {"build": nlp.t_build, "solve": state.t_solve,
              "total": time.perf_counter() - t0, "n_evaluations": nlp.runs.n_evaluations,
              "n_crossings": len(nlp.runs.specs), "n_constraints": int(nlp.block.g.numel()),
              "rounds": [{k: v for k, v in r.items() if k not in ("z", "lam_g", "lam_x")}
                         for r in nlp.rounds], "phase1": state.phase1 is not None}
    problem = {**nlp.problem.to_dict(), "variables": [asdict(v) for v in nlp.variables]}
    return TuningResult(
        success=bool(state.success) and state.phase1 is None,
        feasible=bool(state.feasible), status=status,
        message=_message(nlp, state, viol, worst_txt), variables=list(nlp.names),
        initial=nlp.values(nlp.z_start), optimum=nlp.values(z),
        objective_initial=nlp.J0, objective_optimum=float(Jopt),
        case_comfort={c.label: {"initial": float(a), "optimum": float(b)} for c, a, b in
                      zip(nlp.cases, nlp.comfort0, np.asarray(comf_opt).ravel())},
        constraints=constraints, limit_multipliers=limit_mult, bound_multipliers=bmult,
        active_bounds=active, iterations=nlp.history, timing=timing, problem=problem,
        histories=histories, explanations=expl, warnings=warns, carbody_modes=modes,
        design_basis=_basis(nlp.problem))


def _basis(problem) -> dict:
    """:func:`~hldesign.design.problem.design_basis` (a report, never fatal)."""
    from hldesign.design.problem import design_basis

    try:
        return design_basis(problem)
    except Exception as exc:  # noqa: BLE001 - e.g. a level without a German spectrum
        log.warning("no design-basis summary: %s", exc)
        return {}


def _explain(nlp, z, lam, lam_x, active, constraints):
    """Variable attribution, warnings and the car-body modes (never fatal)."""
    from hldesign.design.explain import carbody_modes, explain_variables

    expl, warns = explain_variables(nlp, z, lam, lam_x, active)
    for w in warns:
        log.warning(w)
    modes = {}
    try:
        modes = {"initial": carbody_modes(nlp.models[0], nlp.values(nlp.z_start)),
                 "optimum": carbody_modes(nlp.models[0], nlp.values(z))}
    except Exception as exc:  # noqa: BLE001 - a report, never fatal
        log.warning("no modal analysis of the optimum: %s", exc)
    modes["set_by"] = [f"{c['channel']} (limit {c['limit']:g}, dJ*/dlimit "
                       f"{c['d_objective_d_limit']:.3g})" for c in constraints
                       if c["kind"] == "design" and c["active"] and "car-body" in c["channel"]]
    return expl, warns, modes


def check_writable(outdir, force: bool = False) -> Path:
    """Create ``outdir`` (or check it) and prove it writable, before any long work.

    Raises
    ------
    OutputExistsError
        ``outdir`` is a file, is not empty (without ``force``), or is not writable.
    """
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputExistsError(f"{out} is not empty; use --force to write into it")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".hldesign-write-test-"):
            pass
    except OSError as exc:
        raise OutputExistsError(f"{out}: cannot write there ({exc.strerror or exc})") from None
    return out


def tuned_parameter_set(result: TuningResult, parameters=None):
    """The optimum as a :class:`~hldesign.parameters.ParameterSet` (schema fields only)."""
    from hldesign.parameters import load_parameter_set
    from hldesign.parameters.schema import SCHEMA

    ps = load_parameter_set(parameters or result.problem.get("parameters", "kisilowski2020"))
    changes = {n: v for n, v in result.optimum.items()
               if n.partition(".")[0] in SCHEMA and n.partition(".")[2] in SCHEMA[
                   n.partition(".")[0]]}
    return ps.updated(changes, name=f"{ps.name}_tuned")


def _write_all(result, outdir, figures, parameters, fmt="png", dpi=None):
    files = []
    target = outdir / RESULT_FILE
    write_atomic(target, json.dumps(result.to_dict(provenance=False), indent=2, sort_keys=True)
                 + "\n")
    files.append(target)
    prov = {"timing": result.timing, "written_unix_s": math.floor(time.time()),
            "hldesign_version": _version()}
    write_atomic(outdir / PROVENANCE_FILE, json.dumps(prov, indent=2, default=_jsonable) + "\n")
    files.append(outdir / PROVENANCE_FILE)
    try:
        ps = tuned_parameter_set(result, parameters)
        write_atomic(outdir / PARAMETERS_FILE, ps.to_toml())
        files.append(outdir / PARAMETERS_FILE)
    except (ParameterError, KeyError, TypeError) as exc:
        log.warning("no tuned parameter set written: %s", exc)
    if figures and result.histories:
        from hldesign.design.plots import save_gap_figures

        files += save_gap_figures(result, outdir, fmt, dpi)
    return files


def _version():
    try:
        from hldesign import __version__

        return __version__
    except ImportError:  # pragma: no cover
        return "unknown"


def save_result(result: TuningResult, outdir, force: bool = False, figures: bool = True,
                parameters=None, fmt: str = "png", dpi: float | None = None) -> list:
    """Write the result, the tuned parameter set and the figures into ``outdir``.

    The figures are written as ``fmt`` (png, svg or pdf) at ``dpi`` [dots per inch].

    Refuses to overwrite ``tuning_result.json`` without ``force``.  If writing fails
    (disk full, permissions changed during the run), the result goes to a new
    temporary directory and :class:`OutputExistsError` names it: a result is never
    lost.
    """
    outdir = Path(outdir)
    target = outdir / RESULT_FILE
    if target.exists() and not force:
        raise OutputExistsError(f"{target} exists; use --force (force=True) to overwrite")
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        return _write_all(result, outdir, figures, parameters, fmt, dpi)
    except OSError as exc:
        rescue = Path(tempfile.mkdtemp(prefix="hldesign-tune-"))
        _write_all(result, rescue, False, parameters)
        raise OutputExistsError(f"cannot write {outdir} ({exc.strerror or exc}); the result "
                                f"was saved in {rescue}{os.sep}") from None
