"""Rung 3 of the plant ladder (:mod:`quadctl.plants.aero`) against RotorPy's ``Multirotor`` and against rung 2.

RotorPy (a test-only dependency) is the reference: with its Crazyflie parameters, and with every one of its
aerodynamic terms switched on (the Crazyflie leaves parasitic drag, translational lift and flapping at zero),
quadctl's state derivative mapped to RotorPy's conventions (:mod:`quadctl.plants.rotorpy_frames`) is
``Multirotor._s_dot_fn``'s at 2000 random states, and a 2 s RK4 flight of both with the same rotor-speed
commands is the same flight. With the aerodynamic terms zeroed and the paper's geometry rung 3 is rung 2.

Agreement is measured per block of the derivative (position, velocity, quaternion, body-rate and rotor-speed
rates), each relative to the largest entry of RotorPy's block over the state: the rotor accelerations (up to
3e4 rad/s^2) would otherwise hide the rest.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from rotorpy.vehicles.crazyflie_params import quad_params as crazyflie
from rotorpy.vehicles.multirotor import Multirotor

from quadctl.errors import ConfigError
from quadctl.mixer import inputs_from_rotor_speeds
from quadctl.model import hold as rung2_hold
from quadctl.params import ModelParams, Vehicle
from quadctl.plants import aero
from quadctl.plants import rigid_body as rb
from quadctl.plants.rotorpy_frames import aero_params_from_rotorpy, from_rotorpy, to_rotorpy

N_STATES = 2000
DT = 1e-3
STEPS = 2000  # 2 s
W_MAX = crazyflie["rotor_speed_max"]  # rad/s
BLOCKS = {"position": slice(0, 3), "velocity": slice(3, 6), "quaternion": slice(6, 10), "body rates": slice(10, 13),
          "rotor speeds": slice(16, 20)}

#: The Crazyflie with every aerodynamic term of RotorPy on and products of inertia, values of the order
#: of RotorPy's other vehicles (its hummingbird's c_D and k_h), k_flap so that flapping is of the order of
#: the other moments.
EVERY_TERM: dict[str, Any] = {**crazyflie, "c_Dx": 0.5e-2, "c_Dy": 0.7e-2, "c_Dz": 1e-2, "k_h": 3.39e-3,
                              "k_flap": 2e-7, "Ixy": 1.0e-7, "Ixz": -2.0e-7, "Iyz": 1.5e-7}


def random_rotorpy_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """RotorPy's s (20,): position, velocity, a uniformly random unit quaternion, body rates, wind, rotor speeds;
    and rotor-speed commands (4,) in RotorPy's range."""
    q = rng.normal(size=4)
    s = np.concatenate([rng.uniform(-10.0, 10.0, 3), rng.uniform(-8.0, 8.0, 3), q / np.linalg.norm(q),
                        rng.uniform(-15.0, 15.0, 3), rng.uniform(-6.0, 6.0, 3), rng.uniform(0.0, W_MAX, 4)])
    return s, rng.uniform(0.0, W_MAX, 4)


def quadctl_rate(s: np.ndarray, cmd: np.ndarray, prm: aero.AeroParams) -> np.ndarray:
    """quadctl's lagged derivative at RotorPy's state s, mapped back to RotorPy's conventions (20,)."""
    x, wind, w = from_rotorpy(s)
    d = aero.lagged_derivatives(np.concatenate([x, w]), cmd, prm, wind)
    return to_rotorpy(d[:13], np.zeros(3), d[13:])


def block_errors(pairs: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, float]:
    """Per block, the largest |ours - theirs| over the cases relative to the block's largest |theirs|."""
    ours = np.array([a for a, _ in pairs])
    theirs = np.array([b for _, b in pairs])
    return {name: float(np.abs(ours[:, b] - theirs[:, b]).max() / np.abs(theirs[:, b]).max())
            for name, b in BLOCKS.items()}


# --- the derivative against RotorPy ---------------------------------------------------------------------------


