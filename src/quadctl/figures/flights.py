"""The figures of flights: signals against time, the inputs with their saturation bounds, the 3D path.

The paper's Figures 4-8 (Euler angles of the attitude study, :func:`attitude`),
their overlays (:func:`overlay_angles`, :func:`overlay_inputs`) and Figures
9-16 of a closed-loop flight (:func:`flight_figures`: velocities, 3D path,
inputs, Euler angles). Each builder returns a :class:`~quadctl.figures.spec.Figure`;
the PNG files and the report draw the same one.

A time-series figure has one panel per signal, sharing the time axis, with two
views: the whole run and the first ``zoom_s`` seconds, where the transients of
the attitude study happen (drawn beside the whole run in a file, a button away
on a page). The saturation bounds drawn are those of the :class:`~quadctl.params.Saturation`
the flight used (N, N, N, N m), whatever scale its vehicle file stated them in.
Angles are drawn in degrees, everything else in SI units.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from quadctl.figure_style import REFERENCE_COLOUR, SIGNAL_COLOUR, series_colour
from quadctl.figures.spec import WHOLE_RUN, Axis, Figure, Level, Panel, Style, Trace, TraceKind, View
from quadctl.outcome import Outcome
from quadctl.params import INPUT_NAMES, INPUT_UNITS, Saturation

#: Panel labels of the Euler angles (deg) and the velocities (m/s).
ANGLE_LABELS: tuple[str, ...] = ("φ [deg]", "θ [deg]", "ψ [deg]")
VELOCITY_LABELS: tuple[str, ...] = ("X' [m/s]", "Y' [m/s]", "Z' [m/s]")
#: The label of the saturation bounds' lines (their legend entry).
BOUND_LABEL = "saturation bound"
TIME = Axis("t [s]")
_SIGNAL = Style(SIGNAL_COLOUR, 1.4)
_REFERENCE = Style(REFERENCE_COLOUR, 1.2, "dash")
_INPUT = Style(SIGNAL_COLOUR, 1.2)
_BOUND = Style("#000000", 0.8, "dot")


@dataclass(frozen=True)
class Curves:
    """One set of curves of a time-series figure: ``y`` (n, panels) against ``t`` (n,) in s, one column
    per panel, drawn as ``kind`` (a held ``step`` for inputs)."""

    label: str
    t: np.ndarray
    y: np.ndarray
    style: Style
    kind: TraceKind = "line"


@dataclass(frozen=True)
class FlightSeries:
    """The logged signals of a closed-loop flight its figures draw, one row per sample, SI units.

    ``t`` (n,) s; ``position``, ``position_ref`` (n, 3) m (NED, Z down); ``velocity``, ``velocity_ref``
    (n, 3) m/s; ``angles``, ``angles_ref`` (n, 3) rad (roll, pitch, yaw); ``inputs`` (n, 4) the applied
    U1..U4 in N, N, N, N m.
    """

    t: np.ndarray
    position: np.ndarray
    position_ref: np.ndarray
    velocity: np.ndarray
    velocity_ref: np.ndarray
    angles: np.ndarray
    angles_ref: np.ndarray
    inputs: np.ndarray


def input_labels(names: Sequence[str] = INPUT_NAMES) -> tuple[str, ...]:
    """Panel labels of the inputs ``names`` with their units: "U1 [N]", ..., "U4 [N m]"."""
    return tuple(f"{n} [{INPUT_UNITS[INPUT_NAMES.index(n)]}]" for n in names)


def bounds_of(saturation: Saturation, names: Sequence[str] = INPUT_NAMES) -> list[tuple[float, float]]:
    """The (lower, upper) saturation bound of each input of ``names``, N or N m, as the flight applied it."""
    return [(saturation.lower[INPUT_NAMES.index(n)], saturation.upper[INPUT_NAMES.index(n)]) for n in names]


def views(zoom_s: float | None) -> tuple[View, ...]:
    """The whole run, then the first ``zoom_s`` s (if given)."""
    return (WHOLE_RUN,) if not zoom_s else (WHOLE_RUN, View(f"first {zoom_s:g} s", (0.0, float(zoom_s))))


def signals(
    curves: Sequence[Curves],
    ylabels: Sequence[str],
    title: str,
    zoom_s: float | None = None,
    bounds: Sequence[tuple[float, float]] | None = None,
    opens_on_zoom: bool = False,
) -> Figure:
    """Signals against time, one panel per label of ``ylabels`` (a column of each ``Curves``' y).

    ``bounds`` (lower, upper) per panel are drawn dotted (the saturation); ``zoom_s`` adds the view of the
    first ``zoom_s`` s, which a page opens on with ``opens_on_zoom`` (else on the whole run).
    """
    panels = []
    for i, label in enumerate(ylabels):
        traces = tuple(
            Trace(c.label, np.asarray(c.t, dtype=float), np.asarray(c.y[:, i], dtype=float), c.style, c.kind,
                  legend=i == 0)
            for c in curves
        )
        levels = () if bounds is None else tuple(Level(float(v), BOUND_LABEL, _BOUND) for v in bounds[i])
        panels.append(Panel(TIME, Axis(label), traces, levels))
    shown = views(zoom_s)
    return Figure(title, tuple(panels), share_x=True, views=shown, hover_x=True,
                  opens_on=len(shown) - 1 if opens_on_zoom else 0)


def versus_reference(t: np.ndarray, y: np.ndarray, ref: np.ndarray, label: str) -> list[Curves]:
    """A signal (blue) and its reference (red, dashed), as the paper's figures draw them; ``ref`` (n, k)
    or (k,) for a constant reference."""
    ref = np.broadcast_to(np.asarray(ref, dtype=float), np.shape(y))
    return [Curves(label, t, y, _SIGNAL), Curves("reference", t, ref, _REFERENCE)]


def euler_angles(t: np.ndarray, angles: np.ndarray, ref: np.ndarray, title: str, zoom_s: float | None = 1.0,
                 opens_on_zoom: bool = False) -> Figure:
    """Euler angles (blue) against their references (red), as Figures 4-8, 12 and 16.

    ``angles`` (n, 3) and ``ref`` ((n, 3), or (3,) for a constant reference) in rad; drawn in degrees.
    """
    deg = np.rad2deg
    return signals(versus_reference(t, deg(angles), deg(ref), "attitude"), ANGLE_LABELS, title, zoom_s,
                   opens_on_zoom=opens_on_zoom)


def velocities(t: np.ndarray, v: np.ndarray, vref: np.ndarray, title: str, zoom_s: float | None = 1.0) -> Figure:
    """Velocities X', Y', Z' (blue) against the references (red), Figures 9 and 13; m/s."""
    return signals(versus_reference(t, v, vref, "vehicle"), VELOCITY_LABELS, title, zoom_s)


def inputs(t: np.ndarray, u: np.ndarray, saturation: Saturation, title: str, zoom_s: float | None = 1.0,
           names: Sequence[str] = INPUT_NAMES) -> Figure:
    """The applied inputs (held over each step) with the saturation bounds they were clipped to
    (Figures 11 and 15): ``u`` (n, k) holds the inputs ``names``."""
    curves = [Curves("applied input", t, u, _INPUT, "step")]
    return signals(curves, input_labels(names), title, zoom_s, bounds_of(saturation, names))


def overlay(runs: Mapping[str, tuple[np.ndarray, np.ndarray]], step: bool = False) -> list[Curves]:
    """One set of curves per run (a controller), each in its colour: ``runs`` maps a label to (t, y (n, k))."""
    return [Curves(name, t, y, Style(series_colour(i)), "step" if step else "line")
            for i, (name, (t, y)) in enumerate(runs.items())]


def _failed_note(outcomes: Mapping[str, Outcome]) -> str:
    failed = [f"{n} failed at t = {o.time:.2f} s" for n, o in outcomes.items() if not o.ok]
    return f" ({'; '.join(failed)})" if failed else ""


def overlay_angles(runs: Mapping[str, tuple[np.ndarray, np.ndarray]], outcomes: Mapping[str, Outcome], preset: str,
                   zoom_s: float = 1.0) -> Figure:
    """Figures 4-8 overlaid, one colour per controller: ``runs`` maps it to (t, angles (n, 3) in rad).

    Opens on the first ``zoom_s`` s, where the transients of the attitude study happen.
    """
    deg = {c: (t, np.rad2deg(a)) for c, (t, a) in runs.items()}
    return signals(overlay(deg), ANGLE_LABELS,
                   f"Figures 4-8 overlaid: Euler angles, preset {preset}{_failed_note(outcomes)}", zoom_s,
                   opens_on_zoom=True)


def overlay_inputs(runs: Mapping[str, tuple[np.ndarray, np.ndarray]], outcomes: Mapping[str, Outcome],
                   saturation: Saturation, preset: str, zoom_s: float = 1.0,
                   names: Sequence[str] = ("U2", "U3", "U4")) -> Figure:
    """The applied inputs ``names`` of Figures 4-8 overlaid (``runs``: controller -> (t, u (n, k))), with
    the saturation bounds of the vehicle flown; opens on the first ``zoom_s`` s."""
    return signals(overlay(runs, step=True), input_labels(names),
                   f"Applied inputs of Figures 4-8, preset {preset}{_failed_note(outcomes)}", zoom_s,
                   bounds_of(saturation, names), opens_on_zoom=True)


def attitude(t: np.ndarray, angles: np.ndarray, ref: np.ndarray, controller: str, preset: str, outcome: Outcome,
             figure: int = 0, zoom_s: float = 1.0) -> Figure:
    """The Euler angles of one run of the attitude study against their reference (Figure ``figure``, 4-8;
    0: no number), the first ``zoom_s`` s beside; opens on them."""
    title = f"{controller.upper()} attitude stabiliser ({preset})"
    if not outcome.ok:
        title += f", failed at t = {outcome.time:.2f} s"
    return euler_angles(t, angles, ref, f"Figure {figure}: {title}" if figure else title, zoom_s, opens_on_zoom=True)


def path_3d(t: np.ndarray, pos: np.ndarray, pos_ref: np.ndarray, title: str) -> Figure:
    """3D position (Figures 10 and 14) and its reference, m, drawn with altitude -Z up; a page moves a marker
    along each with a time slider."""
    def trace(p: np.ndarray, label: str, style: Style) -> Trace:
        return Trace(label, p[:, 0], p[:, 1], style, z=-p[:, 2])

    panel = Panel(Axis("X [m]"), Axis("Y [m]"),
                  (trace(pos_ref, "reference", Style(REFERENCE_COLOUR, 1.0, "dash")),
                   trace(pos, "vehicle", Style(SIGNAL_COLOUR, 1.5))),
                  z=Axis("altitude -Z [m]"), height=5.0, time=np.asarray(t, dtype=float))
    return Figure(title, (panel,), width=6.5, legend_columns=2)


def flight_label(trajectory: str, controller: str, preset: str, outcome: Outcome) -> str:
    """What a flight's figure titles say it is: "helix, SMC inner loop (corrected)", with how it failed."""
    label = f"{trajectory}, {controller.upper()} inner loop ({preset})"
    if not outcome.ok:
        label += f", failed ({outcome.cause}) at t = {outcome.time:.2f} s"
    return label


def flight_figures(series: FlightSeries, saturation: Saturation, label: str, first_figure: int | None = None,
                   zoom_s: float | None = None) -> dict[str, Figure]:
    """The four figures of a flight by name, in the paper's order (velocity, path3d, commands, angles), as
    Figures 9-12 or 13-16 when ``first_figure`` is given; the time series with the first ``zoom_s`` s as a
    second view, each opening on the whole flight. ``label`` from :func:`flight_label`."""
    def title(i: int, text: str) -> str:
        return f"{text}, {label}" if first_figure is None else f"Figure {first_figure + i}: {text}, {label}"

    s = series
    return {
        "velocity": velocities(s.t, s.velocity, s.velocity_ref, title(0, "velocities"), zoom_s),
        "path3d": path_3d(s.t, s.position, s.position_ref, title(1, "3D path")),
        "commands": inputs(s.t, s.inputs, saturation, title(2, "inputs"), zoom_s),
        "angles": euler_angles(s.t, s.angles, s.angles_ref, title(3, "Euler angles"), zoom_s),
    }


__all__ = [
    "ANGLE_LABELS",
    "BOUND_LABEL",
    "VELOCITY_LABELS",
    "Curves",
    "FlightSeries",
    "attitude",
    "bounds_of",
    "euler_angles",
    "flight_figures",
    "flight_label",
    "input_labels",
    "inputs",
    "overlay",
    "overlay_angles",
    "overlay_inputs",
    "path_3d",
    "signals",
    "velocities",
    "versus_reference",
]
