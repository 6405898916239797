"""The API reference covers the package, and the docstrings' reST markup is read as Markdown.

The reference (``mkdocs build --strict``, built by tests/integration/test_packaging.py) has a
page per subject (``docs/api/*.md``), each a list of ``::: module`` directives; a module that
no page names would be missing from it without any warning, so this test walks the package.
"""

from __future__ import annotations

import importlib.util
import pkgutil
import re
from pathlib import Path

import quadctl

ROOT = Path(__file__).resolve().parents[2]


def _griffe_rest():  # noqa: ANN202
    spec = importlib.util.spec_from_file_location("griffe_rest", ROOT / "docs" / "griffe_rest.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_module_has_its_place_in_the_api_reference() -> None:
    named = {m for page in (ROOT / "docs" / "api").glob("*.md")
             for m in re.findall(r"^::: (\S+)$", page.read_text(encoding="utf-8"), re.M)}
    modules = {m.name for m in pkgutil.walk_packages(quadctl.__path__, "quadctl.")
               if not m.name.endswith("__main__") and "._" not in m.name}
    assert modules - named == set(), "add these modules to a page of docs/api/"
    assert named - modules - {"quadctl._compile"} == set(), "these modules named in docs/api/ do not exist"


def test_rest_roles_become_cross_references_and_code() -> None:
    conv = _griffe_rest().rest_to_markdown
    assert conv("see :func:`quadctl.model.hover_input`.") == (
        "see [`quadctl.model.hover_input`][quadctl.model.hover_input].")
    assert conv(":class:`~quadctl.params.Vehicle`") == "[`Vehicle`][quadctl.params.Vehicle]"
    assert conv(":class:`numpy.random.Generator`") == "`numpy.random.Generator`"  # no inventory offline
    assert conv("``x = 1`` and ``y``") == "`x = 1` and `y`"
    assert conv("The file::\n\n    [study]\n") == "The file:\n\n    [study]\n"
    assert conv("a :: b") == "a :: b"
