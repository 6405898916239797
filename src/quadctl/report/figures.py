"""The report's interactive figures (plotly): time series, the 3D path, distributions, the linear loops.

Every builder returns a :class:`plotly.graph_objects.Figure`, to restyle or
to place on a page (:mod:`quadctl.report.html`). Colours are those of the
PNG figures (:mod:`quadctl.figure_style`). Units are SI (angles in deg).

Long time series are thinned before they are embedded (:func:`thin`): every
sample of the first ``window_s`` seconds, where the transients happen, then
the smallest and the largest sample of each of about :data:`MAX_POINTS` / 2
stretches, so peaks and the envelope of a chattering input survive.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from quadctl.analysis import LoopAnalysis
from quadctl.campaign.summary import BOX_MIN_RUNS, wants_log_scale
from quadctl.figure_style import REFERENCE_COLOUR, SIGNAL_COLOUR, series_colour

#: Samples drawn per curve at most (beyond the first window, which is drawn whole).
MAX_POINTS = 4000
#: Positions of the 3D path's time slider.
SLIDER_STEPS = 80
#: Height of one row of a time-series figure, px.
ROW_HEIGHT = 210
_BOUND_STYLE = {"color": "black", "dash": "dot", "width": 1}
#: Dash of each axis's loop (roll, pitch, yaw): roll and pitch often coincide.
_AXIS_DASHES: tuple[str, ...] = ("solid", "dash", "dashdot")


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
    block = np.full(m * k, np.nan)
    block[:rest] = y[head:]
    block = block.reshape(m, k)
    finite = np.isfinite(block)
    lo = np.argmin(np.where(finite, block, np.inf), axis=1)
    hi = np.argmax(np.where(finite, block, -np.inf), axis=1)
    offsets = head + k * np.arange(m)
    picked = np.concatenate([np.arange(head), offsets + lo, offsets + hi, [n - 1]])
    return np.unique(picked[picked < n])


@dataclass(frozen=True)
class Curve:
    """A set of curves, one per row of a time-series figure: ``y`` (n, rows) against ``t`` (n,) in s.

    ``dash`` a plotly dash name; ``step`` draws each sample held until the next (inputs).
    """

    label: str
    t: np.ndarray
    y: np.ndarray
    colour: str
    dash: str = "solid"
    step: bool = False


def _f32(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


def _add_curve(fig: go.Figure, curve: Curve, rows: int, window_s: float | None) -> None:
    """One curve on each of the ``rows`` rows (its columns), thinned for the browser."""
    for i in range(rows):
        idx = thin(curve.t, curve.y[:, i], window_s or 0.0)
        line = {"color": curve.colour, "dash": curve.dash, "width": 1.6, "shape": "hv" if curve.step else "linear"}
        fig.add_trace(
            go.Scatter(x=_f32(curve.t[idx]), y=_f32(curve.y[idx, i]), mode="lines", name=curve.label,
                       legendgroup=curve.label, showlegend=i == 0, line=line),
            row=i + 1, col=1,
        )


def _add_bounds(fig: go.Figure, bounds: tuple[Sequence[float], Sequence[float]], rows: int, t_end: float) -> None:
    """The (lower, upper) bound of each row, dotted over [0, ``t_end``] s."""
    for i in range(rows):
        for k, level in enumerate((bounds[0][i], bounds[1][i])):
            fig.add_trace(
                go.Scatter(x=[0.0, t_end], y=[float(level)] * 2, mode="lines", name="saturation bound",
                           legendgroup="bound", showlegend=i == 0 and k == 0, line=_BOUND_STYLE, hoverinfo="skip"),
                row=i + 1, col=1,
            )


def signals_figure(
    curves: Sequence[Curve],
    ylabels: Sequence[str],
    title: str,
    window_s: float | None = None,
    bounds: tuple[Sequence[float], Sequence[float]] | None = None,
) -> go.Figure:
    """Signals against time, one row each, sharing the time axis; opens on [0, ``window_s``] s if given.

    Buttons switch between the first ``window_s`` s and the whole run; drag
    to zoom, double-click to reset. ``bounds`` (lower, upper), one value per
    row, are drawn dotted (the saturation).
    """
    rows = len(ylabels)
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.05)
    for curve in curves:
        _add_curve(fig, curve, rows, window_s)
    if bounds is not None:
        _add_bounds(fig, bounds, rows, max(float(c.t[-1]) for c in curves))
    for i, label in enumerate(ylabels):
        fig.update_yaxes(title_text=label, row=i + 1, col=1)
    fig.update_xaxes(title_text="t [s]", row=rows, col=1)
    fig.update_layout(
        title={"text": title},
        height=110 + ROW_HEIGHT * rows,
        hovermode="x unified",
        legend={"orientation": "h", "yanchor": "bottom", "y": 1.0, "x": 0.0},
        margin={"t": 100, "r": 20},
    )
    if window_s:
        fig.update_xaxes(range=[0.0, window_s])
        axes = ["xaxis" if i == 0 else f"xaxis{i + 1}" for i in range(rows)]
        fig.update_layout(
            updatemenus=[
                {
                    "type": "buttons",
                    "direction": "left",
                    "x": 1.0,
                    "xanchor": "right",
                    "y": 1.0,
                    "yanchor": "bottom",
                    "pad": {"b": 30},
                    "showactive": False,
                    "buttons": [
                        {
                            "label": f"first {window_s:g} s",
                            "method": "relayout",
                            "args": [{f"{a}.range": [0.0, window_s] for a in axes}],
                        },
                        {
                            "label": "whole run",
                            "method": "relayout",
                            "args": [{f"{a}.autorange": True for a in axes}],
                        },
                    ],
                }
            ]
        )
    return fig


def versus_reference(t: np.ndarray, y: np.ndarray, ref: np.ndarray, label: str) -> list[Curve]:
    """A signal (blue) and its reference (red, dashed), as the paper's figures draw them."""
    return [Curve(label, t, y, SIGNAL_COLOUR), Curve("reference", t, ref, REFERENCE_COLOUR, dash="dash")]


