"""What a tuning reports: Pareto fronts of L2_x against L2_u, rankings, presets, figures.

The front of a controller at a budget B (N s^0.5) is the smallest mean (or
p95) L2_x (rad s^0.5) of any candidate of that controller, from any of its
optimizations, whose flights all ended ok and whose L2_u <= B: a
non-increasing step function of B. The ranking at B orders the controllers
by their front value. Each front point's gains are written as a config file
for ``quadctl attitude --config FILE`` (:func:`preset_toml`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from quadctl.tuning.evaluate import Score
from quadctl.tuning.optimize import Candidate, Optimization, within

if TYPE_CHECKING:
    from matplotlib.figure import Figure


@dataclass
class FrontPoint:
    """The best candidate of ``controller`` within ``budget`` (None: no candidate met it), and its held-out
    numbers: ``held_out`` its score on the second set of states, ``helices`` its helix flights by name."""

    controller: str
    budget: float
    best: Candidate | None
    held_out: Score | None = None
    helices: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The file stem of the point's preset, e.g. ``pid-B2``."""
        return f"{self.controller}-B{self.budget:.4g}"


def best_within(candidates: Sequence[Candidate], budget: float) -> Candidate | None:
    """The candidate with the smallest L2_x among those within ``budget`` (the first on ties)."""
    ok = [c for c in candidates if within(c.score, budget)]
    return min(ok, key=lambda c: c.score.L2_x) if ok else None


def candidates_by_controller(opts: Sequence[Optimization]) -> dict[str, list[Candidate]]:
    """Every evaluated candidate of each controller, in evaluation order."""
    out: dict[str, list[Candidate]] = {}
    for o in opts:
        out.setdefault(o.tuning.name, []).extend(o.candidates)
    return out


def fronts(opts: Sequence[Optimization], budgets: Mapping[str, Sequence[float]]) -> dict[str, list[FrontPoint]]:
    """Each controller's front at each budget of its ladder."""
    pool = candidates_by_controller(opts)
    return {c: [FrontPoint(c, b, best_within(pool.get(c, []), b)) for b in ladder] for c, ladder in budgets.items()}


def _fmt(v: float | None, spec: str = ".3f") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def helix_cell(flight: Mapping[str, Any] | None) -> str:
    """A helix flight's velocity RMS (m/s), or "failed (...)" with the value it had reached."""
    if not flight:
        return "-"
    v = _fmt(flight.get("velocity_rms"), ".4f")
    return v if flight.get("status") == "ok" else f"failed ({v})"


FRONT_COLUMNS: tuple[str, ...] = ("controller", "budget", "L2_x", "L2_u", "held_out_L2_x", "held_out_L2_u",
                                  "helix_velocity_rms", "complex_helix_velocity_rms", "evaluations", "preset")


def front_rows(front: Mapping[str, Sequence[FrontPoint]], evaluations: Mapping[str, int]) -> list[list[str]]:
    """The rows of the fronts' table (:data:`FRONT_COLUMNS`), units N s^0.5, rad s^0.5, m/s."""
    rows = []
    for c, points in front.items():
        for p in points:
            b = p.best
            h = p.held_out
            rows.append([c, f"{p.budget:.4g}", _fmt(b.score.L2_x if b else None, ".4f"),
                         _fmt(b.score.L2_u if b else None, ".4f"), _fmt(h.L2_x if h else None, ".4f"),
                         _fmt(h.L2_u if h else None, ".4f"),
                         helix_cell(p.helices.get("helix")), helix_cell(p.helices.get("complex-helix")),
                         str(evaluations.get(c, 0)), f"presets/{p.name}.toml" if b else "-"])
    return rows


