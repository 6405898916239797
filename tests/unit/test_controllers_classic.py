"""PID, LQR, FL and SMC attitude controllers (Sections 2.2.1-2.2.4, Table 2).

The expectations are derived from the control laws and their design models,
not from simulation output: the Riccati equation and its closed form for a
double integrator (LQR), the closed loops (39)-(42) and (48)-(51) on the
design model (32)-(35) (FL, SMC), integral action and the zero-order-hold
equivalent of the derivative filter (PID). The closed-loop runs use the
nonlinear attitude plant (12)-(17) of :mod:`quadctl.sim.attitude`.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg

from quadctl import builtin_vehicle
from quadctl.config import from_dict
from quadctl.controllers import AttitudeController, controller_class, make_controller
from quadctl.controllers.fl import FL, FLConfig
from quadctl.controllers.lqr import LQR, LQRConfig, lqr_gain
from quadctl.controllers.pid import PID, PIDConfig
from quadctl.controllers.smc import SMC, SMCConfig
from quadctl.errors import ConfigError
from quadctl.integrate import rk4_step_inplace
from quadctl.linearisation import attitude_linear_model
from quadctl.mixer import rotor_speeds
from quadctl.model import attitude_derivatives_into_kernel
from quadctl.params import ModelParams
from quadctl.sim.attitude import AttitudeRun, paper_initial_state, simulate_attitude

VEHICLE = builtin_vehicle()
PRM = VEHICLE.model_params()
SAT = VEHICLE.saturation
LQR_FIXED = {"q_order": "rates_angles"}  # Table 2's q read as (rates, angles): detectable
SMC_CORRECTED = {"k_d": [10.0, 10.0, 2.5]}  # Table 2's K_d x 50, the corrected preset's


def _axis_inertia_and_arm(prm: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """(I_i, L_i): roll and pitch moments are L U2, L U3; yaw is U4 itself."""
    return np.array([prm.Ix, prm.Iy, prm.Iz]), np.array([prm.arm_length, prm.arm_length, 1.0])


def _design_rhs(x: np.ndarray, u: np.ndarray, f: float, prm: ModelParams, sign: float) -> np.ndarray:
    """(p', q', r') of the design model, eqs. (33)-(35); ``sign`` of the I_R term in (34): -1 as
    printed; the I_R term of (33) carries prm.gyro_p_sign (-1 only in the 'reaction' reading)."""
    p, q, r = x[3:]
    ix, iy, iz, ir, kd, arm = prm.Ix, prm.Iy, prm.Iz, prm.rotor_inertia, prm.rot_drag, prm.arm_length
    return np.array(
        [
            ((iy - iz) * q * r - prm.gyro_p_sign * ir * q * f - kd * p + arm * u[0]) / ix,
            ((iz - ix) * p * r + sign * ir * p * f - kd * q + arm * u[1]) / iy,
            ((ix - iy) * p * q - kd * r + u[2]) / iz,
        ]
    )


def _gyro_at(u_prev: np.ndarray, prm: ModelParams, clip: bool) -> float:
    """f(u) of eq. (19) at (m g, u_prev), u_prev clipped to the saturation when ``clip``."""
    lo, hi = (a[1:] for a in SAT.arrays())
    u3 = np.clip(u_prev, lo, hi) if clip else u_prev
    w = rotor_speeds(np.array([prm.mass * prm.gravity, *u3]), prm)
    return float(w[0] - w[1] + w[2] - w[3])


def _call(controller: AttitudeController, x: np.ndarray, ref: np.ndarray, state: np.ndarray) -> np.ndarray:
    """One call of the compiled step from a given internal state (public kernel interface)."""
    controller.reset(1e-3)
    kern = controller.kernel()
    u = np.zeros(3)
    kern.step(0.0, x, ref, kern.params, state, u)
    return u


def _random_case(rng: np.random.Generator, rate_refs: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.concatenate([rng.uniform(-1.0, 1.0, 3), rng.uniform(-10.0, 10.0, 3)])
    ref = np.concatenate([rng.uniform(-0.5, 0.5, 3), rng.uniform(-2.0, 2.0, 6) if rate_refs else np.zeros(6)])
    u_prev = rng.uniform([-12.0, -12.0, -2.0], [12.0, 12.0, 2.0])  # partly beyond the bounds
    return x, ref, u_prev


def test_registered_by_name() -> None:
    for name, cls in (("pid", PID), ("lqr", LQR), ("fl", FL), ("smc", SMC)):
        assert controller_class(name) is cls
    assert isinstance(make_controller("fl", PRM, {"gain_reading": "cascade"}, SAT), FL)


# --------------------------------------------------------------------------- LQR


def test_lqr_printed_q_is_rejected_with_reason() -> None:
    """Table 2's q = (0,0,0,1,1,1) on (26)'s state leaves the angle modes unweighted."""
    with pytest.raises(ConfigError, match=r"lqr\.q .*not detectable"):
        make_controller("lqr", PRM, {"q_order": "angles_rates"}, SAT)
    # ... unless asked to accept the solver's gain, as the 'printed' preset does
    c = make_controller("lqr", PRM, {"q_order": "angles_rates", "undetectable": "accept"}, SAT)
    np.testing.assert_allclose(c.gain[:, :3], 0.0, atol=1e-9)


def test_lqr_scipy_returns_a_non_stabilising_gain_for_printed_q() -> None:
    """Why the check exists: scipy does not fail, it returns K = [0 | sqrt(q/r) I] with poles at 0."""
    a, b = attitude_linear_model(PRM)
    q, r = np.diag([0, 0, 0, 1.0, 1, 1]), 1e-4 * np.eye(3)
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    k = np.linalg.solve(r, b.T @ p)
    np.testing.assert_allclose(k[:, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(k[:, 3:], 100.0 * np.eye(3), rtol=1e-9)
    assert np.max(np.linalg.eigvals(a - b @ k).real) > -1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lqr_gain_solves_riccati_and_stabilises(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cfg = LQRConfig(q=tuple(rng.uniform(0.1, 10.0, 6)), r=tuple(rng.uniform(1e-4, 1e-2, 3)))
    k = lqr_gain(PRM, cfg)
    a, b = attitude_linear_model(PRM)
    q, r = cfg.q_matrix(), np.diag(cfg.r)
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    np.testing.assert_allclose(k, np.linalg.solve(r, b.T @ p))
    residual = a.T @ p + p @ a - p @ b @ np.linalg.solve(r, b.T @ p) + q
    assert np.abs(residual).max() < 1e-8 * np.abs(q).max()
    assert np.max(np.linalg.eigvals(a - b @ k).real) < 0.0


@pytest.mark.parametrize("q_order", ["angles_rates", "rates_angles"])
def test_lqr_gain_is_the_double_integrator_closed_form(q_order: str) -> None:
    """Per axis x'' = b u, Q = diag(q1, q2), R = r: k1 = sqrt(q1/r), k2 = sqrt(q2/r + 2 k1/b).

    From A^T P + P A - P B B^T P / r + Q = 0 with P = [[p1, p2], [p2, p3]]:
    (1,1) q1 = b^2 p2^2 / r, (2,2) 2 p2 + q2 = b^2 p3^2 / r, and K = b (p2, p3) / r.
    """
    q_angle, q_rate, r = np.array([3.0, 0.5, 2.0]), np.array([0.2, 1.5, 0.0]), np.array([1e-3, 4e-4, 1e-2])
    q = np.concatenate([q_angle, q_rate] if q_order == "angles_rates" else [q_rate, q_angle])
    k = lqr_gain(PRM, LQRConfig(q=tuple(q), r=tuple(r), q_order=q_order))
    inertia, arm = _axis_inertia_and_arm(PRM)
    b = arm / inertia
    k1 = np.sqrt(q_angle / r)
    k2 = np.sqrt(q_rate / r + 2.0 * k1 / b)
    expected = np.hstack([np.diag(k1), np.diag(k2)])
    np.testing.assert_allclose(k, expected, rtol=1e-9, atol=1e-9 * k.max())


def test_lqr_command_is_minus_k_times_error() -> None:
    c = make_controller("lqr", PRM, LQR_FIXED, SAT)
    rng = np.random.default_rng(5)
    x, ref, _ = _random_case(rng, rate_refs=True)
    np.testing.assert_allclose(_call(c, x, ref, np.zeros(0)), -c.gain @ (x - ref[:6]), rtol=1e-13)


# --------------------------------------------------------------------------- FL


def test_fl_printed_gains_give_a_slow_pole() -> None:
    """READING-NOTES: s^2 - D s + P with [D, P] = [-120, 38], [-50, 20] has a pole near -0.32 (-0.40).

    (120 - sqrt(120^2 - 4 * 38)) / 2 = 0.3175 and (50 - sqrt(50^2 - 4 * 20)) / 2 = 0.4033.
    """
    d_eff, p_eff = FLConfig().effective_gains()
    slow = [min(abs(np.roots([1.0, -d, p]))) for d, p in zip(d_eff, p_eff, strict=True)]
    np.testing.assert_allclose(slow, [0.3175, 0.3175, 0.4033], atol=1e-4)


def _fl_expected(cfg: FLConfig, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """x_{i+3}' of the closed loop, (40)-(42) extended to rate references (x'' = x''_ref + D e'... )."""
    d, p = np.array(cfg.d), np.array(cfg.p)
    d_eff, p_eff = {
        "printed": (d, p),
        "natural_frequency": (d, p * p),
        "cascade": (d, -d * p),
        "swapped": (-p, -d),
    }[cfg.gain_reading]
    return ref[6:9] + d_eff * (x[3:] - ref[3:6]) + p_eff * (ref[:3] - x[:3])


@pytest.mark.parametrize("gyro", ["vector", "printed", "reaction"])
@pytest.mark.parametrize("reading", ["printed", "natural_frequency", "cascade", "swapped"])
def test_fl_on_its_design_model_gives_the_linear_closed_loop(reading: str, gyro: str) -> None:
    prm = VEHICLE.model_params(gyro=gyro)
    cfg = FLConfig(gain_reading=reading)
    c = FL(prm, cfg, SAT)
    rng = np.random.default_rng(11)
    for _ in range(20):
        x, ref, u_prev = _random_case(rng, rate_refs=reading != "printed")
        u = _call(c, x, ref, u_prev.copy())
        f = _gyro_at(u_prev, prm, clip=True)
        got = _design_rhs(x, u, f, prm, prm.gyro_q_sign)
        np.testing.assert_allclose(got, _fl_expected(cfg, x, ref), rtol=1e-9, atol=1e-9)


def test_fl_printed_is_eq_40_at_zero_rate_reference() -> None:
    """(40)-(42) as printed: x4' = D1 x4 + P1 (x1ref - x1), with D, P from Table 2."""
    c = FL(PRM, FLConfig(gyro_feedback="zero"), None)
    x = np.array([0.3, -0.2, 0.1, 4.0, -3.0, 2.0])
    ref = np.array([0.1, 0.05, -0.2, 0, 0, 0, 0, 0, 0])
    u = _call(c, x, ref, np.zeros(3))
    got = _design_rhs(x, u, 0.0, PRM, PRM.gyro_q_sign)
    d, p = np.array([-120.0, -120.0, -50.0]), np.array([38.0, 38.0, 20.0])
    np.testing.assert_allclose(got, d * x[3:] + p * (ref[:3] - x[:3]), rtol=1e-12)


