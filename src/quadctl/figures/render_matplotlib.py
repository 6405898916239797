"""The static back end: a :class:`~quadctl.figures.spec.Figure` drawn as a matplotlib Figure (the PNG, SVG and
PDF files of the commands).

:func:`to_matplotlib` returns the figure unsaved, to restyle (``fig.axes``,
``fig.suptitle``); :func:`save` writes it with :class:`~quadctl.figure_style.FigureFiles`.
Figures are built without pyplot (no global state, no display needed) and with
matplotlib's constrained layout, so titles, labels and the legend, drawn
outside the axes, are never clipped. Each view of a one-column figure is a
column (the whole run, then the first seconds, half as wide, its vertical axis
fitted to what it shows); a menu figure's panels are stacked; hover texts and
3D time sliders are for interactive back ends and left out.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis as MplAxis
from matplotlib.figure import Figure as MplFigure
from matplotlib.patches import Patch
from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

from quadctl.figure_style import DEFAULT_FILES, FigureFiles, shade
from quadctl.figures.spec import Axis, Figure, Level, Panel, Style, Trace, View, categories_of, fitted_range

_DASH = {"solid": "-", "dash": "--", "dashdot": "-.", "dot": ":"}
_MARKER = {"": "", "circle": "o", "x": "x", "square": "s", "diamond": "D", "star": "*", "triangle-right": ">"}
#: Characters per line of a title before it wraps, per inch of figure width.
_TITLE_CHARS_PER_INCH = 9.5
#: Height (inches) of the title, legend and time axis around the panels.
_FRAME_HEIGHT = 1.5
#: Width of a category's slot that its groups share side by side.
_SLOT = 0.8
_PLAIN = FuncFormatter(lambda v, _: f"{v:g}")


def _line_style(s: Style) -> dict[str, Any]:
    out: dict[str, Any] = {"color": s.colour, "lw": s.width, "ls": _DASH[s.dash]}
    if s.marker:
        out.update(marker=_MARKER[s.marker], ms=s.size)
        if s.hollow:
            out["mfc"] = "none"
        if s.edge:
            out.update(mec=s.edge, mew=0.4)
    return out


def _positions(panel: Panel, trace: Trace) -> tuple[np.ndarray, float]:
    """x positions of a grouped trace's values (its category's slot, its group's place in it), and the width."""
    groups = categories_of(panel.traces)
    width = _SLOT / max(1, len(groups))
    index = {c: k for k, c in enumerate(panel.x.categories)}
    centre = np.array([index[c] for c in trace.x], dtype=float)
    return centre - _SLOT / 2 + width * (groups.index(trace.legend_group) + 0.5), width


def _box_props(c: str) -> dict[str, Any]:
    """How a box in colour ``c`` looks: filled, the darker line the median, the fliers dots."""
    return {"boxprops": {"facecolor": c, "edgecolor": c, "alpha": 0.8}, "whiskerprops": {"color": c},
            "capprops": {"color": c}, "medianprops": {"color": shade(c, 0.55), "lw": 1.5},
            "flierprops": {"marker": ".", "markersize": 4, "markeredgecolor": c, "markerfacecolor": c}}


def _box(ax: Axes, panel: Panel, tr: Trace) -> Artist:
    """Box plots of a trace's values per category, or of its :class:`~quadctl.figures.spec.BoxStats`, in its
    colour (the darker line the median)."""
    x, width = _positions(panel, tr)
    c = tr.style.colour
    props = _box_props(c)
    if tr.boxes is not None:  # as Axes.boxplot draws the statistics it computes
        props["boxprops"]["linestyle"] = "solid"
        stats = [{"q1": b.q1, "med": b.median, "q3": b.q3, "whislo": b.low, "whishi": b.high,
                  "fliers": np.array(b.fliers, dtype=float)} for b in tr.boxes]
        ax.bxp(stats, positions=x, widths=width * 0.8, patch_artist=True, manage_ticks=False, **props)
    else:
        pos = np.unique(x)
        values = [np.asarray(tr.y, dtype=float)[x == p] for p in pos]
        ax.boxplot(values, positions=pos, widths=width * 0.8, patch_artist=True, manage_ticks=False, **props)
    return Patch(facecolor=c, edgecolor=c, alpha=0.8)


