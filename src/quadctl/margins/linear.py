"""The linear delay margin of a controller at hover, to set beside the simulated one a ``delay`` axis finds
(and the linear gain margins, beside a ``gain`` axis's).

:func:`quadctl.analysis.analyse` breaks the attitude loop at one plant input at a time (the hover
linearisation of the plant, the controller's linear law) and gives each axis's phase margin PM at its gain
crossover omega_c (python-control). A pure delay tau adds a phase lag omega tau and leaves the gain alone,
so that axis loses stability at tau = PM / omega_c (PM in rad): the **linear delay margin**, the smallest
over the three axes. The simulators also hold each command over its step, about dt / 2 of delay the linear
loop does not see, so ``PM / omega_c - dt / 2`` is the delay a simulated flight can add.

``sampled_s`` is the same margin of the loop as the simulators fly it: the law discretised at the step dt
and the plant with a zero-order hold at dt (``analyse`` of the law with ``sample_time = dt``), which counts
the hold and the law's own discretisation. The two agree for a static law (LQR: 7.531 ms against
PM / omega_c - dt / 2 = 7.532 ms at dt = 0.5 ms); the PID's derivative filter, whose state is the error held
over each step, gives the sampled derivative term (1 + N dt / 2) times the continuous gain, which moves its
yaw loop's crossover up and shortens its margin by about 4.4 dt beyond the hold (96.97 against 99.16 ms).
A law analysed in discrete time already (``sample_time > 0``) has its hold in its margin: ``with_hold_s``
and ``sampled_s`` are then its margin itself.

The **gain margin** of an axis loop (python-control's, the factor on the loop gain at its phase crossover; inf
without one) is the other number of the same analysis: ``smallest_gain_margin`` is the smallest over the three
loops, ``gain_axis`` the loop that has it; ``sampled_gain_margin`` the smallest of the loop sampled at dt (the
hold's and the law's discretisation's phase lag give a loop that has none in continuous time, as the paper's
laws on the hover plant, a phase crossover near the Nyquist frequency). A ``gain`` axis differs from it three
ways: it scales all four inputs at once (the thrust too, so the outer loop's gain as well), not one loop
broken at one input; the commands saturate before the effectiveness multiplies them, so a saturated loop's
gain does not grow with x (its rotors deliver x times the bound, its law asks for no more); and a flight fails
at the envelope, not where a loop loses stability.

At hover with a small perturbation the simulated margin agrees with these (docs/margins.md, "Linear and
simulated delay margins"; ``tests/integration/test_margins_delay.py``). Elsewhere it differs by design: its
delay acts on every input at once, the outer loop flies around the attitude loop, the inputs saturate, and
a flight fails at the envelope (a tilt or a distance), not when its loop loses stability: past the linear
margin an attitude loop whose inputs saturate settles into a bounded oscillation and flies on, so a search
with an envelope criterion finds a larger margin, the more so the sooner the loop saturates.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from quadctl.errors import QuadctlError
from quadctl.margins.config import Margins


@dataclass(frozen=True)
class LinearDelayMargin:
    """One controller's linear delay margin: the axis loop that sets it (roll, pitch or yaw), its phase margin
    (deg) at its gain crossover (rad/s), its gain margin (a factor, inf without a phase crossover), the margin
    PM / omega_c (s), that less the hold's dt / 2 (s, the margin itself for a law analysed in discrete time),
    and the smallest margin of the loop sampled at the step dt (s; None where the law cannot be sampled so)."""

    controller: str
    axis: str
    phase_margin_deg: float
    crossover: float
    gain_margin: float
    delay_margin_s: float
    with_hold_s: float
    sampled_s: float | None = None
    gain_axis: str = ""
    smallest_gain_margin: float = math.inf
    sampled_gain_margin: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The margin as results.json holds it (null for an infinite gain margin)."""
        return {"controller": self.controller, "axis": self.axis, "phase_margin_deg": self.phase_margin_deg,
                "crossover_rad_s": self.crossover,
                "gain_margin": self.gain_margin if math.isfinite(self.gain_margin) else None,
                "delay_margin_s": self.delay_margin_s, "with_hold_s": self.with_hold_s, "sampled_s": self.sampled_s,
                "gain_axis": self.gain_axis,
                "smallest_gain_margin": _finite(self.smallest_gain_margin),
                "sampled_gain_margin": None if self.sampled_gain_margin is None
                else _finite(self.sampled_gain_margin)}


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _smallest_gain(analysis: Any) -> tuple[float, str]:
    """The smallest gain margin over the axis loops of ``analysis`` and its loop (inf, '': none finite)."""
    gains = [(float(loop.gain_margin), loop.axis) for loop in analysis.axes if not math.isnan(loop.gain_margin)]
    gm, axis = min(gains, default=(math.inf, ""))
    return gm, axis if math.isfinite(gm) else ""


