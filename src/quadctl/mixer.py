"""The rotor-speed mixer, eq. (18), and its inverse used by eq. (19), for the '+' and the X rotor layouts.

The artificial inputs u = (U1, U2, U3, U4) are linear in the squared rotor
speeds w_i^2 (rad^2/s^2). On every layout they keep the paper's meaning: U1
the total thrust (N), U2 and U3 the roll and pitch inputs (N) whose moments
about the body x and y axes are L U2 and L U3 (L the arm length, m, the
distance from the centre of mass to a rotor axis), U4 the yaw moment (N m).
With rotor i at r_i (body frame: x forward, y right, z down), thrust
F_i = b w_i^2 along -z and drag torque s_i d w_i^2 about z (spin sign s_i)::

    U1 = sum_i F_i,   L U2 = -sum_i y_i F_i,   L U3 = sum_i x_i F_i,   U4 = d sum_i s_i w_i^2

which for the two layouts of :data:`quadctl.params.LAYOUTS` (:data:`LAYOUT_GEOMETRY`) reads

* ``plus``, eq. (18) of the paper: rotor 1 ahead, 2 left, 3 behind, 4 right, s = (1, -1, 1, -1)::

      U1 = b (w1^2 + w2^2 + w3^2 + w4^2)
      U2 = b (w2^2 - w4^2)
      U3 = b (w1^2 - w3^2)
      U4 = d (w1^2 - w2^2 + w3^2 - w4^2)

* ``x``, RotorPy's Crazyflie numbering: rotor 1 front left, 2 front right, 3 rear right, 4 rear left,
  each at 45 deg off the axes (lever arm L / sqrt 2), s = (-1, 1, -1, 1)::

      U1 = b (w1^2 + w2^2 + w3^2 + w4^2)
      U2 = b / sqrt 2 (w1^2 - w2^2 - w3^2 + w4^2)
      U3 = b / sqrt 2 (w1^2 + w2^2 - w3^2 - w4^2)
      U4 = d (-w1^2 + w2^2 - w3^2 + w4^2)

The plants read u alone, so they are the same on both layouts; the layout enters
through the mixer, its inverse and the rotor-speed sum of eq. (19),
Omega = sum_i s_i w_i (w1 - w2 + w3 - w4 on '+', -w1 + w2 - w3 + w4 on X). The
functions below are plain Python on floats, numpy arrays or CasADi symbols
(:data:`quadctl.params.Real`) and are inlined into numba kernels; ``prm.layout``
selects the layout (the '+' branch is the paper's expressions, unchanged).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from quadctl.params import DEFAULT_LAYOUT, LAYOUTS, ModelParams, Real

#: The X layout's code (:data:`quadctl.params.LAYOUTS`), read by the compiled branches.
X_LAYOUT = LAYOUTS["x"]

#: 1 / sqrt 2: an X rotor's lever arm about the body x and y axes, in units of L.
_H = math.sqrt(0.5)


class RotorLayout(NamedTuple):
    """Where the four rotors sit, in units of the arm length L (body frame x forward, y right, z down), and
    their spin signs s_i (drag torque s_i d w_i^2 about body z)."""

    positions: tuple[tuple[float, float, float], ...]
    spins: tuple[float, float, float, float]


#: The rotor layouts by name (:data:`quadctl.params.LAYOUTS`).
LAYOUT_GEOMETRY: dict[str, RotorLayout] = {
    "plus": RotorLayout(((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
                        (1.0, -1.0, 1.0, -1.0)),
    "x": RotorLayout(((_H, -_H, 0.0), (_H, _H, 0.0), (-_H, _H, 0.0), (-_H, -_H, 0.0)), (-1.0, 1.0, -1.0, 1.0)),
}


def layout_name(code: float) -> str:
    """The name of a layout's code (``ModelParams.layout``)."""
    names = {c: name for name, c in LAYOUTS.items()}
    return names[code]


