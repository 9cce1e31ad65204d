"""Identification of rig parameters from rig logs (output error, Gauss–Newton least squares).

The commanded irregularity ``zg`` is exact, so it drives the model; the
platform displacement, load-cell forces and car-body acceleration are noisy
sensor readings and are the *outputs* compared with the simulation.  The
residuals are weighted by each channel's noise standard deviation and summed
over all logs (several logs of one direction share the parameters); the free
parameters are scaled to order one by their initial values and bounded.

Default solver (``solver="ipopt"``): the weighted residuals ``r(q)`` are a
CasADi Function of the parameters — the loop step of :mod:`hldesign.rig.hil`
run by ``mapaccum`` (single shooting) — and their Jacobian comes from CasADi
forward-mode AD; the recursion is generated as C, compiled once into the disk
cache and loaded with :func:`casadi.external` (CasADi virtual machine without
a compiler).  IPOPT minimises ``0.5 |r|^2`` with the gradient ``J^T r`` and the
Gauss–Newton Hessian ``J^T J`` supplied as ``grad_f`` / ``hess_lag``.
``solver="gauss-newton"`` is an independent numpy implementation (damped
Gauss–Newton on :func:`hldesign.rig.hil.simulate_sensitivities`).  Both give
the covariance ``(J^T J)^-1`` (Fisher information at the optimum), scaled by
the reduced chi-square.  See ``docs/identification.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hldesign.identification.estimator import FitOptions
from hldesign.identification.loop_estimator import (  # noqa: F401  (their old home)
    AUTO_LOOP_MAX_ITER,
    LOOP_ACCEPT_RATIO,
)
from hldesign.identification.loop_fit import (
    _check_columns,
    objective_function,  # noqa: F401  (public here)
)
from hldesign.identification.registry import AUTO, get_estimator, model_names, select
from hldesign.identification.result import (
    DEFAULT_FREE,
    EXTRA_NAMES,  # noqa: F401  (the names the command line lists)
    IdentifiabilityError,
    IdentificationResult,
)
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import RigParameters

__all__ = ["IdentifiabilityError", "IdentificationResult", "identify", "objective_function",
           "plot_fit", "DEFAULT_FREE"]

def __getattr__(name):  # MODELS kept for old callers: the registry's names
    if name == "MODELS":
        return model_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def identify(logs: list[RigLog], free=DEFAULT_FREE, fixed: RigParameters | None = None,
             initial=None, sigma: dict | None = None, scale_covariance: bool = True,
             max_iter: int = 100, tol: float = 1e-10, solver: str | None = None,
             compile: bool | None = None, model: str = "auto",
             split_half: bool = True, prediction_error: bool = True,
             check_physics: bool = True) -> IdentificationResult:
    """Estimate rig parameters from one or more logs of the same direction.

    ``model`` names a registered estimator
    (:data:`hldesign.identification.registry.ESTIMATORS`: ``"loop"``,
    ``"carbody"``, and any added by
    :func:`~hldesign.identification.registry.register_estimator`) or ``"auto"``,
    the selection rule over the registry
    (:func:`hldesign.identification.registry.select`).  With the built-in
    estimators, ``model="auto"`` (default) first fits the loop model (cheap) when the
    request and the logs allow it; if it explains every channel to the spec
    sensor noise (residual r.m.s. / noise within :data:`LOOP_ACCEPT_RATIO`)
    that fit is reported, otherwise the car-body model's.  A log made by a
    rig with the loop model's exact structure (the example generator: 20 Hz
    platform, no delays, no fed-back noise, a continuous plant) is then fitted
    by the model that generated it; any other rig (other platform, delays,
    fed-back noise, decimated log, friction) leaves residuals far above the
    1 µm platform noise and gets the physical model.
    ``solver`` then applies to the loop stage only.
    ``model="carbody"`` (default) fits the physical car body + secondary,
    driven by the measured (smoothed) platform motion, and tests the fit's
    adequacy (:func:`hldesign.identification.identify_physical.identify_carbody`; the
    platform, delays, controller rate and fed-back noise drop out).
    ``model="loop"`` fits the whole hardware-in-the-loop rig driven by the
    commanded irregularity, as the example logs were generated (the
    parameters below describe that estimator).

    Parameters
    ----------
    logs : list of RigLog
        Logs of one direction; they share all parameters (multi-experiment).
    free : sequence of str
        Canonical names of the parameters to estimate.
    fixed : RigParameters, optional
        Values of the other parameters (and the geometry); default
        :meth:`RigParameters.design` of the logs' direction.
    initial : dict or RigParameters, optional
        Starting values of the free parameters (default: ``fixed``'s values);
        they also set the scaling ``theta = initial * q``.
    sigma : dict, optional
        Noise standard deviation per channel used as weights (``zb1, zb2``
        [m], ``F1, F2`` [N], ``ac`` [m/s^2]); default the spec's sensor noise.
    scale_covariance : bool
        Multiply ``(J^T W J)^-1`` by the reduced chi-square of the residuals.
    max_iter : int
        Iteration limit of the solver.
    tol : float
        Convergence tolerance: IPOPT's ``tol`` (scaled NLP error), or for
        ``"gauss-newton"`` the relative decrease of the cost.
    solver : {"ipopt", "gauss-newton"}
        ``"ipopt"`` (default): CasADi residual Functions (``mapaccum`` of the
        loop step, forward-mode AD for the Jacobian, compiled to C when a
        compiler is available) and IPOPT with the Gauss–Newton Hessian
        ``J^T J`` supplied as ``hess_lag``.  ``"gauss-newton"``: damped
        Gauss–Newton in numpy with the sensitivities of
        :func:`hldesign.rig.hil.simulate_sensitivities` (an independent
        implementation of the same estimator).
    compile : bool or None
        IPOPT solver only: ``None`` compiles the residual recursion to C when a
        compiler is found (cached on disk), ``False`` uses the CasADi virtual
        machine, ``True`` warns if compilation is impossible.
    model : str
        ``"auto"`` or a name of
        :data:`~hldesign.identification.registry.ESTIMATORS`.
    split_half : bool
        Car-body model: run the split-half consistency check.
    prediction_error : bool
        Car-body model: refine an adequate fit by the prediction-error fit on a
        commanded platform (:mod:`hldesign.identification.pem_stage`).

    check_physics : bool
        Check units and signs of the force and acceleration columns against the
        car body's physics before fitting
        (:func:`hldesign.rig.log_physics.check_log_physics`).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ParameterError
        Unknown names, mixed directions, bad sample rate.
    LogFormatError
        A column in the wrong units (force in kN, acceleration in g) or with the wrong
        sign, named with its file.
    IdentifiabilityError
        A free parameter the data cannot determine.
    SolverError
        The solver did not converge.
    """
    estimator = None if model == AUTO else get_estimator(model)
    if check_physics:
        _check_columns(logs, free, fixed)
    options = FitOptions(initial=initial, sigma=sigma, scale_covariance=scale_covariance,
                         max_iter=max_iter, tol=tol, solver=solver, compile=compile,
                         split_half=split_half, prediction_error=prediction_error)
    if estimator is None:
        return select(logs, free, fixed, options)
    return estimator.fit(logs, free, fixed, options)


def plot_fit(result: IdentificationResult, logs: list[RigLog], outdir, fmt: str = "png",
             dpi: float | None = None) -> list[Path]:
    """Plot measured vs fitted time histories, residuals and spectra, one file per log.

    Figures are built with the object-oriented :class:`matplotlib.figure.Figure`
    API (the user's backend is never switched), in the style of
    :mod:`hldesign.plotting.style`.

    Parameters
    ----------
    result : IdentificationResult
        The fit.
    logs : list of RigLog
        The logs that were fitted.
    outdir : str or os.PathLike
        Directory for ``<log>_fit.<fmt>`` (created if missing).
    fmt : {"png", "svg", "pdf"}
        File format.
    dpi : float, optional
        Raster resolution [dots per inch] (default 100).

    Returns
    -------
    list of pathlib.Path
        Files written.
    """
    from hldesign.plotting import style

    fmt = style.check_format(fmt)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = []
    for i, log in enumerate(logs):
        fitted = _fitted_channels(result, logs, i)
        fig = style.styled(_fit_figure)(log, fitted, result)
        name = Path(log.name).stem if log.path else f"log{i}"
        written.append(style.save_figure(fig, outdir / f"{name}_fit.{fmt}", dpi))
    return written


_UNITS = {"zb1": "m", "zb2": "m", "F1": "N", "F2": "N", "ac": "m/s²"}


def _fitted_channels(result: IdentificationResult, logs, i: int) -> dict:
    """Model outputs per channel for log ``i`` (noise-free fit)."""
    log = logs[i]
    if result.model == "carbody" and getattr(result, "_residuals", None) is not None:
        R = result._residuals[i]
        return {c: log.column(c) + R[j] for j, c in enumerate(("F1", "F2", "ac"))}
    from hldesign.rig.hil import simulate_hil

    return simulate_hil(result.parameters(), log.t, log.zg1, log.zg2)


#: Rig channels in words (figure labels).
_NAMES = {"zb1": "car-body displacement, bogie 1", "zb2": "car-body displacement, bogie 2",
          "F1": "load-cell force, bogie 1", "F2": "load-cell force, bogie 2",
          "ac": "car-body acceleration"}


def _fit_figure(log: RigLog, fitted: dict, result: IdentificationResult):
    from hldesign.plotting import style

    chans = list(fitted)
    fig, axes = style.new_figure(2.3 * len(chans) + 1.2, len(chans), 3, width=13.0,
                                 layout="constrained")
    f = np.fft.rfftfreq(log.n_samples, log.dt)
    for j, c in enumerate(chans):
        meas = log.column(c)
        colour = style.channel_colour(c, j)
        unit = _UNITS.get(c, "?")
        ax = axes[j, 0]
        ax.plot(log.t, meas, lw=0.5, color="0.55", label="measured")
        ax.plot(log.t, fitted[c], lw=0.8, color=colour, label="fitted model")
        ax.set_ylabel(style.label(c, unit))
        ax.set_title(_NAMES.get(c, c), fontsize=style.FONT["subtitle"], loc="left")
        axr = axes[j, 1]
        axr.plot(log.t, meas - fitted[c], lw=0.4, color=colour)
        axr.set_ylabel(style.label(f"residual {c}", unit))
        ax2 = axes[j, 2]
        sel = (f > 0) & (f <= 40.0)
        ax2.loglog(f[sel], (np.abs(np.fft.rfft(meas)) * 2 / log.n_samples)[sel], lw=0.5,
                   color="0.55", label="measured")
        ax2.loglog(f[sel], (np.abs(np.fft.rfft(fitted[c])) * 2 / log.n_samples)[sel], lw=0.8,
                   color=colour, label="fitted model")
        if sel.any():
            style.log_frequency_axis(ax2, float(f[sel][0]), 40.0)
        ax2.set_ylabel(style.label(f"amplitude of {c}", unit))
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside upper right", ncols=2)
    for k, lab in enumerate((style.label("time", "s"), style.label("time", "s"),
                             style.label("frequency", "Hz"))):
        axes[-1, k].set_xlabel(lab)
    verdict = ("" if result.adequate is None else
               ("  (adequate)" if result.adequate else "  (flagged INADEQUATE)"))
    fig.suptitle(f"{log.name} [{result.model} model]: " + ", ".join(
        f"{k}={v:.4g}" for k, v in result.estimates.items()) + verdict)
    return fig