def _margins_of(analysis: Any, controller: str) -> list[LinearDelayMargin]:
    """Each axis loop of ``analysis`` with a gain crossover and a finite phase margin, as a margin (no hold)."""
    found = []
    for loop in analysis.axes:
        wc = loop.gain_crossover
        if wc is None or not math.isfinite(loop.phase_margin):
            continue
        found.append(LinearDelayMargin(controller, loop.axis, float(loop.phase_margin), float(wc),
                                       float(loop.gain_margin), max(0.0, math.radians(loop.phase_margin)) / wc, 0.0))
    return found


def _sampled_margin(margins: Margins, controller: str) -> tuple[float | None, float | None]:
    """The smallest PM / omega_c of the loop sampled at the study's step (the law with ``sample_time = dt``),
    and its smallest gain margin; None where the law has no such analysis (no compiled step, no sample_time,
    no gain crossover)."""
    from quadctl.analysis import analyse
    from quadctl.controllers import make_controller

    c = margins.campaign
    dt = c.settings.dt
    try:
        ctrl = make_controller(controller, c.design, {**c.controllers[controller], "sample_time": dt},
                               c.vehicle.saturation)
        analysis = analyse(ctrl, c.settings.preset, c.vehicle.name, dt)
    except QuadctlError:
        return None, None
    found = _margins_of(analysis, controller)
    return min((m.delay_margin_s for m in found), default=None), _smallest_gain(analysis)[0]


def linear_delay_margin(margins: Margins, controller: str) -> LinearDelayMargin:
    """The linear delay margin of ``controller`` with the study's gains on its design model, at its step dt;
    QuadctlError when it has no linear analysis (the MPC, no python-control, a law without a gain crossover)."""
    from quadctl.analysis import analyse
    from quadctl.controllers import make_controller

    c = margins.campaign
    ctrl = make_controller(controller, c.design, c.controllers[controller], c.vehicle.saturation)
    analysis = analyse(ctrl, c.settings.preset, c.vehicle.name, c.settings.dt)
    candidates = _margins_of(analysis, controller)
    if not candidates:
        raise QuadctlError(f"{controller}: no axis loop has a gain crossover; no linear delay margin")
    best = min(candidates, key=lambda m: m.delay_margin_s)
    gm, gm_axis = _smallest_gain(analysis)
    best = dataclasses.replace(best, gain_axis=gm_axis, smallest_gain_margin=gm)
    if analysis.sample_time is not None:  # a discrete loop: its hold is in its phase already
        return dataclasses.replace(best, with_hold_s=best.delay_margin_s, sampled_s=best.delay_margin_s,
                                   sampled_gain_margin=gm)
    sampled_s, sampled_gm = _sampled_margin(margins, controller)
    return dataclasses.replace(best, with_hold_s=best.delay_margin_s - c.settings.dt / 2.0, sampled_s=sampled_s,
                               sampled_gain_margin=sampled_gm)


def linear_delay_margins(margins: Margins) -> tuple[dict[str, LinearDelayMargin], list[str]]:
    """Every controller's linear delay margin that can be had, and a note for each that cannot (why)."""
    found: dict[str, LinearDelayMargin] = {}
    notes: list[str] = []
    for controller in margins.controllers:
        try:
            found[controller] = linear_delay_margin(margins, controller)
        except QuadctlError as exc:
            notes.append(f"{controller}: no linear delay margin ({exc})")
    return found, notes


__all__ = ["LinearDelayMargin", "linear_delay_margin", "linear_delay_margins"]
