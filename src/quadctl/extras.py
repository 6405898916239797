"""Optional dependencies: the extras of ``pyproject.toml`` and the packages they bring.

The base install stays light; ``quadctl report`` needs the ``report`` extra
(plotly, python-control) and ``quadctl analyze`` the ``analysis`` extra
(python-control). :func:`require` imports such a package where a command
needs it, or raises :class:`~quadctl.errors.MissingDependency` with one line
saying which extra installs it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from quadctl.errors import MissingDependency

#: Import name -> (distribution name, the extra that installs it).
OPTIONAL: dict[str, tuple[str, str]] = {
    "plotly": ("plotly", "report"),
    "control": ("control", "analysis"),
    "cma": ("cma", "tune"),
}


def require(module: str, purpose: str) -> ModuleType:
    """Import the optional package ``module`` (a key of :data:`OPTIONAL`) needed for ``purpose``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        dist, extra = OPTIONAL[module]
        raise MissingDependency(
            f"{purpose} needs the package {dist!r}, which is not installed: pip install 'quadctl[{extra}]'"
        ) from None


__all__ = ["OPTIONAL", "require"]
