"""Griffe extension: the reStructuredText idioms of the package's docstrings render in the Markdown docs.

The docstrings cross-reference with Sphinx roles (:func:`run`, :class:`~sts_jax.scenario.Scenario`), which
Markdown would show literally: each becomes a code span of its target (``~`` keeps the last name, as Sphinx
does). A paragraph ending ``::`` before a literal block ends ``:``, as Sphinx shows it. The source files are
unchanged; only the text that mkdocstrings renders is.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc|const):`(~?)([^`<>]+)`")
LITERAL_INTRO = re.compile(r"(\S)::$", re.M)


def _code(match: re.Match[str]) -> str:
    short, target = match.group(1), match.group(2).strip()
    return f"`{target.rsplit('.', 1)[-1] if short else target}`"


class SphinxRoles(griffe.Extension):
    """Rewrite every object's docstring as it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = LITERAL_INTRO.sub(r"\1:", ROLE.sub(_code, obj.docstring.value))
