"""Figures of the paper's studies and of the linear analysis (matplotlib).

Every function returns a :class:`matplotlib.figure.Figure` and writes nothing:
restyle it (``fig.axes``, ``fig.suptitle``, ...), then write it with
:meth:`quadctl.figure_style.FigureFiles.save` or ``fig.savefig``. The figures
are built without pyplot (no global state, no display needed) and with
matplotlib's constrained layout, so titles, labels and the legend, drawn
outside the axes, are never clipped.

A time-series figure has one row per signal (:func:`plot_signals`); with
``zoom_s`` a second column shows the first ``zoom_s`` seconds, where the
transients of the attitude study happen (the fast controllers settle within
0.3 s of a 10 s run), its vertical axis fitted to what it shows.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from quadctl.figure_style import REFERENCE_COLOUR, SIGNAL_COLOUR, series_colour

if TYPE_CHECKING:
    from quadctl.analysis import LoopAnalysis

#: Row labels of the Euler angles (degrees), the velocities (m/s) and the inputs (N, N, N, N m).
ANGLE_LABELS: tuple[str, ...] = (r"$\phi$ [deg]", r"$\theta$ [deg]", r"$\psi$ [deg]")
VELOCITY_LABELS: tuple[str, ...] = ("X' [m/s]", "Y' [m/s]", "Z' [m/s]")
INPUT_LABELS: tuple[str, ...] = ("U1 [N]", "U2 [N]", "U3 [N]", "U4 [N m]")

#: Line styles of the three axes' loops (roll, pitch, yaw): roll and pitch often coincide.
_AXIS_DASHES: tuple[str, ...] = ("-", "--", "-.")
#: Characters per line of a suptitle before it wraps, per inch of figure width.
_TITLE_CHARS_PER_INCH = 9.5


@dataclass(frozen=True)
class Series:
    """One set of curves of a time-series figure: ``y`` (n, rows) against ``t`` (n,) in s.

    ``style`` holds matplotlib line properties (``color``, ``ls``, ``drawstyle``, ...).
    """

    label: str
    t: np.ndarray
    y: np.ndarray
    style: dict[str, Any] = field(default_factory=dict)


def _suptitle(fig: Figure, title: str) -> None:
    width = fig.get_figwidth()
    fig.suptitle(textwrap.fill(title, int(_TITLE_CHARS_PER_INCH * width)), fontsize=11)


def _fit_y(ax: Axes, series: Sequence[Series], row: int, t_max: float, extra: Sequence[float]) -> None:
    """Fit the vertical axis of a zoom panel to the samples with t <= t_max (and the ``extra`` levels)."""
    parts = [np.asarray(s.y[np.asarray(s.t) <= t_max, row], dtype=float) for s in series]
    v = np.concatenate([*parts, np.asarray(extra, dtype=float)])
    v = v[np.isfinite(v)]
    if v.size:
        lo, hi = float(v.min()), float(v.max())
        pad = 0.06 * (hi - lo) if hi > lo else max(1e-9, 0.06 * abs(hi))
        ax.set_ylim(lo - pad, hi + pad)


def plot_signals(
    series: Sequence[Series],
    ylabels: Sequence[str],
    title: str,
    zoom_s: float | None = None,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> Figure:
    """Signals against time, one row per column of each series' ``y``; shared legend below the axes.

    ``zoom_s`` (s) adds a second column over [0, zoom_s]; ``bounds`` = (lower,
    upper), one value per row, are drawn as dotted lines (the saturation).
    """
    rows = len(ylabels)
    cols = 1 if zoom_s is None else 2
    fig = Figure(figsize=(7.0 + 3.5 * (cols - 1), 1.5 + 1.75 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, sharex="col", squeeze=False, width_ratios=[2.0, 1.0][:cols])
    for s in series:
        for i in range(rows):
            for ax in axes[i]:
                ax.plot(s.t, s.y[:, i], label=s.label, **{"lw": 1.3, **s.style})
    for i, label in enumerate(ylabels):
        levels = () if bounds is None else (float(bounds[0][i]), float(bounds[1][i]))
        for ax in axes[i]:
            for k, level in enumerate(levels):
                ax.axhline(level, color="k", lw=0.8, ls=":", label="saturation bound" if k == 0 else None)
            ax.grid(alpha=0.3)
        axes[i, 0].set_ylabel(label)
        if zoom_s is not None:
            axes[i, 1].set_xlim(0.0, zoom_s)
            _fit_y(axes[i, 1], series, i, zoom_s, levels)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    if zoom_s is not None:
        axes[0, 0].set_title("whole run", fontsize=9)
        axes[0, 1].set_title(f"first {zoom_s:g} s", fontsize=9)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 6), fontsize=8)
    _suptitle(fig, title)
    return fig


def _versus_reference(t: np.ndarray, y: np.ndarray, ref: np.ndarray, label: str) -> list[Series]:
    ref = np.broadcast_to(np.asarray(ref, dtype=float), y.shape)
    return [
        Series(label, t, y, {"color": SIGNAL_COLOUR, "lw": 1.4}),
        Series("reference", t, ref, {"color": REFERENCE_COLOUR, "lw": 1.2, "ls": "--"}),
    ]


def plot_euler_angles(
    t: np.ndarray, angles: np.ndarray, ref: np.ndarray, title: str, zoom_s: float | None = 1.0
) -> Figure:
    """Euler angles (blue) against their references (red), as Figures 4-8, 12 and 16.

    ``angles`` (n, 3) and ``ref`` ((n, 3), or (3,) for a constant reference)
    in rad; drawn in degrees, with the first ``zoom_s`` s beside the whole run.
    """
    deg = np.rad2deg
    return plot_signals(_versus_reference(t, deg(angles), deg(ref), "attitude"), ANGLE_LABELS, title, zoom_s)


def plot_velocities(
    t: np.ndarray, v: np.ndarray, vref: np.ndarray, title: str, zoom_s: float | None = 1.0
) -> Figure:
    """Velocities X', Y', Z' (blue) against the references (red), Figures 9 and 13; m/s."""
    return plot_signals(_versus_reference(t, v, vref, "vehicle"), VELOCITY_LABELS, title, zoom_s)


