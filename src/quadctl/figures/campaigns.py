"""The figures of a robustness campaign: failure rates, the distribution of each metric, empirical CDFs,
metrics against a sampled parameter, and the summary figure of ``quadctl sweep --figure``.

Scenarios run along a category axis, the controllers side by side within
each, each in its colour (:func:`quadctl.figure_style.series_colour`, in the
campaign's order). Values are those of the successful runs: a pair with at
least :data:`BOX_MIN_RUNS` of them is a box plot (the quartiles, whiskers at
1.5 interquartile ranges, the darker line the median); one with fewer, such
as a scenario flown once, shows its runs as points. A pair may be given by the
:class:`~quadctl.figures.spec.BoxStats` of its values instead (a streamed
summary's, without holding the values): it is always a box, whatever its
count, with the fliers it holds. A metric whose values are
all positive and span more than :data:`LOG_SCALE_SPAN` (the attitude error of
a slow and of fast inner loops) is drawn on a logarithmic axis ticked at 1, 2
and 5 of each decade (:func:`value_axis`). The builders take numbers already
grouped by controller and scenario (:func:`quadctl.campaign.summary.values_by_pair`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from quadctl.figure_style import series_colour
from quadctl.figures.spec import Axis, BoxStats, Figure, Panel, Style, Trace

#: A metric's axis is logarithmic when its positive values span more than this ratio.
LOG_SCALE_SPAN = 30.0
#: A (scenario, controller) with fewer successful runs than this is drawn as its points, not as a box
#: (one given by its :class:`~quadctl.figures.spec.BoxStats` is a box whatever its count).
BOX_MIN_RUNS = 5

#: ``values[controller][scenario]``: a metric's values over the successful runs of that pair.
PairValues = Mapping[str, Mapping[str, np.ndarray]]
#: ``values[controller][scenario]``: a metric's values over the successful runs of that pair, or their box's
#: statistics.
PairBoxes = Mapping[str, Mapping[str, np.ndarray | BoxStats]]


def wants_log_scale(values: np.ndarray) -> bool:
    """Whether a metric's values (all > 0) span more than :data:`LOG_SCALE_SPAN`: then boxes near 0 stay visible."""
    v = values[np.isfinite(values)]
    return bool(v.size) and bool(np.all(v > 0.0)) and float(v.max()) > LOG_SCALE_SPAN * float(v.min())


def value_axis(values: np.ndarray, label: str) -> Axis:
    """A metric's axis: logarithmic when its values span decades (:func:`wants_log_scale`), ticked at 1, 2 and 5
    of each decade around them; linear otherwise."""
    v = np.asarray(values, dtype=float)
    if not wants_log_scale(v):
        return Axis(label)
    v = v[np.isfinite(v)]
    lo, hi = float(v.min()), float(v.max())
    ticks = tuple(m * 10.0**k for k in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
                  for m in (1.0, 2.0, 5.0) if lo / 2.5 <= m * 10.0**k <= hi * 2.5)
    return Axis(label, "log", ticks=ticks)


def _reach(given: np.ndarray | BoxStats) -> np.ndarray:
    """The values of a pair, or the extremes its box draws (whisker ends and fliers, the most extreme kept)."""
    if isinstance(given, BoxStats):
        return np.array([given.low, given.high, *given.fliers], dtype=float)
    return np.asarray(given, dtype=float)


def _everything(values: PairBoxes) -> np.ndarray:
    parts = [_reach(v) for by_s in values.values() for v in by_s.values()]
    return np.concatenate(parts) if parts else np.zeros(0)


def _scenario_axis(scenarios: Sequence[str]) -> Axis:
    return Axis("scenario", "category", categories=tuple(scenarios))


def failure_panel(rates: Mapping[str, Sequence[float | None]], scenarios: Sequence[str],
                  causes: Mapping[str, Sequence[str]] | None = None) -> Panel:
    """Failure rate (%) per scenario, a bar per controller (``rates[controller]``, a fraction per scenario,
    None without runs), its value written above; hover lists the ``causes`` per scenario."""
    traces = []
    for j, (ctrl, r) in enumerate(rates.items()):
        pct = np.array([np.nan if v is None else 100.0 * v for v in r], dtype=float)
        why = causes[ctrl] if causes else [""] * len(scenarios)
        traces.append(Trace(ctrl, np.array(scenarios, dtype=object), pct, Style(series_colour(j)), "bar",
                            text=tuple("" if not np.isfinite(v) else f"{v:.0f}" for v in pct),
                            hover=tuple(f"{ctrl}, {s}: {v:.1f} % failed" + (f"; {c}" if c else "")
                                        for s, v, c in zip(scenarios, pct, why, strict=True))))
    return Panel(_scenario_axis(scenarios), Axis("failed [%]", limits=(0.0, 118.0)), tuple(traces), height=2.3)


