"""A Griffe extension for quadctl's API reference: the docstrings' reST inline markup read as Markdown.

quadctl's docstrings are prose in reST's inline markup (``code``, :func:`quadctl.x.y`, a paragraph
ending in ``::`` before an indented literal block), which mkdocstrings renders as Markdown. This
extension rewrites, before rendering: a role on a quadctl name into a cross-reference (so the strict
build fails on a reference to something that does not exist), a role on another name into code,
double backquotes into single ones, and a closing ``::`` into ``:``. A module or class attribute
documented the Sphinx way, by ``#:`` comment lines just above it, gets them as its docstring.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const):`(~?)([^`<>]+?)`")
_LITERAL = re.compile(r"``([^`]+?)``")
_BLOCK = re.compile(r"(\S)::\n")


def _role(match: re.Match[str]) -> str:
    short, target = match.group(1), match.group(2).strip()
    shown = target.rsplit(".", 1)[-1] if short else target
    if target.startswith("quadctl."):
        return f"[`{shown}`][{target}]"
    return f"`{shown}`"


def rest_to_markdown(text: str) -> str:
    """The docstring ``text`` with its reST inline markup as Markdown (module docstring)."""
    text = _ROLE.sub(_role, text)
    text = _LITERAL.sub(r"`\1`", text)
    return _BLOCK.sub(r"\1:\n", text)


def _comment_docstring(attr: griffe.Attribute) -> str:
    """The ``#:`` comment lines right above ``attr``'s assignment, as one text ('' if none)."""
    if attr.lineno is None or attr.filepath is None or isinstance(attr.filepath, list):
        return ""
    lines = attr.lines_collection[attr.filepath]
    comments: list[str] = []
    i = attr.lineno - 2
    while i >= 0 and lines[i].strip().startswith("#:"):
        comments.insert(0, lines[i].strip()[2:].strip())
        i -= 1
    return "\n".join(comments)


class RestInlineMarkup(griffe.Extension):
    """Rewrite every docstring's reST inline markup as Markdown, as each object is loaded; give an attribute
    its ``#:`` comments as docstring."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:  # noqa: ARG002
        """Rewrite ``obj``'s docstring (an attribute's ``#:`` comments first become it)."""
        if obj.docstring is None and isinstance(obj, griffe.Attribute):
            text = _comment_docstring(obj)
            if text:
                obj.docstring = griffe.Docstring(text, lineno=obj.lineno, parent=obj)
        if obj.docstring is not None:
            obj.docstring.value = rest_to_markdown(obj.docstring.value)
