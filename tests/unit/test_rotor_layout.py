"""The X rotor layout (:mod:`quadctl.mixer`): its mixer, closed-form inverse, eq. (19) sum and rung 3's rotors.

The expectations come from the rotors themselves (positions in the body frame, x forward, y right, z down;
thrust along -z; RotorPy's Crazyflie numbering, rotor 1 front left, 2 front right, 3 rear right, 4 rear
left) and from linear algebra, not from the closed forms under test. The '+' layout's own tests are in
``test_mixer.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from rotorpy.vehicles.crazyflie_params import quad_params as crazyflie
from rotorpy.vehicles.multirotor import Multirotor

from quadctl.actuators import realised_inputs
from quadctl.mixer import (
    LAYOUT_GEOMETRY,
    gyro_rotor_speed,
    inputs_from_rotor_speeds,
    mixer_matrix,
    rotor_speeds,
    rotor_speeds_squared,
)
from quadctl.model import hover_input
from quadctl.params import LAYOUTS, ModelParams, builtin_vehicle
from quadctl.plants import aero
from quadctl.plants import rigid_body as rb
from quadctl.plants.rotorpy_frames import aero_params_from_rotorpy, from_rotorpy, to_rotorpy

speeds = arrays(np.float64, 4, elements=st.floats(100.0, 2500.0))
H = np.sqrt(0.5)
#: The Crazyflie's rotors in units of its arm length: front left, front right, rear right, rear left.
X_ROTORS = np.array([[H, -H, 0.0], [H, H, 0.0], [-H, H, 0.0], [-H, -H, 0.0]])
X_SPINS = np.array([-1.0, 1.0, -1.0, 1.0])


@pytest.fixture(scope="module")
def x_prm() -> ModelParams:
    """The Crazyflie of quadctl's library (X layout)."""
    return builtin_vehicle("crazyflie").model_params()


def x_matrix(b: float, d: float) -> np.ndarray:
    """The X mixer written out: U1 = b sum, U2 = b/sqrt 2 (w1^2 - w2^2 - w3^2 + w4^2), U3 = b/sqrt 2 (w1^2 + w2^2
    - w3^2 - w4^2), U4 = d (-w1^2 + w2^2 - w3^2 + w4^2)."""
    return np.array([[b, b, b, b], [b * H, -b * H, -b * H, b * H], [b * H, b * H, -b * H, -b * H],
                     [-d, d, -d, d]])


def closed_form_inverse(prm: ModelParams) -> np.ndarray:
    return np.column_stack([np.array(rotor_speeds_squared(*np.eye(4)[j], prm)) for j in range(4)])


def test_the_layouts_are_declared_once() -> None:
    assert set(LAYOUT_GEOMETRY) == set(LAYOUTS)
    np.testing.assert_array_equal(np.array(LAYOUT_GEOMETRY["x"].positions), X_ROTORS)
    np.testing.assert_array_equal(LAYOUT_GEOMETRY["x"].spins, X_SPINS)


def test_x_mixer_is_the_rotors_forces_and_moments(x_prm: ModelParams) -> None:
    """Row by row, M_bd on X is (sum F_i, -sum y_i F_i / L, sum x_i F_i / L, d sum s_i w_i^2) of the rotors above."""
    b, d = x_prm.thrust_coeff, x_prm.drag_coeff
    np.testing.assert_allclose(mixer_matrix(b, d, "x"), x_matrix(b, d), rtol=1e-15)


@pytest.mark.parametrize("b, d", [(2.3e-8, 7.8e-10), (1.0, 1.0), (5.84e-6, 3.5e-7)])
def test_x_closed_form_inverts_the_mixer(x_prm: ModelParams, b: float, d: float) -> None:
    p = x_prm._replace(thrust_coeff=b, drag_coeff=d)
    m, minv = x_matrix(b, d), closed_form_inverse(p)
    np.testing.assert_allclose(m @ minv, np.eye(4), atol=1e-12)
    inv = np.linalg.inv(m)
    np.testing.assert_allclose(minv, inv, rtol=1e-12, atol=1e-12 * np.abs(inv).max())


@given(w=speeds)
def test_x_round_trip_and_rotor_speed_sum(x_prm: ModelParams, w: np.ndarray) -> None:
    """w -> u = M_bd w^2 -> w, and eq. (19)'s sum is sum_i s_i w_i = -w1 + w2 - w3 + w4 on X."""
    u = inputs_from_rotor_speeds(w, x_prm)
    np.testing.assert_allclose(u, x_matrix(x_prm.thrust_coeff, x_prm.drag_coeff) @ w**2, rtol=1e-12)
    np.testing.assert_allclose(rotor_speeds(u, x_prm), w, rtol=1e-7)
    assert gyro_rotor_speed(*u, x_prm) == pytest.approx(-w[0] + w[1] - w[2] + w[3], rel=1e-7, abs=1e-4)


def test_x_hover_and_input_meaning(x_prm: ModelParams) -> None:
    """Hover: four equal speeds, f(u) = 0. U2 > 0 (roll right) speeds up the left rotors 1, 4; U3 > 0 (nose up)
    the front rotors 1, 2; U4 > 0 (yaw right) the rotors 2, 4 whose drag torque is +z (down)."""
    u = hover_input(x_prm)
    w = rotor_speeds(u, x_prm)
    np.testing.assert_allclose(w, np.full(4, np.sqrt(x_prm.mass * x_prm.gravity / (4 * x_prm.thrust_coeff))),
                               rtol=1e-14)
    assert gyro_rotor_speed(*u, x_prm) == 0.0
    for k, faster in {1: (0, 3), 2: (0, 1), 3: (1, 3)}.items():
        v = u.copy()
        v[k] = 0.05 * (u[0] if k < 3 else u[0] * x_prm.arm_length)
        w = rotor_speeds(v, x_prm)
        slower = [i for i in range(4) if i not in faster]
        assert min(w[list(faster)]) > max(w[slower]), (k, w)