def overlay(runs: Mapping[str, tuple[np.ndarray, np.ndarray]], step: bool = False) -> list[Curve]:
    """One curve set per run (a controller), each in its colour: ``runs`` maps a label to (t, y (n, rows))."""
    return [Curve(name, t, y, series_colour(i), step=step) for i, (name, (t, y)) in enumerate(runs.items())]


def path_figure(t: np.ndarray, pos: np.ndarray, pos_ref: np.ndarray, title: str) -> go.Figure:
    """The 3D path (altitude -Z up) and its reference, m; a slider moves both positions through time."""
    stride = max(1, t.size // MAX_POINTS)
    paths = (  # (positions, name, line of the path, marker of the position at t)
        (pos_ref, "reference", {"color": REFERENCE_COLOUR, "dash": "dash", "width": 3},
         {"color": REFERENCE_COLOUR, "size": 5, "symbol": "diamond"}),
        (pos, "vehicle", {"color": SIGNAL_COLOUR, "width": 5}, {"color": SIGNAL_COLOUR, "size": 6}),
    )  # fmt: skip
    fig = go.Figure()
    for p, name, line, _ in paths:
        fig.add_trace(go.Scatter3d(x=_f32(p[::stride, 0]), y=_f32(p[::stride, 1]), z=_f32(-p[::stride, 2]),
                                   mode="lines", name=name, line=line))  # fmt: skip
    for p, name, _, marker in paths:  # traces 2 and 3, moved by the slider
        fig.add_trace(go.Scatter3d(x=[p[0, 0]], y=[p[0, 1]], z=[-p[0, 2]], mode="markers", name=f"{name} at t",
                                   marker=marker))  # fmt: skip
    steps = []
    for k in np.unique(np.linspace(0, t.size - 1, SLIDER_STEPS).astype(int)):
        where = {
            axis: [[sign * p[k, i]] for p, *_ in paths]
            for i, (axis, sign) in enumerate(zip("xyz", (1, 1, -1)))
        }
        steps.append({"method": "restyle", "label": f"{t[k]:.2f}", "args": [where, [2, 3]]})
    fig.update_layout(
        title={"text": title},
        height=640,
        margin={"t": 70},
        scene={"xaxis_title": "X [m]", "yaxis_title": "Y [m]", "zaxis_title": "altitude -Z [m]"},
        sliders=[
            {
                "active": 0,
                "currentvalue": {"prefix": "t = ", "suffix": " s"},
                "steps": steps,
                "pad": {"t": 10},
            }
        ],
    )
    return fig


def value_axis(values: np.ndarray, title: str) -> dict:
    """A metric's axis: logarithmic when its values span decades (the summary plot's rule), then ticked
    and labelled in plain numbers at 1, 2 and 5 of each decade; linear otherwise."""
    axis: dict = {"title": {"text": title}}
    if not wants_log_scale(values):
        return axis
    v = values[np.isfinite(values)]
    lo, hi = float(v.min()), float(v.max())
    ticks = [
        m * 10.0**k
        for k in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
        for m in (1.0, 2.0, 5.0)
        if lo / 2.5 <= m * 10.0**k <= hi * 2.5
    ]
    return {**axis, "type": "log", "tickvals": ticks, "ticktext": [f"{x:g}" for x in ticks]}


def distribution_figure(
    values: Mapping[str, Mapping[str, np.ndarray]],
    labels: Mapping[str, Mapping[str, Sequence[str]]],
    scenarios: Sequence[str],
    metric: str,
    unit: str,
) -> go.Figure:
    """Box plots of a metric per scenario, controllers side by side in their colours; hover names the runs.

    ``values[controller][scenario]`` the successful runs' values, ``labels``
    their run ids, ``scenarios`` the order along the axis. A pair with fewer
    than :data:`BOX_MIN_RUNS` runs (a scenario flown once) is drawn as its points.
    """
    fig = go.Figure()
    everything = []
    for j, (ctrl, by_scenario) in enumerate(values.items()):
        colour = series_colour(j)
        # the legend entry: an empty box in the controller's colour (its points-only trace would show none)
        fig.add_trace(go.Box(x=[scenarios[0]], y=[None], name=ctrl, legendgroup=ctrl, offsetgroup=ctrl,
                             line={"color": colour}, hoverinfo="skip"))  # fmt: skip
        for few in (False, True):
            xs, ys, ids = [], [], []
            for scen, v in by_scenario.items():
                if (v.size < BOX_MIN_RUNS) == few:
                    xs += [scen] * v.size
                    ys += list(v)
                    ids += list(labels[ctrl][scen])
            everything += ys
            if not ys:
                continue
            style = (
                {
                    "boxpoints": "all",
                    "jitter": 0.0,
                    "pointpos": 0.0,
                    "fillcolor": "rgba(0,0,0,0)",
                    "line": {"width": 0},
                    "hoveron": "points",
                    "marker": {"color": colour, "size": 8, "line": {"color": "black", "width": 0.5}},
                }
                if few
                else {
                    "boxpoints": "outliers",
                    "marker": {"color": colour, "size": 4},
                    "line": {"color": colour},
                }
            )
            fig.add_trace(
                go.Box(
                    x=xs,
                    y=ys,
                    text=ids,
                    name=ctrl,
                    legendgroup=ctrl,
                    offsetgroup=ctrl,
                    showlegend=False,
                    hovertemplate="%{text}<br>%{y:.4g}<extra>" + ctrl + "</extra>",
                    **style,
                )
            )
    fig.update_layout(
        title={"text": f"{metric} [{unit}] over the successful runs"},
        boxmode="group",
        height=430,
        yaxis=value_axis(np.asarray(everything, dtype=float), f"{metric} [{unit}]"),
        xaxis={
            "title": {"text": "scenario"},
            "type": "category",
            "categoryorder": "array",
            "categoryarray": list(scenarios),
        },
        legend={"title": {"text": "controller"}},
    )
    return fig


def ecdf_figure(
    values: Mapping[str, Mapping[str, np.ndarray]], scenarios: Sequence[str], metric: str, unit: str
) -> go.Figure:
    """Empirical CDF of a metric, one panel per scenario, one curve per controller in its colour."""
    cols = min(3, len(scenarios))
    rows = math.ceil(len(scenarios) / cols)
    fig = make_subplots(
        rows=rows,
        cols=cols,
        subplot_titles=list(scenarios),
        shared_yaxes=True,
        horizontal_spacing=0.06,
        vertical_spacing=0.16 if rows > 1 else 0.1,
    )
    everything = np.concatenate([v for by_s in values.values() for v in by_s.values()] or [np.zeros(0)])
    for j, (ctrl, by_scenario) in enumerate(values.items()):
        for k, scen in enumerate(scenarios):
            v = np.sort(by_scenario.get(scen, np.zeros(0)))
            if not v.size:
                continue
            fig.add_trace(
                go.Scatter(
                    x=v,
                    y=np.arange(1, v.size + 1) / v.size,
                    mode="lines+markers",
                    name=ctrl,
                    legendgroup=ctrl,
                    showlegend=k == 0,
                    line={"color": series_colour(j), "shape": "hv"},
                    marker={"size": 4},
                ),
                row=k // cols + 1,
                col=k % cols + 1,
            )
    fig.update_xaxes(**value_axis(everything, f"{metric} [{unit}]"))
    fig.update_yaxes(title_text="fraction of runs <=", col=1, range=[0.0, 1.02])
    fig.update_layout(
        title={"text": f"Empirical CDF of {metric} [{unit}] over the successful runs"},
        height=120 + 300 * rows,
        legend={"title": {"text": "controller"}},
        margin={"t": 110},
    )
    return fig


def failure_figure(
    rates: Mapping[str, Sequence[float | None]], causes: Mapping[str, Sequence[str]], scenarios: Sequence[str]
) -> go.Figure:
    """Failure rate (%) per scenario, controllers side by side; hover lists the causes."""
    fig = go.Figure()
    for j, (ctrl, r) in enumerate(rates.items()):
        fig.add_trace(
            go.Bar(
                x=list(scenarios),
                y=[None if v is None else 100.0 * v for v in r],
                name=ctrl,
                marker={"color": series_colour(j)},
                text=[f"{100 * v:.0f} %" if v is not None else "" for v in r],
                customdata=list(causes[ctrl]),
                hovertemplate="%{x}: %{y:.1f} % failed<br>%{customdata}<extra>" + ctrl + "</extra>",
            )
        )
    fig.update_layout(
        title={"text": "Failure rate per scenario"},
        barmode="group",
        height=380,
        yaxis={"title": {"text": "failed [%]"}, "range": [0, 105]},
        legend={"title": {"text": "controller"}},
    )
    return fig


def front_figure(fronts: Mapping[str, Sequence[tuple[float, float]]],
                 presets: Mapping[str, Mapping[str, tuple[float, float]]]) -> go.Figure:
    """Pareto fronts of a tuning: per controller its (L2_u, L2_x) points (a step line), its presets marked."""
    fig = go.Figure()
    symbols = {"printed": "square-open", "corrected": "diamond-open"}
    for j, (ctrl, pts) in enumerate(fronts.items()):
        colour = series_colour(j)
        fig.add_trace(go.Scatter(x=[u for u, _ in pts], y=[x for _, x in pts], mode="lines+markers", name=ctrl,
                                 line={"color": colour, "shape": "hv"}, legendgroup=ctrl,
                                 hovertemplate="L2_u %{x:.3f}, L2_x %{y:.3f}<extra>" + ctrl + "</extra>"))
        for preset, (u, x) in presets.get(ctrl, {}).items():
            fig.add_trace(go.Scatter(x=[u], y=[x], mode="markers", name=f"{ctrl} {preset} preset",
                                     legendgroup=ctrl, marker={"color": colour, "size": 11,
                                                               "symbol": symbols.get(preset, "x")}))
    fig.update_layout(
        title={"text": "Pareto fronts: best L2_x within an effort budget L2_u <= B"},
        height=480,
        xaxis={"title": {"text": "L2_u [N s^0.5]"}},
        yaxis={"title": {"text": "L2_x [rad s^0.5]"}},
    )
    return fig


def parameter_figure(
    parameter: str,
    unit: str,
    x: Mapping[str, np.ndarray],
    ys: Mapping[str, Mapping[str, np.ndarray]],
    ok: Mapping[str, np.ndarray],
    ids: Mapping[str, np.ndarray],
    units: Mapping[str, str],
) -> go.Figure:
    """A metric against a sampled parameter, one colour per controller, failed runs as crosses.

    ``x[ctrl]`` the parameter's values of the runs that sample it,
    ``ys[metric][ctrl]`` the metrics of the same runs, ``ok[ctrl]`` which
    succeeded, ``ids[ctrl]`` their run ids; a menu chooses the metric.
    """
    metrics = list(ys)
    fig = go.Figure()
    order = []  # (controller, succeeded) of each trace, for the menu's restyle
    for j, ctrl in enumerate(x):
        for good in (True, False):
            sel = ok[ctrl] if good else ~ok[ctrl]
            if not np.any(sel):
                continue
            order.append((ctrl, sel))
            fig.add_trace(
                go.Scatter(
                    x=x[ctrl][sel],
                    y=ys[metrics[0]][ctrl][sel],
                    text=ids[ctrl][sel],
                    mode="markers",
                    name=ctrl if good else f"{ctrl} (failed)",
                    legendgroup=ctrl,
                    marker={
                        "color": series_colour(j),
                        "symbol": "circle" if good else "x",
                        "size": 7 if good else 9,
                    },
                    hovertemplate="%{text}<br>%{x:.4g}, %{y:.4g}<extra></extra>",
                )
            )
    buttons = [
        {
            "label": m,
            "method": "update",
            "args": [
                {"y": [ys[m][ctrl][sel] for ctrl, sel in order]},
                {"yaxis.title.text": f"{m} [{units[m]}]"},
            ],
        }
        for m in metrics
    ]
    fig.update_layout(
        title={
            "text": f"Metrics against {parameter} [{unit}] (failed runs: their metrics up to the failure)"
        },
        height=430,
        xaxis={"title": {"text": f"{parameter} [{unit}]"}},
        yaxis={"title": {"text": f"{metrics[0]} [{units[metrics[0]]}]"}},
        updatemenus=[{"buttons": buttons, "x": 1.0, "xanchor": "right", "y": 1.12, "yanchor": "bottom"}],
    )
    return fig


def bode_figure(analyses: Mapping[str, LoopAnalysis], title: str) -> go.Figure:
    """Bode plot of each axis's loop (dB and deg against rad/s, log axis), gain crossovers marked.

    One colour per controller (the keys of ``analyses``), one dash per axis; click a legend entry to hide it.
    """
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08)
    for j, (name, analysis) in enumerate(analyses.items()):
        colour = series_colour(j)
        for i, loop in enumerate(analysis.axes):
            label = f"{name} {loop.axis}: {loop.describe()}"
            line = {"color": colour, "dash": _AXIS_DASHES[i % len(_AXIS_DASHES)]}
            group = f"{name}-{loop.axis}"
            fig.add_trace(
                go.Scatter(x=loop.omega, y=loop.magnitude_db, name=label, legendgroup=group, line=line),
                row=1,
                col=1,
            )
            fig.add_trace(
                go.Scatter(
                    x=loop.omega, y=loop.phase_deg, name=label, legendgroup=group, showlegend=False, line=line
                ),
                row=2,
                col=1,
            )
            if loop.gain_crossover is not None:
                for row, y in ((1, 0.0), (2, loop.phase_at_gain_crossover)):
                    fig.add_trace(
                        go.Scatter(
                            x=[loop.gain_crossover],
                            y=[y],
                            mode="markers",
                            legendgroup=group,
                            showlegend=False,
                            marker={"color": colour, "size": 8},
                            hovertemplate=f"{name} {loop.axis} gain crossover %{{x:.4g}} rad/s<extra></extra>",
                        ),
                        row=row,
                        col=1,
                    )
    for row, level in ((1, 0.0), (2, -180.0)):
        fig.add_hline(y=level, line=_BOUND_STYLE, row=row, col=1)
    fig.update_xaxes(type="log")
    fig.update_xaxes(title_text="omega [rad/s]", row=2, col=1)
    fig.update_yaxes(title_text="|L(j omega)| [dB]", row=1, col=1)
    fig.update_yaxes(title_text="arg L(j omega) [deg]", row=2, col=1)
    fig.update_layout(title={"text": title}, height=640, legend={"font": {"size": 10}}, margin={"t": 70})
    return fig


