"""Box plots drawn from their statistics: BoxStats are matplotlib's, and a summary figure drawn from them is the one
drawn from the values, in both back ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib import cbook
from matplotlib.axes import Axes
from matplotlib.colors import to_hex

from quadctl.figure_style import series_colour
from quadctl.figures import campaigns
from quadctl.figures.render_matplotlib import to_matplotlib
from quadctl.figures.render_plotly import to_plotly
from quadctl.figures.spec import BoxStats, Figure

RNG = np.random.default_rng(11)
SAMPLES = {
    "normal": RNG.normal(3.0, 1.0, 500),
    "outliers on both sides": np.concatenate([RNG.normal(0.0, 1.0, 300), [-40.0, -12.0, 9.0, 25.0, 60.0]]),
    "heavy tail": RNG.lognormal(0.0, 1.5, 1000),
    "ties": RNG.integers(0, 4, 50).astype(float),
    "constant": np.full(9, 2.5),
    "one": np.array([4.0]),
    "two": np.array([1.0, 7.0]),
    "three": np.array([5.0, -1.0, 2.0]),
    "four with a far one": np.array([1.0, 1.1, 1.2, 50.0]),  # the upper whisker ends at q3
    "a far one below": np.array([0.0, 10.0, 11.0, 12.0]),  # the lower at q1
}
SCENARIOS = ["nominal", "wind", "gusts"]
CONTROLLERS = ["pid", "lqr"]


@pytest.mark.parametrize("name", SAMPLES)
def test_the_statistics_of_values_are_matplotlibs(name: str) -> None:
    v = SAMPLES[name]
    box, mpl = BoxStats.of(v), cbook.boxplot_stats(v, whis=1.5)[0]
    assert (box.q1, box.median, box.q3, box.low, box.high) == (mpl["q1"], mpl["med"], mpl["q3"], mpl["whislo"],
                                                                mpl["whishi"])
    assert box.fliers == tuple(sorted(mpl["fliers"])) and box.outliers == len(mpl["fliers"])
    assert box.count == v.size
    assert (box.q1, box.median, box.q3) == tuple(np.percentile(v, [25, 50, 75]))


def test_beyond_max_fliers_the_most_extreme_are_kept_on_each_side() -> None:
    v = np.concatenate([RNG.normal(0.0, 1.0, 2000), -100.0 - np.arange(30.0), 100.0 + np.arange(20.0)])
    every, few = BoxStats.of(v), BoxStats.of(v, max_fliers=4)
    assert few.fliers == (-129.0, -128.0, -127.0, -126.0, 116.0, 117.0, 118.0, 119.0)
    assert few.outliers == every.outliers == len(every.fliers) >= 50
    assert (few.count, few.q1, few.median, few.q3, few.low, few.high) == (
        every.count, every.q1, every.median, every.q3, every.low, every.high)
    none = BoxStats.of(v, max_fliers=0)
    assert none.fliers == () and none.outliers == every.outliers


def test_only_finite_values_count_and_without_any_the_statistics_are_nan() -> None:
    v = SAMPLES["outliers on both sides"]
    assert BoxStats.of(np.concatenate([v, [np.nan, np.inf]])) == BoxStats.of(v)
    empty = BoxStats.of(np.array([np.nan]))
    assert empty.count == 0 and math.isnan(empty.median) and empty.fliers == ()


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"q1": 3.0}, "low <= q1 <= median"),
    ({"fliers": (1.5,), "outliers": 1}, "within the whiskers"),
    ({"fliers": (-5.0, 9.0), "outliers": 1}, "outliers"),
    ({"outliers": 11}, "outliers"),
])
def test_statistics_out_of_order_are_refused(kwargs: dict, needle: str) -> None:
    good = {"count": 10, "q1": 1.0, "median": 2.0, "q3": 2.5, "low": 0.5, "high": 4.0}
    BoxStats(**good)
    with pytest.raises(ValueError, match=needle):
        BoxStats(**{**good, **kwargs})


def _values() -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Two metrics (one spanning decades: a log axis), every pair with enough runs for a box, outliers included."""
    rng = np.random.default_rng(5)
    out: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for metric, base in (("velocity_rms", 1.0), ("attitude_error_rms_deg", 0.01)):
        out[metric] = {c: {s: np.concatenate([base * (1 + j) * np.exp(rng.normal(0.0, 0.3 + 0.4 * k, 60 + 40 * k)),
                                              [base * 90.0 * (1 + j), np.nan]])
                           for k, s in enumerate(SCENARIOS)} for j, c in enumerate(CONTROLLERS)}
    return out


def _stats(values: dict, max_fliers: int = 200, pairs: set[tuple[str, str]] | None = None) -> dict:
    """The BoxStats of every pair (of ``pairs``, (controller, scenario), when given; the others stay values)."""
    return {m: {c: {s: BoxStats.of(v, max_fliers) if pairs is None or (c, s) in pairs else v
                    for s, v in by_s.items()} for c, by_s in by_c.items()} for m, by_c in values.items()}


