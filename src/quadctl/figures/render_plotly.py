"""The interactive back end: a :class:`~quadctl.figures.spec.Figure` drawn as a plotly Figure (the report).

Needs plotly (the ``report`` extra). What the static back end draws side by
side, this one offers a click away: the figure opens on its view
``opens_on`` (:class:`~quadctl.figures.spec.Figure`) with a button per view (each
fitting the vertical axes to what it shows); a menu figure shows one panel at a
time; a 3D panel with sample times gets a slider that moves a marker along
each trace. Hover texts are shown; a legend entry hides its group. Boxes given
by their statistics are drawn as given, the run count on hover.

Long curves are thinned before they are embedded (:func:`thin`): every sample
of the narrowest view, where the transients happen, then the smallest and the
largest sample of each of about :data:`MAX_POINTS` / 2 stretches, so peaks and
the envelope of a chattering input survive. A ``symlog`` axis (absent from
plotly) is drawn as sign(x) log10(1 + |x| / linthresh), its ticks labelled
with the values they stand for.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import plotly.graph_objects as go
from plotly.basedatatypes import BaseTraceType
from plotly.subplots import make_subplots

from quadctl.figures.spec import Axis, Figure, Level, Panel, Style, Trace, View, fitted_range

#: Samples drawn per curve at most (beyond the narrowest view, which is drawn whole).
MAX_POINTS = 4000
#: Positions of a 3D panel's time slider.
SLIDER_STEPS = 80
#: Pixels per inch of the figure's sizes; line widths and marker sizes are scaled from points.
PX_PER_INCH = 120
_FRAME_PX = 110
_PX_PER_PT = 1.25
_DASH = {"solid": "solid", "dash": "dash", "dashdot": "dashdot", "dot": "dot"}
_SYMBOL = {"": "circle", "circle": "circle", "x": "x", "square": "square", "diamond": "diamond", "star": "star",
           "triangle-right": "triangle-right"}


def thin(t: np.ndarray, y: np.ndarray, window_s: float, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of the samples drawn: all those with t <= ``window_s``, then the min and max of each stretch."""
    n = t.size
    head = int(np.searchsorted(t, window_s, side="right"))
    rest = n - head
    buckets = max(1, (max_points - head) // 2)
    if rest <= 2 * buckets:
        return np.arange(n)
    k = -(-rest // buckets)  # samples per stretch
    m = -(-rest // k)
    flat = np.full(m * k, np.nan)
    flat[:rest] = y[head:]
    block = flat.reshape(m, k)
    finite = np.isfinite(block)
    lo = np.argmin(np.where(finite, block, np.inf), axis=1)
    hi = np.argmax(np.where(finite, block, -np.inf), axis=1)
    offsets = head + k * np.arange(m)
    picked = np.concatenate([np.arange(head), offsets + lo, offsets + hi, [n - 1]])
    return np.unique(picked[picked < n])


def symlog(x: float | Sequence[float] | np.ndarray, linthresh: float) -> np.ndarray:
    """The coordinate a ``symlog`` axis draws x at: sign(x) log10(1 + |x| / linthresh)."""
    v = np.asarray(x, dtype=float)
    return np.sign(v) * np.log10(1.0 + np.abs(v) / linthresh)


def _symlog_ticks(spec: Axis) -> tuple[list[float], list[str]]:
    lo, hi = spec.limits or (-1e3 * spec.linthresh, 1e3 * spec.linthresh)
    values = [0.0]
    for k in range(0, 12):
        m = spec.linthresh * 10.0**k
        values += [v for v in (-m, m) if lo <= v <= hi]
    values.sort()
    return [float(v) for v in symlog(values, spec.linthresh)], [f"{v:g}" for v in values]


def _coordinates(spec: Axis, values: Sequence[float] | np.ndarray) -> np.ndarray:
    return symlog(values, spec.linthresh) if spec.scale == "symlog" else np.asarray(values, dtype=float)


def _axis_layout(spec: Axis) -> dict[str, Any]:
    """The plotly axis of a spec axis: title, type, range, ticks."""
    out: dict[str, Any] = {"title": {"text": spec.label}}
    if spec.scale in ("log", "category"):
        out["type"] = spec.scale
    if spec.scale == "category":
        out.update(categoryorder="array", categoryarray=list(spec.categories))
    if spec.limits is not None:
        lo, hi = spec.limits
        out["range"] = ([math.log10(lo), math.log10(hi)] if spec.scale == "log"
                        else list(_coordinates(spec, [lo, hi])) if spec.scale == "symlog" else [lo, hi])
    if spec.scale == "symlog":
        out["tickvals"], out["ticktext"] = _symlog_ticks(spec)
    elif spec.ticks is not None:
        out.update(tickvals=list(spec.ticks), ticktext=[f"{v:g}" for v in spec.ticks])
    return out


def _f32(a: Sequence[float] | np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


def _marker(s: Style) -> dict[str, Any]:
    symbol = _SYMBOL[s.marker] + ("-open" if s.hollow else "")
    out: dict[str, Any] = {"color": s.colour, "size": s.size * _PX_PER_PT * 1.1, "symbol": symbol}
    if s.edge:
        out["line"] = {"color": s.edge, "width": 0.5}
    return out


def _common(tr: Trace, shown: set[str]) -> dict[str, Any]:
    """Name, legend group and entry (the first trace of a group), hover text."""
    group = tr.legend_group
    show = bool(tr.legend and tr.label and group not in shown)
    if show:
        shown.add(group)
    out: dict[str, Any] = {"name": tr.label, "legendgroup": group, "showlegend": show}
    if tr.hover is not None:
        out.update(hovertext=list(tr.hover), hoverinfo="text")
    return out


def _scatter(tr: Trace, panel: Panel, window: float, shown: set[str]) -> BaseTraceType:
    """A line, step or markers trace (3D on a 3D panel), long lines thinned."""
    x, y = np.asarray(tr.x, dtype=float), np.asarray(tr.y, dtype=float)
    if tr.z is not None:
        stride = max(1, x.size // MAX_POINTS)
        return go.Scatter3d(x=_f32(x[::stride]), y=_f32(y[::stride]), z=_f32(np.asarray(tr.z)[::stride]),
                            mode="lines", line={"color": tr.style.colour, "dash": _DASH[tr.style.dash],
                                                "width": 2.5 * tr.style.width}, **_common(tr, shown))
    idx = thin(x, y, window) if tr.kind != "markers" else np.arange(x.size)
    mode = "markers" if tr.kind == "markers" else "lines+markers" if tr.style.marker else "lines"
    kwargs = _common(tr, shown)
    if tr.text is not None:
        mode += "+text"
        kwargs.update(text=[tr.text[i] for i in idx], textposition="top right", textfont={"size": 10})
    line = {"color": tr.style.colour, "dash": _DASH[tr.style.dash], "width": tr.style.width * _PX_PER_PT,
            "shape": "hv" if tr.kind == "step" else "linear"}
    return go.Scatter(x=_f32(_coordinates(panel.x, x[idx])), y=_f32(y[idx]), mode=mode, line=line,
                      marker=_marker(tr.style), **kwargs)


def _grouped(tr: Trace, shown: set[str]) -> BaseTraceType:
    """A box, strip or bar trace, side by side with the other groups in each category."""
    common = {**_common(tr, shown), "x": list(tr.x), "y": list(map(float, tr.y)), "offsetgroup": tr.legend_group}
    if tr.kind == "bar":
        return go.Bar(marker={"color": tr.style.colour}, text=list(tr.text) if tr.text else None, **common)
    if tr.kind == "strip":
        return go.Box(boxpoints="all", jitter=0.0, pointpos=0.0, fillcolor="rgba(0,0,0,0)", line={"width": 0},
                      hoveron="points", marker=_marker(Style(tr.style.colour, size=6.0, edge="#000000")), **common)
    return go.Box(boxpoints="outliers", marker={"color": tr.style.colour, "size": 4},
                  line={"color": tr.style.colour}, **common)


def _stats_boxes(tr: Trace) -> list[BaseTraceType]:
    """A box trace's :class:`~quadctl.figures.spec.BoxStats` drawn as given, a trace per box (its hover text,
    the run count, beside the statistics), its fliers as the box's points; side by side with the other groups."""
    assert tr.boxes is not None
    out = []
    for k, (scen, b) in enumerate(zip(tr.x, tr.boxes, strict=True)):
        points = {"y": [list(b.fliers)], "boxpoints": "all", "jitter": 0.0, "pointpos": 0.0} if b.fliers else {
            "boxpoints": False}  # plotly takes a box's points as a row of a 2D y; an empty row hides the box
        out.append(go.Box(x=[scen], q1=[b.q1], median=[b.median], q3=[b.q3], lowerfence=[b.low], upperfence=[b.high],
                          name=tr.hover[k] if tr.hover else tr.label, legendgroup=tr.legend_group, showlegend=False,
                          offsetgroup=tr.legend_group, marker={"color": tr.style.colour, "size": 4},
                          line={"color": tr.style.colour}, hoverlabel={"namelength": -1}, **points))
    return out


def _legend_box(tr: Trace, first: str) -> BaseTraceType:
    """An empty box in a group's colour: its legend entry (a strip's transparent box would show none)."""
    return go.Box(x=[first], y=[None], name=tr.label, legendgroup=tr.legend_group, offsetgroup=tr.legend_group,
                  line={"color": tr.style.colour}, hoverinfo="skip", showlegend=True)


def _traces(panel: Panel, window: float, shown: set[str]) -> list[BaseTraceType]:
    out = []
    for tr in panel.traces:
        if tr.kind in ("box", "strip"):
            if tr.legend and tr.label and tr.legend_group not in shown:
                out.append(_legend_box(tr, panel.x.categories[0]))
                shown.add(tr.legend_group)
            out += _stats_boxes(tr) if tr.boxes is not None else [_grouped(tr, shown)]
        elif tr.kind == "bar":
            out.append(_grouped(tr, shown))
        else:
            out.append(_scatter(tr, panel, window, shown))
    return out


def _x_span(panel: Panel) -> tuple[float, float]:
    xs = np.concatenate([np.asarray(t.x, dtype=float) for t in panel.traces if t.kind not in ("box", "strip",
                                                                                               "bar")] or [np.zeros(1)])
    xs = xs[np.isfinite(xs)]
    return (float(xs.min()), float(xs.max())) if xs.size else (0.0, 1.0)


def _level(fig: go.Figure, lv: Level, panel: Panel, cell: dict[str, int], shown: set[str]) -> None:
    """A labelled level as a trace across the panel (its legend entry once); an unlabelled one as a line."""
    line = {"color": lv.style.colour, "dash": _DASH[lv.style.dash], "width": lv.style.width * _PX_PER_PT}
    if not lv.label:
        add = fig.add_vline if lv.vertical else fig.add_hline
        add(float(_coordinates(panel.x, [lv.value])[0]) if lv.vertical else lv.value, line=line, **cell)
        return
    lo, hi = _x_span(panel)
    fig.add_trace(go.Scatter(x=[lo, hi], y=[lv.value] * 2, mode="lines", name=lv.label, legendgroup=lv.label,
                             showlegend=lv.label not in shown, line=line, hoverinfo="skip"), **cell)
    shown.add(lv.label)


def _window(spec: Figure) -> float:
    """The end (s) of the narrowest view, drawn whole."""
    ends = [v.x_range[1] for v in spec.views if v.x_range is not None]
    return min(ends) if ends else 0.0


def _specs(spec: Figure, rows: int) -> list[list[dict[str, str] | None]]:
    cells: list[list[dict[str, str] | None]] = [[None] * spec.columns for _ in range(rows)]
    for i, p in enumerate(spec.panels):
        cells[i // spec.columns][i % spec.columns] = {"type": "scene" if p.z is not None else "xy"}
    return cells


def _view_ranges(fig: go.Figure, spec: Figure, view: View) -> dict[str, Any]:
    """The relayout of a view: each 2D panel's x window and fitted y range (autorange for the whole run)."""
    out: dict[str, Any] = {}
    for i, p in enumerate(spec.panels):
        if p.z is not None:
            continue
        sub = fig.get_subplot(i // spec.columns + 1, i % spec.columns + 1)
        x, y = sub.xaxis.plotly_name, sub.yaxis.plotly_name
        fitted = None if view.x_range is None else fitted_range(p, view.x_range)
        if view.x_range is None:
            out.update({f"{x}.autorange": True, f"{y}.autorange": p.y.limits is None})
        else:
            out[f"{x}.range"] = list(view.x_range)
        if fitted is not None:
            out[f"{y}.range"] = list(fitted)
    return out


def _view_buttons(fig: go.Figure, spec: Figure) -> None:
    first = _view_ranges(fig, spec, spec.views[spec.opens_on])
    fig.plotly_relayout(first)
    if len(spec.views) > 1:
        buttons = [{"label": v.label, "method": "relayout", "args": [_view_ranges(fig, spec, v)]} for v in spec.views]
        fig.update_layout(updatemenus=[{"type": "buttons", "direction": "left", "x": 1.0, "xanchor": "right",
                                        "y": 1.0, "yanchor": "bottom", "pad": {"b": 30}, "showactive": True,
                                        "active": spec.opens_on, "buttons": buttons}])


def _slider(fig: go.Figure, panel: Panel, cell: dict[str, int]) -> None:
    """Markers at the first sample of each trace of a 3D panel, moved through time by a slider."""
    assert panel.time is not None
    first = len(fig.data)
    for tr in panel.traces:
        fig.add_trace(go.Scatter3d(x=[tr.x[0]], y=[tr.y[0]], z=[np.asarray(tr.z)[0]], mode="markers",
                                   name=f"{tr.label} at t", marker={"color": tr.style.colour, "size": 5}), **cell)
    moved = list(range(first, len(fig.data)))
    steps = []
    t = panel.time
    for k in np.unique(np.linspace(0, t.size - 1, SLIDER_STEPS).astype(int)):
        where = {axis: [[float(getattr(tr, axis)[k])] for tr in panel.traces] for axis in "xyz"}
        steps.append({"method": "restyle", "label": f"{t[k]:.2f}", "args": [where, moved]})
    fig.update_layout(sliders=[{"active": 0, "currentvalue": {"prefix": "t = ", "suffix": " s"}, "steps": steps,
                                "pad": {"t": 10}}])


def _menu(spec: Figure) -> go.Figure:
    """One panel at a time on one pair of axes, chosen from a menu (a static back end stacks them)."""
    fig = go.Figure()
    owner: list[int] = []
    for k, panel in enumerate(spec.panels):
        for trace in _traces(panel, _window(spec), set()):  # each panel its legend
            trace.visible = k == 0
            fig.add_trace(trace)
            owner.append(k)
    buttons = [{"label": p.y.label, "method": "update",
                "args": [{"visible": [o == k for o in owner]}, {"yaxis": _axis_layout(p.y)}]}
               for k, p in enumerate(spec.panels)]
    fig.update_layout(xaxis=_axis_layout(spec.panels[0].x), yaxis=_axis_layout(spec.panels[0].y),
                      updatemenus=[{"buttons": buttons, "x": 1.0, "xanchor": "right", "y": 1.12, "yanchor": "bottom"}])
    return fig


def _panels(spec: Figure) -> go.Figure:
    heights = spec.row_heights()
    rows = len(heights)
    titles = [p.title for p in spec.panels]
    fig = make_subplots(rows=rows, cols=spec.columns, specs=_specs(spec, rows), shared_xaxes=spec.share_x,
                        shared_yaxes=spec.share_y, row_heights=heights, subplot_titles=titles if any(titles) else None,
                        vertical_spacing=(0.05 if not any(titles) else 0.12) if rows > 1 else None,
                        horizontal_spacing=0.06 if spec.columns > 1 else None)
    shown: set[str] = set()
    for i, panel in enumerate(spec.panels):
        cell = {"row": i // spec.columns + 1, "col": i % spec.columns + 1}
        for trace in _traces(panel, _window(spec), shown):
            fig.add_trace(trace, **cell)
        for lv in panel.levels:
            _level(fig, lv, panel, cell, shown)
        if panel.z is not None:
            fig.update_scenes(xaxis_title=panel.x.label, yaxis_title=panel.y.label, zaxis_title=panel.z.label,
                              **cell)
            if panel.time is not None:
                _slider(fig, panel, cell)
            continue
        bottom = cell["row"] == rows or not spec.share_x
        x_axis = _axis_layout(panel.x)
        if not bottom:
            x_axis["title"] = {"text": ""}
        fig.update_xaxes(**x_axis, **cell)
        fig.update_yaxes(**_axis_layout(panel.y), **cell)
    return fig


def to_plotly(spec: Figure) -> go.Figure:
    """The figure drawn by plotly (module docstring)."""
    fig = _menu(spec) if spec.menu else _panels(spec)
    heights = spec.panels[0].height if spec.menu else sum(spec.row_heights())
    across = spec.legend == "below" and spec.legend_columns > 1  # a row above the panels; else a column beside
    above = 1.06 if any(p.title for p in spec.panels) else 1.0  # clear of the panels' titles
    legend: dict[str, Any] = {"orientation": "h", "yanchor": "bottom", "y": above, "x": 0.0} if across else {}
    if spec.legend_title:
        legend["title"] = {"text": spec.legend_title}
    groups = {t.kind for p in spec.panels for t in p.traces}
    fig.update_layout(title={"text": spec.title}, height=round(_FRAME_PX + PX_PER_INCH * heights), legend=legend,
                      hovermode="x unified" if spec.hover_x else "closest", margin={"t": 110, "r": 20},
                      boxmode="group" if groups & {"box", "strip"} else None,
                      barmode="group" if "bar" in groups else None)
    if not spec.menu:
        _view_buttons(fig, spec)
    return fig


__all__ = ["MAX_POINTS", "PX_PER_INCH", "symlog", "thin", "to_plotly"]
