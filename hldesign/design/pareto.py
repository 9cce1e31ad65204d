"""Comfort vs clearance limit: a Pareto sweep over the limit.

Each point re-solves the tuning problem with the chosen limit scaled by a
factor (warm-started from the previous optimum), so the curve is the best
achievable comfort for every clearance budget.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from hldesign.atomic import write_atomic
from hldesign.design.cases import build_models
from hldesign.design.channels import default_channels
from hldesign.design.tune import tune
from hldesign.errors import OutputExistsError

__all__ = ["pareto_sweep", "plot_pareto"]


def pareto_sweep(problem, factors=(0.6, 0.8, 1.0, 1.2), which: str = "lateral", model=None,
                 progress=None):
    """Optimal comfort for limits ``factor x nominal`` of the ``which`` channels.

    Parameters
    ----------
    problem : TuningProblem
        Base problem.
    factors : sequence of float
        Limit factors (the nominal limit is 1.0).
    which : {"vertical", "lateral", "all"}
        Which clearance limits are swept.
    model : Model, optional
        Model to use (default built from the problem).
    progress : callable, optional
        ``progress(line)``: one line per point (and the tuner's own lines).

    Returns
    -------
    dict
        ``{"which", "factors", "limits_m", "objective", "feasible", "optimum", "status",
        "seconds"}``.
    """
    models = build_models(problem, model)
    lim, _ = default_channels(models[0], problem.question.limits, problem.question.comfort)
    out = {"which": which, "factors": [], "limits_m": [], "objective": [], "feasible": [],
           "optimum": [], "status": [], "seconds": []}
    start = None
    for f in sorted(factors):
        new = {n: (L * f if which == "all" or which in n else L) for n, L in lim.items()}
        pr = replace(problem, limits=new)
        r = tune(pr, model=model, start=start, progress=progress)
        if progress:
            progress(f"pareto: {which} limit x {f:g}: objective {r.objective_optimum:.5g} m/s^2, "
                     f"feasible {r.feasible}, {r.timing['total']:.1f} s")
        if r.feasible:  # warm start from feasible optima only
            start = r.optimum
        out["factors"].append(float(f))
        out["limits_m"].append(float(next((L for n, L in new.items()
                                           if which == "all" or which in n), np.nan)))
        out["objective"].append(r.objective_optimum)
        out["feasible"].append(bool(r.feasible))
        out["optimum"].append(r.optimum)
        out["status"].append(r.status)
        out["seconds"].append(r.timing["total"])
    return out


def _pareto_figure(sweep: dict):
    from hldesign.plotting import style

    fig, axes = style.new_figure(4.2, 1, width=7.5, right=0.62)
    ax = axes[0, 0]
    lim = 1e3 * np.array(sweep["limits_m"])
    obj = np.array(sweep["objective"])
    feas = np.array(sweep["feasible"])
    ax.plot(lim[feas], obj[feas], "-o", label="optimum (feasible)")
    if (~feas).any():  # not an optimum: the comfort of the least-violating design
        ax.plot(lim[~feas], obj[~feas], "x", color="tab:red",
                label="infeasible (least-violating design)")
    ax.set_xlabel(style.label(f"{sweep['which']} clearance limit", "mm"))
    ax.set_ylabel(style.label("optimal ISO 2631 weighted r.m.s. acceleration", "m/s²"))
    ax.set_title("ride comfort against the clearance limit")
    style.legend_outside(ax)
    return fig


def plot_pareto(sweep: dict, outdir, force: bool = False):
    """Write ``pareto.json`` and ``pareto.png`` (comfort vs limit) into ``outdir``."""
    outdir = Path(outdir)
    if (outdir / "pareto.json").exists() and not force:
        raise OutputExistsError(f"{outdir / 'pareto.json'} exists; use force=True")
    outdir.mkdir(parents=True, exist_ok=True)
    write_atomic(outdir / "pareto.json", json.dumps(sweep, indent=2))
    from hldesign.plotting import style

    style.save_figure(style.styled(_pareto_figure)(sweep), outdir / "pareto.png", 110)
    return [outdir / "pareto.json", outdir / "pareto.png"]
