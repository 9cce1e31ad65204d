"""Clearance study: the capsule crossing the guideway at the design speeds.

The study composes the library one way: parameter set -> model
(:func:`hldesign.model.build_capsule_model`) -> one crossing per speed
(:func:`hldesign.simulation.simulate`) -> analysis
(:mod:`hldesign.analysis`, via :func:`hldesign.study.summary.build_summary`)
-> summary dict.  Figures (:mod:`hldesign.study.figures`), the Markdown report
(:mod:`hldesign.study.report`) and the command line (``hldesign study
clearance``) only read the results and the summary.

The default case is seed 000's (Kisilowski & Kowalik 2020, sections 5-6):
the ``kisilowski2020`` capsule at 1000 and 2000 km/h on 24 x 25 m flexible
spans, linear (Table 1) magnets, clearance limits 8 mm vertical and 2 mm
lateral, and -- unlike the seed's smooth track -- a German high-speed
low-interference irregularity synthesised with seed 1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hldesign.errors import ParameterError
from hldesign.irregularity import make_irregularity  # noqa: F401 (re-export)
from hldesign.model import build_capsule_model
from hldesign.model.eds import RUN_SPEED
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate
from hldesign.simulation.equilibrium import static_equilibrium
from hldesign.simulation.result import SimulationResult
from hldesign.simulation.simulate import default_run
from hldesign.study.summary import (
    build_summary,
    clearance_report,
    speed_key,
    static_deflection,
    vehicle_modes,
)

__all__ = [
    "ClearanceStudy",
    "IRREGULARITY_HELP",
    "initial_state",
    "make_irregularity",
    "run_clearance_study",
]

#: Accepted irregularity names (for ``--help`` texts).
IRREGULARITY_HELP = (
    "german-low | german-high (German high-speed spectra, low / high interference), "
    "fra-N with N = 1..6 (FRA track class N), none (ideal guideway)"
)

@dataclass
class ClearanceStudy:
    """Outcome of :func:`run_clearance_study`.

    Attributes
    ----------
    results : dict[float, SimulationResult]
        One crossing per speed, keyed by the speed [km/h].
    summary : dict
        JSON-ready evaluation (see :func:`hldesign.study.summary.build_summary`).
    options : dict
        The study's inputs (parameter set, guideway, magnets, irregularity, seed, ...).
    runtime_s : dict[float, float]
        Wall-clock time of each crossing [s].
    """

    results: dict
    summary: dict
    options: dict
    runtime_s: dict = field(default_factory=dict)

    @property
    def speeds_kmh(self) -> list[float]:
        """Speeds of the study [km/h], in run order."""
        return list(self.results)

    def result(self, speed_kmh: float) -> SimulationResult:
        """Result of the crossing at ``speed_kmh`` [km/h]."""
        for v, r in self.results.items():
            if abs(v - float(speed_kmh)) < 1e-9:
                return r
        raise KeyError(f"no result at {speed_kmh} km/h; speeds: {self.speeds_kmh}")

    @property
    def any_contact(self) -> bool:
        """True if any gap reaches its clearance at any speed."""
        return any(s["clearance"]["any_contact"] for s in self.summary["speeds"].values())

    @property
    def any_force_exceedance(self) -> bool:
        """True if any magnet set's force demand leaves its capacity at any speed."""
        return any(s.get("forces", {}).get("any_exceedance", False)
                   for s in self.summary["speeds"].values())


