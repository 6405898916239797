"""Sliding-mode attitude controller, eqs. (43)-(51) and Table 2 (Section 2.2.4).

On the design model (32)-(35) (Euler rates = body rates), per axis i with
the sliding variable of eq. (44)

    s_i = (x_{i+3,ref} - x_{i+3}) + beta_i (x_{i,ref} - x_i)          (rad/s)

the command is u_i = u_c^i + u_d^i (43). The continuous part (45)-(47),

    u_c^i = (I_i / L_i) [ c_i(x, f) + x'_{i+3,ref} + beta_i (x_{i+3,ref} - x_{i+3}) ],

(c_i the terms that cancel the design model's nonlinearity, shared with
:mod:`quadctl.controllers.fl`; L_i = L for roll and pitch, 1 for yaw) makes
s_i' = 0 (when the rate reference is the derivative of the angle reference,
as it is for a constant one); the discontinuous part (44), with sign(s) smoothed to
s / sqrt(s^2 + a), drives s_i to zero, after which the angle error decays as
exp(-beta_i t). The rate-reference derivative x'_{i+3,ref} is ref[6:9].

The units of K_d are not stated. ``k_d_placement`` chooses:

* ``"outside"`` (default, eq. 43 as printed): u_d^i = K_di sat(s_i) is added
  to the input, K_d in N (N m for yaw); with the rate error
  e'_i = x_{i+3,ref} - x_{i+3} the closed loop is
  x_{i+3}' = x'_{i+3,ref} + beta_i e'_i + (L_i / I_i) K_di sat(s_i);
* ``"inside"`` (the closed loop (49)-(51) as printed): K_d is an angular
  acceleration (rad/s^2) inside the bracket, u_d^i = (I_i / L_i) K_di sat(s_i),
  and x_{i+3}' = x'_{i+3,ref} + beta_i e'_i + K_di sat(s_i).

(49)-(51) as printed write the sliding variable with the rate error twice
(x_{4ref} - x_4 + beta (x_{4ref} - x_4)); this module follows eq. (44),
rate error + beta * angle error, without which the angles would have no
feedback. The gyroscopic f(u) is handled as in FL: the previous command,
saturated, with U1 = m g (``gyro_feedback = "previous"``) or zero.

With Table 2's K_d neither reading is fast from the state of Section 3.1:
s(0) = -10 - 20 * 0.349 = -17.0 rad/s (roll), and the reaching law
s' = -K sat(s) needs |s(0)| / K = 2.2 s with K = K_d L / I_x = 7.7 rad/s^2
(outside) or 85 s with K = 0.2 rad/s^2 (inside); meanwhile s is held and the
angle error approaches s / beta (about 50 deg).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import kernel
from quadctl.config import Tune, param, section
from quadctl.controllers import design_model as dm
from quadctl.controllers.base import sample_time_field
from quadctl.controllers.registry import register
from quadctl.records import Vec3, as_vec3


@section("smc")
class SMCConfig:
    """Gains and options of the sliding-mode controller (Table 2, eqs. 43-47)."""

    k_d: tuple[float, ...] = param(
        default=(0.2, 0.2, 0.05), unit="N (N m for yaw) outside; rad/s^2 inside",
        doc="K_di of eq. (44), per axis (roll, pitch, yaw); unit set by k_d_placement: the reaching gain", min=0.0,
        length=3, tune=Tune(1e-3, 1e3),
        per_vehicle="input", per_vehicle_unless=("k_d_placement", "inside"),
    )
    beta: tuple[float, ...] = param(
        default=(20.0, 20.0, 5.0), unit="1/s", doc="beta_i of the sliding variable, eq. (44): the surface slope",
        gt=0.0, length=3, tune=Tune(0.1, 1e3),
    )
    a: float = param(
        default=0.1, unit="rad^2/s^2", doc="smoothing of sign(s) ~ s / sqrt(s^2 + a), eq. (44): the boundary layer",
        gt=0.0, tune=Tune(1e-4, 1e3),
    )
    k_d_placement: str = param(
        default="outside", unit="-",
        doc="where K_d sat(s) enters: 'outside' (added to u, a force / moment, eq. 43) or 'inside' "
        "(an angular acceleration in the bracket, scaled by I/L, as the closed loop (49)-(51))",
        choices=("outside", "inside"),
    )
    gyro_feedback: str = dm.gyro_feedback_field()
    gyro_sign: str = dm.gyro_sign_field()
    sample_time: float = sample_time_field()

    def step_params(self, model: dm.DesignModel) -> SMCParams:
        """What :func:`smc_step` reads: ``model`` and the gains of eqs. (43)-(47)."""
        inside = self.k_d_placement == "inside"
        return SMCParams(model, as_vec3(self.beta), as_vec3(self.k_d), inside, float(self.a))


class SMCParams(NamedTuple):
    """What :func:`smc_step` reads: the design model and the gains of eqs. (43)-(47).

    ``beta`` (1/s) and ``k_d`` (N, N m for yaw, or rad/s^2 with
    ``k_d_inside``) per axis; ``a`` (rad^2/s^2) the smoothing of sign(s).
    """

    model: dm.DesignModel
    beta: Vec3
    k_d: Vec3
    k_d_inside: bool
    a: float


@register_jitable
def smoothed_sign(s: float, a: float) -> float:
    """sign(s) smoothed to s / sqrt(s^2 + a), the sat(s) of eq. (44); ``a`` (rad^2/s^2) the boundary layer."""
    return s / np.sqrt(s * s + a)


@kernel
def smc_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """One SMC call, eqs. (43)-(47): (U2, U3, U4) in N, N, N m into ``u_out``.

    ``params`` an :class:`SMCParams`; ``state`` = the previous command (3,).
    """
    c = dm.cancellation_terms(x, state, params.model)
    for i in range(3):
        scale = dm.input_scale(params.model, i)
        rate_err = ref[3 + i] - x[3 + i]
        s = rate_err + params.beta[i] * (ref[i] - x[i])
        smooth = smoothed_sign(s, params.a)
        u_c = scale * (c[i] + ref[6 + i] + params.beta[i] * rate_err)
        u_d = params.k_d[i] * smooth * (scale if params.k_d_inside else 1.0)
        u_out[i] = u_c + u_d
    dm.remember_command(u_out, state)


@register("smc")
class SMC(dm.DesignModelController):
    """Sliding-mode control on the design model (32)-(35), eqs. (43)-(47).

    K_d sat(s_i) drives the sliding variable s_i of eq. (44) to zero; on the surface the angle error decays
    as exp(-beta_i t).
    """

    Config = SMCConfig
    _step = smc_step


__all__ = ["SMC", "SMCConfig", "SMCParams", "smc_step", "smoothed_sign"]
