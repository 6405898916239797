"""The robustness profile of an axis: each controller's success rate against the intensity, with intervals.

One panel per axis: for each controller (in its colour, :func:`quadctl.figure_style.series_colour`)
the success rate of every level its search flew, joined in order of intensity, with the level's
Wilson interval as a vertical bar; the success level p as a dashed line, and each controller's
margin as a dotted vertical line in its colour. Built as data (:mod:`quadctl.figures.spec`), drawn
by either back end.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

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


__all__ = ["Profile", "profile"]
