"""Every public name is documented (issue 25: an API reference from the docstrings): each
module has a docstring, and so does every class and function in a module's ``__all__``
and every public method or property of those classes (inherited docstrings count)."""

from __future__ import annotations

import inspect

from _shared import package_modules


def _public():
    import casadi as ca

    for mod in package_modules():
        name_ = mod.__name__
        yield name_, mod, None
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name, None)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            yield f"{name_}.{name}", obj, None
            if inspect.isclass(obj) and obj.__module__ == name_ and \
                    not issubclass(obj, ca.Callback):   # CasADi's own protocol methods
                for m, f in vars(obj).items():
                    if m.startswith("_"):
                        continue
                    if isinstance(f, property):
                        yield f"{name_}.{name}.{m}", f, None
                    elif inspect.isfunction(f):
                        yield f"{name_}.{name}.{m}", getattr(obj, m), None


def test_every_public_name_has_a_docstring():
    missing = [name for name, obj, _ in _public() if not (inspect.getdoc(obj) or "").strip()]
    assert not missing, missing