def csv_text(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Comma-separated text with a header line."""
    return "\n".join([",".join(columns), *(",".join(r) for r in rows)]) + "\n"


def text_table(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A fixed-width text table."""
    widths = [max(len(str(x)) for x in col) for col in zip(columns, *rows, strict=True)]
    line = lambda r: "  ".join(str(x).rjust(w) for x, w in zip(r, widths, strict=True))
    return "\n".join([line(columns), "-" * (sum(widths) + 2 * (len(widths) - 1)), *(line(r) for r in rows)])


def ranking_columns(n: int) -> tuple[str, ...]:
    """The ranking table's header for ``n`` controllers: B, then 1st, 2nd, ..."""
    return ("B", *(f"{i + 1}{'st' if i == 0 else 'nd' if i == 1 else 'rd' if i == 2 else 'th'}" for i in range(n)))


def ranking_rows(pool: Mapping[str, Sequence[Candidate]], budgets: Sequence[float]) -> list[list[str]]:
    """At each budget B: the controllers from the smallest front L2_x to the largest, with their L2_x
    (a controller with no candidate within B last, marked "-")."""
    rows = []
    for b in budgets:
        best = {c: best_within(cands, b) for c, cands in pool.items()}
        met = sorted((x.score.L2_x, c) for c, x in best.items() if x is not None)
        missed = [f"{c} -" for c, x in best.items() if x is None]
        rows.append([f"{b:.4g}", *(f"{c} {v:.3f}" for v, c in met), *missed])
    return rows


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    import json

    return json.dumps(str(v))


def preset_toml(point: FrontPoint, study_table: Mapping[str, Any], note: str) -> str:
    """A config file with the point's gains, for ``quadctl attitude --config FILE --controller NAME``."""
    assert point.best is not None
    s = point.best.score
    lines = [f"# quadctl tune: {point.controller}, the best candidate within L2_u <= {point.budget:.4g} N s^0.5",
             f"# on the evaluation set: L2_x {s.L2_x:.4f} rad s^0.5, L2_u {s.L2_u:.4f} N s^0.5 ({note})",
             "[study]", *(f"{k} = {_toml_value(v)}" for k, v in study_table.items()),
             "", f"[controllers.{point.controller}]",
             *(f"{k} = {_toml_value(v)}" for k, v in point.best.config.items())]
    return "\n".join(lines) + "\n"


#: Marker of each reference point on the front plots: (label, matplotlib marker).
MARKERS: dict[str, str] = {"paper": "*", "printed": "s", "corrected": "D"}


def _axes(title: str, xlabel: str, ylabel: str) -> tuple[Figure, Any]:
    """A figure with one grid-lined axes, its title and labels."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 4.8), layout="constrained")
    ax = fig.add_subplot()
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _x_limit(front: Mapping[str, Sequence[FrontPoint]], paper: Mapping[str, tuple[float, float]],
             names: Sequence[str]) -> float:
    """The right edge of a front figure (N s^0.5): past the fronts and the paper's points of ``names``."""
    xs = [p.best.score.L2_u for c in names for p in front[c] if p.best is not None]
    xs += [paper[c][0] for c in names if c in paper]
    return 1.3 * max(xs, default=1.0)


def front_figure(front: Mapping[str, Sequence[FrontPoint]], references: Mapping[str, Mapping[str, Score | None]],
                 paper: Mapping[str, tuple[float, float]], controllers: Sequence[str] | None = None) -> Figure:
    """The fronts (L2_x against the budget, a step line through the points met) of ``controllers``
    (default all), with the presets on the evaluation set and the paper's Table 3 point marked; a preset
    beyond the fronts' effort is drawn at the right edge, its L2_u in the legend."""
    from quadctl.figure_style import series_colour

    fig, ax = _axes("Pareto fronts: best L2_x within an effort budget", "L2_u (N s^0.5)", "L2_x (rad s^0.5)")
    names = list(front) if controllers is None else list(controllers)
    edge = _x_limit(front, paper, names)
    for c in names:
        colour = series_colour(list(front).index(c))  # a controller's colour is the same in every figure
        pts = [(p.best.score.L2_u, p.best.score.L2_x) for p in front[c] if p.best is not None]
        if pts:
            ax.step([b for b, _ in pts], [x for _, x in pts], where="post", color=colour, marker="o",
                    label=f"{c} tuned front")
        for ref, score in references.get(c, {}).items():
            if score is None or not score.feasible:
                continue
            off = score.L2_u > edge
            ax.plot(min(score.L2_u, 0.98 * edge), score.L2_x, ">" if off else MARKERS[ref], color=colour,
                    mfc="none", ms=8, label=f"{c} {ref} preset" + (f" (L2_u {score.L2_u:.1f}, off scale)" if off else ""))
        if c in paper:
            ax.plot(*paper[c], MARKERS["paper"], color=colour, ms=10, label=f"{c} paper Table 3 (one state)")
    ax.set_xlim(0.0, edge)
    ax.legend(fontsize=6, ncols=1, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig


def history_figure(opts: Sequence[Optimization]) -> Figure:
    """The optimizer's history: the best objective so far against evaluations, one line per (controller, B)."""
    import numpy as np

    from quadctl.figure_style import series_colour

    fig, ax = _axes("CMA-ES history per (controller, budget)", "evaluations",
                    "best penalised objective so far (rad s^0.5)")
    names = list(dict.fromkeys(o.tuning.name for o in opts))
    for o in opts:
        f = np.minimum.accumulate([c.objective for c in o.candidates]) if o.candidates else np.zeros(0)
        ax.plot(np.arange(1, f.size + 1), f, color=series_colour(names.index(o.tuning.name)), lw=1.0,
                label=f"{o.tuning.name} B {o.budget:.3g}")
    ax.set_yscale("log")
    ax.legend(fontsize=6, ncols=3)
    return fig


def write_figures(out: Path, front: Mapping[str, Sequence[FrontPoint]],
                  references: Mapping[str, Mapping[str, Score | None]], paper: Mapping[str, tuple[float, float]],
                  opts: Sequence[Optimization], files: Any) -> list[Path]:
    """front_NAME (each controller), fronts (all), history: the figure files written."""
    written = [files.save(front_figure(front, references, paper, [c]), out / f"front_{c}") for c in front]
    written.append(files.save(front_figure(front, references, paper), out / "fronts"))
    written.append(files.save(history_figure(opts), out / "history"))
    return written


__all__ = [
    "FRONT_COLUMNS",
    "FrontPoint",
    "best_within",
    "candidates_by_controller",
    "csv_text",
    "front_figure",
    "front_rows",
    "fronts",
    "helix_cell",
    "history_figure",
    "preset_toml",
    "ranking_columns",
    "ranking_rows",
    "text_table",
    "write_figures",
]