def test_fl_state_holds_the_previous_command_and_zero_option_ignores_it() -> None:
    x, ref = paper_initial_state(), np.zeros(9)
    held = np.array([5.0, -5.0, 1.0])
    c = FL(PRM, FLConfig(), SAT)
    state = held.copy()
    u = _call(c, x, ref, state)
    np.testing.assert_array_equal(state, u)
    u_zero = _call(FL(PRM, FLConfig(gyro_feedback="zero"), SAT), x, ref, held.copy())
    u_fresh = _call(c, x, ref, np.zeros(3))  # zero previous command: f = 0 (all rotors at hover speed)
    np.testing.assert_allclose(u_zero, u_fresh, rtol=1e-12)
    assert not np.allclose(u, u_zero)


def test_fl_config_rejects_unstable_gains() -> None:
    with pytest.raises(ConfigError, match=r"fl\.d\[0\].*not stable"):
        from_dict(FLConfig, {"d": [120.0, -120.0, -50.0]}, where="fl")
    with pytest.raises(ConfigError, match="gain_reading"):
        from_dict(FLConfig, {"gain_reading": "other"}, where="fl")


# --------------------------------------------------------------------------- SMC


def _smc_expected(cfg: SMCConfig, x: np.ndarray, ref: np.ndarray, prm: ModelParams) -> np.ndarray:
    """(49)-(51) with the sliding variable of (44): x'_ref + beta e' + K sat(s)."""
    beta, k_d = np.array(cfg.beta), np.array(cfg.k_d)
    inertia, arm = _axis_inertia_and_arm(prm)
    gain = k_d if cfg.k_d_placement == "inside" else k_d * arm / inertia
    rate_err = ref[3:6] - x[3:]
    s = rate_err + beta * (ref[:3] - x[:3])
    return ref[6:9] + beta * rate_err + gain * s / np.sqrt(s * s + cfg.a)


