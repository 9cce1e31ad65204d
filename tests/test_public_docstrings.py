"""Every public name is documented (issue 25: an API reference from the docstrings): each
module has a docstring, and so does every class and function in a module's ``__all__``
and every public method or property of those classes (inherited docstrings count)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import hldesign


def _public():
    import casadi as ca

    for info in pkgutil.walk_packages(hldesign.__path__, "hldesign."):
        if info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        yield info.name, mod, None
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name, None)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            yield f"{info.name}.{name}", obj, None
            if inspect.isclass(obj) and obj.__module__ == info.name and \
                    not issubclass(obj, ca.Callback):   # CasADi's own protocol methods
                for m, f in vars(obj).items():
                    if m.startswith("_"):
                        continue
                    if isinstance(f, property):
                        yield f"{info.name}.{name}.{m}", f, None
                    elif inspect.isfunction(f):
                        yield f"{info.name}.{name}.{m}", getattr(obj, m), None


def test_every_public_name_has_a_docstring():
    missing = [name for name, obj, _ in _public() if not (inspect.getdoc(obj) or "").strip()]
    assert not missing, missing
