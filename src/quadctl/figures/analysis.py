"""The figures of the linear analysis at hover (:mod:`quadctl.analysis`): Bode plots and closed-loop poles,
and the files of ``quadctl analyze --out``.

Each builder takes one :class:`~quadctl.analysis.LoopAnalysis` or several by
name (the report compares the controllers of a preset): with one, each axis's
loop has its colour; with several, each controller has its colour and each axis
its dash (roll solid, pitch dashed, yaw dash-dotted: roll and pitch often
coincide). This module stands above :mod:`quadctl.analysis`, which draws nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from quadctl.analysis import AxisLoop, LoopAnalysis
from quadctl.figure_style import DEFAULT_FILES, SIGNAL_COLOUR, FigureFiles, series_colour
from quadctl.figures.spec import Axis, Dash, Figure, Level, Panel, Style, Trace
from quadctl.files import atomic_write_json, atomic_write_text, make_folder

#: Dash of each axis's loop (roll, pitch, yaw).
AXIS_DASHES: tuple[Dash, ...] = ("solid", "dash", "dashdot")
_ZERO = Style("#000000", 0.8, "dot")


def _named(analyses: LoopAnalysis | Mapping[str, LoopAnalysis]) -> dict[str, LoopAnalysis]:
    return {"": analyses} if isinstance(analyses, LoopAnalysis) else dict(analyses)


def _loop_traces(name: str, colour: str, dash: Dash, loop: AxisLoop) -> tuple[list[Trace], list[Trace]]:
    """The magnitude and phase traces of one axis's loop, its gain crossover (circles) and phase crossover
    (square) marked."""
    label = f"{name} {loop.axis}: {loop.describe()}".lstrip()
    group = f"{name}-{loop.axis}"
    line = Style(colour, 1.4, dash)
    dot = Style(colour, marker="circle", size=5.0)
    mag = [Trace(label, loop.omega, loop.magnitude_db, line, group=group)]
    phase = [Trace(label, loop.omega, loop.phase_deg, line, legend=False, group=group)]
    if loop.gain_crossover is not None:
        hover = (f"{label}: gain crossover {loop.gain_crossover:.4g} rad/s",)
        mag.append(Trace(label, np.array([loop.gain_crossover]), np.array([0.0]), dot, "markers", legend=False,
                         group=group, hover=hover))
        phase.append(Trace(label, np.array([loop.gain_crossover]), np.array([loop.phase_at_gain_crossover]), dot,
                           "markers", legend=False, group=group, hover=hover))
    if loop.phase_crossover is not None:
        phase.append(Trace(label, np.array([loop.phase_crossover]), np.array([-180.0]),
                           Style(colour, marker="square", size=5.0), "markers", legend=False, group=group,
                           hover=(f"{label}: phase crossover {loop.phase_crossover:.4g} rad/s",)))
    return mag, phase


def bode(analyses: LoopAnalysis | Mapping[str, LoopAnalysis], title: str) -> Figure:
    """Bode plot of each axis's loop (magnitude in dB, phase in deg against rad/s), crossovers marked.

    The gain crossover (0 dB) of each axis is marked on both panels, the legend giving its phase margin;
    the phase crossover (-180 deg), if any, with its gain margin.
    """
    named = _named(analyses)
    mag: list[Trace] = []
    phase: list[Trace] = []
    for j, (name, analysis) in enumerate(named.items()):
        for i, loop in enumerate(analysis.axes):
            colour = series_colour(j if len(named) > 1 else i)
            m, p = _loop_traces(name, colour, AXIS_DASHES[i % len(AXIS_DASHES)], loop)
            mag += m
            phase += p
    omega = Axis("omega [rad/s]", "log")
    panels = (Panel(omega, Axis("|L(j omega)| [dB]"), tuple(mag), (Level(0.0, style=_ZERO),), height=2.5),
              Panel(omega, Axis("arg L(j omega) [deg]"), tuple(phase), (Level(-180.0, style=_ZERO),), height=2.5))
    return Figure(title, panels, width=8.0, share_x=True, legend_columns=1)


def _pole_text(poles: np.ndarray) -> tuple[str, ...]:
    """A label per pole: its value (and multiplicity) on the first of equal poles with Im >= 0, else ""."""
    rounded = np.round(poles, 6)
    seen: set[complex] = set()
    out = []
    for p in rounded:
        if p.imag < 0.0 or p in seen:
            out.append("")
            continue
        seen.add(p)
        n = int(np.sum(rounded == p))
        out.append(f"{p.real:.4g}" + (f" ± {p.imag:.4g}j" if p.imag > 0 else "") + (f" (×{n})" if n > 1 else ""))
    return tuple(out)


def _pole_hover(poles: np.ndarray, name: str) -> tuple[str, ...]:
    out = []
    for p in poles:
        wn = abs(p)
        damping = f"{-p.real / wn:.3f}" if wn > 0 else "-"
        out.append(f"{name} {p.real:.4g} {p.imag:+.4g}j: omega_n {wn:.4g} rad/s, damping {damping}".lstrip())
    return tuple(out)


def _real_axis(poles: np.ndarray) -> Axis:
    """Re s on a symmetric-log axis: linear over the slowest pole's decade around 0, logarithmic beyond
    (the poles span 0.3 to 1000 1/s)."""
    re = poles.real
    magnitudes = np.abs(re[np.abs(re) > 1e-9])
    lin = 10.0 ** math.floor(math.log10(magnitudes.min())) if magnitudes.size else 1.0
    left = -3.0 * float(np.abs(re[re < 0]).max()) if np.any(re < -1e-9) else -lin
    right = 3.0 * float(re.max()) if np.any(re > 1e-9) else lin
    return Axis("Re s [1/s]", "symlog", (left, right), linthresh=lin)


def poles(analyses: LoopAnalysis | Mapping[str, LoopAnalysis], title: str) -> Figure:
    """The closed-loop poles in the complex plane (1/s); with one analysis each labelled with its value and
    multiplicity, with several one colour per controller (hover gives natural frequency and damping)."""
    named = _named(analyses)
    traces = []
    for j, (name, analysis) in enumerate(named.items()):
        p = np.asarray(analysis.poles, dtype=complex)
        one = len(named) == 1
        style = Style(SIGNAL_COLOUR if one else series_colour(j), 1.6, marker="x", size=8.0)
        traces.append(Trace(name or "closed-loop pole", p.real, p.imag, style, "markers",
                            hover=_pole_hover(p, name), text=_pole_text(p) if one else None))
    every = np.concatenate([np.asarray(a.poles, dtype=complex) for a in named.values()])
    real_only = bool(np.all(np.abs(every.imag) < 1e-9))
    levels = (Level(0.0, style=Style("#000000", 0.8), vertical=True), Level(0.0, style=Style("#000000", 0.5)))
    panel = Panel(_real_axis(every), Axis("Im s [rad/s]", limits=(-1.0, 1.0) if real_only else None),
                  tuple(traces), levels, height=3.5)
    return Figure(title, (panel,), width=8.0)


def write_analysis_outputs(res: LoopAnalysis, out: Path, files: FigureFiles = DEFAULT_FILES) -> list[Path]:
    """``analysis_<controller>_<preset>`` (a stack's: ``analysis_<controller>_stack_<preset>``): .json (the
    analysis with its loops' curves, which the report reads back), .txt, and the Bode and pole figures, in
    ``out``."""
    from quadctl.figures.render_matplotlib import save  # matplotlib only where figures are drawn

    make_folder(out)
    stack = "" if res.stack is None else "_stack"
    stem = out / f"analysis_{res.controller}{stack}_{res.preset}"
    what = f"{res.controller.upper()}{'' if res.stack is None else ' stack'} ({res.preset}) at hover"
    json_path, txt_path = stem.with_name(stem.name + ".json"), stem.with_name(stem.name + ".txt")
    atomic_write_json(json_path, res.to_json(curves=True))
    atomic_write_text(txt_path, res.format() + "\n")
    return [
        json_path,
        txt_path,
        save(bode(res, f"Loops of {what}, broken at the plant input"), stem.with_name(stem.name + "_bode"), files),
        save(poles(res, f"Closed-loop poles of {what}"), stem.with_name(stem.name + "_poles"), files),
    ]


__all__ = ["AXIS_DASHES", "bode", "poles", "write_analysis_outputs"]
