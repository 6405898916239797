"""The figure layer: one figure built as data, the same curves and bounds in both back ends, one-way imports."""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import numpy as np
import pytest

import quadctl
from quadctl.analysis import LoopAnalysis, analyse_study
from quadctl.figures import Axis, Panel, Style, Trace, analysis, flights
from quadctl.figures.render_matplotlib import to_matplotlib
from quadctl.figures.render_plotly import symlog, thin, to_plotly
from quadctl.figures.spec import fitted_range
from quadctl.outcome import Outcome
from quadctl.params import builtin_vehicle

T = np.linspace(0.0, 10.0, 10_001)
U = np.column_stack([np.sin(7 * T) * np.exp(-T), np.cos(5 * T), 0.1 * T, np.full_like(T, 0.2)])
OK = Outcome("ok", "", 10.0, "")
SRC = Path(quadctl.__file__).parent


def _imports(module: Path) -> set[str]:
    """Every module a source file imports, at its top or inside functions."""
    names = set()
    for node in ast.walk(ast.parse(module.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_the_analysis_imports_no_figure_module() -> None:
    """analysis <-> plots was a cycle: the figures of an analysis stand above it, never the other way round."""
    found = {n for n in _imports(SRC / "analysis.py")
             if n.startswith(("quadctl.figure", "quadctl.plots", "quadctl.report", "matplotlib", "plotly"))}
    assert not found, found
    assert "quadctl.analysis" in _imports(SRC / "figures" / "analysis.py")


def test_the_builders_import_no_plotting_library() -> None:
    """Figures are data: only the two back ends know matplotlib or plotly."""
    for path in (SRC / "figures").glob("*.py"):
        libraries = {n.split(".")[0] for n in _imports(path)} & {"matplotlib", "plotly"}
        if path.stem.startswith("render_"):
            assert libraries == {path.stem.removeprefix("render_")}, path.name
        else:
            assert not libraries, path.name


def test_the_bounds_drawn_are_the_vehicles_in_newtons_whatever_scale_its_file_states() -> None:
    """rinaldi2023 states its bounds as multiples of m g and m g L (Section 2.2): drawn in N and N m."""
    v = builtin_vehicle("rinaldi2023")
    assert {v.saturation.scale_of(i) for i in range(4)} == {"weight"}
    mg = v.mass * v.gravity
    expected = [(0.0, 3 * mg), (-1.5 * mg, 1.5 * mg), (-1.5 * mg, 1.5 * mg), (-mg * v.arm_length, mg * v.arm_length)]
    fig = flights.inputs(T, U, v.saturation, "inputs")
    assert fig.level(flights.BOUND_LABEL) == [pytest.approx(list(b)) for b in expected]
    assert expected[0][1] == pytest.approx(17.66, abs=0.01) and expected[3][1] == pytest.approx(1.18, abs=0.01)


def _matplotlib_levels(fig: object) -> list[list[float]]:
    """The saturation bounds a matplotlib figure drew, per row of its first column."""
    axes = fig.axes[::2]  # type: ignore[attr-defined]  # whole run, first second: two columns
    return [[float(line.get_ydata()[0]) for line in ax.get_lines() if line.get_gid() == "level:saturation bound"]
            for ax in axes]


def _plotly_levels(fig: object) -> list[list[float]]:
    """The saturation bounds a plotly figure drew, per y axis, in the order of the panels."""
    out: dict[str, list[float]] = {}
    for tr in fig.data:  # type: ignore[attr-defined]
        if tr.name == "saturation bound":
            out.setdefault(tr.yaxis, []).append(float(tr.y[0]))
    return [out[k] for k in sorted(out, key=lambda a: int(a[1:] or 1))]


def test_both_back_ends_draw_the_same_curves_and_bounds() -> None:
    v = builtin_vehicle("rinaldi2023")
    spec = flights.inputs(T, U, v.saturation, "inputs")
    drawn_mpl, drawn_plotly = to_matplotlib(spec), to_plotly(spec)
    assert _matplotlib_levels(drawn_mpl) == _plotly_levels(drawn_plotly) == spec.level(flights.BOUND_LABEL)
    curves = [tr for tr in drawn_plotly.data if tr.name == "applied input"]
    assert len(curves) == 4
    for i, tr in enumerate(curves):  # thinned for the browser, but every sample drawn is a sample of the run
        k = np.searchsorted(T, np.asarray(tr.x, dtype=float) - 1e-6)
        assert np.allclose(np.asarray(tr.y, dtype=float), U[k, i], atol=1e-6)
        assert tr.line.shape == "hv"  # held over each step, as the PNG's steps-post
    whole = drawn_mpl.axes[0].get_lines()[0]
    assert whole.get_drawstyle() == "steps-post" and np.array_equal(whole.get_ydata(), U[:, 0])


def test_a_flight_opens_on_its_whole_run_and_the_attitude_study_on_its_first_second() -> None:
    series = flights.FlightSeries(T, *(np.zeros((T.size, 3)),) * 6, U)
    figures = flights.flight_figures(series, builtin_vehicle().saturation, "helix", zoom_s=1.0)
    for name in ("velocity", "commands", "angles"):
        fig = to_plotly(figures[name])
        assert fig.layout.xaxis.range is None, name  # autorange: the whole flight
        assert [b.label for b in fig.layout.updatemenus[0].buttons] == ["whole run", "first 1 s"]
        assert fig.layout.updatemenus[0].active == 0
    overlay = to_plotly(flights.overlay_angles({"pid": (T, U[:, :3])}, {"pid": OK}, "corrected"))
    assert tuple(overlay.layout.xaxis.range) == (0.0, 1.0) and overlay.layout.updatemenus[0].active == 1


def test_a_view_fits_the_vertical_axis_to_what_it_shows() -> None:
    panel = Panel(Axis("t [s]"), Axis("y"), (Trace("a", T, U[:, 2], Style("#000000")),))
    lo, hi = fitted_range(panel, (0.0, 1.0), pad=0.0)
    assert (lo, hi) == pytest.approx((0.0, 0.1))
    fig = to_plotly(flights.signals([flights.Curves("a", T, U[:, 2:3], Style("#000000"))], ["y"], "t", zoom_s=1.0))
    zoom = fig.layout.updatemenus[0].buttons[1].args[0]
    assert zoom["xaxis.range"] == [0.0, 1.0] and zoom["yaxis.range"] == pytest.approx([-0.006, 0.106])


def test_thinning_keeps_the_first_window_and_each_stretchs_extremes() -> None:
    y = np.sin(40 * T)
    idx = thin(T, y, 1.0, max_points=2000)
    assert idx.size <= 2000 + 2 and np.all(np.diff(idx) > 0) and idx[-1] == T.size - 1
    assert np.array_equal(idx[: 1001], np.arange(1001))  # every sample of the first second
    assert y[idx].max() == y.max() and y[idx].min() == y.min()


def test_symlog_is_linear_near_zero_logarithmic_beyond_and_odd() -> None:
    c = 0.1
    x = np.array([-1000.0, -10.0, -0.1, 0.0, 1e-4, 0.1, 10.0, 1000.0])
    s = symlog(x, c)
    assert np.all(np.diff(s) > 0) and np.allclose(s, -symlog(-x, c))
    assert symlog(1e-4, c) == pytest.approx(1e-4 / c / math.log(10), rel=1e-3)  # slope 1/(c ln 10) at 0
    assert symlog(1000.0, c) - symlog(100.0, c) == pytest.approx(1.0, abs=1e-3)  # a decade per unit far out


@pytest.fixture(scope="module")
def lqr() -> LoopAnalysis:
    pytest.importorskip("control")
    return analyse_study("lqr", "corrected")


def test_an_analysis_read_back_from_its_file_is_the_one_written(lqr: LoopAnalysis) -> None:
    back = LoopAnalysis.from_json(json.loads(json.dumps(lqr.to_json(curves=True))))
    assert np.array_equal(back.poles, lqr.poles) and back.dt == lqr.dt
    for a, b in zip(back.axes, lqr.axes, strict=True):
        assert np.array_equal(a.omega, b.omega) and np.array_equal(a.phase_deg, b.phase_deg)
        assert np.array_equal(a.magnitude_db, b.magnitude_db)
        assert (a.gain_margin, a.phase_margin, a.gain_crossover, a.phase_crossover, a.hold_phase_deg) == (
            b.gain_margin, b.phase_margin, b.gain_crossover, b.phase_crossover, b.hold_phase_deg)
    assert "omega" not in lqr.to_json()["axes"]["roll"]  # quadctl analyze --json prints the margins only


def test_the_bode_plot_marks_each_gain_crossover_at_0_db_and_its_phase(lqr: LoopAnalysis) -> None:
    fig = analysis.bode(lqr, "lqr")
    mag, phase = fig.panels
    for loop in lqr.axes:
        marks = [t for t in mag.traces if t.kind == "markers" and t.group.endswith(loop.axis)]
        assert [(float(m.x[0]), float(m.y[0])) for m in marks] == [(loop.gain_crossover, 0.0)]
        at = np.interp(math.log(loop.gain_crossover), np.log(loop.omega), loop.magnitude_db)
        assert abs(at) < 0.1  # the curve crosses 0 dB where the mark is
        marks = [t for t in phase.traces if t.kind == "markers" and t.group.endswith(loop.axis)]
        assert float(marks[0].y[0]) == pytest.approx(-180.0 + loop.phase_margin)
    assert [lv.value for lv in mag.levels] == [0.0] and [lv.value for lv in phase.levels] == [-180.0]


def test_the_poles_figure_draws_every_pole_once_labelled(lqr: LoopAnalysis) -> None:
    fig = analysis.poles(lqr, "poles")
    (tr,) = fig.panels[0].traces
    assert np.array_equal(tr.x + 1j * tr.y, lqr.poles)
    labelled = [t for t in tr.text or () if t]
    assert len(labelled) == len({complex(p) for p in np.round(lqr.poles, 6) if p.imag >= 0})
    left, right = fig.panels[0].x.limits or (0, 0)
    assert left < lqr.poles.real.min() and right > 0.0
