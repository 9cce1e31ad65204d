"""What sets each design variable of an optimum, and the car-body modes it leaves.

* :func:`explain_variables` - per variable: on a bound (which, its meaning, whether
  that meaning is a physical requirement, the multiplier ``dJ*/d ln p``) or inside its
  bounds, set by the active constraints whose multiplier-weighted gradients balance the
  objective's there (KKT stationarity ``dJ/dz_j + sum_i lam_i dg_i/dz_j + lam_x_j = 0``,
  each term's share); a variable on a bound without a physical reason gets a warning;
* :func:`carbody_modes` - frequencies and damping ratios of the car-body rigid modes of
  the linearised model at a design (:func:`hldesign.linear.modes.modal_analysis`).
"""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["explain_variables", "carbody_modes", "PHYSICAL_BOUNDS"]

log = logging.getLogger(__name__)

#: Bounds that are physical requirements: ``{variable: (lower reason, upper reason)}``
#: (``None``: that side is only the range in which the model is trusted, so an optimum
#: on it is reported as a warning).  The rest of :data:`~hldesign.design.problem.
#: BOUND_MEANING` is a model-trust range.
PHYSICAL_BOUNDS = {
    "ems.gap_gain": ("closed-loop stability margin of the gap controller",
                     "current-loop saturation of the magnet coil"),
    "primary.vertical_stiffness": ("an EMS gap control weaker than 1/20 of nominal no longer "
                                   "holds the gap under the static load (assumed)",
                                   "the coil bandwidth limits the gap stiffness to ~4x "
                                   "nominal (assumed)"),
    "primary.lateral_stiffness": ("guidance magnet, as vertical (assumed)",
                                  "guidance magnet, as vertical (assumed)"),
}


def _jacobians(nlp, z):
    import casadi as ca

    jg = ca.Function("jg_explain", [nlp.z], [ca.jacobian(nlp.block.g, nlp.z)])
    gj = ca.Function("gJ_explain", [nlp.z], [ca.gradient(nlp.J, nlp.z)])
    return np.asarray(jg(z)), np.asarray(gj(z)).ravel()


def explain_variables(nlp, z, lam_g, lam_x, active_bounds: dict) -> tuple[list, list]:
    """Per design variable: what sets it, and warnings for unexplained bounds.

    Returns
    -------
    (list of dict, list of str)
        ``[{"variable", "value", "initial", "set_by" ("lower bound" / "upper bound" /
        "constraint" / "objective"), "bound_meaning", "physical", "multiplier"
        (dJ*/d ln p of the bound), "constraints": [{"case", "channel", "share",
        "contribution"}], "text"}]`` and the warning lines.
    """
    from hldesign.design.problem import BOUND_MEANING

    lam_g = np.asarray(lam_g, dtype=float).ravel()
    lam_x = np.asarray(lam_x, dtype=float).ravel()
    try:
        J, gJ = _jacobians(nlp, z)
    except Exception as exc:  # noqa: BLE001 - attribution is a report, never fatal
        log.warning("no constraint attribution of the design variables: %s", exc)
        J, gJ = None, None
    rows = nlp.block.rows
    J0 = nlp.J0
    out, warnings = [], []
    for j, name in enumerate(nlp.names):
        value, init = nlp.values(z)[name], nlp.values(nlp.z_start)[name]
        side = active_bounds.get(name)
        entry = {"variable": name, "value": value, "initial": init,
                 "factor_of_initial": value / init if init else float("nan"),
                 "constraints": []}
        if J is not None and lam_g.size == J.shape[0]:
            contrib = lam_g * J[:, j]
            agg = {}  # rows of one channel and case (samples, realisations) together
            for i in np.flatnonzero(np.abs(lam_g) >= nlp.problem.solver.multiplier_tol):
                key = (rows[i].get("case"), rows[i].get("channel"))
                agg[key] = agg.get(key, 0.0) + float(contrib[i])
            total = sum(abs(v) for v in agg.values()) + abs(lam_x[j]) + 1e-300
            for (case, ch), v in sorted(agg.items(), key=lambda kv: -abs(kv[1]))[:3]:
                if abs(v) <= 1e-3 * total:
                    break
                entry["constraints"].append({"case": case, "channel": ch,
                                             "share": float(abs(v) / total),
                                             "contribution": float(J0 * v)})
            entry["objective_gradient"] = float(gJ[j])
        meaning = BOUND_MEANING.get(name)
        if side:
            phys = PHYSICAL_BOUNDS.get(name, (None, None))[0 if side == "lower" else 1]
            mult = float(J0 * lam_x[j])
            entry.update(set_by=f"{side} bound", physical=phys, multiplier=mult,
                         bound_meaning=meaning[2] if meaning else None)
            entry["text"] = (f"on its {side} bound ({value:.4g}, {value / init:.3g} x the "
                             f"initial); dJ*/d ln p = {mult:.3g}; "
                             + (f"physical limit: {phys}" if phys else
                                "the bound is a model-trust range, not a physical limit"))
            if not phys:
                warnings.append(f"WARNING: {name} sits on its {side} bound ({value / init:.3g} "
                                "x the initial) without a stated physical reason "
                                f"({meaning[2] if meaning else 'no meaning given'}); "
                                f"dJ*/d ln p = {mult:.3g}: widen the bound or add the "
                                "limit that should set it")
        elif entry["constraints"]:
            top = entry["constraints"][0]
            entry.update(set_by="constraint", physical=None, multiplier=None,
                         bound_meaning=meaning[2] if meaning else None)
            entry["text"] = (f"inside its bounds ({value:.4g}, {value / init:.3g} x); set by "
                             + "; ".join(f"{c['case']} {c['channel']} ({100 * c['share']:.0f} "
                                         "%)" for c in entry["constraints"]))
            del top
        else:
            entry.update(set_by="objective", physical=None, multiplier=None,
                         bound_meaning=meaning[2] if meaning else None)
            entry["text"] = (f"inside its bounds ({value:.4g}, {value / init:.3g} x); no "
                             "active constraint acts on it: the ride optimum (dJ/dz = 0)")
        out.append(entry)
    return out, warnings


def carbody_modes(model, parameters: dict) -> list[dict]:
    """Car-body rigid modes of the linearised ``model`` at ``parameters``.

    Returns ``[{"dof", "frequency_hz", "damping_ratio"}]`` of the modes dominated by a
    car-body coordinate, lowest five, sorted by frequency.
    """
    from hldesign.linear.linearize import linearize
    from hldesign.linear.modes import modal_analysis

    modes = modal_analysis(linearize(model, parameters=dict(parameters)))
    sel = [md for md in modes if md.dominant.startswith("carbody")][:5]
    return [{"dof": md.dominant, "frequency_hz": md.frequency_hz,
             "damping_ratio": md.damping_ratio} for md in sel]