def initial_state(model, irregularity, start_position: float | None = None,
                  speed: float | None = None) -> np.ndarray:
    """Start state: vehicle at rest on the irregular track, guideway undeformed.

    The vehicle states are the static equilibrium of the same vehicle on a
    rigid guideway with the irregularity (averaged over each magnet) frozen at
    the start position and all rates zero; beam states
    are zero (the spans are unloaded before the vehicle enters).  Starting from
    the ideal-track equilibrium instead would give every gap a step equal to
    the local irregularity at t = 0, a start-up artefact that is not a
    clearance result.

    Parameters
    ----------
    model : Model
        The study's model.
    irregularity : TrackIrregularity
        The run's irregularity.
    start_position : float, optional
        Car-body centre at t = 0 [m] (default: that of :func:`simulate`).
    speed : float, optional
        The run's speed [m/s]: an SC-EDS model's equilibrium is solved with ``run.speed``
        at it, as :func:`~hldesign.simulation.simulate` sets it (default: the model's
        ``run.speed``); other models ignore it.

    Returns
    -------
    numpy.ndarray
        ``x0`` for :func:`~hldesign.simulation.simulate`.
    """
    if start_position is None:
        start_position = default_run(model)[0]
    opts = dict(model.options)
    rigid = build_capsule_model(model.parameter_set, layout=opts.get("layout", "3d"),
                                guideway="rigid", magnets=opts.get("magnets", "linear"))
    ref = ({RUN_SPEED: float(speed)} if speed is not None and RUN_SPEED in rigid.parameter_names
           else None)
    xr, _ = static_equilibrium(rigid, float(start_position), parameters=ref,
                               irregularity=irregularity)
    x0 = np.zeros(model.nx)
    index = {n: i for i, n in enumerate(model.state_names)}
    for n, v in zip(rigid.state_names, xr):
        if n not in index:
            raise ParameterError(f"initial_state: state {n!r} of the rigid model is not in "
                                 f"model {model.name!r}")
        x0[index[n]] = v
    return x0


#: Speeds a study simulates [km/h] (the CLI's ``--speeds`` range, hldesign.cli.common).
SPEED_RANGE_KMH = (1.0, 4000.0)


def _check_speeds(speeds_kmh) -> list[float]:
    try:
        speeds = [float(v) for v in speeds_kmh]
    except (TypeError, ValueError):
        raise ParameterError(f"speeds must be numbers in km/h, got {speeds_kmh!r}") from None
    if not speeds:
        raise ParameterError("give at least one speed")
    for v in speeds:
        if not (SPEED_RANGE_KMH[0] <= v <= SPEED_RANGE_KMH[1]):
            raise ParameterError(
                f"speed {v:g} km/h is outside {SPEED_RANGE_KMH[0]:g}..{SPEED_RANGE_KMH[1]:g} "
                "km/h (below, the crossing is quasi-static; above, no hyperloop design exists)")
    if len(set(speeds)) != len(speeds):
        raise ParameterError(f"repeated speed in {speeds}")
    return speeds


