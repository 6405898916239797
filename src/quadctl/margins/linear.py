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

**The whole stack, every input at once.** The axes scale or delay all four inputs together, through the
outer loop (or a stack's own position part) as well. :func:`stack_margins` takes the whole stack as the
flights fly it (:func:`quadctl.analysis.stack_step`, its one-step map at dt) in closed loop with the plant:

* ``stack_delay_margin_s``: the stack linearised at hover (:func:`quadctl.analysis.linear_stack`), the plant
  with a zero-order hold at dt, all four commands N steps late (a shift register): the largest N dt at which
  the sampled loop's spectral radius is below 1 (beyond the one step the loop already has). A delay leaves
  the equilibrium where it was.
* ``stack_gain_margin``: the smallest k > 1 at which the loop with every input k times as effective (the
  plant of :func:`quadctl.margins.config.with_gain`) loses stability, linearised at **its own** equilibrium:
  the plant's RK4 step at dt and the stack's step as one map, its fixed point found by Newton's method from
  hover, its Jacobian by central differences. The equilibrium moves with k: the rotors hold the vehicle
  with U1 = m g / k, and the paper's outer loop, whose dynamic inversion divides the commanded acceleration
  by the commanded thrust, then turns a velocity error into an angle k times as large. A loop broken at one
  input at the design's hover cannot see that: for the corrected PID it gives 47.7 where the whole stack
  fails at 10.4 (docs/margins.md).

Where the simulated margin at hover with a small perturbation meets these, what is left of a gap on a
trajectory is what no linearisation at an equilibrium has: the saturation and the large-signal transient of a
flight (a gained plant starts k m g of thrust away from its trim, the helix from rest; docs/margins.md).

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

import numpy as np

from quadctl.errors import QuadctlError
from quadctl.margins.config import Margins
from quadctl.plants.ladder import PLANT_NAMES


@dataclass(frozen=True)
class LinearDelayMargin:
    """One controller's linear delay margin: the axis loop that sets it (roll, pitch or yaw), its phase margin
    (deg) at its gain crossover (rad/s), its gain margin (a factor, inf without a phase crossover), the margin
    PM / omega_c (s), that less the hold's dt / 2 (s, the margin itself for a law analysed in discrete time),
    and the smallest margin of the loop sampled at the step dt (s; None where the law cannot be sampled so);
    the gain margin of the loop broken at one input (the smallest, its loop, and sampled at dt); and the whole
    stack's all-input margins (:func:`stack_margins`; None where the stack has no linearisation)."""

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
    stack_gain_margin: float | None = None
    stack_delay_margin_s: float | None = None
    stack_stable: bool | None = None

    def to_json(self) -> dict[str, Any]:
        """The margin as results.json holds it (null for an infinite gain margin)."""
        return {"controller": self.controller, "axis": self.axis, "phase_margin_deg": self.phase_margin_deg,
                "crossover_rad_s": self.crossover,
                "gain_margin": self.gain_margin if math.isfinite(self.gain_margin) else None,
                "delay_margin_s": self.delay_margin_s, "with_hold_s": self.with_hold_s, "sampled_s": self.sampled_s,
                "gain_axis": self.gain_axis,
                "smallest_gain_margin": _finite(self.smallest_gain_margin),
                "sampled_gain_margin": None if self.sampled_gain_margin is None
                else _finite(self.sampled_gain_margin),
                "stack_gain_margin": None if self.stack_gain_margin is None else _finite(self.stack_gain_margin),
                "stack_delay_margin_s": self.stack_delay_margin_s, "stack_stable": self.stack_stable}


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


#: The largest input gain :func:`stack_margins` looks at (a margin beyond it is reported as inf).
STACK_GAIN_LIMIT = 1e3

#: The longest delay :func:`stack_margins` looks at, in s (a margin beyond it is reported as None).
STACK_DELAY_LIMIT_S = 1.0


def _spectral_radius(m: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(m)).max())


def _stack_of(margins: Margins, controller: str) -> tuple[Any, Any]:
    """(the attitude law, its reference loop): ``controller``'s stack as the study's flights build it."""
    from quadctl.controllers import make_controller
    from quadctl.outer_loop import outer_loop_for

    c = margins.campaign
    ctrl = make_controller(controller, c.design, c.controllers[controller], c.vehicle.saturation)
    return ctrl, outer_loop_for(ctrl, c.design, margins.outer_loops.get(controller, c.outer_loop))


