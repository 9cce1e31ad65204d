from pathlib import Path

import matplotlib
import pytest
from _shared import SHARED

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The project's shared/ folder (beside the repo, or $HLDESIGN_SHARED).

    Tests should prefer the vendored copies in ``tests/data`` (``_shared.LOGS``).
    """
    if not SHARED.is_dir():
        pytest.skip(f"shared/ folder not found at {SHARED}")
    return SHARED
