"""The constraint formulations by name: the one place that says which exist.

:class:`~hldesign.design.problem.TuningProblem` takes its ``constraint`` choices and
their validation from here, and :class:`~hldesign.design.nlp.TuningNLP` its
formulation object; everything else it needs to know of a formulation is a class
attribute of :class:`~hldesign.design.formulation.ConstraintFormulation`.

Adding a formulation::

    from hldesign.design.formulation import ConstraintFormulation
    from hldesign.design.registry import register_formulation

    @register_formulation
    class MyFormulation(ConstraintFormulation):
        name = "mine"
        ...

Then ``TuningProblem(constraint="mine")`` poses it.  The built-in formulations are
registered below, in the order the CLI lists them (``hldesign/cli/tune.py`` spells the
names out so that ``--help`` imports nothing heavy; a test checks they agree).

This module imports the formulation modules; none of them imports it (no import cycle
in :mod:`hldesign.design`, ``tests/test_design_formulations.py``).
"""

from __future__ import annotations

from hldesign._registry import ClassRegistry
from hldesign.design.formulation import ConstraintFormulation, KSFormulation, PathFormulation
from hldesign.design.sample import SampleFormulation
from hldesign.design.spectral_formulation import SpectralFormulation

__all__ = ["FORMULATIONS", "register_formulation", "unregister_formulation",
           "formulation_class", "formulation_names", "make_formulation"]

_REGISTRY = ClassRegistry(
    "formulation", "name", "constraint",
    accepts=lambda cls: isinstance(cls, type) and issubclass(cls, ConstraintFormulation),
    expected="a ConstraintFormulation subclass", reserved=(ConstraintFormulation.name,))
#: ``{name: class}`` of the registered constraint formulations, in registration order.
FORMULATIONS: dict = _REGISTRY.items


def register_formulation(cls):
    """Register a :class:`~hldesign.design.formulation.ConstraintFormulation` subclass
    under its :attr:`~hldesign.design.formulation.ConstraintFormulation.name`.

    Parameters
    ----------
    cls : type
        The class; it is made with no arguments for each NLP.

    Returns
    -------
    type
        ``cls`` (so that this works as a class decorator).

    Raises
    ------
    ParameterError
        ``cls`` is not a formulation class, has no name of its own, or its name is
        taken by another class.
    """
    return _REGISTRY.register(cls)


def unregister_formulation(name: str) -> None:
    """Remove the formulation registered under ``name`` (no error when there is none)."""
    _REGISTRY.unregister(name)


def formulation_names() -> tuple:
    """Names of the registered formulations, in registration order."""
    return _REGISTRY.keys()


def formulation_class(name: str) -> type:
    """The class registered under ``name``.

    Raises
    ------
    ParameterError
        No formulation has that name (the message lists the names).
    """
    return _REGISTRY.get(name)


def make_formulation(name: str) -> ConstraintFormulation:
    """A new instance of the formulation registered under ``name``."""
    return formulation_class(name)()


for _cls in (SampleFormulation, SpectralFormulation, PathFormulation, KSFormulation):
    register_formulation(_cls)
del _cls