def _sampled_stack(margins: Margins, ctrl: Any, loop: Any) -> tuple[np.ndarray, np.ndarray, Any]:
    """(Phi, Gamma, law) of the stack ``ctrl`` under ``loop`` at hover, sampled at the study's step dt: the
    regulated plant states with a zero-order hold, and the stack's one-step law on e = -x restricted to them
    (:func:`quadctl.analysis.linear_stack`). ConfigError (a QuadctlError) where it cannot be had."""
    from scipy.linalg import expm

    from quadctl.analysis import LinearLaw, linear_stack

    c = margins.campaign
    dt = c.settings.dt
    stack = linear_stack(ctrl, loop, dt, c.settings.rate_reference)
    keep = [j for j in range(12) if j not in stack.unregulated]
    n = len(keep)
    block = np.zeros((n + 4, n + 4))
    block[:n, :n], block[:n, n:] = stack.a[np.ix_(keep, keep)], stack.b[keep]
    hold = expm(block * dt)
    law = stack.sampled
    return hold[:n, :n], hold[:n, n:], LinearLaw(law.a, law.b[:, keep], law.c, law.d[:, keep])


def _stack_loop(phi: np.ndarray, gamma: np.ndarray, law: Any, gain: float, delay: int) -> np.ndarray:
    """The sampled closed loop on (x, the law's state, the ``delay`` commands in flight) with the four inputs
    multiplied by ``gain`` and applied ``delay`` steps after they are computed."""
    n, nz, nu = phi.shape[0], law.a.shape[0], gamma.shape[1]
    size = n + nz + nu * delay
    m = np.zeros((size, size))
    m[n:n + nz, :n], m[n:n + nz, n:n + nz] = -law.b, law.a
    if delay == 0:
        m[:n, :n], m[:n, n:n + nz] = phi - gain * gamma @ law.d, gain * gamma @ law.c
        return m
    w = n + nz  # the shift register: w_1 <- the command computed now, w_i <- w_(i-1), w_N applied
    m[:n, :n], m[:n, size - nu:] = phi, gain * gamma
    m[w:w + nu, :n], m[w:w + nu, n:n + nz] = -law.d, law.c
    for i in range(1, delay):
        m[w + i * nu:w + (i + 1) * nu, w + (i - 1) * nu:w + i * nu] = np.eye(nu)
    return m


#: Newton iterations :func:`_trimmed_radius` allows to find a closed loop's equilibrium.
TRIM_ITERATIONS = 30


def _trimmed_radius(margins: Margins, one_step: Any, z0: np.ndarray, gain: float) -> float:
    """The spectral radius of the whole sampled closed loop (the stack's one-step map ``one_step`` from its state
    ``z0``, :func:`quadctl.analysis.stack_step`, and the plant's RK4 step at dt) with every input ``gain`` times
    as effective, linearised at its own equilibrium (module docstring):
    Newton's method on F(w) = w from hover, the Jacobian by central differences, the plant states that
    nothing reads (a velocity loop's positions, eigenvalue 1) left out. inf where no equilibrium is found."""
    from quadctl.analysis import SETTLE_CALLS
    from quadctl.disturbances import Disturbances
    from quadctl.margins.config import with_gain
    from quadctl.model import derivatives

    c = margins.campaign
    dt = c.settings.dt
    plant = with_gain(Disturbances(), c.design, gain)[1]

    def f(w: np.ndarray) -> np.ndarray:
        x, z = w[:12], w[12:]
        z_next, u = one_step(z, x)
        k1 = derivatives(x, u, plant)
        k2 = derivatives(x + 0.5 * dt * k1, u, plant)
        k3 = derivatives(x + 0.5 * dt * k2, u, plant)
        k4 = derivatives(x + dt * k3, u, plant)
        return np.concatenate([x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), z_next])

    def jac(w: np.ndarray) -> np.ndarray:
        j = np.zeros((w.size, w.size))
        for i in range(w.size):
            h = 1e-6 * max(1.0, abs(w[i]))
            d = np.zeros(w.size)
            d[i] = h
            j[:, i] = (f(w + d) - f(w - d)) / (2.0 * h)
        return j

    z = z0
    for _ in range(SETTLE_CALLS):  # past its first call (a flag, a filter's start), as the linear analysis
        z = one_step(z, np.zeros(12))[0]
    w = np.concatenate([np.zeros(12), z])
    for _ in range(TRIM_ITERATIONS):
        r = f(w) - w
        if np.abs(r).max() <= 1e-12 * max(1.0, np.abs(w).max()):
            break
        w = w + np.linalg.lstsq(jac(w) - np.eye(w.size), -r, rcond=None)[0]
    else:
        return math.inf
    j = jac(w)
    free = [i for i in range(12) if abs(j[i, i] - 1.0) <= 1e-9 and np.abs(np.delete(j[:, i], i)).max() <= 1e-9]
    keep = [i for i in range(w.size) if i not in free]
    return _spectral_radius(j[np.ix_(keep, keep)])


