"""logging throughout: the library reports through ``logging`` (or the progress callables
it is given), never ``print``; Dask's own log lines are quiet unless ``--verbose``."""

from __future__ import annotations

import ast
import logging
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hldesign"
#: the presentation layer, where printing is the job
PRESENTATION = ("cli/", "study/report.py", "plotting/")


def _prints(path: Path) -> list[int]:
    tree = ast.parse(path.read_text(), str(path))
    return [node.lineno for node in ast.walk(tree)
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == "print"]


def test_no_bare_print_outside_the_presentation_layer():
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith(PRESENTATION):
            continue
        lines = _prints(path)
        if lines:
            found[rel] = lines
    assert found == {}, f"print() in the library (use logging or a progress callable): {found}"


def test_the_scan_would_see_a_print(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    x = 1\n    print(x)\n")
    assert _prints(f) == [3]


@pytest.fixture
def hldesign_level():
    logger = logging.getLogger("hldesign")
    old = logger.level
    yield logger
    logger.setLevel(old)


def test_dask_logs_quiet_unless_verbose(hldesign_level):
    from hldesign.executors.dask import dask_log_level

    hldesign_level.setLevel(logging.NOTSET)     # the CLI's default: WARNING from the root
    logging.getLogger().setLevel(logging.WARNING)
    assert dask_log_level() == logging.ERROR
    hldesign_level.setLevel(logging.ERROR)      # --quiet
    assert dask_log_level() == logging.ERROR
    hldesign_level.setLevel(logging.INFO)       # --verbose
    assert dask_log_level() == logging.INFO


def test_a_dask_sweep_prints_no_dask_info_lines(tmp_path):
    import os
    import subprocess
    import sys

    pytest.importorskip("distributed")
    root = PACKAGE.parent
    path = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
    args = ["sweep", "--speeds", "1000", "--tracks", "none", "--set", "guideway.span_count=4",
            "--modes", "1", "--components", "100", "--distance", "60", "--executor", "dask",
            "--workers", "1", "--store", str(tmp_path / "s.zarr")]
    run = subprocess.run([sys.executable, "-m", "hldesign", *args], cwd=tmp_path,
                         env=dict(os.environ, PYTHONPATH=path), capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "1 crossings run" in run.stderr
    dask_lines = [ln for ln in run.stderr.splitlines() if ln.startswith("distributed.")
                  or " - distributed." in ln or "INFO" in ln]
    assert dask_lines == [], dask_lines