def _strip(ax: Axes, panel: Panel, tr: Trace) -> Artist:
    x, _ = _positions(panel, tr)
    style = _line_style(Style(tr.style.colour, marker="circle", size=4.5, edge=tr.style.edge or "#000000"))
    return ax.plot(x, tr.y, **{**style, "ls": "none"})[0]


def _bar(ax: Axes, panel: Panel, tr: Trace) -> Artist:
    x, width = _positions(panel, tr)
    ax.bar(x, tr.y, width * 0.9, color=tr.style.colour)
    for xk, yk, text in zip(x, tr.y, tr.text or (), strict=False):
        if text and np.isfinite(yk):
            ax.annotate(text, (xk, yk), textcoords="offset points", xytext=(0, 2), ha="center", va="bottom",
                        fontsize=7)
    return Patch(color=tr.style.colour)


def _points(ax: Axes, tr: Trace) -> Artist:
    style = _line_style(tr.style)
    if tr.kind == "markers":
        style.update(ls="none", mew=tr.style.width if tr.style.marker == "x" else style.get("mew", 1.0))
    if tr.kind == "step":
        style["drawstyle"] = "steps-post"
    data = (tr.x, tr.y) if tr.z is None else (tr.x, tr.y, tr.z)
    line = ax.plot(*data, **style)[0]
    for x, y, text in zip(tr.x, tr.y, tr.text or (), strict=False):
        if text:
            ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 6), fontsize=7.5, rotation=30)
    return line


_GROUPED = {"box": _box, "strip": _strip, "bar": _bar}


def _draw_trace(ax: Axes, panel: Panel, tr: Trace) -> Artist:
    """Draw one trace; returns the artist that stands for it in the legend."""
    return _GROUPED[tr.kind](ax, panel, tr) if tr.kind in _GROUPED else _points(ax, tr)


def _draw_level(ax: Axes, lv: Level) -> Artist:
    draw = ax.axvline if lv.vertical else ax.axhline
    return draw(lv.value, color=lv.style.colour, lw=lv.style.width, ls=_DASH[lv.style.dash], gid=f"level:{lv.label}")


def _ticks(axis: MplAxis, spec: Axis) -> None:
    """The spec's ticks, labelled as plain numbers (a log axis loses its minor labels); a symlog axis's too."""
    if spec.ticks is not None:
        axis.set_major_locator(FixedLocator(list(spec.ticks)))
        axis.set_minor_formatter(NullFormatter())
    if spec.ticks is not None or spec.scale == "symlog":
        axis.set_major_formatter(_PLAIN)


def _axis(ax: Axes, which: str, spec: Axis, label: bool) -> None:
    """Scale, limits, ticks and label of one axis of ``ax`` (``which`` "x" or "y")."""
    axis = ax.xaxis if which == "x" else ax.yaxis
    set_scale, set_lim = (ax.set_xscale, ax.set_xlim) if which == "x" else (ax.set_yscale, ax.set_ylim)
    if spec.scale == "category":
        n = len(spec.categories)
        axis.set_major_locator(FixedLocator(list(range(n))))
        axis.set_major_formatter(FuncFormatter(lambda v, _: spec.categories[int(round(v))] if 0 <= v < n else ""))
        set_lim(-0.5, n - 0.5)
        for k in range(1, n):
            (ax.axvline if which == "x" else ax.axhline)(k - 0.5, color="0.8", lw=0.8)
    elif spec.scale == "symlog":
        set_scale("symlog", linthresh=spec.linthresh)
    elif spec.scale == "log":
        set_scale("log")
    if spec.limits is not None:
        set_lim(*spec.limits)
    if spec.scale != "category":
        _ticks(axis, spec)
    if label:
        (ax.set_xlabel if which == "x" else ax.set_ylabel)(spec.label)


