"""Rotor dynamics and faults between the saturated command and the plant (issue 5).

The paper's rotors are ideal: the plant receives the saturated inputs
u = (U1, U2, U3, U4) themselves. :class:`quadctl.disturbances.Motors` replaces
that by a model of the four rotors, applied once per simulation step of
length dt (s):

1. **Allocation.** The flight controller turns the command u into rotor-speed
   commands through the inverse of the mixer of eq. (18) with the *design*
   coefficients b, d (what the controller knows)::

       s = M_bd^-1 u   (:func:`quadctl.mixer.rotor_speeds_squared`, rad^2/s^2)
       w_cmd,i = min(sqrt(max(s_i, w_min^2)), w_max)

   A negative squared speed (u not realisable by rotors that only push) is
   raised to w_min^2, and the speeds are limited to [w_min, w_max] in rad/s
   (``w_max = 0`` means no upper limit).
2. **Lag.** Each rotor speed follows its command through a first-order lag
   w' = (w_cmd - w) / tau, integrated exactly for a command held over the
   step (zero-order hold)::

       w_{k+1} = w_k + alpha (w_cmd,k - w_k),   alpha = 1 - exp(-dt / tau)

   so a speed step reaches 1 - e^-1 = 63.2 % of its size after tau seconds
   whatever dt; ``tau = 0`` gives alpha = 1 (no lag). The plant receives the
   speeds at the end of the update, w_{k+1}: the lag adds no extra step of
   delay, and tau -> 0 tends continuously to the ideal rotor. (A first-order
   rotor-speed response is the usual reduced model of a small quadrotor's
   motor and propeller, e.g. S. Bouabdallah, "Design and control of
   quadrotors with application to autonomous flying", PhD thesis, EPFL, 2007.)
3. **Realisation.** The plant receives u = M_bd(b_i, d_i) w^2 of eq. (18)
   with the *plant's* coefficients, rotor by rotor (on the '+' layout; the X
   layout's rows are those of :mod:`quadctl.mixer`)::

       U1 = sum_i b_i w_i^2,   U2 = b_2 w_2^2 - b_4 w_4^2,   U3 = b_1 w_1^2 - b_3 w_3^2,
       U4 = d_1 w_1^2 - d_2 w_2^2 + d_3 w_3^2 - d_4 w_4^2

   where b_i = b and d_i = d, except that from ``failure_time`` on the failed
   rotor has b_i = e b and d_i = e d (loss of effectiveness e in [0, 1]: its
   thrust and drag torque are scaled by e, as in the actuator-fault models of
   the fault-tolerant control literature, e.g. Y. Zhang, A. Chamseddine,
   "Fault tolerant flight control techniques with application to a quadrotor
   UAV testbed", in Automatic Flight Control Systems, InTech, 2012, where a
   loss of effectiveness multiplies the rotor's force by a factor in [0, 1]).

The rotors start at the speeds that realise the hover command (m g, 0, 0, 0)
of the design model, saturated, like the vehicle that hovers at t = 0. The
gyroscopic term of the plant keeps eq. (19)'s f(u), evaluated on the realised
u with the plant's coefficients.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba.extending import register_jitable

from quadctl.disturbances import Motors
from quadctl.mixer import mixed_inputs, rotor_speeds_squared


class MotorParams(NamedTuple):
    """The rotor model as the compiled loop reads it; build it with :func:`motor_params`.

    ``active`` False skips the whole block (ideal rotors, the paper's).
    ``alpha`` = 1 - exp(-dt / tau) (1 for tau = 0); speeds in rad/s
    (``w_max`` = inf when unlimited); ``failed`` the 0-based index of the
    rotor that loses effectiveness (-1: none), scaled by ``effectiveness``
    from ``failure_time`` (s) on.
    """

    active: bool
    alpha: float
    w_min: float
    w_max: float
    failed: int
    effectiveness: float
    failure_time: float


def motor_params(motors: Motors, dt: float) -> MotorParams:
    """The :class:`MotorParams` of ``motors`` for the simulation step dt (s)."""
    faulty = motors.failed_rotor != 0 and motors.effectiveness != 1.0
    active = motors.tau > 0.0 or motors.w_min > 0.0 or motors.w_max > 0.0 or faulty
    return MotorParams(
        active=bool(active),
        alpha=float(-math.expm1(-dt / motors.tau)) if motors.tau > 0.0 else 1.0,
        w_min=float(motors.w_min),
        w_max=float(motors.w_max) if motors.w_max > 0.0 else math.inf,
        failed=int(motors.failed_rotor) - 1 if faulty else -1,
        effectiveness=float(motors.effectiveness),
        failure_time=float(motors.failure_time),
    )


@register_jitable
def rotor_speed_commands(u, design, w_min, w_max, out):  # noqa: ANN001, ANN201
    """Write the commanded rotor speeds (rad/s) for inputs u (4,) into ``out`` (4,), step 1 above.

    ``design`` has the allocation's ``thrust_coeff`` b and ``drag_coeff`` d
    (a :class:`~quadctl.params.ModelParams`); w_min, w_max in rad/s.
    """
    s1, s2, s3, s4 = rotor_speeds_squared(u[0], u[1], u[2], u[3], design)
    floor = w_min * w_min
    out[0] = min(math.sqrt(max(s1, floor)), w_max)
    out[1] = min(math.sqrt(max(s2, floor)), w_max)
    out[2] = min(math.sqrt(max(s3, floor)), w_max)
    out[3] = min(math.sqrt(max(s4, floor)), w_max)


@register_jitable
def rotor_lag(w, w_cmd, alpha):  # noqa: ANN001, ANN201
    """Advance the rotor speeds w (4,) in place by one step of the exact first-order lag, step 2 above."""
    for i in range(4):
        w[i] += alpha * (w_cmd[i] - w[i])


@register_jitable
def realised_inputs(w, thrust_coeff, drag_coeff, layout, failed, factor, out):  # noqa: ANN001, ANN201
    """Write u = M_bd(b_i, d_i) w^2 (N, N, N, N m) for rotor speeds w (4,) rad/s into ``out``, step 3, on the
    rotor layout of code ``layout`` (:func:`quadctl.mixer.mixed_inputs`).

    b_i = b and d_i = d except rotor ``failed`` (0-based; -1: none), whose
    coefficients are multiplied by ``factor``.
    """
    k1 = factor if failed == 0 else 1.0
    k2 = factor if failed == 1 else 1.0
    k3 = factor if failed == 2 else 1.0
    k4 = factor if failed == 3 else 1.0
    f1, q1 = thrust_coeff * w[0] * w[0] * k1, drag_coeff * w[0] * w[0] * k1
    f2, q2 = thrust_coeff * w[1] * w[1] * k2, drag_coeff * w[1] * w[1] * k2
    f3, q3 = thrust_coeff * w[2] * w[2] * k3, drag_coeff * w[2] * w[2] * k3
    f4, q4 = thrust_coeff * w[3] * w[3] * k4, drag_coeff * w[3] * w[3] * k4
    out[0], out[1], out[2], out[3] = mixed_inputs(f1, f2, f3, f4, q1, q2, q3, q4, layout)


@register_jitable
def motors_step(t, u_in, mp, design, plant, w, w_cmd, u_out):  # noqa: ANN001, ANN201
    """One step of the rotor model at time t (s): command u_in (4,) -> realised input u_out (4,).

    ``mp`` a :class:`MotorParams`; ``design`` and ``plant`` the
    :class:`~quadctl.params.ModelParams` of the allocation and of the vehicle;
    ``w`` (4,) the rotor speeds (rad/s), advanced in place; ``w_cmd`` (4,) scratch.
    """
    rotor_speed_commands(u_in, design, mp.w_min, mp.w_max, w_cmd)
    rotor_lag(w, w_cmd, mp.alpha)
    failed = mp.failed if t >= mp.failure_time else -1
    realised_inputs(w, plant.thrust_coeff, plant.drag_coeff, plant.layout, failed, mp.effectiveness, u_out)


__all__ = [
    "MotorParams",
    "motor_params",
    "motors_step",
    "realised_inputs",
    "rotor_lag",
    "rotor_speed_commands",
]