@pytest.mark.parametrize("params", [crazyflie, EVERY_TERM], ids=["crazyflie", "every-term"])
def test_derivative_equals_rotorpy_at_random_states(params: dict[str, Any]) -> None:
    """2000 random states with wind and rotor speeds: s' of rung 3 is RotorPy's, each block to 1e-9 of its
    largest entry (measured: 8e-16); the wind's derivative is zero on both sides."""
    rotorpy = Multirotor(params, aero=True)
    prm = aero_params_from_rotorpy(params)
    rng = np.random.default_rng(11)
    pairs = []
    for _ in range(N_STATES):
        s, cmd = random_rotorpy_state(rng)
        pairs.append((quadctl_rate(s, cmd, prm), rotorpy._s_dot_fn(0.0, s, cmd)))
    assert all(np.all(b[13:16] == 0.0) and np.all(a[13:16] == 0.0) for a, b in pairs)
    errors = block_errors(pairs)
    assert max(errors.values()) < 1e-9, errors


def test_derivative_equals_rotorpy_without_aerodynamics() -> None:
    """RotorPy with ``aero=False`` is rung 3 with its aerodynamic coefficients zero."""
    rotorpy = Multirotor(EVERY_TERM, aero=False)
    prm = aero_params_from_rotorpy(EVERY_TERM)._replace(
        rotor_drag=0.0, inflow_drag=0.0, lift_coeff=0.0, flap_coeff=0.0, parasitic_x=0.0, parasitic_y=0.0,
        parasitic_z=0.0)
    rng = np.random.default_rng(12)
    pairs = []
    for _ in range(200):
        s, cmd = random_rotorpy_state(rng)
        pairs.append((quadctl_rate(s, cmd, prm), rotorpy._s_dot_fn(0.0, s, cmd)))
    errors = block_errors(pairs)
    assert max(errors.values()) < 1e-9, errors


def test_without_lag_the_rotor_speeds_are_the_input() -> None:
    """The 13-state kernel with the rotors at w is the lagged kernel's rigid-body part at rotor speeds w."""
    prm = aero_params_from_rotorpy(EVERY_TERM)
    rng = np.random.default_rng(13)
    for _ in range(100):
        s, cmd = random_rotorpy_state(rng)
        x, wind, w = from_rotorpy(s)
        np.testing.assert_array_equal(aero.derivatives(x, w, prm, wind),
                                      aero.lagged_derivatives(np.concatenate([x, w]), cmd, prm, wind)[:13])


def test_state_map_round_trips() -> None:
    rng = np.random.default_rng(14)
    for _ in range(50):
        s, _ = random_rotorpy_state(rng)
        x, wind, w = from_rotorpy(s)
        np.testing.assert_array_equal(to_rotorpy(x, wind, w), s)


def test_crazyflie_hovers_at_its_hover_speed() -> None:
    """Level, at rest, in still air, the rotors at sqrt(m g / (4 k_eta)): no acceleration (thrust up, gravity
    down, no drag at zero airspeed), in quadctl's frame (Z down) as in RotorPy's."""
    prm = aero_params_from_rotorpy(crazyflie)
    w = np.full(4, np.sqrt(prm.mass * prm.gravity / (4.0 * prm.thrust_coeff)))
    x = rb.quaternion_state(np.zeros(12))
    np.testing.assert_allclose(aero.derivatives(x, w, prm), np.zeros(13), atol=1e-12)
    # climbing at 1 m/s the induced drag k_z pushes down (+Z) and the rotors' H-force is along z only
    x[5] = -1.0
    d = aero.derivatives(x, w, prm)
    np.testing.assert_allclose(d[3] ** 2 + d[4] ** 2, 0.0, atol=1e-24)
    np.testing.assert_allclose(d[5], 4.0 * w[0] * prm.inflow_drag * -x[5] / prm.mass, rtol=1e-12)


# --- a flight against RotorPy ---------------------------------------------------------------------------------


def rk4(f, s: np.ndarray, dt: float, *args: Any) -> np.ndarray:  # noqa: ANN001
    """One classic RK4 step of s' = f(s, *args)."""
    k1 = f(s, *args)
    k2 = f(s + 0.5 * dt * k1, *args)
    k3 = f(s + 0.5 * dt * k2, *args)
    k4 = f(s + dt * k3, *args)
    return s + dt / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)


