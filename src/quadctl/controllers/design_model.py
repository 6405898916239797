"""The design model (32)-(35) that the model-based attitude controllers (FL, SMC) cancel.

Sections 2.2.3-2.2.4 design on the rotational dynamics (12)-(14) with the
Euler rates taken equal to the body rates, x = (phi, theta, psi, p, q, r)::

    x_{i+3}' = -c_i(x, f) + (L_i / I_i) u_i,    L_i = L (roll, pitch), 1 (yaw)

The terms c_i are the plant's own rotational dynamics at zero input,
c_i = -(p', q', r')_i of :func:`quadctl.model.rotational_dynamics` with
u = 0: one definition of the physics, the plant's, read with the
controller's choice of the gyroscopic signs. The gyroscopic f(u) of eq. (19)
depends on u itself; the controllers use the command they output at their
previous call, clipped to the saturation bounds when they know them (what the
plant received), with U1 = m g as in Section 3.1 (``gyro_feedback =
"previous"``), or leave it out (``"zero"``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.config import param
from quadctl.controllers.base import KernelController
from quadctl.mixer import gyro_rotor_speed
from quadctl.model import rotational_dynamics
from quadctl.params import GYRO_READINGS, ModelParams, Saturation
from quadctl.records import Vec3, as_floats

#: Readings of the gyroscopic signs a controller's design model may take: the plant's, or one of GYRO_READINGS.
GYRO_SIGN_CHOICES: tuple[str, ...] = ("model", *GYRO_READINGS)
#: The choices of ``gyro_feedback``: f(u) from the previous command, or zero.
GYRO_FEEDBACKS: tuple[str, ...] = ("previous", "zero")


def gyro_feedback_field() -> Any:
    """The ``gyro_feedback`` config field of a controller that cancels the design model."""
    return param(
        default="previous", unit="-",
        doc="f(u) of eq. (19) in the cancellation: 'previous' (the previous command, saturated, U1 = m g) or 'zero'",
        choices=GYRO_FEEDBACKS,
    )


def gyro_sign_field() -> Any:
    """The ``gyro_sign`` config field of a controller that cancels the design model."""
    return param(
        default="model", unit="-",
        doc="reading of the gyroscopic terms in the design model: 'model' (the plant parameters'), "
        "'printed' (eq. 34), 'vector' (eqs. 5-6) or 'reaction' (see quadctl.params.GYRO_READINGS)",
        choices=GYRO_SIGN_CHOICES,
    )


class DesignModel(NamedTuple):
    """The design model as a compiled controller step reads it.

    ``prm`` the vehicle's parameters with the controller's reading of the
    gyroscopic signs; ``use_gyro`` whether f(u) enters the cancellation;
    ``lower``, ``upper`` the bounds of (U2, U3, U4) the previous command is
    clipped to (N, N, N m; +-inf when the controller is not given them).
    """

    prm: ModelParams
    use_gyro: bool
    lower: Vec3
    upper: Vec3


def saturation_bounds(saturation: Saturation | None) -> tuple[Vec3, Vec3]:
    """Bounds of (U2, U3, U4); +-inf when the controller is not given them."""
    if saturation is None:
        return (-np.inf,) * 3, (np.inf,) * 3  # type: ignore[return-value]
    return as_floats(saturation.lower[1:]), as_floats(saturation.upper[1:])  # type: ignore[return-value]


def design_model(prm: ModelParams, gyro_sign: str, gyro_feedback: str, saturation: Saturation | None) -> DesignModel:
    """The :class:`DesignModel` of a controller: ``gyro_sign`` of :data:`GYRO_SIGN_CHOICES`, ``gyro_feedback``
    of :data:`GYRO_FEEDBACKS`."""
    p_sign, q_sign = (prm.gyro_p_sign, prm.gyro_q_sign) if gyro_sign == "model" else GYRO_READINGS[gyro_sign]
    lower, upper = saturation_bounds(saturation)
    signed = prm._replace(gyro_p_sign=float(p_sign), gyro_q_sign=float(q_sign))
    return DesignModel(ModelParams(*as_floats(signed)), gyro_feedback == "previous", lower, upper)


@register_jitable
def held_gyro_speed(u_prev, model):  # noqa: ANN001, ANN201
    """f(u) of eq. (19), rad/s, at the previous command u_prev (3,) clipped, U1 = m g; 0 unless ``use_gyro``."""
    if not model.use_gyro:
        return 0.0
    prm = model.prm
    u2 = min(max(u_prev[0], model.lower[0]), model.upper[0])
    u3 = min(max(u_prev[1], model.lower[1]), model.upper[1])
    u4 = min(max(u_prev[2], model.lower[2]), model.upper[2])
    return gyro_rotor_speed(prm.mass * prm.gravity, u2, u3, u4, prm)


@register_jitable
def cancellation_terms(x, u_prev, model):  # noqa: ANN001, ANN201
    """(c_1, c_2, c_3) in rad/s^2, the terms in the brackets of (36)-(38) and (45)-(47).

    c_i = -(p', q', r')_i of the plant's rotational dynamics (12)-(14) at zero
    input, rates x[3:6], and f = :func:`held_gyro_speed` of ``u_prev``.
    """
    omega_r = held_gyro_speed(u_prev, model)
    pd, qd, rd = rotational_dynamics(x[3], x[4], x[5], 0.0, 0.0, 0.0, omega_r, model.prm)
    return -pd, -qd, -rd


@register_jitable
def remember_command(u_out, state):  # noqa: ANN001, ANN201
    """Keep the command (3,) just given as the state: the 'previous command' of the next call's f(u)."""
    for i in range(3):
        state[i] = u_out[i]


@register_jitable
def input_scale(model, i):  # noqa: ANN001, ANN201
    """I_i / L_i of axis i (kg m for roll and pitch, kg m^2 for yaw): u_i = (I_i / L_i) x_{i+3}'."""
    prm = model.prm
    if i == 0:
        return prm.Ix / prm.arm_length
    if i == 1:
        return prm.Iy / prm.arm_length
    return prm.Iz


class DesignModelController(KernelController):
    """A compiled controller that cancels the design model (FL, SMC): its state is the previous command.

    The config has ``gyro_sign`` and ``gyro_feedback`` (:func:`gyro_sign_field`, :func:`gyro_feedback_field`)
    and ``step_params(model)``, the record its step reads given the :class:`DesignModel`.
    """

    def design_model(self) -> DesignModel:
        """The design model of this controller's vehicle, config and saturation."""
        return design_model(self.prm, self.config.gyro_sign, self.config.gyro_feedback, self.saturation)

    def _kernel_params(self, dt: float) -> Any:
        """The config's step record on :meth:`design_model`."""
        return self.config.step_params(self.design_model())

    def _initial_state(self, dt: float) -> np.ndarray:
        """The previous command, zero before the first call: shape (3,)."""
        return np.zeros(3)


__all__ = [
    "GYRO_FEEDBACKS",
    "GYRO_SIGN_CHOICES",
    "DesignModel",
    "DesignModelController",
    "cancellation_terms",
    "design_model",
    "gyro_feedback_field",
    "gyro_sign_field",
    "held_gyro_speed",
    "input_scale",
    "remember_command",
    "saturation_bounds",
]
