"""Every ```python block of README.md and docs/*.md runs as pasted (issue 23, item 4).

Each block runs in a fresh interpreter (``python -c``) in an empty folder, so it may
only use what it imports itself.  A comment line right above a block changes that:

* ``<!-- docs-test: illustrative (why) -->`` -- a sketch: only compiled, not run;
* ``<!-- docs-test: small OLD => NEW; OLD2 => NEW2 -->`` -- run with these text
  replacements (smaller sizes; the docs show the real ones).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_MARK = re.compile(r"<!--\s*docs-test:\s*(illustrative|small)\b(.*?)-->", re.S)


def _blocks():
    for path in DOCS:
        lines = path.read_text(encoding="utf-8").splitlines()
        i = 0
        while i < len(lines):
            if lines[i].strip() == "```python":
                start = i + 1
                j = start
                while j < len(lines) and lines[j].strip() != "```":
                    j += 1
                above = next((ln for ln in reversed(lines[:i]) if ln.strip()), "")
                mark = _MARK.search(above)
                yield pytest.param(path, start + 1, "\n".join(lines[start:j]) + "\n",
                                   mark.group(1) if mark else "run",
                                   mark.group(2).strip() if mark else "",
                                   id=f"{path.name}:{start + 1}")
                i = j
            i += 1


BLOCKS = list(_blocks())


def test_the_docs_have_python_blocks():
    assert len(BLOCKS) >= 10


def _small(code: str, spec: str) -> str:
    for item in filter(None, (s.strip() for s in spec.split(";"))):
        old, sep, new = item.partition("=>")
        assert sep, f"bad docs-test spec {item!r}"
        assert old.strip() in code, f"{old.strip()!r} is not in the block"
        code = code.replace(old.strip(), new.strip())
    return code


@pytest.mark.parametrize("path,line,code,kind,spec", BLOCKS)
def test_docs_block_runs(tmp_path, path, line, code, kind, spec):
    compile(code, f"{path.name}:{line}", "exec")   # every block is valid Python
    if kind == "illustrative":
        return
    if kind == "small":
        code = _small(code, spec)
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{path.name}:{line}\n{proc.stderr[-3000:]}"
