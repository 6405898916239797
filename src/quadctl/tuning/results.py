"""What a tuning reports: fronts with their seed spread, paired comparisons, rankings as groups, figures.

**Front point.** The point of a controller at a budget B (N s^0.5) comes from
that budget's own optimizations, one per optimizer seed (replicate), never
from another budget's candidates: each replicate's result is its candidate
with the smallest L2_x (rad s^0.5, mean or p95 over the evaluation set) among
those whose flights all ended ok with L2_u <= B, and the front point is the
best of the replicates. Beside it: the replicates' **seed spread** (the range
of their L2_x over the best, relative), whether each replicate converged
(:mod:`quadctl.tuning.optimize`), and the evaluations spent. The **best known**
front pools every candidate of the controller (all budgets and replicates);
it is reported beside the front, labelled as such, and is never ranked.

**Comparison at a budget.** Every replicate's point is flown again on the
ranking set: the held-out states (the tuning's distribution, another seed),
or the evaluation set when the tuning has none. The controllers are compared
there on the same states, paired: B bootstrap resamples of the states (the
same resamples for every controller, seeded by the tuning's seed) give a
percentile interval at the ``confidence`` level for each front point's L2_x
and for each pairwise difference. A replicate's point with a failed flight on
the ranking set is not taken as the front point while another replicate's
point flies all of it (the summary names each one passed over: the ranking
set validates the tuning, pass or fail, and its L2_x is never used to choose);
a front point that fails there all the same is ranked after every point
without a failure.

**Ranking as groups** (:func:`group`). Sort the controllers by their front
point's L2_x on the ranking set. The first opens the first group. Each next
controller joins the open group if its paired difference to the group's
first member is not significant (the interval contains 0), or is no larger
than the two's seed spreads on the ranking set added (each the range of the
replicates' L2_x there, absolute: how far each point's value moves with the
optimizer's seeds alone; over the converged replicates when two or more
converged), or than the tuning's stated accuracy
(``spread_tolerance``, 1 % by default, times the first member's L2_x: a point
converges to within ``tolerance`` of its optimum and its seeds may spread by
up to ``spread_tolerance`` unflagged, so a smaller difference between two
controllers is not theirs); otherwise it opens the next group. A group is a
tie: the data cannot order its members. (The rule compares with the
group's first member, so a group's last may differ significantly from its
neighbour in the next group's only through that member; no correction for
multiple comparisons is made.)

Each front point's gains are written as a config file for
``quadctl attitude --config FILE`` (:func:`preset_toml`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadctl.tuning.evaluate import Score, per_state_values
from quadctl.tuning.optimize import CONVERGED, Candidate, Optimization, within

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from quadctl.figure_style import FigureFiles


@dataclass
class FrontPoint:
    """The point of ``controller`` at ``budget``: its ``replicates`` (the optimizations of that budget, one per
    seed), each one's point on the ranking set (``ranked``), the best point's ``held_out`` score on the
    held-out states and its ``helices`` flights by name."""

    controller: str
    budget: float
    replicates: list[Optimization]
    held_out: Score | None = None
    ranked: list[Score | None] = field(default_factory=list)
    helices: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def seeds(self) -> list[Candidate | None]:
        """Each replicate's best candidate within the budget (None: none met it)."""
        return [o.best() for o in self.replicates]

    @property
    def best(self) -> Candidate | None:
        """The best of the replicates' points on the evaluation set (None if none met the budget); once the
        points are flown on the ranking set (:attr:`ranked`), the best of those that flew all of it without a
        failure (of all of them if none did)."""
        found = [c for c in self.seeds if c is not None]
        valid = [c for c in found if c.replicate not in self.failed_on_ranking]
        return min(valid or found, key=lambda c: c.score.L2_x) if found else None

    @property
    def failed_on_ranking(self) -> dict[int, Score]:
        """The replicates whose point had a failed flight on the ranking set, by index, with that score: a
        point that does not hold on states it was not tuned on is not taken as the front point while
        another replicate's point holds."""
        return {r: s for r, s in enumerate(self.ranked) if s is not None and not s.feasible}

    @property
    def best_replicate(self) -> int:
        """The index of the replicate whose point is :attr:`best` (-1 if none)."""
        b = self.best
        return -1 if b is None else b.replicate

    @property
    def spread(self) -> float:
        """The replicates' seed spread on the evaluation set: (max - min) / min of their L2_x (NaN with fewer
        than two points; inf if a replicate found no point while another did)."""
        xs = [c.score.L2_x if c is not None else math.inf for c in self.seeds]
        finite = [x for x in xs if math.isfinite(x)]
        if len(xs) < 2 or not finite:
            return math.nan
        return (max(xs) - min(finite)) / min(finite)

    @property
    def ranked_spread(self) -> float:
        """The seed spread on the ranking set: max - min of the replicates' L2_x there (rad s^0.5; NaN with
        fewer than two), over the replicates that converged when at least two of them flew it (a replicate
        stopped at the cap, reported as not converged, measures a stalled optimizer, not how far a converged
        point moves with the seed), else over all that flew it without a failure."""
        ok = [(o, s) for o, s in zip(self.replicates, self.ranked, strict=False) if s is not None and s.feasible]
        done = [s.L2_x for o, s in ok if o.status == CONVERGED]
        xs = done if len(done) >= 2 else [s.L2_x for _, s in ok]
        return max(xs) - min(xs) if len(xs) >= 2 else math.nan

    @property
    def evaluations(self) -> int:
        """Candidates evaluated by the point's optimizations (all replicates)."""
        return sum(len(o.candidates) for o in self.replicates)

    @property
    def converged(self) -> bool:
        """Whether every replicate converged."""
        return all(o.status == CONVERGED for o in self.replicates)

    @property
    def status(self) -> str:
        """'converged', or how many replicates did not."""
        n = sum(o.status != CONVERGED for o in self.replicates)
        return "converged" if n == 0 else f"NOT CONVERGED ({n} of {len(self.replicates)})"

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
    """Each controller's front at each budget of its ladder, each point from that budget's replicates."""
    return {c: [FrontPoint(c, b, [o for o in opts if o.tuning.name == c and o.budget == b]) for b in ladder]
            for c, ladder in budgets.items()}


