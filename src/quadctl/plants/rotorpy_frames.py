"""RotorPy's conventions and parameters in quadctl's: the map of :mod:`quadctl.plants.aero`'s docstring.

RotorPy (``rotorpy.vehicles.multirotor.Multirotor``, 3.0) packs its state as s (20,) = (x, v, q, w, wind,
rotor_speeds): inertial position and velocity with z up, the attitude quaternion scalar last
[i, j, k, w], body rates in a body frame x forward, y left, z up, the wind (whose derivative it sets to
zero) and the four rotor speeds. quadctl's frames are RotorPy's turned by P = diag(1, -1, -1) (pi about
x), inertial and body alike, so every vector maps by P and the quaternion (w, x, y, z) of quadctl is
(w_r, x_r, -y_r, -z_r). The map is linear: it maps state derivatives as it maps states.

RotorPy's parameters (``quad_params``, e.g. ``rotorpy.vehicles.crazyflie_params.quad_params``) become an
:class:`~quadctl.plants.aero.AeroParams` by :func:`aero_params_from_rotorpy`: positions P r_i, spin
signs -d_i, inertia P I P, RotorPy's g = 9.81 m/s^2, no rotor inertia and no linear drags (RotorPy has
neither term).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from quadctl.errors import ConfigError
from quadctl.plants._checks import vector
from quadctl.plants.aero import AeroParams, aero_params

#: The rotation between RotorPy's frames and quadctl's (its own inverse): v_quadctl = P v_rotorpy.
P = np.diag([1.0, -1.0, -1.0])

#: RotorPy's gravitational acceleration (fixed in ``Multirotor.__init__``), m/s^2.
ROTORPY_GRAVITY = 9.81


def aero_params_from_rotorpy(quad_params: Mapping[str, Any], gravity: float = ROTORPY_GRAVITY) -> AeroParams:
    """The :class:`~quadctl.plants.aero.AeroParams` of a RotorPy ``quad_params`` dict, in quadctl's frames.

    Reads what ``Multirotor`` reads, with its defaults (0 for ``c_Dx``, ``c_Dy``, ``c_Dz``, ``k_d``,
    ``k_z``, ``k_h``, ``k_flap``); the four rotors in the order of ``rotor_pos``. ConfigError for a
    vehicle that is not a quadrotor or lacks a key.
    """
    try:
        if quad_params["num_rotors"] != 4 or len(quad_params["rotor_pos"]) != 4:
            raise ConfigError(f"rung 3 models four rotors, got num_rotors = {quad_params['num_rotors']!r}")
        inertia = np.array([[quad_params["Ixx"], quad_params["Ixy"], quad_params["Ixz"]],
                            [quad_params["Ixy"], quad_params["Iyy"], quad_params["Iyz"]],
                            [quad_params["Ixz"], quad_params["Iyz"], quad_params["Izz"]]], dtype=float)
        positions = np.array([quad_params["rotor_pos"][k] for k in quad_params["rotor_pos"]], dtype=float)
        directions = -np.asarray(quad_params["rotor_directions"], dtype=float)
        return aero_params(
            mass=quad_params["mass"], gravity=gravity, inertia=P @ inertia @ P,
            thrust_coeff=quad_params["k_eta"], drag_coeff=quad_params["k_m"],
            rotor_positions=positions @ P, rotor_directions=directions,
            rotor_drag=quad_params.get("k_d", 0.0), inflow_drag=quad_params.get("k_z", 0.0),
            lift_coeff=quad_params.get("k_h", 0.0), flap_coeff=quad_params.get("k_flap", 0.0),
            parasitic=(quad_params.get("c_Dx", 0.0), quad_params.get("c_Dy", 0.0), quad_params.get("c_Dz", 0.0)),
            motor_tau=quad_params["tau_m"])
    except KeyError as exc:
        raise ConfigError(f"RotorPy's quad_params lack {exc}") from None


def to_rotorpy(x: np.ndarray, wind: np.ndarray, rotor_speeds: np.ndarray) -> np.ndarray:
    """RotorPy's state vector s (20,) of quadctl's 13-state x, inertial wind (3,) in m/s and rotor speeds
    (4,) in rad/s; applied to a derivative (dx, 0, the rotor accelerations) it gives RotorPy's s'."""
    xa = vector(x, 13, "the 13-state")
    s = np.empty(20)
    s[0:3] = P @ xa[0:3]
    s[3:6] = P @ xa[3:6]
    s[6:10] = (xa[7], -xa[8], -xa[9], xa[6])
    s[10:13] = P @ xa[10:13]
    s[13:16] = P @ vector(wind, 3, "the wind")
    s[16:20] = vector(rotor_speeds, 4, "the rotor speeds")
    return s


def from_rotorpy(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """quadctl's (13-state, inertial wind (3,), rotor speeds (4,)) of RotorPy's state vector s (20,)."""
    sa = vector(s, 20, "RotorPy's state vector")
    x = np.empty(13)
    x[0:3] = P @ sa[0:3]
    x[3:6] = P @ sa[3:6]
    x[6:10] = (sa[9], sa[6], -sa[7], -sa[8])
    x[10:13] = P @ sa[10:13]
    return x, P @ sa[13:16], sa[16:20].copy()


__all__ = ["P", "ROTORPY_GRAVITY", "aero_params_from_rotorpy", "from_rotorpy", "to_rotorpy"]
