"""Where the test data are.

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
