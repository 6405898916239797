"""The figures of a margins study: the robustness profile of each axis, and the summary across axes.

**Profile** (:func:`profile`, ``profile-AXIS.png``): one panel per axis: for each controller (in its
colour, :func:`quadctl.figure_style.series_colour`) the success rate of every level its search flew,
joined in order of intensity, with the level's Wilson interval as a vertical bar; the success level p as
a dashed line, and each controller's margin as a dotted vertical line in its colour.

**Summary** (:func:`summary_figure`, ``margins-summary.png``): a bar chart of every controller's margin
on every axis, one panel per axis (axes differ in unit and scale), each normalised by the best
controller's margin on that axis (1 = the best, named in the panel's title with its value in the axis's
unit); the margin's interval [lower, upper] as an error bar, normalised alike; the margin in the
axis's unit written above its bar. A margin outside the range is drawn at the range's end it passed
(``> high``, its error bar open upwards; ``< low``); the axes share the normalised scale. The bars are
outlines drawn as lines on a numeric axis, one slot per controller (the legend names the colours): the
figure layer's own bars sit in categories, where no line can be placed beside them to draw the error bars.

Both are built as data (:mod:`quadctl.figures.spec`) from the study's ``results.json`` object
(:func:`margin_figures`), drawn by either back end: the figure files and the report page
(:mod:`quadctl.report.pages`) draw the same Figure.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadctl.figure_style import series_colour
from quadctl.figures.spec import Axis, Figure, Level, Panel, Style, Trace


@dataclass(frozen=True)
class Profile:
    """One controller's search on one axis: the levels flown (intensity, rate, Wilson interval), its margin."""

    levels: Sequence[float]
    rates: Sequence[float]
    intervals: Sequence[tuple[float, float]]
    margin: float | None


