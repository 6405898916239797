"""A figure as data: panels of traces on labelled axes, reference levels, the views it opens on.

A :class:`Figure` says what is drawn and nothing of how: which curves (each a
:class:`Trace` of a kind: a line, a held step, markers, box plots, the points
of a strip, bars), on which :class:`Axis` (label with its unit, scale, limits,
ticks), with which :class:`Level` lines (saturation bounds, 0 dB), under which
titles, and the :class:`View` windows of its time axis (the whole run, the
first second). The back ends (:mod:`quadctl.figures.render_matplotlib` for the
figure files, :mod:`quadctl.figures.render_plotly` for the report) only know
how to draw each kind of trace, so a PNG and a page built from one Figure
cannot disagree.

Layout: the panels fill a grid of :attr:`Figure.columns` columns, row by row.
A static back end draws each :class:`View` of a one-column figure as a column
of its own (the first ``zoom`` seconds beside the whole run); an interactive
one draws the view :attr:`Figure.opens_on` and offers the others as buttons.
With :attr:`Figure.menu`, an interactive back end shows one panel at a time,
chosen from a menu, where a static one stacks them. Sizes are in inches
(:attr:`Figure.width`, :attr:`Panel.height`), colours ``"#rrggbb"``
(:mod:`quadctl.figure_style`), line widths and marker sizes in points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

#: How a trace is drawn: a line through its points, a step held from each point to the next, markers only,
#: a box plot per category of x, the points of each category of x side by side, a bar per category of x.
TraceKind = Literal["line", "step", "markers", "box", "strip", "bar"]
Dash = Literal["solid", "dash", "dashdot", "dot"]
Marker = Literal["", "circle", "x", "square", "diamond", "star", "triangle-right"]
#: ``symlog``: logarithmic on either side of a linear stretch [-linthresh, linthresh] around 0.
Scale = Literal["linear", "log", "symlog", "category"]


@dataclass(frozen=True)
class Style:
    """How a trace or a level looks: colour, line width (pt), dash, marker, marker size (pt).

    ``hollow`` draws the marker as its outline; ``edge`` a marker edge colour ("" none).
    """

    colour: str
    width: float = 1.3
    dash: Dash = "solid"
    marker: Marker = ""
    size: float = 5.0
    hollow: bool = False
    edge: str = ""


@dataclass(frozen=True)
class Axis:
    """An axis: its label with the unit (``"t [s]"``), scale, limits, ticks.

    ``ticks`` are labelled as plain numbers; ``categories`` order a category axis; ``linthresh`` is the
    half-width of the linear stretch of a ``symlog`` axis.
    """

    label: str
    scale: Scale = "linear"
    limits: tuple[float, float] | None = None
    ticks: tuple[float, ...] | None = None
    categories: tuple[str, ...] = ()
    linthresh: float = 1.0


@dataclass(frozen=True)
class Trace:
    """One set of points of a panel: ``y`` against ``x`` (and ``z`` on a 3D panel), drawn as ``kind``.

    ``label`` names it in the legend (one entry per ``group``, the label by default; ``legend`` False for a
    trace that repeats another's entry); ``hover`` is a text per point shown by interactive back ends,
    ``text`` a text per point written beside it ("" none; above a bar). For ``box``, ``strip`` and ``bar``
    x holds the category of each value.
    """

    label: str
    x: np.ndarray
    y: np.ndarray
    style: Style
    kind: TraceKind = "line"
    z: np.ndarray | None = None
    legend: bool = True
    group: str = ""
    hover: tuple[str, ...] | None = None
    text: tuple[str, ...] | None = None

    @property
    def legend_group(self) -> str:
        """The legend entry this trace belongs to (hidden together from the legend)."""
        return self.group or self.label


@dataclass(frozen=True)
class Level:
    """A reference line across a panel: horizontal at y = ``value`` (vertical at x with ``vertical``).

    ``label`` is its legend entry ("" none; one entry per label in a figure).
    """

    value: float
    label: str = ""
    style: Style = Style("#000000", 0.8, "dot")
    vertical: bool = False


@dataclass(frozen=True)
class Panel:
    """One plot of a figure: its axes, traces and levels; ``z`` makes it 3D.

    ``height`` in inches; ``time`` (s, one per sample of each trace) on a 3D panel lets an interactive
    back end move a marker along each trace with a time slider.
    """

    x: Axis
    y: Axis
    traces: tuple[Trace, ...]
    levels: tuple[Level, ...] = ()
    z: Axis | None = None
    title: str = ""
    height: float = 1.75
    time: np.ndarray | None = None


@dataclass(frozen=True)
class View:
    """A window of the x axis of every panel (None: all of it), e.g. the first second of a run."""

    label: str
    x_range: tuple[float, float] | None = None


WHOLE_RUN = View("whole run")


@dataclass(frozen=True)
class Figure:
    """A whole figure: title, panels on a grid of ``columns``, its views, its legend (module docstring).

    ``width`` (inches) is that of the first view's column; ``share_x`` / ``share_y`` link the panels' axes;
    ``hover_x`` asks an interactive back end to show every trace's value at the pointer's x;
    ``legend`` "below" or "right" of the panels, in ``legend_columns`` columns, under ``legend_title``.
    """

    title: str
    panels: tuple[Panel, ...]
    width: float = 7.0
    columns: int = 1
    share_x: bool = False
    share_y: bool = False
    views: tuple[View, ...] = (WHOLE_RUN,)
    opens_on: int = 0
    menu: bool = False
    hover_x: bool = False
    legend: Literal["below", "right"] = "below"
    legend_columns: int = 6
    legend_title: str = ""

    def __post_init__(self) -> None:
        """Check that the figure opens on one of its views, and that views are given to one column."""
        if not 0 <= self.opens_on < len(self.views):
            raise ValueError(f"opens_on {self.opens_on}: the figure has {len(self.views)} view(s)")
        if len(self.views) > 1 and self.columns != 1:
            raise ValueError("views are columns of a one-column figure")

    def row_heights(self) -> list[float]:
        """The height (inches) of each row of panels: its tallest panel's."""
        c = self.columns
        return [max(p.height for p in self.panels[r:r + c]) for r in range(0, len(self.panels), c)]

    def level(self, label: str) -> list[list[float]]:
        """The values of the levels labelled ``label``, per panel (the saturation bounds drawn, say)."""
        return [[lv.value for lv in p.levels if lv.label == label] for p in self.panels]


def fitted_range(panel: Panel, x_range: tuple[float, float], pad: float = 0.06) -> tuple[float, float] | None:
    """The y range of a panel's traces over ``x_range`` and of its horizontal levels, padded by ``pad`` of
    its span; None when nothing finite falls in the window."""
    lo_x, hi_x = x_range
    parts = []
    for tr in panel.traces:
        x = np.asarray(tr.x, dtype=float)
        parts.append(np.asarray(tr.y, dtype=float)[(x >= lo_x) & (x <= hi_x)])
    parts.append(np.array([lv.value for lv in panel.levels if not lv.vertical], dtype=float))
    v = np.concatenate(parts)
    v = v[np.isfinite(v)]
    if not v.size:
        return None
    lo, hi = float(v.min()), float(v.max())
    margin = pad * (hi - lo) if hi > lo else max(1e-9, pad * abs(hi))
    return lo - margin, hi + margin


def categories_of(traces: Sequence[Trace]) -> list[str]:
    """The groups of the grouped traces (box, strip, bar) of a panel, in order: one slot per group in each
    category, side by side."""
    return list(dict.fromkeys(t.legend_group for t in traces if t.kind in ("box", "strip", "bar")))


__all__ = [
    "WHOLE_RUN",
    "Axis",
    "Dash",
    "Figure",
    "Level",
    "Marker",
    "Panel",
    "Scale",
    "Style",
    "Trace",
    "TraceKind",
    "View",
    "categories_of",
    "fitted_range",
]