def _values_trace(ctrl: str, by_scenario: Mapping[str, np.ndarray | BoxStats], scenarios: Sequence[str],
                  style: Style, few: bool, ids: Mapping[str, Mapping[str, Sequence[str]]] | None) -> Trace | None:
    """The boxes of a controller's pairs given by values with at least :data:`BOX_MIN_RUNS` of them (the
    points of those with fewer when ``few``); None without any."""
    xs: list[str] = []
    ys: list[float] = []
    names: list[str] = []
    for scen in scenarios:
        given = by_scenario.get(scen, np.zeros(0))
        if isinstance(given, BoxStats):
            continue
        v = np.asarray(given, dtype=float)
        v = v[np.isfinite(v)]
        if v.size and (v.size < BOX_MIN_RUNS) == few:
            xs += [scen] * v.size
            ys += list(v)
            names += list(ids[ctrl][scen]) if ids else [""] * v.size
    if not ys:
        return None
    return Trace(ctrl, np.array(xs, dtype=object), np.array(ys), style, "strip" if few else "box", group=ctrl,
                 hover=tuple(f"{ctrl} {n}: {y:.4g}" if n else f"{ctrl}: {y:.4g}"
                             for n, y in zip(names, ys, strict=True)))


def _stats_hover(ctrl: str, box: BoxStats) -> str:
    beyond = f", {box.outliers} beyond the whiskers ({len(box.fliers)} shown)" if box.outliers > len(box.fliers) else ""
    return f"{ctrl}: {box.count} runs{beyond}"


def _stats_trace(ctrl: str, by_scenario: Mapping[str, np.ndarray | BoxStats], scenarios: Sequence[str],
                 style: Style) -> Trace | None:
    """The boxes of a controller's pairs given by their statistics (with values); None without any."""
    boxes = {scen: b for scen in scenarios if isinstance(b := by_scenario.get(scen), BoxStats) and b.count}
    if not boxes:
        return None
    return Trace(ctrl, np.array(list(boxes), dtype=object), np.array([b.median for b in boxes.values()]), style,
                 "box", group=ctrl, hover=tuple(_stats_hover(ctrl, b) for b in boxes.values()),
                 boxes=tuple(boxes.values()))


def distribution_panel(values: PairBoxes, scenarios: Sequence[str], metric: str, unit: str,
                       ids: Mapping[str, Mapping[str, Sequence[str]]] | None = None) -> Panel:
    """The distribution of a metric per scenario, one box (or the points, below :data:`BOX_MIN_RUNS` runs)
    per controller; ``ids`` the runs' ids, shown on hover. A pair given by its
    :class:`~quadctl.figures.spec.BoxStats` is a box whatever its count (none without values), its hover the
    run count."""
    traces = []
    for j, (ctrl, by_scenario) in enumerate(values.items()):
        style = Style(series_colour(j))
        drawn = (_values_trace(ctrl, by_scenario, scenarios, style, False, ids),
                 _stats_trace(ctrl, by_scenario, scenarios, style),
                 _values_trace(ctrl, by_scenario, scenarios, style, True, ids))
        traces += [t for t in drawn if t is not None]
    return Panel(_scenario_axis(scenarios), value_axis(_everything(values), f"{metric} [{unit}]"), tuple(traces),
                 height=2.3)


def summary(rates: Mapping[str, Sequence[float | None]], values: Mapping[str, PairBoxes], units: Mapping[str, str],
            scenarios: Sequence[str], title: str = "") -> Figure:
    """The summary figure of a sweep: the failure rates, then the distribution of each metric of ``values``
    (metric -> :data:`PairBoxes`: each pair's values or their :class:`~quadctl.figures.spec.BoxStats`, units
    ``units``) over the successful runs."""
    nc = len(rates)
    panels = [failure_panel(rates, scenarios)]
    panels += [distribution_panel(v, scenarios, m, units.get(m, "-")) for m, v in values.items()]
    return Figure(title, tuple(panels), width=max(7.0, 2.6 + 0.42 * nc * len(scenarios)), share_x=True,
                  legend="right", legend_title="controller")