def stack_margins(margins: Margins, controller: str) -> tuple[bool, float, float | None]:
    """(stable, gain, delay): whether the whole stack's sampled loop is stable at hover, and its all-input margins
    there (module docstring, "The whole stack"). The gain is the smallest k > 1 at which the closed loop with
    every input k times as effective, at its own equilibrium (:func:`_trimmed_radius`), reaches a spectral
    radius of 1 (to 1e-3 relative; inf beyond :data:`STACK_GAIN_LIMIT`); the delay the largest N dt at which
    the loop with all four inputs N steps late is still inside it (found by doubling N, then bisection; None
    beyond :data:`STACK_DELAY_LIMIT_S`). A loop already outside at k = 1 is not stable, its margins 1 and 0.
    QuadctlError where the stack has no linearisation (the MPC, a multirate stack)."""
    from quadctl.analysis import stack_step

    ctrl, loop = _stack_of(margins, controller)
    phi, gamma, law = _sampled_stack(margins, ctrl, loop)
    dt = margins.campaign.settings.dt

    def unstable(delay: int) -> bool:
        return _spectral_radius(_stack_loop(phi, gamma, law, 1.0, delay)) >= 1.0

    if unstable(0):
        return False, 1.0, 0.0
    one_step, z0 = stack_step(ctrl, loop, dt, margins.campaign.settings.rate_reference)

    def unstable_at(gain: float) -> bool:
        return _trimmed_radius(margins, one_step, z0, gain) >= 1.0

    ks = np.geomspace(1.0, STACK_GAIN_LIMIT, 61)[1:]
    first = next((i for i, k in enumerate(ks) if unstable_at(float(k))), None)
    gain = math.inf
    if first is not None:
        lo, hi = (1.0 if first == 0 else float(ks[first - 1])), float(ks[first])
        while hi - lo > 1e-3 * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if unstable_at(mid) else (mid, hi)
        gain = hi
    limit = int(STACK_DELAY_LIMIT_S / dt)
    stable, late = 0, 1
    while late <= limit and not unstable(late):
        stable, late = late, 2 * late
    if late > limit:
        return True, gain, None
    while late - stable > 1:
        mid = (stable + late) // 2
        stable, late = (stable, mid) if unstable(mid) else (mid, late)
    return True, gain, stable * dt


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
    try:
        stack_stable, stack_gain, stack_delay = stack_margins(margins, controller)
    except QuadctlError:
        stack_stable, stack_gain, stack_delay = None, None, None
    best = dataclasses.replace(best, gain_axis=gm_axis, smallest_gain_margin=gm, stack_gain_margin=stack_gain,
                               stack_delay_margin_s=stack_delay, stack_stable=stack_stable)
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
    plant = margins.settings.plant
    if found and plant != PLANT_NAMES[0]:
        notes.append(f"the linear margins are the paper's model's (the hover linearisation of rung 1, the design "
                     f"model); the searched margins fly margins.plant = {plant!r}")
    return found, notes


__all__ = ["STACK_DELAY_LIMIT_S", "STACK_GAIN_LIMIT", "TRIM_ITERATIONS", "LinearDelayMargin", "linear_delay_margin",
           "linear_delay_margins", "stack_margins"]
