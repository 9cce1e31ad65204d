"""mkdocs hook: Sphinx cross-reference roles in the docstrings as links (mkdocs.yml ``hooks``).

The docstrings use numpydoc with Sphinx roles (``:func:`hldesign.simulation.simulate```),
which mkdocstrings leaves as the literal text ``:func:`` before the code.  This hook turns
each role into a cross-reference resolved by mkdocs-autorefs (``optional``: a name that
is not in the API reference, such as a NumPy function, stays plain code without a
warning); ``~a.b.c`` shows ``c``, as in Sphinx.  ``:math:`` keeps its formula as code.
"""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|attr|data|exc|obj|const):"
                   r"<code>(~?)([\w.]+)(\(\))?</code>")
_MATH = re.compile(r":math:(<code>)")


def _ref(match: re.Match) -> str:
    tilde, name, call = match.group(1), match.group(2), match.group(3) or ""
    text = (name.rsplit(".", 1)[-1] if tilde else name) + call
    if "." not in name:                      # a relative name: no unique target
        return f"<code>{text}</code>"
    return f'<autoref identifier="{name}" optional><code>{text}</code></autoref>'


def on_page_content(html, page, config, files):
    """Replace the Sphinx roles of a rendered page by cross-references."""
    return _MATH.sub(r"\1", _ROLE.sub(_ref, html))
