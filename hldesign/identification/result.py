"""The result of an identification and the checks every estimator makes of its request.

Shared by the loop fit (:mod:`~hldesign.identification.loop_fit`), the car-body fit
(:mod:`~hldesign.identification.identify_physical`) and the front end
(:func:`hldesign.identification.identify.identify`), which re-exports these names.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from hldesign import __version__
from hldesign.errors import HLDesignError, OutputExistsError, ParameterError
from hldesign.identification import status as _status
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters

__all__ = ["DEFAULT_FREE", "EXTRA_NAMES", "IdentifiabilityError", "IdentificationResult"]

DEFAULT_FREE = ("c_secondary", "k_secondary", "loadcell_gain")
#: Names beyond the canonical ones that the car-body model can estimate.
EXTRA_NAMES = ("friction_secondary",)
#: Statuses taken as converged (IPOPT's and the home-made solvers'); IPOPT's tiny
#: search direction is accepted after a check.
_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level", _status.CONVERGED,
              _status.NO_DECREASE)
_TINY_STEP = "Search_Direction_Becomes_Too_Small"

#: Largest acceptable condition number of the (correlation-normalised) Fisher matrix.
MAX_CONDITION = 1e10


class IdentifiabilityError(HLDesignError, ValueError):
    """The requested free parameters cannot be determined from the data."""


@dataclass
class IdentificationResult:
    """Outcome of :func:`identify` (SI units throughout).

    Attributes
    ----------
    names : tuple of str
        Free parameters, in fit order.
    estimates, stderr : dict of str to float
        Estimates and standard errors.
    ci95 : dict of str to (float, float)
        95 % confidence intervals ``estimate -+ 1.96 stderr``.
    correlation : numpy.ndarray
        Correlation matrix of the estimates.
    covariance : numpy.ndarray
        Covariance matrix of the estimates.
    residual_rms : dict of str to float
        R.m.s. residual per channel [m, N or m/s^2].
    residual_ratio : dict of str to float
        R.m.s. residual per channel divided by its noise sigma [-].
    sigma : dict of str to float
        Noise standard deviations used as weights.
    fixed : RigParameters
        Values of the parameters that were not free.
    chi2_reduced : float
        ``sum(r^2) / (m - p)`` of the weighted residuals.
    status : str
        Return status of the solver: IPOPT's names for ``solver="ipopt"``, the
        statuses of :mod:`hldesign.identification.status` for the home-made
        solvers (``"converged"``, ``"no-further-decrease"``, ...).
    iterations : int
        Solver iterations (also ``nit``).
    direction : str
        ``"vertical"`` or ``"lateral"``.
    files : list of str
        Logs used.
    hashes : dict of str to str
        SHA-256 of each log file.
    covariance_scaled : bool
        Whether the covariance was multiplied by the reduced chi-square.
    fit_time_s : float
        Wall time of :func:`identify` [s] (including model set-up and, on the
        first IPOPT call, code generation and compilation).
    solver : str
        ``"ipopt"``, ``"gauss-newton"`` or ``"levenberg-marquardt"`` (car-body model).
    backend : str
        How the residuals were evaluated: ``"compiled-c"``, ``"casadi-vm"``
        (IPOPT) or ``"numpy"`` (Gauss–Newton).
    evaluations : int
        Residual + Jacobian evaluations.
    model : str
        ``"carbody"`` (car body driven by the measured platform motion),
        ``"loop"`` (the whole hardware-in-the-loop rig driven by ``zg``), or the
        name of another registered estimator.
    adequate : bool or None
        Outcome of the model-adequacy tests (None: not tested).
    diagnostics : dict
        Whiteness, colour, chi-square and split-half results, and warnings.
    ci95_fisher, ci95_robust : dict
        Fisher and misfit-robust (Newey–West) 95 % intervals; ``ci95`` is the
        one reported (``interval``).
    interval : str
        ``"fisher"`` or ``"robust"``: which interval ``ci95``/``stderr`` are.
    interval_kind : dict
        Per parameter, where its reported interval comes from when that differs
        by parameter (car-body model): ``"robust"``, ``"newton"`` (load-cell gain
        from Newton's law on the car body) or ``"physical bounds (not
        identified)"`` (the data do not determine it; ``ci95`` is the rig's
        credible range, ``estimate`` the fit's last value).
    nuisance : dict
        Estimated nuisance parameters (per-log initial state and offsets, ...).
    message : str
        One line on how the solver stopped (default: from ``status``,
        :func:`hldesign.identification.status.message`).
    converged : bool or None
        Whether the solver converged, for an estimator whose statuses
        :mod:`hldesign.identification.status` does not know (``None``: from ``status``).

    Notes
    -----
    Like :class:`scipy.optimize.OptimizeResult`, a result answers ``x`` (the
    estimates in ``names`` order), ``success``, ``status``, ``message``, ``nit``
    (iterations) and ``nfev`` (evaluations), whatever estimator made it.
    """

    names: tuple
    estimates: dict
    stderr: dict
    ci95: dict
    correlation: np.ndarray
    covariance: np.ndarray
    residual_rms: dict
    residual_ratio: dict
    sigma: dict
    fixed: RigParameters
    chi2_reduced: float
    status: str
    iterations: int
    direction: str
    files: list = field(default_factory=list)
    hashes: dict = field(default_factory=dict)
    covariance_scaled: bool = True
    fit_time_s: float = 0.0
    solver: str = "ipopt"
    backend: str = ""
    evaluations: int = 0
    model: str = "loop"
    adequate: bool | None = None
    diagnostics: dict = field(default_factory=dict)
    ci95_fisher: dict = field(default_factory=dict)
    ci95_robust: dict = field(default_factory=dict)
    interval: str = "fisher"
    nuisance: dict = field(default_factory=dict)
    interval_kind: dict = field(default_factory=dict)
    message: str = ""
    converged: bool | None = None

    def __post_init__(self):
        if not self.message:
            self.message = _status.message(self.status, self.solver)

    def __repr__(self) -> str:
        def one(n):
            lo, hi = self.ci95.get(n, (float("nan"), float("nan")))
            return f"{n}={self.estimates[n]:.4g} (95 % {lo:.4g}..{hi:.4g})"

        est = ", ".join(one(n) for n in self.names)
        verdict = {True: "adequate", False: "NOT adequate", None: "adequacy not checked"}
        return (f"IdentificationResult({self.direction}, {self.model}, {est}; "
                f"{verdict.get(self.adequate, self.adequate)}, status={self.status!r})")

    @property
    def success(self) -> bool:
        """Whether the solver reported convergence."""
        if self.converged is not None:
            return bool(self.converged)
        return _status.is_success(self.status)

    @property
    def optimal(self) -> bool:
        """Whether the solver stopped at an optimal (not only acceptable) point."""
        return _status.is_optimal(self.status)

    @property
    def x(self) -> np.ndarray:
        """The estimates as an array, in ``names`` order (``OptimizeResult.x``)."""
        return np.array([self.estimates[n] for n in self.names], dtype=float)

    @property
    def nit(self) -> int:
        """Solver iterations (``OptimizeResult.nit``; the same as ``iterations``)."""
        return self.iterations

    @property
    def nfev(self) -> int:
        """Residual (+ Jacobian) evaluations (``OptimizeResult.nfev``; ``evaluations``)."""
        return self.evaluations

    def parameters(self) -> RigParameters:
        """The fixed parameters with the estimates substituted."""
        known = {k: v for k, v in self.estimates.items() if k in CANONICAL_NAMES}
        return self.fixed.replace(**known)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (estimates, stderr, ci95, correlation, provenance)."""
        return {
            "direction": self.direction,
            "free": list(self.names),
            "estimates": dict(self.estimates),
            "stderr": dict(self.stderr),
            "ci95": {k: [float(v[0]), float(v[1])] for k, v in self.ci95.items()},
            "correlation": np.asarray(self.correlation).tolist(),
            "fixed": {k: v for k, v in self.fixed.canonical().items() if k not in self.names},
            "residual_rms": dict(self.residual_rms),
            "residual_over_sigma": dict(self.residual_ratio),
            "sigma": dict(self.sigma),
            "chi2_reduced": self.chi2_reduced,
            "covariance_scaled_by_residual_variance": self.covariance_scaled,
            "model": self.model,
            "adequate": self.adequate,
            "interval": self.interval,
            "interval_kind": dict(self.interval_kind),
            "ci95_fisher": {k: [float(v[0]), float(v[1])] for k, v in self.ci95_fisher.items()},
            "ci95_robust": {k: [float(v[0]), float(v[1])] for k, v in self.ci95_robust.items()},
            "diagnostics": self.diagnostics,
            "nuisance": self.nuisance,
            "solver": {"name": self.solver, "status": self.status,
                       "success": self.success, "message": self.message,
                       "iterations": self.iterations, "backend": self.backend,
                       "evaluations": self.evaluations, "fit_time_s": self.fit_time_s},
            "provenance": {
                "files": list(self.files),
                "sha256": dict(self.hashes),
                "versions": {"hldesign": __version__, "casadi": ca.__version__,
                             "numpy": np.__version__},
                "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            },
        }

    def to_json(self, path, overwrite: bool = False) -> Path:
        """Write :meth:`to_dict` to ``path`` (refuses to overwrite unless asked).

        Written to a temporary file beside ``path`` and renamed, so a failed
        write never leaves a truncated result.
        """
        path = Path(path)
        if path.is_dir():
            raise OutputExistsError(f"{path}: is a directory; give a file name for the JSON")
        if path.exists() and not overwrite:
            raise OutputExistsError(f"{path}: exists; refusing to overwrite")
        from hldesign.atomic import write_atomic

        return write_atomic(path, json.dumps(self.to_dict(), indent=2, default=_jsonable)
                            + "\n")


def _jsonable(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _check_request(logs, free):
    if not logs:
        raise ParameterError("identify: no logs given")
    for log in logs:
        if not isinstance(log, RigLog):
            raise ParameterError(f"identify: not a RigLog: {log!r}")
    dirs = sorted({log.direction for log in logs})
    if len(dirs) > 1:
        listing = ", ".join(f"{log.name}={log.direction}" for log in logs)
        raise ParameterError(f"identify: logs mix directions ({listing}); "
                             "fit vertical and lateral logs separately")
    free = tuple(free)
    if not free:
        raise ParameterError("identify: no free parameters")
    unknown = [n for n in free if n not in CANONICAL_NAMES + EXTRA_NAMES]
    if unknown:
        raise ParameterError(f"identify: unknown parameter name(s) {unknown}; "
                             f"valid names: {', '.join(CANONICAL_NAMES + EXTRA_NAMES)}")
    dup = sorted({n for n in free if free.count(n) > 1})
    if dup:
        raise ParameterError(f"identify: parameter(s) listed twice: {dup}")
    if {"m_carbody", "k_secondary", "c_secondary", "loadcell_gain"} <= set(free):
        raise IdentifiabilityError(
            "identify: m_carbody, k_secondary, c_secondary and loadcell_gain cannot all be "
            "free: scaling the first three by a and the gain by 1/a leaves every logged "
            "channel unchanged; fix one of them (e.g. --fix m_carbody=10)")
    return dirs[0], free


def _sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
