"""The linear delay margin of a controller at hover, to set beside the simulated one a ``delay`` axis finds.

:func:`quadctl.analysis.analyse` breaks the attitude loop at one plant input at a time (the hover
linearisation of the plant, the controller's linear law) and gives each axis's phase margin PM at its gain
crossover omega_c (python-control). A pure delay tau adds a phase lag omega tau and leaves the gain alone,
so that axis loses stability at tau = PM / omega_c (PM in rad): the **linear delay margin**, the smallest
over the three axes. The simulators also hold each command over its step, about dt / 2 of delay the linear
loop does not see, so ``PM / omega_c - dt / 2`` is the delay a simulated flight can add.

The simulated margin differs by design: its delay acts on every input at once, the outer loop flies
around the attitude loop, the inputs saturate, and a flight fails at the envelope (a tilt or a distance)
well before it diverges, from a transient rather than from an unstable pole; a gap is expected, largest
for a controller whose loop nears saturation.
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
    PM / omega_c (s) and that less the hold's dt / 2 (s)."""

    controller: str
    axis: str
    phase_margin_deg: float
    crossover: float
    gain_margin: float
    delay_margin_s: float
    with_hold_s: float

    def to_json(self) -> dict[str, Any]:
        """The margin as results.json holds it (null for an infinite gain margin)."""
        return {"controller": self.controller, "axis": self.axis, "phase_margin_deg": self.phase_margin_deg,
                "crossover_rad_s": self.crossover,
                "gain_margin": self.gain_margin if math.isfinite(self.gain_margin) else None,
                "delay_margin_s": self.delay_margin_s, "with_hold_s": self.with_hold_s}


def linear_delay_margin(margins: Margins, controller: str) -> LinearDelayMargin:
    """The linear delay margin of ``controller`` with the study's gains on its design model, at its step dt;
    QuadctlError when it has no linear analysis (the MPC, no python-control, a law without a gain crossover)."""
    from quadctl.analysis import analyse
    from quadctl.controllers import make_controller

    c = margins.campaign
    ctrl = make_controller(controller, c.design, c.controllers[controller], c.vehicle.saturation)
    analysis = analyse(ctrl, c.settings.preset, c.vehicle.name, c.settings.dt)
    candidates = []
    for loop in analysis.axes:
        wc = loop.gain_crossover
        if wc is None or not math.isfinite(loop.phase_margin):
            continue
        candidates.append(LinearDelayMargin(controller, loop.axis, float(loop.phase_margin), float(wc),
                                            float(loop.gain_margin), max(0.0, math.radians(loop.phase_margin)) / wc,
                                            0.0))
    if not candidates:
        raise QuadctlError(f"{controller}: no axis loop has a gain crossover; no linear delay margin")
    best = min(candidates, key=lambda m: m.delay_margin_s)
    dt = analysis.sample_time or c.settings.dt
    return dataclasses.replace(best, with_hold_s=best.delay_margin_s - dt / 2.0)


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