def best_known(opts: Sequence[Optimization], budgets: Mapping[str, Sequence[float]]
               ) -> dict[str, list[Candidate | None]]:
    """The "best known" front: at each budget of a controller's ladder, the best of all its candidates (every
    budget's optimizations and replicates pooled). Labelled as such; never ranked."""
    pool = candidates_by_controller(opts)
    return {c: [best_within(pool.get(c, []), b) for b in ladder] for c, ladder in budgets.items()}


# ----------------------------------------------------------------------------------------- comparisons
@dataclass
class Difference:
    """A paired difference ``L2_x(worse) - L2_x(better)`` on the ranking set (rad s^0.5): its value, its
    bootstrap interval, whether it is significant and whether it exceeds the seed spreads."""

    better: str
    worse: str
    value: float
    low: float
    high: float

    @property
    def significant(self) -> bool:
        """Whether the interval excludes 0."""
        return self.low > 0.0 or self.high < 0.0


@dataclass
class Comparison:
    """The controllers at one budget on the ranking set (``states``: "held_out" or "evaluation"):
    each front point's L2_x ``value`` and its ``interval``, the seed ``spread`` (absolute), the paired
    ``differences`` and the ``groups``; ``missing`` the controllers left out, with why."""

    budget: float
    states: str
    value: dict[str, float]
    interval: dict[str, tuple[float, float]]
    spread: dict[str, float]
    differences: list[Difference]
    groups: list[list[str]]
    missing: dict[str, str]

    def difference(self, a: str, b: str) -> Difference | None:
        """The difference between ``a`` and ``b`` (either order)."""
        return next((d for d in self.differences if {d.better, d.worse} == {a, b}), None)

    def relative(self, c: str) -> tuple[float, float, float]:
        """``c``'s L2_x over the best's, minus 1, with the interval of the paired difference over the best's
        L2_x: (value, low, high), 0 for the best itself."""
        first = self.groups[0][0]
        ref = self.value[first]
        if c == first:
            return 0.0, 0.0, 0.0
        d = self.difference(first, c)
        if d is None:
            return math.nan, math.nan, math.nan
        sign = 1.0 if d.worse == c else -1.0
        lo, hi = sorted((sign * d.low, sign * d.high))
        return sign * d.value / ref, lo / ref, hi / ref