def poles_figure(analyses: Mapping[str, LoopAnalysis], title: str) -> go.Figure:
    """The closed-loop poles (1/s), one colour per controller; hover gives natural frequency and damping.

    The poles span decades, so when all are stable the horizontal axis is the
    decay rate -Re s on a log scale; otherwise Re s, linear, which shows the
    poles on or right of the imaginary axis.
    """
    stable = all(a.stable for a in analyses.values())
    fig = go.Figure()
    for j, (name, analysis) in enumerate(analyses.items()):
        p = analysis.poles
        wn = np.abs(p)
        damping = np.where(wn > 0, -p.real / np.where(wn > 0, wn, 1.0), np.nan)
        fig.add_trace(
            go.Scatter(
                x=-p.real if stable else p.real,
                y=p.imag,
                mode="markers",
                name=name,
                marker={"symbol": "x", "size": 11, "color": series_colour(j)},
                customdata=np.column_stack([p.real, wn, damping]),
                hovertemplate="%{customdata[0]:.4g} %{y:+.4g}j<br>omega_n %{customdata[1]:.4g} rad/s, "
                "damping %{customdata[2]:.3f}<extra>" + name + "</extra>",
            )
        )
    xaxis = (
        {"type": "log", "title": {"text": "decay rate -Re s [1/s]"}}
        if stable
        else {"title": {"text": "Re s [1/s]"}}
    )
    fig.update_layout(
        title={"text": title}, height=420, xaxis=xaxis, yaxis={"title": {"text": "Im s [rad/s]"}}
    )
    return fig


__all__ = [
    "MAX_POINTS",
    "Curve",
    "bode_figure",
    "distribution_figure",
    "ecdf_figure",
    "failure_figure",
    "overlay",
    "parameter_figure",
    "path_figure",
    "poles_figure",
    "signals_figure",
    "thin",
    "value_axis",
    "versus_reference",
]
