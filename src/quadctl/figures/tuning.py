"""The figures of a tuning (``quadctl tune``): the Pareto fronts of error against effort.

The builders take plain numbers, (L2_u, L2_x) pairs in N s^0.5 and rad s^0.5,
so that a tuning in progress (:mod:`quadctl.tuning.results`) and its
``results.json`` read back (the report) draw the same figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from quadctl.figure_style import series_colour
from quadctl.figures.spec import Axis, Figure, Marker, Panel, Style, Trace

#: Marker of each reference point on the fronts: the paper's Table 3 and the presets.
MARKERS: dict[str, Marker] = {"paper": "star", "printed": "square", "corrected": "diamond"}
#: A front point, a preset or the paper's value: (L2_u in N s^0.5, L2_x in rad s^0.5).
Point = tuple[float, float]


def _edge(fronts: Mapping[str, Sequence[Point]], paper: Mapping[str, Point], names: Sequence[str]) -> float:
    """The right edge of the figure (N s^0.5): past the fronts and the paper's points of ``names``."""
    xs = [u for c in names for u, _ in fronts[c]] + [paper[c][0] for c in names if c in paper]
    return 1.3 * max(xs, default=1.0)


def _references(c: str, colour: str, presets: Mapping[str, Point], edge: float) -> list[Trace]:
    """A controller's presets, hollow; one beyond the fronts' effort at the right edge, its L2_u in the label."""
    out = []
    for ref, (u, x) in presets.items():
        off = u > edge
        label = f"{c} {ref} preset" + (f" (L2_u {u:.1f}, off scale)" if off else "")
        marker: Marker = "triangle-right" if off else MARKERS.get(ref, "x")
        out.append(Trace(label, np.array([min(u, 0.98 * edge)]), np.array([x]),
                         Style(colour, marker=marker, size=8.0, hollow=True), "markers", group=f"{c}-{ref}",
                         hover=(f"{label}: L2_u {u:.3f}, L2_x {x:.3f}",)))
    return out


def pareto_fronts(fronts: Mapping[str, Sequence[Point]], presets: Mapping[str, Mapping[str, Point]],
                  paper: Mapping[str, Point], controllers: Sequence[str] | None = None,
                  x_unit: str = "rad s^0.5") -> Figure:
    """The fronts (best L2_x within each budget: a step line through the points met, in budget order) of
    ``controllers`` (default all), with each controller's ``presets`` (name -> point, feasible ones) and the
    paper's Table 3 point; a controller has its colour by its place in ``fronts`` in every figure; ``x_unit``
    L2_x's unit (m s^0.5 for a tracking tuning)."""
    names = list(fronts) if controllers is None else list(controllers)
    edge = _edge(fronts, paper, names)
    traces: list[Trace] = []
    for c in names:
        colour = series_colour(list(fronts).index(c))
        pts = list(fronts[c])
        if pts:
            traces.append(Trace(f"{c} tuned front", np.array([u for u, _ in pts]), np.array([x for _, x in pts]),
                                Style(colour, 1.3, marker="circle", size=5.0), "step", group=f"{c}-front",
                                hover=tuple(f"{c}: L2_u {u:.3f}, L2_x {x:.3f}" for u, x in pts)))
        traces += _references(c, colour, presets.get(c, {}), edge)
        if c in paper:
            u, x = paper[c]
            traces.append(Trace(f"{c} paper Table 3 (one state)", np.array([u]), np.array([x]),
                                Style(colour, marker=MARKERS["paper"], size=10.0), "markers", group=f"{c}-paper"))
    panel = Panel(Axis("L2_u [N s^0.5]", limits=(0.0, edge)), Axis(f"L2_x [{x_unit}]"), tuple(traces), height=3.3)
    return Figure("Pareto fronts: best L2_x within an effort budget L2_u <= B", (panel,), width=9.0,
                  legend="right")


__all__ = ["MARKERS", "Point", "pareto_fronts"]
