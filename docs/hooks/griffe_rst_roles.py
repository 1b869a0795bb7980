"""Griffe extension for the API reference: reST roles in docstrings as code spans.

The package's docstrings name other objects the Sphinx way (``:class:`~pkg.mod.Name```,
``:func:`name```); Markdown shows those literally. This writes each as a code span with
the name as it reads (``~`` keeps the last component), before mkdocstrings renders it.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|data|attr|meth|exc|obj|const):`(~?)([^`]+)`")


def _span(match: re.Match[str]) -> str:
    short, target = match.group(1), match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if short else target}`"


def rst_roles_to_code(text: str) -> str:
    """``:class:`~a.b.C``` -> ```C```, ``:func:`a.f``` -> ```a.f```."""
    return _ROLE.sub(_span, text)


class RstRoles(griffe.Extension):
    """Rewrites the roles of every docstring griffe loads."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rst_roles_to_code(obj.docstring.value)
