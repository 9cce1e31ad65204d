"""The example notebooks (``examples/*.py``, jupytext percent format) run as scripts, at the
small sizes they take under ``HLDESIGN_EXAMPLES_SMALL=1`` (issue 25, item 2)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("[0-9][0-9]_*.py"))


def test_there_are_the_five_examples():
    names = [p.stem for p in EXAMPLES]
    assert names == ["01_first_crossing", "02_clearance_study", "03_robust_tuning",
                     "04_envelope_on_dask", "05_rig_identification"]
    for path in EXAMPLES:
        text = path.read_text()
        assert text.startswith("# %% [markdown]\n# # "), path.name   # a title cell first


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(path, tmp_path):
    env = dict(os.environ, HLDESIGN_EXAMPLES_SMALL="1", MPLBACKEND="Agg",
               PYTHONPATH=str(ROOT), TMPDIR=str(tmp_path))
    proc = subprocess.run([sys.executable, str(path)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert not [p for p in tmp_path.iterdir() if p.suffix in (".npz", ".json")]  # no litter