def mixer_matrix(thrust_coeff: float, drag_coeff: float, layout: str = DEFAULT_LAYOUT) -> np.ndarray:
    """M_bd of eq. (18) for ``layout``, shape (4, 4): u = M_bd @ w^2, built from :data:`LAYOUT_GEOMETRY`."""
    b, d = thrust_coeff, drag_coeff
    geometry = LAYOUT_GEOMETRY[layout]
    x, y = (np.array([r[k] for r in geometry.positions]) for k in (0, 1))
    return np.array([np.full(4, b), -b * y, b * x, d * np.array(geometry.spins)])


@register_jitable
def rotor_speeds_squared(U1: Real, U2: Real, U3: Real, U4: Real, prm: ModelParams) -> tuple[Real, Real, Real, Real]:
    """M_bd^{-1} u: the four squared rotor speeds (rad^2/s^2), closed form, on the layout ``prm.layout``.

    Returns a tuple (w1^2, w2^2, w3^2, w4^2). Entries are negative when u is
    not realisable by rotors that only push; the caller decides what to do.
    """
    b = prm.thrust_coeff
    d = prm.drag_coeff
    if prm.layout == X_LAYOUT:
        pair13 = 0.5 * (U1 / b - U4 / d)  # w1^2 + w3^2
        pair24 = 0.5 * (U1 / b + U4 / d)  # w2^2 + w4^2
        diag13 = _H * (U2 / b + U3 / b)  # w1^2 - w3^2
        diag24 = _H * (U3 / b - U2 / b)  # w2^2 - w4^2
        return (
            0.5 * (pair13 + diag13),
            0.5 * (pair24 + diag24),
            0.5 * (pair13 - diag13),
            0.5 * (pair24 - diag24),
        )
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
    """f(u) of eq. (19): sum_i s_i w_i (rad/s), with w_i = sqrt(|(M_bd^-1 u)_i|): w1 - w2 + w3 - w4 on the
    '+' layout, its opposite on X (whose rotor 1 spins the other way).

    The absolute value is the paper's: it keeps f defined where u asks for a
    negative squared speed (the paper's U4 bound m g L does).
    """
    s1, s2, s3, s4 = rotor_speeds_squared(U1, U2, U3, U4, prm)
    omega = np.sqrt(np.abs(s1)) - np.sqrt(np.abs(s2)) + np.sqrt(np.abs(s3)) - np.sqrt(np.abs(s4))
    return -omega if prm.layout == X_LAYOUT else omega


@register_jitable
def mixed_inputs(f1, f2, f3, f4, q1, q2, q3, q4, layout):  # noqa: ANN001, ANN201
    """u = (U1, U2, U3, U4) (N, N, N, N m) of the rotors' thrusts f_i (N) and drag torques q_i = d_i w_i^2
    (N m, each of its rotor's coefficient) on the layout of code ``layout``: eq. (18) rotor by rotor."""
    if layout == X_LAYOUT:
        return (f1 + f2 + f3 + f4, _H * (f1 - f2 - f3 + f4), _H * (f1 + f2 - f3 - f4), -q1 + q2 - q3 + q4)
    return (f1 + f2 + f3 + f4, f2 - f4, f1 - f3, q1 - q2 + q3 - q4)


def rotor_speeds(u: np.ndarray, prm: ModelParams) -> np.ndarray:
    """Rotor speeds w (rad/s) for inputs u of shape (..., 4), sqrt(|M_bd^-1 u|)."""
    u = np.asarray(u, dtype=float)
    s = rotor_speeds_squared(u[..., 0], u[..., 1], u[..., 2], u[..., 3], prm)
    return np.sqrt(np.abs(np.stack(s, axis=-1)))


def inputs_from_rotor_speeds(w: np.ndarray, prm: ModelParams) -> np.ndarray:
    """Eq. (18): u = M_bd w^2 for rotor speeds w (rad/s) of shape (..., 4), on the layout ``prm.layout``."""
    w2 = np.square(np.asarray(w, dtype=float))
    return w2 @ mixer_matrix(prm.thrust_coeff, prm.drag_coeff, layout_name(prm.layout)).T


__all__ = [
    "LAYOUT_GEOMETRY",
    "X_LAYOUT",
    "RotorLayout",
    "gyro_rotor_speed",
    "inputs_from_rotor_speeds",
    "layout_name",
    "mixed_inputs",
    "mixer_matrix",
    "rotor_speeds",
    "rotor_speeds_squared",
]
