"""``python -m hldesign.cli``: the ``hldesign`` command line."""

import sys

from hldesign.interrupts import install_early_handlers

install_early_handlers()  # a signal during the imports below still ends in exit code 130

from hldesign.cli.main import entry  # noqa: E402

if __name__ == "__main__":
    sys.exit(entry())
