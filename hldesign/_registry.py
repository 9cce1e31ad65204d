"""Classes by name, in registration order: the one mechanism behind the toolkit's
registries (executor backends, :mod:`hldesign.executors.registry`; constraint
formulations, :mod:`hldesign.design.registry`).

A registry keys each class by one of its class attributes (``kind``, ``name``), set on
the class itself, refuses a second class under a taken key, and answers an unknown key
with one :class:`~hldesign.errors.ParameterError` that lists the keys.
"""

from __future__ import annotations

from collections.abc import Callable

from hldesign.errors import ParameterError

__all__ = ["ClassRegistry"]


class ClassRegistry:
    """Registered classes ``{key: class}``, keyed by the class attribute ``attr``.

    Parameters
    ----------
    what : str
        What the classes are, in messages (``"executor"``, ``"formulation"``).
    attr : str
        The class attribute that names a class (``"kind"``, ``"name"``).
    option : str
        The option that chooses one, in the unknown-key message (``"executor"``,
        ``"constraint"``).
    accepts : callable
        ``accepts(cls) -> bool``: whether ``cls`` may be registered.
    expected : str
        What ``accepts`` asks for, in its message (``"a concrete Executor subclass"``).
    reserved : tuple
        Keys a class may not take (e.g. the base class's placeholder name).
    """

    def __init__(self, what: str, attr: str, option: str, accepts: Callable[[type], bool],
                 expected: str, reserved: tuple = ()):
        self.what, self.attr, self.option = what, attr, option
        self.accepts, self.expected, self.reserved = accepts, expected, reserved
        #: ``{key: class}`` in registration order.
        self.items: dict = {}

    def __repr__(self) -> str:
        return f"ClassRegistry({self.what}: {', '.join(self.items) or 'empty'})"

    def register(self, cls):
        """Register ``cls`` under its ``attr``; return it (works as a class decorator).

        Raises
        ------
        ParameterError
            ``cls`` is not accepted, has no key of its own, or its key is taken.
        """
        if not self.accepts(cls):
            raise ParameterError(f"{cls!r} is not {self.expected}")
        key = cls.__dict__.get(self.attr)
        if not isinstance(key, str) or not key or key in self.reserved:
            raise ParameterError(f"{self.what} {cls.__name__}: set a class attribute "
                                 f"{self.attr}")
        if self.items.get(key, cls) is not cls:
            raise ParameterError(f"{self.what} {self.attr} {key!r} is taken by "
                                 f"{self.items[key].__name__}")
        self.items[key] = cls
        return cls

    def unregister(self, key: str) -> None:
        """Remove the class registered under ``key`` (no error when there is none)."""
        self.items.pop(key, None)

    def keys(self) -> tuple:
        """The registered keys, in registration order."""
        return tuple(self.items)

    def get(self, key: str) -> type:
        """The class registered under ``key``.

        Raises
        ------
        ParameterError
            No class has that key (the message lists the keys).
        """
        try:
            return self.items[key]
        except (KeyError, TypeError):
            raise ParameterError(f"{self.option} = {key!r} is not one of "
                                 f"{', '.join(self.items)}") from None