def failures(rates: Mapping[str, Sequence[float | None]], causes: Mapping[str, Sequence[str]],
             scenarios: Sequence[str]) -> Figure:
    """Failure rate (%) per scenario and controller, hover listing the causes."""
    return Figure("Failure rate per scenario", (failure_panel(rates, scenarios, causes),), width=9.0,
                  legend_title="controller")


def distribution(values: PairValues, ids: Mapping[str, Mapping[str, Sequence[str]]], scenarios: Sequence[str],
                 metric: str, unit: str) -> Figure:
    """Box plots of a metric per scenario, controllers side by side; hover names the runs."""
    return Figure(f"{metric} [{unit}] over the successful runs",
                  (distribution_panel(values, scenarios, metric, unit, ids),), width=9.0, legend_title="controller")


def ecdf(values: PairValues, scenarios: Sequence[str], metric: str, unit: str) -> Figure:
    """Empirical CDF of a metric, one panel per scenario (three per row), one step curve per controller."""
    cols = min(3, len(scenarios))
    x = value_axis(_everything(values), f"{metric} [{unit}]")
    panels = []
    for k, scen in enumerate(scenarios):
        traces = []
        for j, (ctrl, by_scenario) in enumerate(values.items()):
            v = np.sort(np.asarray(by_scenario.get(scen, np.zeros(0)), dtype=float))
            if v.size:
                traces.append(Trace(ctrl, v, np.arange(1, v.size + 1) / v.size,
                                    Style(series_colour(j), marker="circle", size=3.0), "step"))
        y = Axis("fraction of runs <=" if k % cols == 0 else "", limits=(0.0, 1.02))
        panels.append(Panel(x, y, tuple(traces), title=scen, height=2.5))
    return Figure(f"Empirical CDF of {metric} [{unit}] over the successful runs", tuple(panels), width=9.0,
                  columns=cols, share_y=True, legend_title="controller")


def against_parameter(parameter: str, unit: str, x: Mapping[str, np.ndarray],
                      ys: Mapping[str, Mapping[str, np.ndarray]], ok: Mapping[str, np.ndarray],
                      ids: Mapping[str, np.ndarray], units: Mapping[str, str]) -> Figure:
    """Each metric against a sampled parameter, one colour per controller, failed runs as crosses (their
    metrics up to the failure): ``x[ctrl]`` the parameter's values of the runs that sample it,
    ``ys[metric][ctrl]`` their metrics, ``ok[ctrl]`` which succeeded, ``ids[ctrl]`` their run ids.
    One panel per metric, chosen from a menu on a page."""
    panels = []
    for metric, by_ctrl in ys.items():
        traces = []
        for j, ctrl in enumerate(x):
            for good in (True, False):
                sel = ok[ctrl] if good else ~ok[ctrl]
                if not np.any(sel):
                    continue
                style = Style(series_colour(j), 1.5, marker="circle" if good else "x", size=5.0 if good else 6.5)
                traces.append(Trace(ctrl if good else f"{ctrl} (failed)", x[ctrl][sel], by_ctrl[ctrl][sel], style,
                                    "markers", group=ctrl if good else f"{ctrl}-failed",
                                    hover=tuple(f"{i}: {a:.4g}, {b:.4g}" for i, a, b in
                                                zip(ids[ctrl][sel], x[ctrl][sel], by_ctrl[ctrl][sel], strict=True))))
        panels.append(Panel(Axis(f"{parameter} [{unit}]"), Axis(f"{metric} [{units[metric]}]"), tuple(traces),
                            height=2.7))
    return Figure(f"Metrics against {parameter} [{unit}] (failed runs: their metrics up to the failure)",
                  tuple(panels), width=9.0, menu=True)


__all__ = [
    "BOX_MIN_RUNS",
    "LOG_SCALE_SPAN",
    "PairBoxes",
    "PairValues",
    "against_parameter",
    "distribution",
    "distribution_panel",
    "ecdf",
    "failure_panel",
    "failures",
    "summary",
    "value_axis",
    "wants_log_scale",
]
