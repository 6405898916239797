"""The rotor-speed mixer, eq. (18), and its inverse used by eq. (19).

The artificial inputs u = (U1, U2, U3, U4) are linear in the squared rotor
speeds w_i^2 (rad^2/s^2)::

    U1 = b (w1^2 + w2^2 + w3^2 + w4^2)      total thrust, N
    U2 = b (w2^2 - w4^2)                    roll input, N  (roll moment L U2)
    U3 = b (w1^2 - w3^2)                    pitch input, N (pitch moment L U3)
    U4 = d (w1^2 - w2^2 + w3^2 - w4^2)      yaw moment, N m

Rotors 1 and 3 spin one way, 2 and 4 the other. The functions below are
plain Python on floats, numpy arrays or CasADi symbols (:data:`quadctl.params.Real`)
and are inlined into numba kernels.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from quadctl.params import ModelParams, Real


def mixer_matrix(thrust_coeff: float, drag_coeff: float) -> np.ndarray:
    """M_bd of eq. (18), shape (4, 4): u = M_bd @ w^2."""
    b, d = thrust_coeff, drag_coeff
    return np.array(
        [
            [b, b, b, b],
            [0.0, b, 0.0, -b],
            [b, 0.0, -b, 0.0],
            [d, -d, d, -d],
        ]
    )


@register_jitable
def rotor_speeds_squared(U1: Real, U2: Real, U3: Real, U4: Real, prm: ModelParams) -> tuple[Real, Real, Real, Real]:
    """M_bd^{-1} u: the four squared rotor speeds (rad^2/s^2), closed form.

    Returns a tuple (w1^2, w2^2, w3^2, w4^2). Entries are negative when u is
    not realisable by rotors that only push; the caller decides what to do.
    """
    b = prm.thrust_coeff
    d = prm.drag_coeff
    odd = 0.5 * (U1 / b + U4 / d)  # w1^2 + w3^2
    even = 0.5 * (U1 / b - U4 / d)  # w2^2 + w4^2
    return (
        0.5 * (odd + U3 / b),
        0.5 * (even + U2 / b),
        0.5 * (odd - U3 / b),
        0.5 * (even - U2 / b),
    )


@register_jitable
def gyro_rotor_speed(U1: Real, U2: Real, U3: Real, U4: Real, prm: ModelParams) -> Real:
    """f(u) of eq. (19): w1 - w2 + w3 - w4 (rad/s), with w_i = sqrt(|(M_bd^-1 u)_i|).

    The absolute value is the paper's: it keeps f defined where u asks for a
    negative squared speed (the paper's U4 bound m g L does).
    """
    s1, s2, s3, s4 = rotor_speeds_squared(U1, U2, U3, U4, prm)
    return np.sqrt(np.abs(s1)) - np.sqrt(np.abs(s2)) + np.sqrt(np.abs(s3)) - np.sqrt(np.abs(s4))


def rotor_speeds(u: np.ndarray, prm: ModelParams) -> np.ndarray:
    """Rotor speeds w (rad/s) for inputs u of shape (..., 4), sqrt(|M_bd^-1 u|)."""
    u = np.asarray(u, dtype=float)
    s = rotor_speeds_squared(u[..., 0], u[..., 1], u[..., 2], u[..., 3], prm)
    return np.sqrt(np.abs(np.stack(s, axis=-1)))


def inputs_from_rotor_speeds(w: np.ndarray, prm: ModelParams) -> np.ndarray:
    """Eq. (18): u = M_bd w^2 for rotor speeds w (rad/s) of shape (..., 4)."""
    w2 = np.square(np.asarray(w, dtype=float))
    return w2 @ mixer_matrix(prm.thrust_coeff, prm.drag_coeff).T


__all__ = [
    "gyro_rotor_speed",
    "inputs_from_rotor_speeds",
    "mixer_matrix",
    "rotor_speeds",
    "rotor_speeds_squared",
]
