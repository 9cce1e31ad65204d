"""The registry of identification estimators and the ``model="auto"`` rule.

:data:`ESTIMATORS` maps a name to an estimator (protocol:
:mod:`hldesign.identification.estimator`); ``identify(model=...)``'s choices and
their validation, and the CLI's ``--model`` choices, are :func:`model_names`.

``model="auto"`` (:func:`select`) tries the estimators with an ``auto_order``
in that order: an estimator is skipped when it is not eligible or ``solver``
names none of its solvers; it is fitted with its ``selection_options``; a fit
that raises a ``ParameterError``, ``SolverError`` or ``IdentifiabilityError``,
or that its ``accept`` refuses, passes to the next.  The last one (the fallback, the car-body model)
is fitted with the caller's options (``solver`` dropped if not its own) and
reported whatever its fit says.  What was tried is recorded in
``diagnostics["model_selection"]`` (``"<name>_refused"``, the estimators'
records, ``"chosen"``).
"""

from __future__ import annotations

from hldesign.errors import ParameterError, SolverError
from hldesign.identification.carbody_estimator import CarBodyEstimator
from hldesign.identification.estimator import FitOptions
from hldesign.identification.loop_estimator import LoopEstimator

__all__ = ["AUTO", "ESTIMATORS", "register_estimator", "unregister_estimator", "model_names",
           "get_estimator", "select"]

#: The name of the selection rule (not an estimator).
AUTO = "auto"
#: name -> estimator, in registration order.
ESTIMATORS: dict = {}


def register_estimator(estimator, replace: bool = False):
    """Add ``estimator`` to :data:`ESTIMATORS` (returns it; usable as a class decorator).

    Parameters
    ----------
    estimator : Estimator or type
        An instance (or a class, instantiated without arguments) with the protocol
        of :mod:`hldesign.identification.estimator`.
    replace : bool
        Allow replacing an estimator of the same name.

    Returns
    -------
    The argument.

    Raises
    ------
    ParameterError
        An empty name, ``"auto"``, a missing method, or a name taken (``replace=False``).
    """
    instance = estimator() if isinstance(estimator, type) else estimator
    name = getattr(instance, "name", "")
    if not name or not isinstance(name, str) or name == AUTO:
        raise ParameterError(f"register_estimator: invalid estimator name {name!r}")
    missing = [m for m in ("eligible", "fit") if not callable(getattr(instance, m, None))]
    if missing:
        raise ParameterError(f"register_estimator: {name!r} has no {missing}")
    if name in ESTIMATORS and not replace:
        raise ParameterError(f"register_estimator: {name!r} is registered already")
    ESTIMATORS[name] = instance
    return estimator


def unregister_estimator(name: str) -> None:
    """Remove estimator ``name`` from :data:`ESTIMATORS` (no error if absent)."""
    ESTIMATORS.pop(name, None)


def model_names() -> tuple:
    """``("auto", <registered names>...)``: the valid ``model=`` values."""
    return (AUTO,) + tuple(ESTIMATORS)


def get_estimator(name: str):
    """The registered estimator ``name``.

    Raises
    ------
    ParameterError
        ``name`` is neither registered nor ``"auto"``.
    """
    if name not in ESTIMATORS:
        raise ParameterError(f"identify: unknown model {name!r}; expected one of "
                             f"{model_names()}")
    return ESTIMATORS[name]


def _candidates() -> list:
    ranked = [e for e in ESTIMATORS.values() if getattr(e, "auto_order", None) is not None]
    return sorted(ranked, key=lambda e: e.auto_order)


def select(logs, free, fixed, options: FitOptions):
    """``model="auto"``: the rule of this module's docstring; returns the reported result."""
    candidates = _candidates()
    if not candidates:
        raise ParameterError("identify: no estimator takes part in model='auto'")
    selection: dict = {}
    for est in candidates:
        defaults = getattr(est, "selection_defaults", None)
        if defaults is not None:
            selection.update(defaults())
    *tried, fallback = candidates
    for est in tried:
        if options.solver not in (None,) + tuple(est.solvers):
            continue
        ok, reason = est.eligible(logs, free, fixed)
        if not ok:
            selection[f"{est.name}_refused"] = reason
            continue
        try:
            result = est.fit(logs, free, fixed, est.selection_options(options))
        except _refusals() as exc:
            selection[f"{est.name}_refused"] = str(exc)
            continue
        accepted, record = est.accept(result)
        selection.update(record)
        if accepted:
            return _chosen(result, est, selection)
    own = options if options.solver in (None,) + tuple(fallback.solvers) else \
        options.replace(solver=None)
    return _chosen(fallback.fit(logs, free, fixed, own), fallback, selection)


def _refusals() -> tuple:
    """The errors that pass ``auto`` to the next estimator (not interrupts, not I/O)."""
    from hldesign.identification.result import IdentifiabilityError

    return (ParameterError, SolverError, IdentifiabilityError)


def _chosen(result, est, selection: dict):
    selection["chosen"] = est.name
    result.diagnostics["model_selection"] = selection
    return result


register_estimator(LoopEstimator())
register_estimator(CarBodyEstimator())
