"""Old import paths of the modules that moved to :mod:`hldesign.identification`.

Each ``hldesign/rig/<name>.py`` of a moved module is a two-line shim calling
:func:`alias`: the old name then *is* the new module (``sys.modules`` entry), so
``from hldesign.rig.identify import identify``, attribute access and
``monkeypatch.setattr(hldesign.rig.pem_stage, ...)`` keep working unchanged.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["alias"]


def alias(old: str, new: str):
    """Make module name ``old`` refer to the module ``new`` (imported); return it.

    Parameters
    ----------
    old : str
        The old dotted module name (the shim's ``__name__``).
    new : str
        The dotted name of the module now holding the code.

    Returns
    -------
    module
        The new module, now also ``sys.modules[old]``.
    """
    module = importlib.import_module(new)
    sys.modules[old] = module
    return module