def _statistic(samples: np.ndarray, statistic: str) -> np.ndarray:
    """The statistic of each row of ``samples`` (resamples x states)."""
    return samples.mean(axis=1) if statistic == "mean" else np.percentile(samples, 95.0, axis=1)


Interval = tuple[float, float]
#: A paired difference: its value and interval.
Paired = tuple[float, float, float]


def paired_bootstrap(values: Mapping[str, np.ndarray], statistic: str, resamples: int, confidence: float, seed: int
                     ) -> tuple[dict[str, float], dict[str, Interval], dict[tuple[str, str], Paired]]:
    """The statistic of each controller's per-state values (the same states), its percentile interval, and for
    each ordered pair (a, b) the paired difference stat(b) - stat(a) with its interval, from ``resamples``
    bootstrap resamples of the states shared by every controller."""
    names = list(values)
    n = len(next(iter(values.values()))) if names else 0
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(resamples, n))
    q = [50.0 * (1.0 - confidence), 50.0 * (1.0 + confidence)]
    boot = {c: _statistic(values[c][idx], statistic) for c in names}
    point = {c: float(_statistic(values[c][None, :], statistic)[0]) for c in names}
    interval = {c: (float(np.percentile(boot[c], q[0])), float(np.percentile(boot[c], q[1]))) for c in names}
    diffs = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            d = boot[b] - boot[a]
            diffs[(a, b)] = (point[b] - point[a], float(np.percentile(d, q[0])), float(np.percentile(d, q[1])))
    return point, interval, diffs


def spread_sum(a: float | None, b: float | None) -> float:
    """The seed spreads of two points added (the finite ones; 0 if neither is): how far their difference can
    move by the optimizer's seeds alone, each point's held-out value by its own replicates' range."""
    return sum(s for s in (a, b) if s is not None and math.isfinite(s))


def group(order: Sequence[str], differences: Sequence[Difference], spread: Mapping[str, float],
          value: Mapping[str, float] | None = None, resolution: float = 0.0) -> list[list[str]]:
    """The ranking groups of controllers sorted from best to worst (the rule of the module docstring): a
    difference to the group's first ties when it is not significant, or no larger than the two's seed
    spreads added (:func:`spread_sum`), or than ``resolution`` (relative) times the first's ``value``."""
    groups: list[list[str]] = []
    for c in order:
        if groups:
            lead = groups[-1][0]
            d = next(x for x in differences if {x.better, x.worse} == {lead, c})
            floor = resolution * abs(value[lead]) if value is not None else 0.0
            noise = max(spread_sum(spread.get(lead), spread.get(c)), floor)
            if not d.significant or abs(d.value) <= noise:
                groups[-1].append(c)
                continue
        groups.append([c])
    return groups


def compare(front: Mapping[str, Sequence[FrontPoint]], budget: float, statistic: str, resamples: int,
            confidence: float, seed: int, states: str, resolution: float = 0.0) -> Comparison:
    """The comparison of the controllers' front points at ``budget`` on the ranking set; differences within
    ``resolution`` (relative: the tuning's ``spread_tolerance``) are ties."""
    values: dict[str, np.ndarray] = {}
    spread: dict[str, float] = {}
    missing: dict[str, str] = {}
    failing: list[str] = []
    for c, points in front.items():
        p = next((q for q in points if q.budget == budget), None)
        if p is None or p.best is None:
            missing[c] = "no candidate within the budget"
            continue
        score = p.ranked[p.best_replicate] if p.ranked else None
        if score is None or not score.per_state:
            missing[c] = "not flown on the ranking set"
            continue
        v = per_state_values(score)
        if not np.all(np.isfinite(v)):
            missing[c] = f"{score.failed} of {score.flights} flights failed on the ranking set"
            failing.append(c)
            continue
        values[c] = v
        spread[c] = p.ranked_spread
    point, interval, diffs = paired_bootstrap(values, statistic, resamples, confidence, seed)
    order = sorted(values, key=lambda c: point[c])
    differences = []
    for (a, b), (value, low, high) in diffs.items():
        better, worse, sign = (a, b, 1.0) if point[a] <= point[b] else (b, a, -1.0)
        lo, hi = sorted((sign * low, sign * high))
        differences.append(Difference(better, worse, sign * value, lo, hi))
    groups = group(order, differences, spread, point, resolution)
    groups += [[c] for c in failing]  # ranked after every point without a failed flight
    return Comparison(budget, states, point, interval, spread, differences, groups, missing)


