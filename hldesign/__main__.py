"""``python -m hldesign``: the ``hldesign`` command line."""

import sys

from hldesign.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
