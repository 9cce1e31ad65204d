"""Where the test data are, and walks over the package and its command line.

The example rig logs and their ``truth.json`` are vendored in ``tests/data/rig-logs``
(copied from the project's ``shared/data/rig-logs``), so no test depends on a folder
outside the repository.  ``SHARED`` is the project's shared/ folder (beside the
repository, or ``$HLDESIGN_SHARED``) for the few tests that want other shared files.
"""

import os
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"
LOGS = DATA / "rig-logs"
SHARED = (Path(os.environ["HLDESIGN_SHARED"]) if os.environ.get("HLDESIGN_SHARED")
          else Path(__file__).resolve().parents[1].parent / "shared")


def parser_leaves(parser):
    """The command parsers of ``parser`` that have no subcommands (every leaf command)."""
    import argparse

    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield parser
    for action in subs:
        for child in set(action.choices.values()):
            yield from parser_leaves(child)


def package_modules():
    """Every module of ``hldesign`` but the ``__main__`` ones, imported."""
    import importlib
    import pkgutil

    import hldesign

    for info in pkgutil.walk_packages(hldesign.__path__, "hldesign."):
        if not info.name.endswith("__main__"):
            yield importlib.import_module(info.name)
