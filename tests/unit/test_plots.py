"""The figure files' back end: figures drawn by matplotlib, returned, not saved; transients zoomed; legends outside;
files in every format."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from matplotlib.colors import to_hex
from matplotlib.figure import Figure

from quadctl.campaign.summary import summary_figure
from quadctl.errors import ConfigError
from quadctl.figure_style import FigureFiles, series_colour, shade
from quadctl.figures import Style, flights
from quadctl.figures.flights import ANGLE_LABELS, Curves
from quadctl.figures.render_matplotlib import save, to_matplotlib
from quadctl.outcome import Outcome
from quadctl.params import Saturation

T = np.linspace(0.0, 10.0, 1001)
DECAY = np.column_stack([np.exp(-20 * T), np.exp(-10 * T), np.exp(-T)])


SATURATION = Saturation((0.0, -1.0, -1.0, -1.0), (3.0, 1.0, 1.0, 1.0))
OK = Outcome("ok", "", 10.0, "")


def _figures() -> list[Figure]:
    runs = {"a": (T, DECAY), "b": (T, 2 * DECAY)}
    return [to_matplotlib(f) for f in (
        flights.euler_angles(T, DECAY, np.zeros(3), "angles"),
        flights.velocities(T, DECAY, DECAY, "velocities"),
        flights.inputs(T, np.column_stack([DECAY, DECAY[:, 0]]), SATURATION, "commands"),
        flights.path_3d(T, DECAY, DECAY, "path"),
        flights.overlay_angles(runs, {"a": OK, "b": OK}, "corrected"),
        flights.overlay_inputs(runs, {"a": OK, "b": OK}, SATURATION, "corrected"),
    )]


def test_every_plot_returns_a_figure_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    for fig in _figures():
        assert isinstance(fig, Figure) and fig.get_layout_engine() is not None  # constrained: nothing clipped
        assert fig.legends, "the legend is drawn outside the axes, on the figure"
        assert not any(ax.get_legend() for ax in fig.axes)
    assert list(tmp_path.iterdir()) == []


def test_the_second_column_shows_the_transient_fitted_to_it() -> None:
    fig = to_matplotlib(flights.euler_angles(T, DECAY, np.zeros(3), "angles", zoom_s=0.3))
    whole, zoom = fig.axes[0], fig.axes[1]
    assert zoom.get_xlim() == (0.0, 0.3) and whole.get_xlim()[1] >= 10.0
    lo, hi = zoom.get_ylim()
    assert hi == pytest.approx(np.rad2deg(1.0), rel=0.1) and lo < 0.0  # degrees of the first 0.3 s
    assert len(to_matplotlib(flights.euler_angles(T, DECAY, np.zeros(3), "angles", zoom_s=None)).axes) == 3


def test_a_long_title_wraps_instead_of_being_clipped() -> None:
    title = "Figure 16: Euler angles, complex-helix, SMC inner loop (printed), failed (distance_envelope) at t = 2.91 s"
    fig = to_matplotlib(flights.euler_angles(T, DECAY, np.zeros(3), title))
    shown = fig.get_suptitle()
    assert "\n" in shown and shown.replace("\n", " ") == title


def test_overlay_draws_each_run_in_its_colour_with_its_label() -> None:
    fig = to_matplotlib(flights.overlay_inputs({"pid": (T, DECAY), "lqr": (T, DECAY)}, {"pid": OK, "lqr": OK},
                                               SATURATION, "corrected"))
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["pid", "lqr", "saturation bound"]
    lines = fig.axes[0].get_lines()
    assert [to_hex(line.get_color()) for line in lines[:2]] == [series_colour(0), series_colour(1)]


@pytest.mark.parametrize(("fmt", "magic"), [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_figure_files_write_the_chosen_format(tmp_path: Path, fmt: str, magic: bytes) -> None:
    fig = flights.signals([Curves("a", T[:50], DECAY[:50, :1], Style("#1f77b4"))], ANGLE_LABELS[:1], "small")
    path = save(fig, tmp_path / "fig04_pid_corrected", FigureFiles(dpi=72, format=fmt))
    assert path == tmp_path / f"fig04_pid_corrected.{fmt}"
    assert path.read_bytes()[: len(magic)] == magic


@pytest.mark.parametrize(
    ("kwargs", "needle"), [({"format": "jpg"}, "jpg"), ({"dpi": 0}, "--dpi"), ({"dpi": 1.5}, "--dpi")]
)
def test_bad_figure_options_are_refused(kwargs: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        FigureFiles(**kwargs)


def test_shade_darkens_a_colour() -> None:
    assert shade("#1f77b4", 0.5) == "#103c5a" and shade("#808080", 1.0) == "#808080"


def test_summary_plot_draws_single_runs_as_points_and_labels_its_log_axis() -> None:
    rows = [("pid", "nominal", "ok", 10.0)]  # one run: points, not a box
    rows += [("lqr", "nominal", "ok", 0.2)]
    rows += [
        (c, "wind", "ok", v)
        for c, base in (("pid", 12.0), ("lqr", 0.25))
        for v in base * (1 + 0.1 * np.arange(8))
    ]
    table = pa.table(
        {k: [r[i] for r in rows] for i, k in enumerate(("controller", "scenario", "status", "m"))}
    )
    fig = to_matplotlib(summary_figure(table, ["pid", "lqr"], ["nominal", "wind"], ["m"], "campaign"))
    metric_ax = fig.axes[1]
    points = [line for line in metric_ax.get_lines() if line.get_marker() == "o"]
    assert sorted(to_hex(p.get_color()) for p in points) == sorted([series_colour(0), series_colour(1)])
    assert metric_ax.get_yscale() == "log"
    fig.canvas.draw()
    labels = [t.get_text() for t in metric_ax.get_yticklabels() if t.get_text()]
    assert {"0.2", "0.5", "1", "2", "5", "10"} <= set(labels)