# ----------------------------------------------------------------------------------------- tables
def _fmt(v: float | None, spec: str = ".3f") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def helix_cell(flight: Mapping[str, Any] | None) -> str:
    """A helix flight's velocity RMS (m/s), or "failed (...)" with the value it had reached."""
    if not flight:
        return "-"
    v = _fmt(flight.get("velocity_rms"), ".4f")
    return v if flight.get("status") == "ok" else f"failed ({v})"


FRONT_COLUMNS: tuple[str, ...] = ("controller", "budget", "L2_x", "L2_u", "seed_spread", "status", "evaluations",
                                  "best_known_L2_x", "held_out_L2_x", "held_out_L2_u", "helix_velocity_rms",
                                  "complex_helix_velocity_rms", "preset")


def _percent(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{100 * v:.2f} %"


def front_rows(front: Mapping[str, Sequence[FrontPoint]], known: Mapping[str, Sequence[Candidate | None]],
               spread_tolerance: float) -> list[list[str]]:
    """The rows of the fronts' table (:data:`FRONT_COLUMNS`), units N s^0.5, rad s^0.5, m/s; a seed spread
    above ``spread_tolerance`` is marked with "!"."""
    rows = []
    for c, points in front.items():
        for p, k in zip(points, known.get(c, [None] * len(points)), strict=True):
            b = p.best
            h = p.held_out
            flag = " !" if math.isfinite(p.spread) and p.spread > spread_tolerance else ""
            rows.append([c, f"{p.budget:.4g}", _fmt(b.score.L2_x if b else None, ".4f"),
                         _fmt(b.score.L2_u if b else None, ".4f"), _percent(p.spread) + flag, p.status,
                         str(p.evaluations), _fmt(k.score.L2_x if k else None, ".4f"),
                         _fmt(h.L2_x if h else None, ".4f"), _fmt(h.L2_u if h else None, ".4f"),
                         helix_cell(p.helices.get("helix")), helix_cell(p.helices.get("complex-helix")),
                         f"presets/{p.name}.toml" if b else "-"])
    return rows


def csv_text(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Comma-separated text with a header line."""
    return "\n".join([",".join(columns), *(",".join(r) for r in rows)]) + "\n"


def text_table(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A fixed-width text table."""
    widths = [max(len(str(x)) for x in col) for col in zip(columns, *rows, strict=True)]

    def line(r: Sequence[str]) -> str:
        return "  ".join(str(x).rjust(w) for x, w in zip(r, widths, strict=True))

    return "\n".join([line(columns), "-" * (sum(widths) + 2 * (len(widths) - 1)), *(line(r) for r in rows)])


def comparison_json(cmp: Comparison) -> dict[str, Any]:
    """A budget's comparison as results.json holds it (``rankings[i]``): the groups, each controller's L2_x, its
    interval and its distance to the group's best, the seed spreads, the left out, every paired difference."""
    return {"budget": cmp.budget, "states": cmp.states, "ranking": cmp.groups,
            "L2_x": cmp.value, "interval": {c: list(v) for c, v in cmp.interval.items()},
            "relative": {c: list(cmp.relative(c)) for c in cmp.value},
            "seed_spread": cmp.spread, "missing": cmp.missing,
            "differences": [{"better": d.better, "worse": d.worse, "difference": d.value, "interval": [d.low, d.high],
                             "significant": d.significant} for d in cmp.differences]}


def groups_text(entry: Mapping[str, Any]) -> str:
    """One budget's ranking groups from its results.json entry (:func:`comparison_json`), best first, separated
    by ">" (a group is a tie), each member with its L2_x, interval and distance to the group's best; the summary
    and the report print this same text."""
    parts = []
    for g in entry["ranking"]:
        members = []
        for c in g:
            if c in entry["L2_x"]:
                lo, hi = entry["interval"][c]
                rel = entry["relative"][c][0]
                members.append(f"{c} {entry['L2_x'][c]:.4f} [{lo:.4f}, {hi:.4f}] {100 * rel:+.2f} %")
            else:
                members.append(f"{c} ({entry['missing'][c]})")
        parts.append("{" + ", ".join(members) + "}")
    absent = [f"{c}: {why}" for c, why in entry["missing"].items() if not any(c in g for g in entry["ranking"])]
    return (" > ".join(parts) or "-") + (f"   (left out: {'; '.join(absent)})" if absent else "")


def ranking_note(states: str, confidence: float) -> str:
    """What the ranking lines mean: the states they are measured on, the intervals, the groups."""
    return (f"L2_x on the {states.replace('_', '-')} states, {100 * confidence:g} % paired bootstrap intervals; +x % "
            "relative to the group's best; {...} a group: no difference there is significant and larger than both "
            "the two's seed spreads added and the tuning's accuracy (spread_tolerance)")


def ranking_text(comparisons: Sequence[Comparison], confidence: float) -> str:
    """The ranking groups at each budget (:func:`groups_text`), one line per budget, under their note."""
    lines = [f"B {cmp.budget:.4g}: " + groups_text(comparison_json(cmp)) for cmp in comparisons]
    return "\n".join([ranking_note(comparisons[0].states, confidence), *lines] if comparisons else lines)


def difference_rows(entries: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """Every pairwise difference at every budget, from the budgets' results.json entries (:func:`comparison_json`):
    B, the pair, value, interval, significant, the two's seed spreads added (:func:`spread_sum`)."""
    rows = []
    for entry in entries:
        value, spread = entry["L2_x"], entry["seed_spread"]
        for d in sorted(entry["differences"], key=lambda x: (value[x["better"]], value[x["worse"]])):
            noise = spread_sum(spread.get(d["better"]), spread.get(d["worse"]))
            lo, hi = d["interval"]
            rows.append([f"{entry['budget']:.4g}", f"{d['worse']} - {d['better']}", f"{d['difference']:.4f}",
                         f"[{lo:.4f}, {hi:.4f}]", "yes" if d["significant"] else "no", _fmt(noise, ".4f")])
    return rows


DIFFERENCE_COLUMNS: tuple[str, ...] = ("B", "pair", "difference", "interval", "significant", "seed spreads")


def _toml_value(v: object) -> str:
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


def preset_toml(point: FrontPoint, study_table: Mapping[str, Any], note: str, x_unit: str = "rad s^0.5") -> str:
    """A config file with the point's gains, for ``quadctl attitude --config FILE --controller NAME`` (and
    ``quadctl track``; a tracking tuning's outer-loop gains are its [outer_loop] table); ``x_unit`` L2_x's unit."""
    from quadctl.tuning.space import OUTER_LOOP

    best = point.best
    assert best is not None
    s = best.score
    config = dict(best.config)
    outer = config.pop(OUTER_LOOP, None)
    lines = [f"# quadctl tune: {point.controller}, the best candidate within L2_u <= {point.budget:.4g} N s^0.5 "
             f"(seed {best.replicate + 1} of {len(point.replicates)}, {point.status})",
             f"# on the evaluation set: L2_x {s.L2_x:.4f} {x_unit}, L2_u {s.L2_u:.4f} N s^0.5 ({note})",
             "[study]", *(f"{k} = {_toml_value(v)}" for k, v in study_table.items()),
             "", f"[controllers.{point.controller}]",
             *(f"{k} = {_toml_value(v)}" for k, v in config.items())]
    if outer is not None:
        lines += ["", f"[{OUTER_LOOP}]", *(f"{k} = {_toml_value(v)}" for k, v in outer.items())]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------- figures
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
    xs = [b.score.L2_u for c in names for p in front[c] if (b := p.best) is not None]
    xs += [paper[c][0] for c in names if c in paper]
    return 1.3 * max(xs, default=1.0)


def front_figure(front: Mapping[str, Sequence[FrontPoint]], references: Mapping[str, Mapping[str, Score | None]],
                 paper: Mapping[str, tuple[float, float]], controllers: Sequence[str] | None = None,
                 x_unit: str = "rad s^0.5") -> Figure:
    """The fronts (L2_x, in ``x_unit``, against L2_u, a step line through the points met) of ``controllers``
    (default all), with the presets on the evaluation set and the paper's Table 3 point marked; a preset beyond
    the fronts' effort is drawn at the right edge, its L2_u in the legend."""
    from quadctl.figure_style import series_colour

    fig, ax = _axes("Pareto fronts: best L2_x within an effort budget (evaluation set)", "L2_u (N s^0.5)",
                    f"L2_x ({x_unit})")
    names = list(front) if controllers is None else list(controllers)
    edge = _x_limit(front, paper, names)
    for c in names:
        colour = series_colour(list(front).index(c))  # a controller's colour is the same in every figure
        pts = [(b.score.L2_u, b.score.L2_x) for p in front[c] if (b := p.best) is not None]
        if pts:
            ax.step([b for b, _ in pts], [x for _, x in pts], where="post", color=colour, marker="o",
                    label=f"{c} tuned front")
        for ref, score in references.get(c, {}).items():
            if score is None or not score.feasible:
                continue
            off = score.L2_u > edge
            label = f"{c} {ref} preset" + (f" (L2_u {score.L2_u:.1f}, off scale)" if off else "")
            ax.plot(min(score.L2_u, 0.98 * edge), score.L2_x, ">" if off else MARKERS[ref], color=colour,
                    mfc="none", ms=8, label=label)
        if c in paper:
            ax.plot(*paper[c], MARKERS["paper"], color=colour, ms=10, label=f"{c} paper Table 3 (one state)")
    ax.set_xlim(0.0, edge)
    ax.legend(fontsize=6, ncols=1, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig


def relative_figure(comparisons: Sequence[Comparison], front: Mapping[str, Sequence[FrontPoint]],
                    confidence: float) -> Figure:
    """Each controller's L2_x relative to the best at each budget (%, on the ranking set): the shaded band is
    the paired bootstrap interval of its difference to the best, the vertical bar its seed spread (the range
    of its replicates' points), the number beside a point its ranking group (1: the best's). A controller left
    out at a budget (a failed flight on the ranking set, or no point) breaks its line there and is marked x at
    the top of the axes."""
    from matplotlib.transforms import blended_transform_factory

    from quadctl.figure_style import series_colour

    states = comparisons[0].states.replace("_", "-") if comparisons else "held-out"
    fig, ax = _axes(f"L2_x relative to the best at each budget ({states} states)\nshaded: {100 * confidence:g} % "
                    "paired interval of the difference to the best; bar: seed spread; number: ranking group\n"
                    "x at the top: left out at that budget (failed flights on the ranking set, or no point)",
                    "budget B (N s^0.5)", "L2_x / best L2_x - 1 (%)")
    top = blended_transform_factory(ax.transData, ax.transAxes)
    ax.title.set_fontsize(9)
    names = list(front)
    budgets = [cmp.budget for cmp in comparisons]
    step = 0.08 * (max(budgets) - min(budgets) if len(budgets) > 1 else 1.0) / max(len(names), 1)
    for i, c in enumerate(names):
        colour = series_colour(i)
        xs, ys, los, his = [], [], [], []
        for cmp in comparisons:
            x = cmp.budget + (i - (len(names) - 1) / 2) * step
            if c not in cmp.value:  # a gap in its line, and its mark at the top
                xs.append(x)
                ys.append(math.nan)
                los.append(math.nan)
                his.append(math.nan)
                if c in cmp.missing:
                    ax.plot([x], [0.97], "x", color=colour, ms=6, mew=1.5, transform=top, clip_on=False)
                continue
            v, lo, hi = cmp.relative(c)
            g = next(k for k, members in enumerate(cmp.groups) if c in members)
            ref = cmp.value[cmp.groups[0][0]]
            point = next(p for p in front[c] if p.budget == cmp.budget)
            seeds = [s.L2_x for s in point.ranked if s is not None and s.feasible]
            xs.append(x)
            ys.append(100 * v)
            los.append(100 * lo)
            his.append(100 * hi)
            if seeds:
                ax.plot([x, x], [100 * (min(seeds) / ref - 1), 100 * (max(seeds) / ref - 1)], "-", color=colour,
                        lw=3, alpha=0.45, solid_capstyle="butt")
            ax.annotate(str(g + 1), (x, 100 * v), xytext=(3, 3), textcoords="offset points", fontsize=6,
                        color=colour)
        if any(math.isfinite(y) for y in ys):
            ax.plot(xs, ys, "o-", color=colour, lw=1.0, ms=4, label=c)
            ax.fill_between(xs, los, his, color=colour, alpha=0.15, lw=0)
    ax.axhline(0.0, color="black", lw=0.8)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))  # outside: never over a point
    return fig


def history_figure(opts: Sequence[Optimization]) -> Figure:
    """The optimizer's history per controller: the best L2_x within the budget so far against evaluations, one
    line per (budget, replicate), restarts marked."""
    from matplotlib.figure import Figure

    from quadctl.figure_style import series_colour

    names = list(dict.fromkeys(o.tuning.name for o in opts))
    fig = Figure(figsize=(9.0, 2.2 + 1.8 * len(names)), layout="constrained")
    axes = fig.subplots(len(names), 1, squeeze=False)[:, 0]
    for ax, c in zip(axes, names, strict=True):
        ladder = sorted({o.budget for o in opts if o.tuning.name == c})
        for o in (o for o in opts if o.tuning.name == c):
            best, ys = math.inf, []
            for cand in o.candidates:
                if within(cand.score, o.budget):
                    best = min(best, cand.score.L2_x)
                ys.append(best)
            colour = series_colour(ladder.index(o.budget))
            ax.plot(np.arange(1, len(ys) + 1), ys, color=colour, lw=0.9,
                    label=f"B {o.budget:.3g}" if o.replicate == 0 else None)
            starts = [c.index for c in o.candidates if c.index and c.run != o.candidates[c.index - 1].run]
            ax.plot(starts, [ys[i] for i in starts], "|", color=colour, ms=8)
        ax.set(title=f"{c}: best L2_x within B so far (each line a replicate; | a restart)", ylabel="L2_x",
               yscale="log")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, ncols=4)
    axes[-1].set_xlabel("evaluations of the optimization")
    return fig


def write_figures(out: Path, front: Mapping[str, Sequence[FrontPoint]],
                  references: Mapping[str, Mapping[str, Score | None]], paper: Mapping[str, tuple[float, float]],
                  opts: Sequence[Optimization], comparisons: Sequence[Comparison], confidence: float,
                  files: FigureFiles, x_unit: str = "rad s^0.5") -> list[Path]:
    """front_NAME (each controller), fronts (all), relative (the comparison), history: the files written."""
    written = [files.save(front_figure(front, references, paper, [c], x_unit), out / f"front_{c}") for c in front]
    written.append(files.save(front_figure(front, references, paper, x_unit=x_unit), out / "fronts"))
    if any(cmp.value for cmp in comparisons):  # at least one controller compared at some budget
        written.append(files.save(relative_figure(comparisons, front, confidence), out / "relative"))
    written.append(files.save(history_figure(opts), out / "history"))
    return written


__all__ = [
    "DIFFERENCE_COLUMNS",
    "FRONT_COLUMNS",
    "Comparison",
    "Difference",
    "FrontPoint",
    "best_known",
    "best_within",
    "candidates_by_controller",
    "compare",
    "comparison_json",
    "csv_text",
    "difference_rows",
    "front_figure",
    "front_rows",
    "fronts",
    "group",
    "groups_text",
    "helix_cell",
    "history_figure",
    "paired_bootstrap",
    "preset_toml",
    "ranking_note",
    "ranking_text",
    "relative_figure",
    "spread_sum",
    "text_table",
    "write_figures",
]