def kernel_rate(x: np.ndarray, kernel, h: Any, prm: Any) -> np.ndarray:  # noqa: ANN001
    """x' of a compiled kernel(x, h, prm, out)."""
    out = np.empty_like(x)
    kernel(x, h, prm, out)
    return out


def rotorpy_rate(s: np.ndarray, rotorpy: Multirotor, cmd: np.ndarray) -> np.ndarray:
    """RotorPy's s' for the rotor-speed commands cmd (rad/s)."""
    return rotorpy._s_dot_fn(0.0, s, cmd)


def test_flight_equals_rotorpy() -> None:
    """2 s of both with the same rotor-speed commands (new each 20 ms, around hover), motor lag on, a wind, the
    same RK4 step of 1 ms and RotorPy's renormalisation of q after each step: the same flight to 1e-6 in every
    state (m, m/s, -, rad/s, rad/s; measured: 2e-14)."""
    params = EVERY_TERM
    rotorpy = Multirotor(params, aero=True)
    prm = aero_params_from_rotorpy(params)
    rng = np.random.default_rng(15)
    hover = np.sqrt(prm.mass * prm.gravity / (4.0 * prm.thrust_coeff))
    wind = np.array([2.0, -1.0, 0.5])  # RotorPy's frame (z up)
    s = np.concatenate([np.zeros(6), [0.0, 0.0, 0.0, 1.0], np.zeros(3), wind, np.full(4, hover)])
    x13, wind_q, w0 = from_rotorpy(s)
    x = np.concatenate([x13, w0])  # quadctl's lagged state (17,)
    worst = 0.0
    for k in range(STEPS):
        if k % 20 == 0:
            cmd = hover * rng.uniform(0.95, 1.05, 4)
            h = aero.hold(cmd, *wind_q)
        s = rk4(rotorpy_rate, s, DT, rotorpy, cmd)
        s[6:10] /= np.linalg.norm(s[6:10])
        x = rk4(kernel_rate, x, DT, aero.lagged_derivatives_held_kernel, h, prm)
        rb.normalise(x)
        worst = max(worst, float(np.abs(to_rotorpy(x[:13], wind_q, x[13:]) - s).max()))
    assert np.abs(s[10:13]).max() > 1.0  # the commands made it tumble, not hover
    assert worst < 1e-6, worst


# --- rung 3 without aerodynamics is rung 2 ---------------------------------------------------------------------


@pytest.mark.parametrize("gyro", ["vector", "printed", "reaction"])
def test_aero_zeroed_equals_rung_2(vehicle: Vehicle, gyro: str) -> None:
    """The paper's vehicle on its '+' geometry, every aerodynamic coefficient zero: at 2000 random states,
    rotor speeds and winds, rung 3's derivative is rung 2's for u = M_bd w^2 (eq. 18), omega_r of eq. (19)
    included, to 1e-9 of the largest entry (measured: 1.5e-15)."""
    prm = vehicle.model_params(gyro=gyro)
    prm3 = aero.from_model_params(prm)
    rng = np.random.default_rng(16)
    worst = 0.0
    for _ in range(N_STATES):
        x12 = np.concatenate([rng.uniform(-5.0, 5.0, 6), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-10.0, 10.0, 3)])
        x = rb.quaternion_state(x12)
        w = rng.uniform(100.0, 1300.0, 4)
        wind = rng.uniform(-5.0, 5.0, 3)
        d2 = rb.derivatives(x, inputs_from_rotor_speeds(w, prm), prm, wind)
        d3 = aero.derivatives(x, w, prm3, wind)
        worst = max(worst, float(np.abs(d3 - d2).max() / np.abs(d2).max()))
    assert worst < 1e-9, worst