def _panel(ax: Axes, panel: Panel, legend: dict[str, tuple[str, Artist]]) -> None:
    """Draw a panel's traces and levels on ``ax``, recording each legend entry's artist in ``legend``."""
    for tr in panel.traces:
        artist = _draw_trace(ax, panel, tr)
        if tr.legend and tr.label and tr.legend_group not in legend:
            legend[tr.legend_group] = (tr.label, artist)
    for lv in panel.levels:
        artist = _draw_level(ax, lv)
        if lv.label and lv.label not in legend:
            legend[lv.label] = (lv.label, artist)
    log = panel.x.scale in ("log", "symlog") or panel.y.scale == "log"
    ax.grid(alpha=0.3, which="both" if log else "major", axis="y" if panel.x.scale == "category" else "both")


def _view(ax: Axes, panel: Panel, view: View) -> None:
    if view.x_range is not None:
        ax.set_xlim(*view.x_range)
        fitted = fitted_range(panel, view.x_range)
        if fitted is not None:
            ax.set_ylim(*fitted)


def _grid(spec: Figure) -> tuple[MplFigure, list[list[Axes]]]:
    """The figure and its axes, one row per panel (by ``columns``) and one column per view."""
    cols = spec.columns * len(spec.views)
    heights = spec.row_heights()
    rows = len(heights)
    width = spec.width * (1.0 + 0.5 * (len(spec.views) - 1))
    fig = MplFigure(figsize=(width, _FRAME_HEIGHT + sum(heights)), layout="constrained")
    ratios = [2.0] + [1.0] * (len(spec.views) - 1) if len(spec.views) > 1 else [1.0] * cols
    gs = fig.add_gridspec(rows, cols, width_ratios=ratios, height_ratios=heights)
    axes: list[list[Axes]] = []
    for i, panel in enumerate(spec.panels):
        r, c = divmod(i, spec.columns)
        row = []
        for v in range(len(spec.views)):
            k = c * len(spec.views) + v
            share = axes[0][v] if axes and panel.z is None else None
            kwargs: dict[str, Any] = {"projection": "3d"} if panel.z is not None else {
                "sharex": share if spec.share_x else None, "sharey": share if spec.share_y else None}
            row.append(fig.add_subplot(gs[r, k], **kwargs))
        axes.append(row)
    return fig, axes


def to_matplotlib(spec: Figure) -> MplFigure:
    """The figure drawn by matplotlib (module docstring); nothing is written."""
    fig, axes = _grid(spec)
    legend: dict[str, tuple[str, Artist]] = {}
    rows = math.ceil(len(spec.panels) / spec.columns)
    for i, (panel, row) in enumerate(zip(spec.panels, axes, strict=True)):
        bottom = i // spec.columns == rows - 1 or not spec.share_x
        for v, (ax, view) in enumerate(zip(row, spec.views, strict=True)):
            _panel(ax, panel, legend)
            _axis(ax, "x", panel.x, bottom)
            _axis(ax, "y", panel.y, v == 0)
            if panel.z is not None:
                ax.set_zlabel(panel.z.label)  # type: ignore[attr-defined]
            _view(ax, panel, view)
            if panel.z is None:  # a shared time axis is labelled once, at the bottom; categories on every panel
                ax.tick_params(axis="x", labelbottom=bottom or panel.x.scale == "category")
            title = panel.title or (view.label if i == 0 and len(spec.views) > 1 else "")
            if title:
                ax.set_title(title, fontsize=9)
    labels = [label for label, _ in legend.values()]
    handles = [artist for _, artist in legend.values()]
    if handles and spec.legend == "right":
        fig.legend(handles, labels, loc="outside right upper", fontsize=8, title=spec.legend_title or None,
                   title_fontsize=8)
    elif handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), spec.legend_columns),
                   fontsize=8)
    if spec.title:
        fig.suptitle(textwrap.fill(spec.title, int(_TITLE_CHARS_PER_INCH * fig.get_figwidth())), fontsize=11)
    return fig


def save(spec: Figure, stem: str | Path, files: FigureFiles = DEFAULT_FILES) -> Path:
    """Draw ``spec`` and write it to ``stem`` plus the format's suffix (``files``); the path written."""
    return files.save(to_matplotlib(spec), stem)


__all__ = ["save", "to_matplotlib"]