def _bars(x: Sequence[float], intervals: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Vertical segments (x, lower) to (x, upper), separated by NaN (one trace draws them all)."""
    xs: list[float] = []
    ys: list[float] = []
    for xk, (lo, hi) in zip(x, intervals, strict=True):
        xs += [xk, xk, np.nan]
        ys += [lo, hi, np.nan]
    return np.array(xs, dtype=float), np.array(ys, dtype=float)


def profile(axis: str, unit: str, p: float, profiles: Mapping[str, Profile], confidence: float) -> Figure:
    """The profile figure of ``axis`` (intensity in ``unit``): ``profiles`` per controller, the level ``p``; the
    bars are Wilson intervals at ``confidence``."""
    traces: list[Trace] = []
    levels = [Level(p, f"p = {p:g}", Style("#000000", 0.9, "dash"))]
    for j, (ctrl, prof) in enumerate(profiles.items()):
        colour = series_colour(j)
        x = np.asarray(prof.levels, dtype=float)
        traces.append(Trace(ctrl, x, np.asarray(prof.rates, dtype=float), Style(colour, 1.2, marker="circle", size=4.5),
                            "line", group=ctrl,
                            hover=tuple(f"{ctrl}: {a:.4g} {unit}, success {r:.3f} [{lo:.3f}, {hi:.3f}]"
                                        for a, r, (lo, hi) in zip(x, prof.rates, prof.intervals, strict=True))))
        bx, by = _bars(list(x), list(prof.intervals))
        traces.append(Trace(ctrl, bx, by, Style(colour, 0.8), "line", legend=False, group=ctrl))
        if prof.margin is not None:
            levels.append(Level(prof.margin, "", Style(colour, 1.0, "dot"), vertical=True))
    panel = Panel(Axis(f"{axis} [{unit}]"), Axis("success rate", limits=(-0.03, 1.05)), tuple(traces),
                  tuple(levels), height=3.2)
    title = (f"Robustness profile along {axis}: success rate per level flown, bars {100 * confidence:.4g} % Wilson "
             "intervals, dotted lines the margins")
    return Figure(title, (panel,), width=8.0, legend="right", legend_title="controller")


def profiles_of(results: Mapping[str, Any], axis: str) -> tuple[dict[str, Profile], float]:
    """The profiles of ``axis`` per controller from a results.json object, and the level confidence of their
    Wilson intervals."""
    profiles: dict[str, Profile] = {}
    confidence = 0.0
    for r in results["results"]:
        if r["axis"] == axis:
            levels = r["levels"]
            profiles[r["controller"]] = Profile([lv["level"] for lv in levels], [lv["rate"] for lv in levels],
                                                [(lv["wilson"][0], lv["wilson"][1]) for lv in levels], r["margin"])
            confidence = r["level_confidence"]
    return profiles, confidence


# --------------------------------------------------------------------------- the summary across axes
#: Half the width of a bar, in slots (a controller's slot is 1 wide).
_HALF_BAR = 0.3
#: Half the width of an error bar's caps, in slots.
_HALF_CAP = 0.12
#: Colour of the error bars.
_ERROR_COLOUR = "#222222"


@dataclass(frozen=True)
class Bar:
    """One controller's margin on one axis as the summary draws it: ``value`` the bar's height in the axis's
    unit (the margin, or the end of the range it passed; None: nothing to draw), ``lower`` and ``upper`` its
    interval (None: unbounded on that side), ``label`` the text above the bar."""

    value: float | None
    lower: float | None
    upper: float | None
    label: str


def _bar(r: Mapping[str, Any], low: float, high: float) -> Bar:
    """The bar of one search of results.json on an axis of range [low, high]."""
    lower, upper = r["interval"]
    margin = r["margin"]
    if margin is not None:
        return Bar(margin, lower, upper, f"{margin:.3g}")
    if r["status"] == "beyond range":
        return Bar(high, lower if lower is not None else high, None, f"> {high:g}")
    if r["status"] == "below range":
        return Bar(low, None, upper if upper is not None else low, f"< {low:g}")
    if lower is not None:  # a spent budget: what was shown so far
        return Bar(lower, lower, upper, f">= {lower:.3g}")
    if upper is not None:
        return Bar(upper, None, upper, f"<= {upper:.3g}")
    return Bar(None, None, None, "?")


def summary_figure(results: Mapping[str, Any]) -> Figure:
    """The summary across axes of a results.json object (module docstring): a panel per axis, a bar per
    controller (in its colour, in the file's order), normalised by the axis's best margin."""
    controllers = list(results["controllers"])
    colour = {c: series_colour(j) for j, c in enumerate(controllers)}
    by_axis: dict[str, dict[str, Any]] = {}
    for r in results["results"]:
        by_axis.setdefault(r["axis"], {})[r["controller"]] = r
    confidence = results.get("confidence", 0.95)
    interval = f"{100 * confidence:.4g} % interval"
    drawn: list[tuple[str, list[Trace]]] = []
    top = 1.0
    for a in results["axes"]:
        name, unit = a["name"], a["unit"]
        low, high = (float(v) for v in a["range"])
        bars = {c: _bar(r, low, high) for c, r in by_axis.get(name, {}).items()}
        values = {c: b.value for c, b in bars.items() if b.value is not None and b.value > 0.0}
        norm = max(values.values()) if values else (high if high > 0.0 else 1.0)
        best = ", ".join(c for c, v in values.items() if v == norm)
        traces: list[Trace] = []
        # the slots' ends as lone points (nothing drawn): an interactive back end's autorange spans every slot
        ex: list[float] = [-0.6, math.nan, len(controllers) - 0.4, math.nan]
        ey: list[float] = [0.0, math.nan, 0.0, math.nan]
        eh: list[str] = [""] * 4
        for k, c in enumerate(controllers):
            b = bars.get(c)
            if b is None or b.value is None:
                continue
            v = b.value / norm
            x = np.array([k - _HALF_BAR, k - _HALF_BAR, k + _HALF_BAR, k + _HALF_BAR])
            y = np.array([0.0, v, v, 0.0])
            hover = (f"{c} on {name}: margin {b.label} {unit}, interval [{_text(b.lower)}, {_text(b.upper)}] {unit}, "
                     f"{by_axis[name][c]['status']}; {v:.3g} of the best ({best or '-'})")
            traces.append(Trace(c, x, y, Style(colour[c], 1.8), "line", group=c, hover=(hover,) * 4,
                                text=("", b.label, "", "")))
            lo = 0.0 if b.lower is None else b.lower / norm
            hi = math.nan if b.upper is None else b.upper / norm
            if b.upper is None:  # open upwards: up to the panel's top, no cap there
                ex += [k, k, math.nan, k - _HALF_CAP, k + _HALF_CAP, math.nan]
                ey += [lo, math.inf, math.nan, lo, lo, math.nan]
            else:
                ex += [k, k, math.nan, k - _HALF_CAP, k + _HALF_CAP, math.nan, k - _HALF_CAP, k + _HALF_CAP,
                       math.nan]
                ey += [lo, hi, math.nan, lo, lo, math.nan, hi, hi, math.nan]
                top = max(top, hi)
            eh += [f"{c} on {name}: interval [{_text(b.lower)}, {_text(b.upper)}] {unit}"] * (len(ex) - len(eh))
            top = max(top, v)
        if bars:
            traces.append(Trace(interval, np.array(ex), np.array(ey), Style(_ERROR_COLOUR, 1.0), "line",
                                group="interval", hover=tuple(eh)))
        title = f"{name}: 1 = {norm:.4g}" + ("" if unit == "-" else f" {unit}") + (f" ({best})" if best else "")
        drawn.append((title, traces))
    limit = 1.18 * top
    panels = []
    for title, traces in drawn:
        closed = tuple(dataclasses.replace(t, y=np.where(np.isinf(t.y), limit, t.y)) for t in traces)
        panels.append(Panel(Axis("", ticks=(), limits=(-0.6, len(controllers) - 0.4)),
                            Axis("margin / the axis's best", limits=(0.0, limit)), closed, title=title,
                            height=2.6))
    p = {f"{r['p']:g}" for r in results["results"]}
    title = (f"Margins at p = {', '.join(sorted(p))}, each axis normalised by its best controller's; error bars "
             f"the {interval}s")
    return Figure(title, tuple(panels), width=3.0 * max(1, min(len(panels), 3)) + 1.2,
                  columns=max(1, min(len(panels), 3)), share_y=True, legend="right", legend_title="controller")


def _text(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


def margin_figures(results: Mapping[str, Any]) -> dict[str, Figure]:
    """Every figure of a margins study from its results.json object, by file stem: ``profile-AXIS`` per axis
    and ``margins-summary``."""
    out = {}
    for a in results["axes"]:
        profiles, confidence = profiles_of(results, a["name"])
        out[f"profile-{a['name']}"] = profile(a["name"], a["unit"], a["p"], profiles, confidence)
    out["margins-summary"] = summary_figure(results)
    return out


__all__ = ["Bar", "Profile", "margin_figures", "profile", "profiles_of", "summary_figure"]