def test_aero_zeroed_flight_equals_rung_2(prm: ModelParams) -> None:
    """2 s of rung 3 without aerodynamics and rung 2 on the same rotor speeds (new each 10 ms): the same flight."""
    prm3 = aero.from_model_params(prm)
    rng = np.random.default_rng(17)
    x2 = rb.quaternion_state(np.zeros(12))
    x3 = x2.copy()
    hover = np.sqrt(prm.mass * prm.gravity / (4.0 * prm.thrust_coeff))
    worst = 0.0
    for k in range(STEPS):
        if k % 10 == 0:
            w = hover * rng.uniform(0.9, 1.1, 4)
            h2 = rung2_hold(inputs_from_rotor_speeds(w, prm), prm, 1.0, 0.0, 0.0)
            h3 = aero.hold(w, 1.0, 0.0, 0.0)
        x2 = rk4(kernel_rate, x2, DT, rb.derivatives_held_kernel, h2, prm)
        x3 = rk4(kernel_rate, x3, DT, aero.derivatives_held_kernel, h3, prm3)
        rb.normalise(x2)
        rb.normalise(x3)
        worst = max(worst, float(np.abs(x3 - x2).max()))
    assert worst < 1e-9, worst


# --- parameters and checked entry points ----------------------------------------------------------------------


def test_rotorpy_parameters_map_to_quadctl_frames() -> None:
    prm = aero_params_from_rotorpy(EVERY_TERM)
    d = 0.043 / np.sqrt(2.0)
    np.testing.assert_allclose(prm.rotor_x, (d, d, -d, -d))
    np.testing.assert_allclose(prm.rotor_y, (-d, d, d, -d))  # front left, front right, rear right, rear left
    assert prm.rotor_dir == (-1.0, 1.0, -1.0, 1.0)
    assert (prm.Ixy, prm.Ixz, prm.Iyz) == (-1.0e-7, 2.0e-7, 1.5e-7)
    inertia = np.array([[prm.Ixx, prm.Ixy, prm.Ixz], [prm.Ixy, prm.Iyy, prm.Iyz], [prm.Ixz, prm.Iyz, prm.Izz]])
    inverse = np.array([[prm.Jxx, prm.Jxy, prm.Jxz], [prm.Jxy, prm.Jyy, prm.Jyz], [prm.Jxz, prm.Jyz, prm.Jzz]])
    np.testing.assert_allclose(inertia @ inverse, np.eye(3), atol=1e-12)
    assert (prm.rotor_inertia, prm.rot_drag, prm.lin_drag, prm.gravity) == (0.0, 0.0, 0.0, 9.81)


def test_parameters_and_entry_points_refuse_bad_values(prm: ModelParams) -> None:
    good = aero_params_from_rotorpy(crazyflie)
    x = rb.quaternion_state(np.zeros(12))
    with pytest.raises(ConfigError, match="four rotors"):
        aero_params_from_rotorpy({**crazyflie, "num_rotors": 6})
    with pytest.raises(ConfigError, match="lack 'k_eta'"):
        aero_params_from_rotorpy({k: v for k, v in crazyflie.items() if k != "k_eta"})
    with pytest.raises(ConfigError, match="positive-definite"):
        aero_params_from_rotorpy({**crazyflie, "Ixy": 1.0})
    with pytest.raises(ConfigError, match="rotor_directions"):
        aero_params_from_rotorpy({**crazyflie, "rotor_directions": np.array([1, -1, 2, -1])})
    with pytest.raises(ConfigError, match="k_d"):
        aero_params_from_rotorpy({**crazyflie, "k_d": -1.0})
    with pytest.raises(ConfigError, match="not a reading"):
        aero.from_model_params(prm._replace(gyro_p_sign=0.5))
    with pytest.raises(ConfigError, match="AeroParams"):
        aero.derivatives(x, np.zeros(4), prm)
    with pytest.raises(ConfigError, match="finite"):
        aero.derivatives(x, np.zeros(4), good._replace(rotor_x=(np.nan, 0.0, 0.0, 0.0)))
    with pytest.raises(ConfigError, match="rotor speeds"):
        aero.derivatives(x, np.zeros(3), good)
    with pytest.raises(ConfigError, match="motor_tau"):
        aero.lagged_derivatives(np.zeros(17), np.zeros(4), good._replace(motor_tau=0.0))
    with pytest.raises(ConfigError, match="zero quaternion"):
        aero.lagged_derivatives(np.zeros(17), np.zeros(4), good)
