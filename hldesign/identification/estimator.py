"""The estimator protocol of :func:`hldesign.identification.identify.identify`.

An estimator is one model structure with its fitting method (the loop model,
the car-body model with its prediction-error refinement, ...).  It is an object
with

* ``name`` — the value of ``identify(model=...)`` and of ``--model``;
* ``summary`` — one line for the CLI help and the docs;
* ``solvers`` — the ``solver=`` values it accepts (``None`` always means its default);
* ``auto_order`` — its place in the ``model="auto"`` rule (lower first), or
  ``None``: never chosen by ``auto``;
* ``eligible(logs, free, fixed) -> (bool, reason)`` — whether it can fit this
  request, without raising (``reason`` says why not, ``""`` when eligible);
* ``fit(logs, free, fixed, options) -> IdentificationResult`` — the fit (raises
  the typed errors of :mod:`hldesign.errors` on a request it cannot serve);
* ``accept(result) -> (bool, record)`` — for ``auto``: whether this fit is the one
  to report, and what to record of the decision in
  ``diagnostics["model_selection"]``;
* ``selection_options(options) -> FitOptions`` — the options of its fit when
  ``auto`` tries it (e.g. a smaller iteration limit).

:class:`Estimator` is a base class with the defaults; register an instance with
:func:`hldesign.identification.registry.register_estimator`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["FitOptions", "Estimator"]


@dataclass(frozen=True)
class FitOptions:
    """The keyword options of :func:`~hldesign.identification.identify.identify`
    handed to an estimator's ``fit`` (each estimator uses those it knows).

    Attributes
    ----------
    initial : dict or RigParameters or None
        Starting values of the free parameters.
    sigma : dict or None
        Noise standard deviation per channel (weights).
    scale_covariance : bool
        Scale the covariance by the reduced chi-square.
    max_iter : int
        Iteration limit of the solver.
    tol : float
        Convergence tolerance of the solver.
    solver : str or None
        Solver name (``None``: the estimator's default).
    compile : bool or None
        Compile generated residual code to C (``None``: when a compiler is found).
    split_half : bool
        Run the split-half consistency check (car-body model).
    prediction_error : bool
        Refine by the prediction-error fit (car-body model).
    """

    initial: object = None
    sigma: dict | None = None
    scale_covariance: bool = True
    max_iter: int = 100
    tol: float = 1e-10
    solver: str | None = None
    compile: bool | None = None
    split_half: bool = True
    prediction_error: bool = True

    def replace(self, **changes) -> FitOptions:
        """A copy with ``changes`` applied."""
        return replace(self, **changes)


class Estimator:
    """Base class of an identification estimator (defaults of the protocol).

    Subclasses set ``name`` (and ``summary``, ``solvers``, ``auto_order``) and
    implement :meth:`fit`; :meth:`eligible`, :meth:`accept` and
    :meth:`selection_options` have permissive defaults.
    """

    name: str = ""
    summary: str = ""
    solvers: tuple = ()
    auto_order: float | None = None

    def eligible(self, logs, free, fixed) -> tuple[bool, str]:
        """Whether this estimator can fit the request (default: yes).

        Parameters
        ----------
        logs : list of RigLog
            The logs.
        free : tuple of str
            Names to estimate.
        fixed : RigParameters or None
            The other parameters (``None``: design values).

        Returns
        -------
        (bool, str)
            Eligible, and the reason when not (``""`` when eligible).
        """
        return True, ""

    def fit(self, logs, free, fixed, options: FitOptions):
        """Fit the logs; return an ``IdentificationResult``.

        Parameters
        ----------
        logs : list of RigLog
            The logs (one direction).
        free : tuple of str
            Names to estimate.
        fixed : RigParameters or None
            The other parameters (``None``: design values).
        options : FitOptions
            The options of :func:`identify`.

        Returns
        -------
        IdentificationResult
        """
        raise NotImplementedError(f"estimator {self.name!r} has no fit")

    def accept(self, result) -> tuple[bool, dict]:
        """``model="auto"``: whether ``result`` is reported (default: yes, nothing recorded).

        Parameters
        ----------
        result : IdentificationResult
            This estimator's fit.

        Returns
        -------
        (bool, dict)
            Accepted, and entries for ``diagnostics["model_selection"]``.
        """
        return True, {}

    def selection_options(self, options: FitOptions) -> FitOptions:
        """The options of its fit when ``model="auto"`` tries it (default: the same)."""
        return options

    def __repr__(self) -> str:
        return f"<estimator {self.name!r}: {self.summary}>"
