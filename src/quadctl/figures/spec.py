"""A figure as data: panels of traces on labelled axes, reference levels, the views it opens on.

A :class:`Figure` says what is drawn and nothing of how: which curves (each a
:class:`Trace` of a kind: a line, a held step, markers, box plots (of values,
or of their :class:`BoxStats`), the points of a strip, bars), on which
:class:`Axis` (label with its unit, scale, limits, ticks), with which
:class:`Level` lines (saturation bounds, 0 dB), under which titles, and the
:class:`View` windows of its time axis (the whole run, the first second). The
back ends (:mod:`quadctl.figures.render_matplotlib` for the figure files,
:mod:`quadctl.figures.render_plotly` for the report) only know how to draw
each kind of trace, so a PNG and a page built from one Figure cannot disagree.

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

import math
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


#: Whiskers reach the farthest values within this many interquartile ranges of the box (matplotlib's default).
WHISKER_IQR = 1.5
#: Outliers a :class:`BoxStats` keeps on each side of its whiskers (the most extreme) by default.
MAX_FLIERS = 200


@dataclass(frozen=True)
class BoxStats:
    """The statistics one box plot draws, as ``matplotlib.cbook.boxplot_stats(values, whis=1.5)`` computes them.

    ``count`` values (runs); ``q1``, ``median``, ``q3`` their linear percentiles 25, 50, 75 (numpy's default
    method); ``low`` the least value >= q1 - 1.5 IQR and ``high`` the largest value <= q3 + 1.5 IQR (the
    whiskers' ends; q1, q3 when that value lies inside the box), IQR = q3 - q1; ``fliers`` the values drawn
    beyond the whiskers, below ``low`` or above ``high``, in ascending order: all of them, or at most a
    bounded number of the most extreme on each side (:meth:`of`); ``outliers`` how many values lie beyond the
    whiskers in all (>= ``len(fliers)``). Without values (``count`` 0) the statistics are NaN.

    Built from the values with :meth:`of`, or from exact order statistics computed elsewhere (a streamed
    summary): then a figure needs no values (:func:`quadctl.figures.campaigns.distribution_panel`).
    """

    count: int
    q1: float
    median: float
    q3: float
    low: float
    high: float
    fliers: tuple[float, ...] = ()
    outliers: int = 0

    def __post_init__(self) -> None:
        """Hold the fliers as a sorted tuple of floats; check the counts, the order of the statistics, and that
        the fliers lie beyond the whiskers."""
        object.__setattr__(self, "fliers", tuple(sorted(float(f) for f in self.fliers)))
        if self.count < 0 or not len(self.fliers) <= self.outliers <= self.count:
            raise ValueError(f"BoxStats: {self.outliers} outliers ({len(self.fliers)} fliers) of {self.count} values")
        if self.count and not self.low <= self.q1 <= self.median <= self.q3 <= self.high:
            raise ValueError("BoxStats: need low <= q1 <= median <= q3 <= high, got "
                             f"{(self.low, self.q1, self.median, self.q3, self.high)}")
        if any(self.low <= f <= self.high for f in self.fliers):
            raise ValueError(f"BoxStats: a flier within the whiskers [{self.low}, {self.high}]")

    @classmethod
    def of(cls, values: np.ndarray | Sequence[float], max_fliers: int = MAX_FLIERS) -> BoxStats:
        """The statistics of the finite ``values`` (a 1-D array), with at most ``max_fliers`` fliers on each side
        of the whiskers: the lowest below ``low``, the highest above ``high``."""
        if max_fliers < 0:
            raise ValueError(f"max_fliers {max_fliers}: give 0 or more")
        v = np.asarray(values, dtype=float).ravel()
        v = v[np.isfinite(v)]
        if not v.size:
            return cls(0, math.nan, math.nan, math.nan, math.nan, math.nan)
        q1, median, q3 = (float(q) for q in np.percentile(v, [25, 50, 75]))
        iqr = q3 - q1
        inside = v[v >= q1 - WHISKER_IQR * iqr]
        low = float(inside.min()) if inside.size and inside.min() <= q1 else q1
        inside = v[v <= q3 + WHISKER_IQR * iqr]
        high = float(inside.max()) if inside.size and inside.max() >= q3 else q3
        below, above = np.sort(v[v < low]), np.sort(v[v > high])
        fliers = np.concatenate([below[:max_fliers], above[above.size - min(max_fliers, above.size):]])
        return cls(int(v.size), q1, median, q3, low, high, tuple(fliers.tolist()), int(below.size + above.size))


@dataclass(frozen=True)
class Trace:
    """One set of points of a panel: ``y`` against ``x`` (and ``z`` on a 3D panel), drawn as ``kind``.

    ``label`` names it in the legend (one entry per ``group``, the label by default; ``legend`` False for a
    trace that repeats another's entry); ``hover`` is a text per point shown by interactive back ends,
    ``text`` a text per point written beside it ("" none; above a bar). For ``box``, ``strip`` and ``bar``
    x holds the category of each value. A ``box`` trace with ``boxes`` draws those statistics instead of
    box plots of its values: x holds the category of each box, y its median, ``hover`` a text per box.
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
    boxes: tuple[BoxStats, ...] | None = None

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
    "MAX_FLIERS",
    "WHISKER_IQR",
    "WHOLE_RUN",
    "Axis",
    "BoxStats",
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