def _summary(values: dict) -> Figure:
    rates = {c: [0.0, 0.1, 0.2] for c in CONTROLLERS}
    return campaigns.summary(rates, values, {"velocity_rms": "m/s", "attitude_error_rms_deg": "deg"}, SCENARIOS,
                             "campaign")


def _drawn(ax: Axes) -> tuple[list, list]:
    """What a box panel drew: each line's colour, marker and points (a box's fliers in any order), each patch's
    colours and outline, sorted."""
    lines = sorted((to_hex(ln.get_color()), ln.get_marker(), ln.get_linestyle(), ln.get_linewidth(),
                    tuple(sorted(map(tuple, np.asarray(ln.get_xydata()).tolist())))) for ln in ax.get_lines())
    patches = sorted((to_hex(p.get_facecolor(), keep_alpha=True), to_hex(p.get_edgecolor(), keep_alpha=True),
                      p.get_linestyle(), tuple(map(tuple, p.get_path().vertices.tolist()))) for p in ax.patches)
    return lines, patches


@pytest.mark.parametrize("pairs", [None, {("lqr", s) for s in SCENARIOS}, {(c, "wind") for c in CONTROLLERS}],
                         ids=["every pair", "a controller's", "a scenario's"])
def test_the_boxes_drawn_from_statistics_are_those_drawn_from_the_values(pairs: set | None) -> None:
    values = _values()
    spec_values, spec_stats = _summary(values), _summary(_stats(values, pairs=pairs))
    assert [p.y for p in spec_stats.panels] == [p.y for p in spec_values.panels]  # the same (log) axes and ticks
    assert spec_values.panels[1].y.scale == "log"
    by_values, by_stats = to_matplotlib(spec_values), to_matplotlib(spec_stats)
    for ax_v, ax_s in zip(by_values.axes[1:], by_stats.axes[1:], strict=True):
        lines_v, patches_v = _drawn(ax_v)
        assert sum(1 for ln in lines_v if ln[1] == ".") == len(CONTROLLERS) * len(SCENARIOS)  # a flier line a box
        assert _drawn(ax_s) == (lines_v, patches_v)
        assert ax_s.get_ylim() == ax_v.get_ylim() and ax_s.get_yscale() == ax_v.get_yscale()


def test_a_statistics_box_is_a_box_whatever_its_count_and_none_without_values() -> None:
    few = {"pid": {"nominal": BoxStats.of([1.0, 2.0]), "wind": BoxStats.of([]), "gusts": np.array([3.0])}}
    panel = campaigns.distribution_panel(few, SCENARIOS, "velocity_rms", "m/s")
    assert [(t.kind, list(t.x)) for t in panel.traces] == [("box", ["nominal"]), ("strip", ["gusts"])]
    assert panel.traces[0].hover == ("pid: 2 runs",)
    assert panel.traces[0].legend_group == panel.traces[1].legend_group == "pid"


def test_few_fliers_kept_still_give_the_value_axis_its_extremes() -> None:
    values = _values()
    assert [p.y for p in _summary(_stats(values, max_fliers=1)).panels] == [p.y for p in _summary(values).panels]


def test_the_page_draws_each_box_from_its_statistics_with_its_run_count() -> None:
    values = _values()
    stats = _stats(values, max_fliers=3)
    fig = to_plotly(_summary(stats))
    metrics = list(values)
    boxes = [t for t in fig.data if t.type == "box" and t.q1 is not None]
    assert len(boxes) == len(metrics) * len(CONTROLLERS) * len(SCENARIOS)
    for t in boxes:
        metric = metrics[int(t.yaxis[1:]) - 2]  # the failure rates on y, then a panel per metric
        ctrl, (scen,) = t.legendgroup, t.x
        v = values[metric][ctrl][scen]
        v = v[np.isfinite(v)]
        mpl = cbook.boxplot_stats(v, whis=1.5)[0]
        assert (t.q1[0], t.median[0], t.q3[0]) == tuple(np.percentile(v, [25, 50, 75]))
        assert (t.lowerfence[0], t.upperfence[0]) == (mpl["whislo"], mpl["whishi"])
        fliers = np.asarray(mpl["fliers"])
        kept = [*np.sort(fliers[fliers < mpl["whislo"]])[:3], *np.sort(fliers[fliers > mpl["whishi"]])[-3:]]
        assert list(t.y[0]) == kept and t.boxpoints == "all"
        assert t.offsetgroup == ctrl and t.marker.color == t.line.color == series_colour(CONTROLLERS.index(ctrl))
        assert t.name == f"{ctrl}: {v.size} runs" + (
            f", {fliers.size} beyond the whiskers ({len(kept)} shown)" if fliers.size > len(kept) else "")
        assert not t.showlegend
    assert [t.name for t in fig.data if t.showlegend] == CONTROLLERS  # one legend entry a controller
