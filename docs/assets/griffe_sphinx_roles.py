"""Griffe extension for the API reference: Sphinx roles in docstrings as Markdown code.

The docstrings cite other objects the Sphinx way (``:class:`~patrol_env.config.PatrolConfig```,
``:func:`make```); Markdown has no roles, so mkdocstrings would print them literally.  This turns
each into a code span (``PatrolConfig``, ``make``), keeping the text otherwise as written.
Loaded by ``mkdocs.yml`` (``extensions`` of the python handler).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|exc|obj|const):`(~?)([^`]+)`")


def _code(match: re.Match[str]) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


class SphinxRoles(griffe.Extension):
    """Rewrites Sphinx cross-reference roles as code spans in every loaded docstring."""

    def on_object(self, *, obj: griffe.Object, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = ROLE.sub(_code, obj.docstring.value)
