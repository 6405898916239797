"""Feedback-linearisation attitude controller, eqs. (32)-(42) and Table 2 (Section 2.2.3).

The design model (32)-(35) is the rotational dynamics (12)-(14) with the
Euler rates taken equal to the body rates, x = (phi, theta, psi, p, q, r).
Writing it as x_{i+3}' = -c_i(x, f) + (L_i / I_i) u_i (L_i = L for roll and
pitch, 1 for yaw), the law (36)-(38) is

    u_i = (I_i / L_i) [ c_i(x, f) + v_i ],
    v_i = x'_{i+3,ref} + D_eff,i (x_{i+3} - x_{i+3,ref}) + P_eff,i (x_{i,ref} - x_i)

so that the closed loop is the linear, decoupled x_{i+3}' = v_i, eqs. (39)-(42).
With zero rate references (the attitude study) and the printed reading
(D_eff, P_eff) = (D, P) this is (36)-(38) exactly; the rate-reference terms
make the error obey e'' - D_eff e' + P_eff e = 0 for any reference.

Table 2 prints [D_i, P_i] = [-120, 38], [-120, 38], [-50, 20]. Read as
printed, s^2 - D s + P has the poles -0.32 and -119.7 (roll, pitch) and
-0.41 and -49.6 (yaw): a slow closed loop, unlike the fast response the paper
reports. ``gain_reading`` offers the alternatives investigated (see the
reproduction notes for which one matches Table 3):

* ``"printed"``: (D_eff, P_eff) = (D, P);
* ``"natural_frequency"``: P is the natural frequency, (D, P^2);
* ``"cascade"``: P is an angle-to-rate gain inside the rate loop D,
  v = D (x' - P e), i.e. (D, -D P);
* ``"swapped"``: the magnitudes of D and P exchanged, (-P, -D).

The gyroscopic term f(u) of eq. (19) depends on u itself. The controller
uses the command it output at its previous call, held in its state, clipped
to the saturation bounds when it knows them (what the plant received),
with U1 = m g as in Section 3.1 (``gyro_feedback = "previous"``), or leaves
it out (``"zero"``). ``gyro_sign`` chooses the reading of the gyroscopic
terms in the design model's p' and q' (:data:`quadctl.params.GYRO_READINGS`:
eq. 34 prints the q' term negative, the vector form gives it positive;
``"model"`` takes the plant parameters' reading).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quadctl._compile import kernel
from quadctl.config import Tune, param, section
from quadctl.controllers import design_model as dm
from quadctl.controllers.base import sample_time_field
from quadctl.controllers.registry import register
from quadctl.errors import ConfigError
from quadctl.records import Vec3, as_vec3

GAIN_READINGS: tuple[str, ...] = ("printed", "natural_frequency", "cascade", "swapped")


@section("fl")
class FLConfig:
    """Gains and options of the feedback-linearisation controller (Table 2, eqs. 36-38)."""

    d: tuple[float, ...] = param(
        default=(-120.0, -120.0, -50.0), unit="1/s", doc="D_i of eqs. (36)-(38), per axis (roll, pitch, yaw)", length=3,
        tune=Tune(1.0, 2000.0, sign=-1.0),
    )
    p: tuple[float, ...] = param(
        default=(38.0, 38.0, 20.0), unit="1/s^2 (printed reading)", doc="P_i of eqs. (36)-(38), per axis", length=3,
        tune=Tune(0.1, 1e4),
    )
    gain_reading: str = param(
        default="printed", unit="-",
        doc="how [D_i, P_i] enter the closed loop x'' = D_eff x' + P_eff e: 'printed' (D, P), "
        "'natural_frequency' (D, P^2), 'cascade' (D, -D P), 'swapped' (-P, -D)",
        choices=GAIN_READINGS,
    )
    gyro_feedback: str = dm.gyro_feedback_field()
    gyro_sign: str = dm.gyro_sign_field()
    sample_time: float = sample_time_field()

    def effective_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(D_eff, P_eff), each (3,): the closed loop is e'' = D_eff e' - P_eff e (1/s, 1/s^2)."""
        d = np.asarray(self.d, dtype=float)
        p = np.asarray(self.p, dtype=float)
        if self.gain_reading == "printed":
            return d, p
        if self.gain_reading == "natural_frequency":
            return d, p**2
        if self.gain_reading == "cascade":
            return d, -d * p
        return -p, -d

    def check(self, where: str) -> None:
        """Require a stable closed loop s^2 - D_eff s + P_eff (D_eff < 0, P_eff > 0) on every axis."""
        d_eff, p_eff = self.effective_gains()
        for i, axis in enumerate(("roll", "pitch", "yaw")):
            if not (d_eff[i] < 0.0 and p_eff[i] > 0.0):
                raise ConfigError(
                    f"{where}.d[{i}], {where}.p[{i}] = {self.d[i]:g}, {self.p[i]:g} ({axis}, gain_reading = "
                    f"{self.gain_reading!r}) give the closed loop s^2 - ({d_eff[i]:g}) s + ({p_eff[i]:g}), "
                    "which is not stable; need D_eff < 0 and P_eff > 0"
                )

    def step_params(self, model: dm.DesignModel) -> FLParams:
        """What :func:`fl_step` reads: ``model`` and the effective gains of eqs. (36)-(38)."""
        d_eff, p_eff = self.effective_gains()
        return FLParams(model, as_vec3(d_eff), as_vec3(p_eff))


class FLParams(NamedTuple):
    """What :func:`fl_step` reads: the design model and the effective gains (1/s, 1/s^2) per axis."""

    model: dm.DesignModel
    d_eff: Vec3
    p_eff: Vec3


@kernel
def fl_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN201, ARG001
    """One FL call, eqs. (36)-(38): (U2, U3, U4) in N, N, N m into ``u_out``.

    ``params`` an :class:`FLParams`; ``state`` = the previous command (3,).
    u_i = (I_i / L_i) [c_i + v_i], v_i = x'_{i+3,ref} + D_eff,i (x_{i+3} - x_{i+3,ref}) + P_eff,i (x_{i,ref} - x_i).
    """
    c = dm.cancellation_terms(x, state, params.model)
    for i in range(3):
        v = ref[6 + i] + params.d_eff[i] * (x[3 + i] - ref[3 + i]) + params.p_eff[i] * (ref[i] - x[i])
        u_out[i] = dm.input_scale(params.model, i) * (c[i] + v)
    dm.remember_command(u_out, state)


@register("fl")
class FL(dm.DesignModelController):
    """Feedback linearisation of the design model (32)-(35), eqs. (36)-(38).

    The closed loop is linear and decoupled, x_{i+3}' = v_i, eqs. (39)-(42): e'' = D_eff e' - P_eff e per axis.
    """

    Config = FLConfig
    _step = fl_step


__all__ = ["FL", "FLConfig", "FLParams", "GAIN_READINGS", "fl_step"]