@pytest.mark.parametrize("gyro", ["vector", "printed", "reaction"])
@pytest.mark.parametrize("placement", ["outside", "inside"])
def test_smc_on_its_design_model_gives_eqs_48_51(placement: str, gyro: str) -> None:
    prm = VEHICLE.model_params(gyro=gyro)
    cfg = SMCConfig(k_d_placement=placement)
    c = SMC(prm, cfg, SAT)
    rng = np.random.default_rng(13)
    for _ in range(20):
        x, ref, u_prev = _random_case(rng, rate_refs=True)
        u = _call(c, x, ref, u_prev.copy())
        got = _design_rhs(x, u, _gyro_at(u_prev, prm, clip=True), prm, prm.gyro_q_sign)
        np.testing.assert_allclose(got, _smc_expected(cfg, x, ref, prm), rtol=1e-9, atol=1e-9)


def test_smc_sliding_variable_obeys_the_reaching_law() -> None:
    """On the design model with x_ref' = x_{i+3,ref}: s' = -K sat(s) (ref constant, zero rates)."""
    cfg = SMCConfig()
    c = SMC(PRM, cfg, None)
    rng = np.random.default_rng(17)
    x, _, u_prev = _random_case(rng, rate_refs=False)
    ref = np.concatenate([rng.uniform(-0.5, 0.5, 3), np.zeros(6)])
    u = _call(c, x, ref, u_prev.copy())
    xdd = _design_rhs(x, u, _gyro_at(u_prev, PRM, clip=False), PRM, PRM.gyro_q_sign)
    beta = np.array(cfg.beta)
    s = -x[3:] + beta * (ref[:3] - x[:3])
    s_dot = -xdd - beta * x[3:]
    inertia, arm = _axis_inertia_and_arm(PRM)
    reaching = np.array(cfg.k_d) * arm / inertia * s / np.sqrt(s * s + cfg.a)
    np.testing.assert_allclose(s_dot, -reaching, rtol=1e-9)


