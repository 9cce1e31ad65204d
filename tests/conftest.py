from pathlib import Path

import matplotlib
import pytest
from _shared import SHARED

from hldesign.model import build_capsule_model

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The project's shared/ folder (beside the repo, or $HLDESIGN_SHARED).

    Tests should prefer the vendored copies in ``tests/data`` (``_shared.LOGS``).
    """
    if not SHARED.is_dir():
        pytest.skip(f"shared/ folder not found at {SHARED}")
    return SHARED


@pytest.fixture(scope="session")
def capsule():
    """The seed-000 capsule (Table 1 parameters) on the flexible guideway."""
    return build_capsule_model("kisilowski2020")


@pytest.fixture(scope="session")
def capsule_rigid():
    """The seed-000 capsule on a rigid guideway."""
    return build_capsule_model("kisilowski2020", guideway="rigid")
