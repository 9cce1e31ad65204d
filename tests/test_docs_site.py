"""The documentation site builds without a warning (issue 25: ``mkdocs build --strict``).

``--strict`` turns every warning into a failure: a link to a page or an anchor that does
not exist, a docs page missing from the nav, a ``::: module`` that cannot be collected, a
docstring mkdocstrings cannot parse.  The build goes to a temporary directory.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None
        for m in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers")),
    reason="the docs tools are not installed (pip install -e '.[docs]')")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f",
                           str(ROOT / "mkdocs.yml"), "-d", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    return proc, out


def test_mkdocs_build_strict_has_no_warning(site):
    proc, _ = site
    log = proc.stdout + proc.stderr
    warnings = [ln for ln in log.splitlines() if ln.startswith(("WARNING", "ERROR"))]
    assert proc.returncode == 0 and not warnings, log[-4000:]


def test_every_docs_page_is_built(site):
    _, out = site
    pages = sorted((ROOT / "docs").rglob("*.md"))
    assert len(pages) > 20
    for page in pages:
        rel = page.relative_to(ROOT / "docs").with_suffix("")
        html = out / ("index.html" if rel.name == "index" and rel.parent == Path(".")
                      else rel.parent / "index.html" if rel.name == "index"
                      else rel / "index.html")
        assert html.is_file(), html


def _module(name):
    import importlib

    try:
        spec = importlib.util.find_spec(name)
    except ModuleNotFoundError:   # a function or class path (its parent is a module)
        return None
    return importlib.import_module(name) if spec is not None else None


def test_api_pages_render_every_requested_object(site):
    """Each ``::: name`` of docs/api/*.md is an anchor of its page (collected and rendered),
    and every class and function in a package's ``__all__`` appears on its page."""
    import inspect

    _, out = site
    for md in sorted((ROOT / "docs" / "api").glob("*.md")):
        html = (out / "api" / ("" if md.stem == "index" else md.stem) / "index.html").read_text()
        ids = set(re.findall(r'id="(hldesign[\w.]*)"', html))
        shown = {i.rsplit(".", 1)[-1] for i in ids}
        for name in re.findall(r"^::: ([\w.]+)", md.read_text(), flags=re.M):
            assert name in ids, (md.name, name)
            mod = _module(name)
            if mod is None or name == "hldesign":   # the top level is lazy: a table
                continue
            public = [n for n in getattr(mod, "__all__", [])
                      if inspect.isclass(getattr(mod, n)) or inspect.isfunction(getattr(mod, n))]
            missing = [n for n in public if n not in shown]
            assert not missing, (md.name, name, missing)


def test_top_level_names_are_listed():
    """Every name ``import hldesign`` exports is in the table of docs/api/hldesign.md."""
    import hldesign

    text = (ROOT / "docs" / "api" / "hldesign.md").read_text()
    missing = [n for n in hldesign.__all__ if n != "__version__" and f"`hl.{n}`" not in text]
    assert not missing, missing


def test_sphinx_roles_become_links(site):
    """The docstrings' ``:func:`...``` roles are links or code, never literal role text
    (``mkdocs_hooks.py``); a role naming a documented object links to it."""
    _, out = site
    html = "".join(p.read_text() for p in (out / "api").rglob("index.html"))
    assert not re.findall(r":(?:func|class|mod|meth|attr|data|exc|math):<code>", html)
    design = (out / "api" / "design" / "index.html").read_text()
    assert re.search(r'<a class="autorefs autorefs-internal"[^>]*href="[^"]*#hldesign\.', design)