def plot_commands(
    t: np.ndarray,
    u: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    title: str,
    zoom_s: float | None = 1.0,
    labels: Sequence[str] = INPUT_LABELS,
) -> Figure:
    """Inputs (held over each step) with their saturation bounds (Figures 11 and 15); N, N, N, N m.

    ``u`` (n, k) holds the k inputs named by ``labels``; ``lower``, ``upper`` their bounds (k,).
    """
    s = Series("applied input", t, u, {"color": SIGNAL_COLOUR, "lw": 1.2, "drawstyle": "steps-post"})
    return plot_signals([s], labels, title, zoom_s, (lower, upper))


def plot_overlay(
    runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
    ylabels: Sequence[str],
    title: str,
    zoom_s: float | None = 1.0,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    steps: bool = False,
) -> Figure:
    """Several runs overlaid, one colour each: ``runs`` maps a label (a controller) to (t, y (n, rows)).

    ``steps`` draws each sample held until the next (inputs).
    """
    style = {"drawstyle": "steps-post"} if steps else {}
    series = [
        Series(name, t, y, {"color": series_colour(i), **style}) for i, (name, (t, y)) in enumerate(runs.items())
    ]
    return plot_signals(series, ylabels, title, zoom_s, bounds)


def plot_path_3d(pos: np.ndarray, pos_ref: np.ndarray, title: str) -> Figure:
    """3D position (Figures 10 and 14), drawn with altitude -Z up; m."""
    fig = Figure(figsize=(6.5, 6.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ref_style = {"color": REFERENCE_COLOUR, "lw": 1.0, "ls": "--"}
    ax.plot(pos_ref[:, 0], pos_ref[:, 1], -pos_ref[:, 2], label="reference", **ref_style)
    ax.plot(pos[:, 0], pos[:, 1], -pos[:, 2], color=SIGNAL_COLOUR, lw=1.5, label="vehicle")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_zlabel("altitude -Z [m]")
    fig.legend(loc="outside lower center", ncols=2, fontsize=8)
    _suptitle(fig, title)
    return fig


def plot_bode(analysis: LoopAnalysis, title: str) -> Figure:
    """Bode plot of each axis's loop (magnitude in dB, phase in deg against rad/s), crossovers marked.

    The gain crossover (0 dB) of each axis is marked on both panels, with its
    phase margin; the phase crossover (-180 deg), if any, with its gain margin.
    """
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    mag_ax, ph_ax = fig.subplots(2, 1, sharex=True)
    for i, loop in enumerate(analysis.axes):
        colour, dash = series_colour(i), _AXIS_DASHES[i % len(_AXIS_DASHES)]
        label = f"{loop.axis}: {loop.describe()}"
        mag_ax.semilogx(loop.omega, loop.magnitude_db, color=colour, ls=dash, lw=1.4, label=label)
        ph_ax.semilogx(loop.omega, loop.phase_deg, color=colour, ls=dash, lw=1.4)
        if loop.gain_crossover is not None:
            mag_ax.plot(loop.gain_crossover, 0.0, "o", color=colour, ms=5)
            ph_ax.plot(loop.gain_crossover, loop.phase_at_gain_crossover, "o", color=colour, ms=5)
        if loop.phase_crossover is not None:
            ph_ax.plot(loop.phase_crossover, -180.0, "s", color=colour, ms=5)
    mag_ax.axhline(0.0, color="k", lw=0.8, ls=":")
    ph_ax.axhline(-180.0, color="k", lw=0.8, ls=":")
    mag_ax.set_ylabel("|L(j omega)| [dB]")
    ph_ax.set_ylabel("arg L(j omega) [deg]")
    ph_ax.set_xlabel("omega [rad/s]")
    for ax in (mag_ax, ph_ax):
        ax.grid(alpha=0.3, which="both")
    fig.legend(loc="outside lower center", ncols=1, fontsize=8)
    _suptitle(fig, title)
    return fig


def plot_poles(analysis: LoopAnalysis, title: str) -> Figure:
    """The closed-loop poles in the complex plane, each labelled with its value and multiplicity.

    The poles span decades (0.3 to 1000 1/s), so the real axis is logarithmic
    on either side of a linear stretch around 0 as wide as the slowest pole's decade.
    """
    from matplotlib.ticker import FuncFormatter

    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    poles = analysis.poles
    ax.plot(poles.real, poles.imag, "x", color=SIGNAL_COLOUR, ms=8, mew=1.6, label="closed-loop pole")
    values, counts = np.unique(np.round(poles, 6), return_counts=True)
    for p, n in zip(values, counts, strict=True):
        if p.imag >= 0.0:
            text = f"{p.real:.4g}" + (f" ± {p.imag:.4g}j" if p.imag > 0 else "")
            text += f" (×{n})" if n > 1 else ""
            ax.annotate(text, (p.real, p.imag), textcoords="offset points", xytext=(4, 6), fontsize=7.5,
                        rotation=30)
    magnitudes = np.abs(poles.real[np.abs(poles.real) > 1e-9])
    lin = 10.0 ** np.floor(np.log10(magnitudes.min())) if magnitudes.size else 1.0
    ax.set_xscale("symlog", linthresh=lin)
    ax.set_xlim(-3.0 * (magnitudes.max() if magnitudes.size else 1.0), lin)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    if np.all(np.abs(poles.imag) < 1e-9):
        ax.set_ylim(-1.0, 1.0)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.grid(alpha=0.3, which="both")
    fig.legend(loc="outside lower center", fontsize=8)
    _suptitle(fig, title)
    return fig


__all__ = [
    "ANGLE_LABELS",
    "INPUT_LABELS",
    "VELOCITY_LABELS",
    "Series",
    "plot_bode",
    "plot_commands",
    "plot_euler_angles",
    "plot_overlay",
    "plot_path_3d",
    "plot_poles",
    "plot_signals",
    "plot_velocities",
]