# --------------------------------------------------------------------------- PID


@pytest.mark.parametrize("dt", [1e-3, 2e-2])
def test_pid_derivative_filter_matches_continuous_step_response(dt: float) -> None:
    """ZOH equivalent of Kd N s/(s+N): a unit error step gives Kd N exp(-N t) at every sample."""
    cfg = PIDConfig(kp=(0.0,) * 3, ki=(0.0,) * 3)
    c = PID(PRM, cfg, None)
    c.reset(dt)
    x = np.array([-1.0, -1.0, -1.0, 0.0, 0.0, 0.0])  # error ref - angle = +1 from t = 0
    t = np.arange(200) * dt
    u = np.array([c.command(tk, x, np.zeros(9)) for tk in t])
    expected = np.outer(0.23 * 49.74 * np.exp(-49.74 * t), np.ones(3))
    np.testing.assert_allclose(u, expected, rtol=1e-10, atol=1e-12)


def test_pid_filter_init_error_has_no_derivative_kick() -> None:
    c = PID(PRM, PIDConfig(ki=(0.0,) * 3, filter_init="error"), None)
    c.reset(1e-3)
    x = np.array([0.2, -0.1, 0.3, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(c.command(0.0, x, np.zeros(9)), -0.56 * x[:3], rtol=1e-12)


def test_pid_rate_derivative_uses_measured_rates() -> None:
    c = PID(PRM, PIDConfig(derivative="rate"), None)
    c.reset(1e-3)
    x = np.array([0.2, -0.1, 0.3, 1.0, -2.0, 3.0])
    ref = np.array([0, 0, 0, 0.5, 0.5, 0.5, 0, 0, 0])
    np.testing.assert_allclose(c.command(0.0, x, ref), -0.56 * x[:3] + 0.23 * (ref[3:6] - x[3:]), rtol=1e-12)


def _run_with_disturbance(cfg: PIDConfig, force: np.ndarray, duration: float, dt: float = 2e-3) -> np.ndarray:
    """Nonlinear attitude plant with a constant input disturbance (N, N, N m) added after saturation."""
    c = PID(PRM, cfg, SAT)
    c.reset(dt)
    lo, hi = (a[1:] for a in SAT.arrays())
    x = np.zeros(6)
    work = np.empty((5, 6))
    for k in range(int(round(duration / dt))):
        u = np.clip(c.command(k * dt, x, np.zeros(9)), lo, hi) + force
        rk4_step_inplace(attitude_derivatives_into_kernel, x, u, PRM, dt, work)
    return x


def test_pid_integral_action_removes_a_constant_disturbance() -> None:
    """A constant torque L*d on roll: PD leaves phi = d / Kp, PID drives it to zero."""
    force = np.array([0.1, -0.05, 0.01])
    x_pid = _run_with_disturbance(PIDConfig(), force, 40.0)
    np.testing.assert_allclose(x_pid[:3], 0.0, atol=1e-4)
    x_pd = _run_with_disturbance(PIDConfig(ki=(0.0,) * 3), force, 40.0)
    np.testing.assert_allclose(x_pd[:3], force / 0.56, rtol=1e-3)


def test_pid_clamping_holds_the_integrator_while_saturated() -> None:
    x = np.array([-1.0, 1.0, 0.5, 0.0, 0.0, 0.0])  # large errors: every output saturated
    for mode, grows in (("none", True), ("clamping", False)):
        c = PID(PRM, PIDConfig(kp=(100.0,) * 3, anti_windup=mode), SAT)
        c.reset(1e-3)
        kern = c.kernel()
        u = np.zeros(3)
        for k in range(10):
            kern.step(k * 1e-3, x, np.zeros(9), kern.params, kern.state, u)
        expected = 10 * 1e-3 * (-x[:3]) if grows else np.zeros(3)
        np.testing.assert_allclose(kern.state[:3], expected, rtol=1e-12, atol=1e-15)


def test_pid_clamping_needs_the_bounds() -> None:
    c = PID(PRM, PIDConfig(anti_windup="clamping"), None)
    with pytest.raises(ConfigError, match="saturation"):
        c.reset(1e-3)


# --------------------------------------------------------------------------- closed loop

#: (name, config, horizon s): the defaults, and LQR with Table 2's q read as (rates, angles).
STABLE = [
    ("pid", None, 20.0),
    ("lqr", LQR_FIXED, 5.0),
    ("fl", None, 20.0),
    ("fl", {"gain_reading": "natural_frequency"}, 5.0),
    ("fl", {"gain_reading": "cascade"}, 5.0),
    ("smc", None, 20.0),
]


def _settled(run: AttitudeRun) -> bool:
    """Angles within 1 deg and rates within 0.1 rad/s over the last second."""
    tail = run.x[-int(round(1.0 / run.dt)) :]
    return bool(np.abs(tail[:, :3]).max() < np.deg2rad(1.0) and np.abs(tail[:, 3:]).max() < 0.1)


@pytest.mark.parametrize(("name", "cfg", "horizon"), STABLE)
def test_stabilises_from_the_paper_initial_state(name: str, cfg: dict | None, horizon: float) -> None:
    c = make_controller(name, PRM, cfg, SAT)
    run = simulate_attitude(c, PRM, SAT, paper_initial_state(), horizon, 1e-3)
    assert run.status == "ok", run.reason
    assert _settled(run)


GRID = [s for s in STABLE if (s[0] != "fl" or s[1] is None) and s[0] != "smc"] + [("smc", SMC_CORRECTED, 5.0)]


def _grid() -> list[np.ndarray]:
    return [np.array([*a, *r]) for a in itertools.product(np.deg2rad([-60.0, 60.0]), repeat=3)
            for r in itertools.product([-10.0, 10.0], repeat=3)]


@pytest.mark.parametrize(("name", "cfg", "horizon"), GRID)
def test_stabilises_on_a_grid_of_initial_states(name: str, cfg: dict | None, horizon: float) -> None:
    """Angles +-60 deg and rates +-10 rad/s, every sign combination (64 runs), within the default envelope."""
    c = make_controller(name, PRM, cfg, SAT)
    failures = []
    for x0 in _grid():
        run = simulate_attitude(c, PRM, SAT, x0, horizon, 1e-3)
        if run.status != "ok" or not _settled(run):
            failures.append((np.rad2deg(x0[:3]).round(), x0[3:], run.reason))
    assert not failures, failures


def test_table2_smc_gains_tip_over_from_part_of_the_grid() -> None:
    """Table 2's K_d takes seconds to reach the sliding surface (module docstring of smc.py): meanwhile
    the angle error drifts towards s / beta, and from some grid states the roll passes 90 deg."""
    c = make_controller("smc", PRM, None, SAT)
    runs = [simulate_attitude(c, PRM, SAT, x0, 3.0, 1e-3) for x0 in _grid()]
    tipped = [r for r in runs if r.outcome.cause == "tilt_envelope"]
    assert 0 < len(tipped) < len(runs)
    assert all(r.metrics["max_tilt_deg"] > 85.0 for r in tipped)


@pytest.mark.parametrize(("axis", "pole"), [(0, -0.3175), (1, -0.3175), (2, -0.4033)])
def test_fl_printed_decays_at_the_slow_pole_on_the_nonlinear_plant(axis: int, pole: float) -> None:
    """One axis excited (20 deg, 10 rad/s): the nonlinear plant is then exactly the design model
    (no coupling, Euler rate = body rate), so Table 2's [D, P] as printed decay as exp(pole t)."""
    c = make_controller("fl", PRM, None, SAT)
    x0 = np.zeros(6)
    x0[axis], x0[3 + axis] = np.deg2rad(20.0), 10.0
    run = simulate_attitude(c, PRM, SAT, x0, 10.0, 1e-3)
    i5, i10 = int(5.0 / run.dt), int(10.0 / run.dt)
    assert np.log(abs(run.x[i10, axis] / run.x[i5, axis])) / 5.0 == pytest.approx(pole, rel=1e-3)


def test_smc_inside_reading_has_not_converged_after_20_s() -> None:
    """Documented failure: K_d as an angular acceleration (rad/s^2) makes reaching take ~|s0|/K_d.

    From the paper's state, s0 = -10 - beta * 20 deg = -17.0 rad/s (roll) and -11.7 rad/s (yaw):
    |s0| / K_d = 85 s and 235 s, against 2.2 s and 2.2 s for the force reading
    (K_d L/I = 7.7 rad/s^2, K_d / I_z = 5.3 rad/s^2). Meanwhile s is held and the angle errors
    go to s / beta, i.e. roll and pitch near 50 deg, yaw past 130 deg.
    """
    c = make_controller("smc", PRM, {"k_d_placement": "inside"}, SAT)
    run = simulate_attitude(c, PRM, SAT, paper_initial_state(), 20.0, 1e-3)
    assert run.status == "ok", run.reason
    assert not _settled(run)
    assert np.rad2deg(np.abs(run.x[-1, :3])).max() > 30.0


ENGINE_CASES = [("pid", {"anti_windup": "clamping"}), ("lqr", LQR_FIXED), ("fl", None), ("smc", None)]


@pytest.mark.parametrize(("name", "cfg"), ENGINE_CASES)
def test_compiled_and_python_engines_agree(name: str, cfg: dict | None) -> None:
    x0 = paper_initial_state()
    runs = [
        simulate_attitude(make_controller(name, PRM, cfg, SAT), PRM, SAT, x0, 0.5, 1e-3, engine=e)
        for e in ("compiled", "python")
    ]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    np.testing.assert_array_equal(runs[0].u, runs[1].u)
    np.testing.assert_array_equal(runs[0].u_cmd, runs[1].u_cmd)