@given(w=speeds)
def test_rung3_rotors_make_the_moments_l_u2_l_u3_u4(x_prm: ModelParams, w: np.ndarray) -> None:
    """Rotor level: the four rotors of rung 3 (:func:`quadctl.plants.aero.rotor_wrench`, at rest in still air) at
    the Crazyflie's positions give the force -U1 e_z and the moments (L U2, L U3, U4) of u = M_bd w^2."""
    prm3 = aero.from_model_params(x_prm)
    np.testing.assert_allclose(np.column_stack([prm3.rotor_x, prm3.rotor_y, prm3.rotor_z]),
                               x_prm.arm_length * X_ROTORS, rtol=1e-15)
    np.testing.assert_array_equal(prm3.rotor_dir, X_SPINS)
    wrench = np.sum([aero.rotor_wrench(w[i], prm3.rotor_x[i], prm3.rotor_y[i], prm3.rotor_z[i], prm3.rotor_dir[i],
                                       0.0, 0.0, 0.0, 0.0, 0.0, 0.0, prm3) for i in range(4)], axis=0)
    u = inputs_from_rotor_speeds(w, x_prm)
    L = x_prm.arm_length
    np.testing.assert_allclose(wrench, [0.0, 0.0, -u[0], L * u[1], L * u[2], u[3]], rtol=1e-12,
                               atol=1e-12 * u[0] * L)


def test_realised_inputs_follow_the_layout(x_prm: ModelParams) -> None:
    """The rotors stage realises u = M_bd w^2 of the vehicle's layout, and of its failed rotor's coefficients."""
    w = np.array([1500.0, 1700.0, 1600.0, 1800.0])
    out = np.empty(4)
    realised_inputs(w, x_prm.thrust_coeff, x_prm.drag_coeff, x_prm.layout, -1, 1.0, out)
    np.testing.assert_allclose(out, x_matrix(x_prm.thrust_coeff, x_prm.drag_coeff) @ w**2, rtol=1e-14)
    realised_inputs(w, x_prm.thrust_coeff, x_prm.drag_coeff, x_prm.layout, 2, 0.5, out)
    np.testing.assert_allclose(out, x_matrix(x_prm.thrust_coeff, x_prm.drag_coeff) @ (w**2 * [1, 1, 0.5, 1]),
                               rtol=1e-14)


def test_x_aero_zeroed_equals_rung_2(x_prm: ModelParams) -> None:
    """The X vehicle on rung 3 without aerodynamics is rung 2 for u = M_bd w^2 and eq. (19)'s sum, on that layout
    (with a rotor inertia, so that the gyroscopic sum counts)."""
    prm = x_prm._replace(rotor_inertia=1e-8, rot_drag=1e-6, lin_drag=1e-3)
    prm3 = aero.from_model_params(prm)
    rng = np.random.default_rng(23)
    worst = 0.0
    for _ in range(500):
        x = rb.quaternion_state(np.concatenate([rng.uniform(-5, 5, 6), rng.uniform(-np.pi, np.pi, 3),
                                                rng.uniform(-10, 10, 3)]))
        w = rng.uniform(500.0, 2500.0, 4)
        wind = rng.uniform(-3.0, 3.0, 3)
        d2 = rb.derivatives(x, inputs_from_rotor_speeds(w, prm), prm, wind)
        worst = max(worst, float(np.abs(aero.derivatives(x, w, prm3, wind) - d2).max() / np.abs(d2).max()))
    assert worst < 1e-9, worst


def test_crazyflie_file_is_rotorpys_crazyflie(x_prm: ModelParams) -> None:
    """The library's Crazyflie on rung 3 is RotorPy's: the parameters field by field, and the state derivative
    equals ``Multirotor``'s at 2000 random states to 1e-9 of each block (RotorPy's positions carry
    0.70710678118 for 1/sqrt 2: 6e-13 relative)."""
    v = builtin_vehicle("crazyflie")
    c = v.aero
    ours = aero.from_model_params(x_prm, rotor_drag=c.rotor_drag, inflow_drag=c.inflow_drag, lift_coeff=c.lift_coeff,
                                  flap_coeff=c.flap_coeff, parasitic=c.parasitic, motor_tau=crazyflie["tau_m"])
    theirs = aero_params_from_rotorpy(crazyflie)
    for name, a, b in zip(aero.AeroParams._fields, ours, theirs, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-15, err_msg=name)
    rotorpy = Multirotor(crazyflie, aero=True)
    rng = np.random.default_rng(29)
    worst = 0.0
    for _ in range(2000):
        q = rng.normal(size=4)
        s = np.concatenate([rng.uniform(-10, 10, 3), rng.uniform(-8, 8, 3), q / np.linalg.norm(q),
                            rng.uniform(-15, 15, 3), rng.uniform(-6, 6, 3), rng.uniform(0, 2500, 4)])
        cmd = rng.uniform(0, 2500, 4)
        x, wind, w = from_rotorpy(s)
        d = aero.lagged_derivatives(np.concatenate([x, w]), cmd, ours, wind)
        mine, ref = to_rotorpy(d[:13], np.zeros(3), d[13:]), rotorpy._s_dot_fn(0.0, s, cmd)
        worst = max(worst, float(np.max(np.abs(mine - ref) / (np.abs(ref) + 1e-3 * np.abs(ref).max()))))
    assert worst < 1e-9, worst
