"""How figures look and how they are written: series colours, resolution, file format.

Shared by the figure builders (:mod:`quadctl.figures`), whose figures both the
files and the interactive report draw, and the tuning's matplotlib figures, so a
controller has the same colour in a PNG and on the page. Imports no plotting library: the command
line builds a :class:`FigureFiles` from ``--dpi`` and ``--format`` before
anything is drawn.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadctl.errors import ConfigError

#: Colours of successive series (matplotlib's "tab10"): controller i of a comparison is drawn in PALETTE[i].
PALETTE: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
#: Colour of a reference signal, drawn dashed.
REFERENCE_COLOUR = "#d62728"
#: Colour of the measured or applied signal against a reference.
SIGNAL_COLOUR = "#1f77b4"

#: File formats a figure can be written in (``--format``).
FIGURE_FORMATS: tuple[str, ...] = ("png", "svg", "pdf")
#: Default resolution of raster figures, dots per inch (``--dpi``).
DEFAULT_DPI = 150


def series_colour(i: int) -> str:
    """The colour of the i-th series of a comparison (cycling through :data:`PALETTE`)."""
    return PALETTE[i % len(PALETTE)]


def shade(colour: str, factor: float) -> str:
    """A "#rrggbb" colour with each channel scaled by ``factor`` (< 1 darker)."""
    rgb = (int(colour[k : k + 2], 16) for k in (1, 3, 5))
    return "#" + "".join(f"{min(255, round(c * factor)):02x}" for c in rgb)


@dataclass(frozen=True)
class FigureFiles:
    """Resolution (dots per inch, for PNG) and format of the figure files a command writes."""

    dpi: int = DEFAULT_DPI
    format: str = "png"

    def __post_init__(self) -> None:
        if self.format not in FIGURE_FORMATS:
            raise ConfigError(
                f"figure format {self.format!r} is unknown; allowed: {', '.join(FIGURE_FORMATS)}"
            )
        if isinstance(self.dpi, bool) or not isinstance(self.dpi, int) or not 10 <= self.dpi <= 1200:
            raise ConfigError(f"--dpi {self.dpi!r}: expected a whole number from 10 to 1200")

    def save(self, fig: Any, stem: str | Path) -> Path:
        """Write a matplotlib Figure to ``stem`` plus this format's suffix; returns the path written."""
        stem = Path(stem)
        path = stem.parent / f"{stem.name}.{self.format}"
        from quadctl.files import atomic_write

        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=self.dpi, format=self.format))


#: The figure files of a command given neither ``--dpi`` nor ``--format``.
DEFAULT_FILES = FigureFiles()


__all__ = [
    "DEFAULT_DPI",
    "DEFAULT_FILES",
    "FIGURE_FORMATS",
    "PALETTE",
    "REFERENCE_COLOUR",
    "SIGNAL_COLOUR",
    "FigureFiles",
    "series_colour",
    "shade",
]
