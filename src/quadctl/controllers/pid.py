"""PID attitude controller, eq. (27) and Table 2 (Section 2.2.1).

Three independent PIDs, one per axis: roll angle -> U2, pitch angle -> U3,
yaw angle -> U4. With the error e = ref - y (y the measured Euler angle and
y_eq = u_eq = 0 as in (27))::

    u = Kp e + Ki int(e) dt + D,     D = Kd N s / (s + N) [e]   (default)

which is MATLAB/Simulink's parallel PID form with a first-order derivative
filter of coefficient N (Table 2: Kp 0.56, Ki 0.28, Kd 0.23, N 49.74 1/s, the
same on every axis). Gains are in N/rad, N/(rad s), N s/rad for roll and
pitch and in N m/rad, ... for yaw, because the inputs U2, U3 are forces and
U4 a moment (eq. 18).

Discretisation at the call period dt (the controller runs at every call and
its output is held until the next one):

* derivative filter: the exact zero-order-hold equivalent. Writing
  Kd N s / (s + N) = Kd N (1 - N / (s + N)), the state z is e low-passed,
  z' = N (e - z), and D = Kd N (e - z). With e held over a period,
  z_{k+1} = exp(-N dt) z_k + (1 - exp(-N dt)) e_k, so the discrete step
  response equals the continuous one, Kd N exp(-N t), at every sample;
* integrator: forward Euler, I_{k+1} = I_k + dt e_k (the output at t_k uses
  I_k), Simulink's default for a discrete integrator.

Options (``PIDConfig``): what the derivative acts on (the filtered angle
error, as in Simulink, or the measured body rate unfiltered, reading y' in
(27) as the rate that the design model (26) identifies with the Euler rate);
the filter's initial state (zero, Simulink's default, which gives a
derivative kick at t = 0, or the first error, which gives none); and
anti-windup (none, as in the paper, or Simulink's clamping: the integrator
stops while the output is beyond a saturation bound and the error pushes it
further out).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadctl._compile import kernel
from quadctl.config import Tune, param, section
from quadctl.controllers.base import KernelController, sample_time_field
from quadctl.controllers.design_model import saturation_bounds
from quadctl.controllers.registry import register
from quadctl.errors import ConfigError
from quadctl.records import Vec3, as_vec3

#: Index of the "first call done" flag in the PID state (after I and z, 3 each).
_STARTED = 6


@section("pid")
class PIDConfig:
    """Gains and options of the PID attitude controller (Table 2, eq. 27).

    Tuples are per axis (roll -> U2, pitch -> U3, yaw -> U4).
    """

    kp: tuple[float, ...] = param(
        default=(0.56, 0.56, 0.56), unit="N/rad (N m/rad for yaw)", doc="proportional gains K_p^i", min=0.0, length=3,
        tune=Tune(1e-3, 50.0),
        per_vehicle="input",
    )
    ki: tuple[float, ...] = param(
        default=(0.28, 0.28, 0.28), unit="N/(rad s) (N m/(rad s) for yaw)", doc="integral gains K_i^i", min=0.0,
        length=3, tune=Tune(1e-4, 50.0),
        per_vehicle="input",
    )
    kd: tuple[float, ...] = param(
        default=(0.23, 0.23, 0.23), unit="N s/rad (N m s/rad for yaw)", doc="derivative gains K_d^i", min=0.0, length=3,
        tune=Tune(1e-4, 10.0),
        per_vehicle="input",
    )
    filter_coeff: float = param(
        default=49.74, unit="1/s", doc="derivative filter coefficient N: D = Kd N s/(s + N) on the error", gt=0.0,
        tune=Tune(1.0, 2000.0),
    )
    derivative: str = param(
        default="filtered_error", unit="-",
        doc="what the derivative term differentiates: 'filtered_error' (Kd N s/(s+N) on ref - angle, "
        "Simulink) or 'rate' (Kd (rate_ref - body rate), unfiltered; filter_coeff unused)",
        choices=("filtered_error", "rate"),
    )
    filter_init: str = param(
        default="zero", unit="-",
        doc="initial state of the derivative filter: 'zero' (Simulink default, derivative kick at t = 0) "
        "or 'error' (the first error, no kick)",
        choices=("zero", "error"),
    )
    anti_windup: str = param(
        default="none", unit="-",
        doc="integrator anti-windup: 'none' (the paper) or 'clamping' (Simulink's: hold the integrator while "
        "the output is saturated and the error has its sign; needs the saturation bounds)",
        choices=("none", "clamping"),
    )
    sample_time: float = sample_time_field()


class PIDParams(NamedTuple):
    """What :func:`pid_step` reads; per-axis tuples are (roll -> U2, pitch -> U3, yaw -> U4).

    Gains as in :class:`PIDConfig`; ``alpha`` = exp(-N dt) the filter's
    decay over one call period ``dt`` (s); the options as flags; ``lower``,
    ``upper`` the bounds of (U2, U3, U4) for the clamping anti-windup
    (+-inf without saturation).
    """

    kp: Vec3
    ki: Vec3
    kd: Vec3
    filter_coeff: float
    alpha: float
    dt: float
    rate_derivative: bool
    filter_from_error: bool
    clamping: bool
    lower: Vec3
    upper: Vec3


@kernel
def pid_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """One PID call, eq. (27): writes (U2, U3, U4) in N, N, N m into ``u_out``.

    ``params`` a :class:`PIDParams`; ``state`` = (I (3,) integrals of the
    error in rad s, z (3,) low-passed errors in rad, started flag).
    """
    p = params
    if state[_STARTED] == 0.0:
        if p.filter_from_error:
            for i in range(3):
                state[3 + i] = ref[i] - x[i]
        state[_STARTED] = 1.0
    for i in range(3):
        e = ref[i] - x[i]
        if p.rate_derivative:
            d = p.kd[i] * (ref[3 + i] - x[3 + i])
        else:
            d = p.kd[i] * p.filter_coeff * (e - state[3 + i])
            state[3 + i] = p.alpha * state[3 + i] + (1.0 - p.alpha) * e
        u = p.kp[i] * e + p.ki[i] * state[i] + d
        u_out[i] = u
        pushing_out = (u > p.upper[i] and e > 0.0) or (u < p.lower[i] and e < 0.0)
        if not (p.clamping and pushing_out):
            state[i] += p.dt * e


@register("pid")
class PID(KernelController):
    """Three independent PIDs on the Euler angles, eq. (27), Table 2 gains."""

    Config = PIDConfig
    _step = pid_step

    def _kernel_params(self, dt: float) -> PIDParams:
        """The gains, the filter decay over the period dt (s), the options and the bounds."""
        c: PIDConfig = self.config
        clamping = c.anti_windup == "clamping"
        if clamping and self.saturation is None:
            raise ConfigError(
                "pid.anti_windup = 'clamping' needs the input saturation bounds; "
                "build the controller with saturation=vehicle.saturation"
            )
        lower, upper = saturation_bounds(self.saturation)
        return PIDParams(
            kp=as_vec3(c.kp),
            ki=as_vec3(c.ki),
            kd=as_vec3(c.kd),
            filter_coeff=float(c.filter_coeff),
            alpha=math.exp(-c.filter_coeff * dt),
            dt=float(dt),
            rate_derivative=c.derivative == "rate",
            filter_from_error=c.filter_init == "error",
            clamping=clamping,
            lower=lower,
            upper=upper,
        )

    def _initial_state(self, dt: float) -> np.ndarray:  # noqa: ARG002  (KernelController's interface)
        """Zero integrals, zero filter states, not started: shape (7,)."""
        return np.zeros(_STARTED + 1)


__all__ = ["PID", "PIDConfig", "PIDParams", "pid_step"]