def run_clearance_study(parameters="kisilowski2020", speeds_kmh=(1000.0, 2000.0),
                        guideway: str = "flexible", magnets: str = "linear",
                        irregularity="german-low", seed: int = 1, modes_per_span: int = 3,
                        progress=None, overrides: dict | None = None,
                        integrator: str = "rk4", dt: float | None = None,
                        start: str = "track-equilibrium",
                        transverse_modes_per_span: int | None = None) -> ClearanceStudy:
    """Simulate one crossing per speed and evaluate gaps, accelerations, comfort, spectra.

    Parameters
    ----------
    parameters : str, path or ParameterSet
        Built-in set name (default ``"kisilowski2020"``, seed 000) or TOML file.
    speeds_kmh : sequence of float
        Vehicle speeds [km/h] (default 1000 and 2000, the seed's cases).
    guideway : {"flexible", "rigid"}
        Simply supported flexible spans (modal) or a rigid guideway.
    magnets : {"linear", "ems"}
        Equivalent linear primary (Table 1) or EMS electromagnets with gap control.
    irregularity : str or TrackIrregularity
        See :func:`make_irregularity` (default ``"german-low"``).
    seed : int
        Irregularity seed (default 1).
    modes_per_span : int
        Bending modes per span (flexible guideway).
    progress : callable, optional
        ``progress(done, total, message)`` after each speed's crossing
        (``done`` of ``total`` speeds, a one-line message).
    overrides : dict, optional
        Parameter changes ``{"section.key": value}`` [SI], structural ones
        (``guideway.span_count``) included.
    integrator : {"rk4", "cvodes"}
        Passed to :func:`~hldesign.simulation.simulate`.
    dt : float, optional
        Time step [s] (default: chosen from the model and the speed).
    start : {"track-equilibrium", "ideal"}
        Initial state: the vehicle at rest on the irregular track at the start
        position (:func:`initial_state`, default) or the equilibrium on the
        ideal track (zero state; :func:`~hldesign.simulation.simulate` then
        fades the irregularity in over its default length, so there is no
        start-up step either).
    transverse_modes_per_span : int, optional
        Lateral-bending and torsion modes per span (flexible guideway); default
        as many as ``modes_per_span`` when the set has the transverse fields, 0
        for laterally rigid spans (:func:`~hldesign.model.build_capsule_model`).

    Returns
    -------
    ClearanceStudy
    """
    from hldesign.interrupts import check_interrupt

    speeds = _check_speeds(speeds_kmh)
    if start not in ("track-equilibrium", "ideal"):
        raise ParameterError(f"start = {start!r} is not one of track-equilibrium, ideal")
    ps = load_parameter_set(parameters, overrides)
    model = build_capsule_model(ps, layout="3d", guideway=guideway, magnets=magnets,
                                modes_per_span=modes_per_span,
                                transverse_modes_per_span=transverse_modes_per_span)
    irr = make_irregularity(irregularity, seed)
    irr_name = irregularity if isinstance(irregularity, str) or irregularity is None else "custom"
    options = {
        "parameters": ps.name,
        "parameter_source": ps.source,
        "overrides": dict(overrides or {}),
        "speeds_kmh": speeds,
        "guideway": guideway,
        "magnets": magnets,
        "irregularity": irr_name if irr_name is not None else "none",
        "seed": int(seed),
        "modes_per_span": int(modes_per_span),
        "transverse_modes_per_span": int(model.options.get("transverse_modes_per_span", 0)),
        "integrator": integrator,
        "start": start,
    }
    results: dict = {}
    runtime: dict = {}
    per_speed = RUN_SPEED in model.parameter_names  # SC-EDS: the start depends on the speed
    x0 = initial_state(model, irr) if start == "track-equilibrium" else None
    for i, v in enumerate(speeds):
        t0 = time.perf_counter()
        if per_speed and start == "track-equilibrium":
            x0 = initial_state(model, irr, speed=kmh(v))
        res = simulate(model, kmh(v), irr, seed=int(seed), integrator=integrator, dt=dt, x0=x0)
        runtime[v] = time.perf_counter() - t0
        results[v] = res
        if progress is not None:
            w = clearance_report(res).worst
            progress(i + 1, len(speeds),
                     f"{v:g} km/h: crossing simulated in {runtime[v]:.2f} s; worst gap "
                     f"{w.name} {w.peak * 1e3:.3f} mm of {w.limit * 1e3:g} mm "
                     f"({'CONTACT' if w.contact else 'no contact'})")
        check_interrupt()
    # frozen-load analyses of the model, shared by every speed
    static = static_deflection(model) if model.beam is not None else None
    modes = vehicle_modes(ps, magnets=magnets)
    summary = build_summary(results, static_deflection_m=static, vehicle_modes=modes,
                            options=options)
    summary["assumptions"] = dict(ps.assumptions)
    summary["run"] = {"integrator": integrator, "dt_s": {speed_key(v): r.metadata.get("dt_s")
                                                         for v, r in results.items()}}
    return ClearanceStudy(results=results, summary=summary, options=options, runtime_s=runtime)


def load_study_result(path) -> SimulationResult:
    """Reload one speed's result written by the study (``result_<v>kmh.npz``)."""
    return SimulationResult.load(Path(path))
