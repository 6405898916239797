"""The nonlinear MPC attitude controller, eq. (52): bounds, optimality, model, closed loop, config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from quadctl.codegen import compiler
from quadctl.config import from_dict
from quadctl.controllers import controller_class, make_controller
from quadctl.controllers.mpc import MPC, MPCConfig
from quadctl.errors import ConfigError
from quadctl.integrate import rk4_step
from quadctl.mixer import gyro_rotor_speed
from quadctl.model import (
    attitude_derivatives,
    attitude_derivatives_into,
    euler_kinematics,
    rotational_dynamics,
)
from quadctl.params import builtin_vehicle
from quadctl.sim.attitude import AttitudeRun, paper_initial_state, simulate_attitude
from quadctl.study import load_study

VEHICLE = builtin_vehicle()
PRM = VEHICLE.model_params()
SAT = VEHICLE.saturation
LOWER = np.array(SAT.lower[1:])
UPPER = np.array(SAT.upper[1:])
REF = np.zeros(9)


@pytest.fixture(scope="module")
def paper_flight() -> tuple[MPC, AttitudeRun]:
    """Section 3.1 closed loop with the default (sqpmethod) MPC, 3 s at dt = 1 ms: controller and run."""
    c = MPC(PRM, None, SAT)
    return c, simulate_attitude(c, PRM, SAT, paper_initial_state(), 3.0, 1e-3, engine="python")


@pytest.fixture(scope="module")
def paper_run_sqp(paper_flight: tuple[MPC, AttitudeRun]) -> AttitudeRun:
    """The run of :func:`paper_flight`."""
    return paper_flight[1]


def test_registered_python_controller_with_table2_defaults() -> None:
    c = make_controller("mpc", PRM, None, SAT)
    assert controller_class("mpc") is MPC and isinstance(c, MPC)
    assert c.kernel() is None
    assert c.sample_time == 0.01
    cfg = c.config
    assert (cfg.Ts, cfg.Tp, cfg.Tz) == (0.01, 0.1, 0.05)
    assert cfg.Q == (10.0, 10.0, 1.0, 0.0, 0.0, 0.0) and cfg.P == (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    assert cfg.R == (1e-4, 1e-4, 1e-4)
    assert (cfg.blocks, cfg.steps_per_block) == (2, 5)
    np.testing.assert_array_equal(c.u_lower, LOWER)
    np.testing.assert_array_equal(c.u_upper, UPPER)


def test_commands_stay_within_bounds(paper_run_sqp: AttitudeRun) -> None:
    u = paper_run_sqp.u_cmd
    assert np.all(u >= LOWER - 1e-9) and np.all(u <= UPPER + 1e-9)
    # The paper's initial condition drives the first solves onto the bounds.
    assert np.any(np.isclose(np.abs(u[0]), UPPER))


@pytest.mark.parametrize("solver", ["sqpmethod", "ipopt"])
def test_optimal_cost_below_zero_input_cost(solver: str) -> None:
    c = MPC(PRM, MPCConfig(solver=solver), SAT)
    rng = np.random.default_rng(1)
    bound = np.array([0.4] * 3 + [5.0] * 3)
    states = [paper_initial_state()] + [rng.uniform(-bound, bound) for _ in range(4)]
    for x in states:
        c.reset(c.sample_time)
        blocks = c.solve(x, REF)
        assert blocks.shape == (2, 3)
        assert np.all(blocks >= LOWER - 1e-9) and np.all(blocks <= UPPER + 1e-9)
        j_opt = c.cost(x, REF, blocks)
        assert j_opt == pytest.approx(c.last_cost, rel=1e-9)
        assert j_opt < c.cost(x, REF, np.zeros((2, 3)))


def test_cost_is_the_discretised_eq52() -> None:
    """J = trapezoid of x_err' Q x_err on the Ts grid + Tz sum u' R u + x_err(Tp)' P x_err(Tp)."""
    c = MPC(PRM, None, SAT)
    x = paper_initial_state()
    blocks = np.array([[1.0, -2.0, 0.3], [-0.5, 0.7, -0.1]])
    traj = c.predict(x, blocks)
    q, r, p = (np.array(v) for v in (c.config.Q, c.config.R, c.config.P))
    stage = (traj**2) @ q
    integral = 0.01 * (stage.sum() - 0.5 * (stage[0] + stage[-1])) + 0.05 * ((blocks**2) @ r).sum()
    assert c.cost(x, REF, blocks) == pytest.approx(integral + traj[-1] ** 2 @ p, rel=1e-12)


def _design_rk4(x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
    """RK4 step of eqs. (32)-(35): angle rates = body rates, body-rate rows of the plant."""

    def f(xa: np.ndarray) -> np.ndarray:
        return np.concatenate([xa[3:], attitude_derivatives(xa, u, PRM)[3:]])

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("gyro", ["held", "exact"])
@pytest.mark.parametrize("substeps", [1, 2, 4])
@pytest.mark.parametrize("model", ["plant", "design"])
def test_prediction_model_is_the_plant_or_the_design_model(substeps: int, model: str, gyro: str) -> None:
    """Each Ts interval of the prediction equals `substeps` RK4 steps of the numba plant
    (eqs. 12-17) or of the design model (32)-(35) built from the plant's rate rows: with f(u)
    of eq. (19) held at the blocks themselves, or exact (which ignores the held blocks)."""
    c = MPC(PRM, MPCConfig(substeps=substeps, prediction_model=model, gyro_speed=gyro), SAT)
    x0 = paper_initial_state()
    blocks = np.array([[-8.0, 5.0, 1.0], [3.0, -2.0, -0.5]])
    traj = c.predict(x0, blocks, gyro_blocks=blocks if gyro == "held" else np.ones((2, 3)))
    assert traj.shape == (11, 6)
    x = x0.copy()
    for k in range(10):
        for _ in range(substeps):
            if model == "plant":
                x = rk4_step(attitude_derivatives_into, x, blocks[k // 5], PRM, 0.01 / substeps)
            else:
                x = _design_rk4(x, blocks[k // 5], 0.01 / substeps)
        np.testing.assert_allclose(traj[k + 1], x, rtol=1e-11, atol=1e-12)
    # ... and stays close to the plant as simulated (RK4 at dt = 1 ms) over one Ts; the design
    # model drops the Euler kinematics, which at 20 deg and 10 rad/s costs about 0.05 per Ts.
    fine = x0.copy()
    for _ in range(10):
        fine = rk4_step(attitude_derivatives_into, fine, blocks[0], PRM, 1e-3)
    assert np.max(np.abs(traj[1] - fine)) < (1e-3 if model == "plant" else 1e-1)


@pytest.mark.parametrize("model", ["plant", "design"])
def test_held_rotor_speed_is_eq19_at_the_held_blocks(model: str) -> None:
    """gyro_speed = "held": block j predicts with the plant's rotational dynamics (12)-(14) at
    omega_r = f(m g, gyro_blocks_j) of eq. (19), a constant, whatever the input blocks."""
    c = MPC(PRM, MPCConfig(prediction_model=model, substeps=1), SAT)
    x0 = paper_initial_state()
    blocks = np.array([[-8.0, 5.0, 1.0], [3.0, -2.0, -0.5]])
    hold = np.array([[2.0, -6.0, -0.9], [-4.0, 1.0, 0.7]])
    omega = [gyro_rotor_speed(PRM.mass * PRM.gravity, *h, PRM) for h in hold]
    assert min(abs(w) for w in omega) > 100.0  # the term matters (rad/s)

    def f(xa: np.ndarray, u: np.ndarray, w: float) -> np.ndarray:
        s, co = np.sin(xa[:2]), np.cos(xa[:2])
        eul = euler_kinematics(s[0], co[0], s[1], co[1], *xa[3:]) if model == "plant" else xa[3:]
        return np.array([*eul, *rotational_dynamics(*xa[3:], *u, w, PRM)])

    traj = c.predict(x0, blocks, gyro_blocks=hold)
    x = x0.copy()
    for k in range(10):
        u, w, h = blocks[k // 5], omega[k // 5], 0.01
        k1 = f(x, u, w)
        k2 = f(x + 0.5 * h * k1, u, w)
        k3 = f(x + 0.5 * h * k2, u, w)
        k4 = f(x + h * k3, u, w)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        np.testing.assert_allclose(traj[k + 1], x, rtol=1e-11, atol=1e-12)
    # The default is the shifted previous plan; a fresh controller holds f(0) = 0.
    np.testing.assert_array_equal(c.gyro_blocks, np.zeros((2, 3)))
    np.testing.assert_array_equal(c.predict(x0, blocks), c.predict(x0, blocks, gyro_blocks=np.zeros((2, 3))))


def test_stabilises_the_nonlinear_plant_from_the_paper_initial_condition(paper_run_sqp: AttitudeRun) -> None:
    run = paper_run_sqp
    assert run.status == "ok"
    assert np.all(np.abs(run.x[-1, :3]) < 1e-5)
    assert np.all(np.abs(run.x[-1, 3:]) < 1e-4)
    # Settled within the first second.
    assert np.all(np.abs(run.x[run.t >= 1.0, :3]) < 1e-2)


def test_sqpmethod_and_ipopt_agree_in_closed_loop(paper_run_sqp: AttitudeRun) -> None:
    """The fast solver (tolerance 1e-6, at most 20 iterations) follows the IPOPT reference.

    With f(u) of eq. (19) held (smooth prediction) they agree to 1e-6 rad in the
    angles and 3e-5 in the inputs; with the kinks of the exact f the gaps
    reached 2e-3 rad/s in r near t = 0.19 s.
    """
    ipopt = MPC(PRM, MPCConfig(solver="ipopt"), SAT)
    ref = simulate_attitude(ipopt, PRM, SAT, paper_initial_state(), 1.0, 1e-3, engine="python")
    fast = paper_run_sqp
    n = ref.t.size
    np.testing.assert_allclose(fast.x[:n, :3], ref.x[:, :3], atol=1e-5)
    np.testing.assert_allclose(fast.x[:n, 3:], ref.x[:, 3:], atol=2e-4)
    np.testing.assert_allclose(fast.u_cmd[: n - 1], ref.u_cmd[: n - 1], atol=2e-4)

    def l2x(run: AttitudeRun) -> float:
        return float(np.sum(np.sqrt(np.sum(run.x[:n, :3] ** 2, axis=0) * run.dt)))

    assert l2x(fast) == pytest.approx(l2x(ref), rel=1e-4)


def test_receding_every_tz_holds_the_first_block() -> None:
    c = MPC(PRM, MPCConfig(receding="Tz"), SAT)
    run = simulate_attitude(c, PRM, SAT, paper_initial_state(), 0.5, 1e-3, engine="python")
    assert run.status == "ok"
    assert c.solves == 10  # one solve per Tz = 50 ms over 0.5 s
    u = run.u_cmd[:-1].reshape(10, 50, 3)
    np.testing.assert_array_equal(u, np.repeat(u[:, :1], 50, axis=1))


def test_warm_start_from_the_shifted_plan_saves_iterations() -> None:
    """Along the transient, warm-started solves need fewer SQP iterations than cold ones (u = 0)."""
    warm = MPC(PRM, None, SAT)
    cold = MPC(PRM, None, SAT)
    warm.reset(0.01)
    x = paper_initial_state()
    iterations = np.zeros((30, 2), dtype=int)
    for k in range(30):
        u = warm.command(0.01 * k, x, REF)
        iterations[k, 0] = warm.last_stats()["iter_count"]
        cold.reset(0.01)  # the same problem (the held f of eq. 19), started from u = 0
        np.testing.assert_allclose(cold.solve(x, REF, gyro_blocks=warm.gyro_blocks)[0], u, atol=1e-4)
        iterations[k, 1] = cold.last_stats()["iter_count"]
        for _ in range(10):  # the plant over one Ts
            x = rk4_step(attitude_derivatives_into, x, u, PRM, 1e-3)
    assert iterations[0, 0] == iterations[0, 1]  # the first solve is cold
    assert iterations[:, 0].sum() < 0.9 * iterations[:, 1].sum()


def test_the_interpreted_fallback_flies_the_compiled_solvers_bits(
    paper_flight: tuple[MPC, AttitudeRun], monkeypatch: pytest.MonkeyPatch
) -> None:
    """With no C compiler (QUADCTL_CC = "none") sqpmethod evaluates the same functions in CasADi's
    virtual machine: the same closed loop to the last bit, the same solver statistics."""
    compiled_mpc, compiled_run = paper_flight
    monkeypatch.setenv("QUADCTL_CC", "none")
    c = MPC(PRM, None, SAT)
    assert c.codegen == "not built yet"
    run = simulate_attitude(c, PRM, SAT, paper_initial_state(), 3.0, 1e-3, engine="python")
    assert c.codegen.startswith("interpreted: no C compiler")
    if compiler() is not None:
        assert compiled_mpc.codegen in ("compiled", "cached")
    np.testing.assert_array_equal(run.x, compiled_run.x)
    np.testing.assert_array_equal(run.u_cmd, compiled_run.u_cmd)
    assert c.solver_stats() == compiled_mpc.solver_stats()


@pytest.mark.skipif(compiler() is None, reason="no C compiler")
def test_weights_are_parameters_of_the_compiled_library(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Q, R, P are entries of the solver's parameter vector: new weights (a tuning run) load the
    library built for the first ones (only which weights are zero is part of the code); the
    solve is that of the interpreted functions."""
    monkeypatch.setenv("QUADCTL_CACHE_DIR", str(tmp_path))
    x = paper_initial_state()
    first = MPC(PRM, MPCConfig(Q=(5.0, 20.0, 1.0, 0.1, 0.1, 0.1)), SAT)
    first.solve(x, REF)
    assert first.codegen == "compiled"
    weights = {"Q": (30.0, 3.0, 2.0, 0.5, 0.3, 0.2), "R": (1e-3, 2e-4, 1e-5), "P": (2.0, 0.5, 3.0, 0.0, 0.0, 0.0)}
    again = MPC(PRM, MPCConfig(**weights), SAT)
    plan = again.solve(x, REF)
    assert again.codegen == "cached"
    assert len(list(tmp_path.glob("*.so"))) == 1
    monkeypatch.setenv("QUADCTL_CC", "none")
    interpreted = MPC(PRM, MPCConfig(**weights), SAT)
    np.testing.assert_array_equal(interpreted.solve(x, REF), plan)
    assert interpreted.last_cost == again.last_cost


def test_every_solve_is_checked_and_counted(paper_flight: tuple[MPC, AttitudeRun]) -> None:
    c, run = paper_flight
    assert run.status == "ok"
    assert c.solver_stats() == {"solves": 300, "unconverged": 0, "worst": None}
    assert c.solves == 300 and c.failure == ""


def test_unconverged_solve_is_applied_projected_and_reported() -> None:
    """unconverged = "apply": the iterate within the bounds, counted, the worst one kept."""
    c = MPC(PRM, MPCConfig(sqp_max_iter=1), SAT)
    c.reset(c.sample_time)
    x = paper_initial_state()
    blocks = c.solve(x, REF)  # the plan is the projected iterate, and the report describes it
    assert np.all(blocks >= LOWER) and np.all(blocks <= UPPER)
    assert c.last_cost == pytest.approx(c.cost(x, REF, blocks), rel=1e-12)
    assert c.solver_stats()["worst"]["cost"] == c.last_cost and c.solver_stats()["worst"]["t"] is None
    c.reset(c.sample_time)
    worst = []
    for k in range(5):
        u = c.command(0.25 + 0.01 * k, x, REF)
        assert c.failure == ""
        assert np.all(np.isfinite(u)) and np.all(u >= LOWER) and np.all(u <= UPPER)
        stats = c.solver_stats()
        assert (stats["solves"], stats["unconverged"]) == (k + 1, k + 1)
        worst.append(stats["worst"])
        x = x * 0.9
    first = worst[0]
    assert first["t"] == 0.25
    assert first["status"] == "Maximum_Iterations_Exceeded" and first["iterations"] == 1
    assert first["optimality_error"] > 1e-4  # well away from a minimum (N, N m)
    errors = [w["optimality_error"] for w in worst]
    assert errors == sorted(errors)  # the worst so far
    c.reset(c.sample_time)
    assert c.solver_stats() == {"solves": 0, "unconverged": 0, "worst": None}


def test_fail_policy_fails_the_flight_at_the_first_unconverged_solve() -> None:
    c = MPC(PRM, MPCConfig(sqp_max_iter=1, unconverged="fail"), SAT)
    c.reset(c.sample_time)
    assert np.all(np.isnan(c.command(0.25, paper_initial_state(), REF)))
    assert c.failure.startswith(
        "MPC solve at t = 0.2500 s did not converge: Maximum_Iterations_Exceeded after 1 iterations"
    )
    assert "\n" not in c.failure
    assert np.all(np.isnan(c.command(0.26, np.zeros(6), REF)))  # the flight stays failed
    assert c.solver_stats()["solves"] == 1
    c.reset(c.sample_time)
    assert c.failure == ""
    np.testing.assert_array_equal(c.command(0.0, np.zeros(6), REF), np.zeros(3))  # converged: at rest


def test_fail_policy_flies_the_paper_transient() -> None:
    """With the default solver no solve of the Section 3.1 transient is unconverged."""
    c = MPC(PRM, MPCConfig(unconverged="fail"), SAT)
    run = simulate_attitude(c, PRM, SAT, paper_initial_state(), 0.5, 1e-3, engine="python")
    assert run.status == "ok" and c.failure == "" and np.all(np.isfinite(run.u_cmd))
    assert c.solver_stats()["unconverged"] == 0


def test_non_finite_solve_fails_the_flight_whatever_the_policy() -> None:
    c = MPC(PRM, None, SAT)
    c.reset(c.sample_time)
    x = paper_initial_state()
    x[3] = np.nan
    assert np.all(np.isnan(c.command(0.5, x, REF)))
    assert c.failure.startswith("MPC solve at t = 0.5000 s did not converge")
    assert c.failure.endswith("non-finite iterate or cost")
    assert c.solver_stats()["worst"]["optimality_error"] == np.inf


@pytest.mark.parametrize("policy", ["apply", "fail"])
def test_ipopt_failure_on_the_exact_model_is_reported(policy: str) -> None:
    """The printed preset's first solve: IPOPT on the exact f(u) of eq. (19) fails near its kinks
    (its iterate is 8 N off the optimum); it is counted, and fails the flight under "fail"."""
    study = load_study("printed")
    prm, sat = study.vehicle.model_params(study.config.gyro), study.vehicle.saturation
    exact = MPC(prm, MPCConfig(solver="ipopt", gyro_speed="exact", unconverged=policy), sat)
    held = MPC(prm, MPCConfig(solver="ipopt"), sat)
    for c in (exact, held):
        c.reset(c.sample_time)
    u = exact.command(0.0, paper_initial_state(), REF)
    u_held = held.command(0.0, paper_initial_state(), REF)
    worst = exact.solver_stats()["worst"]
    assert exact.solver_stats()["unconverged"] == 1
    assert worst["t"] == 0.0 and worst["status"] != "Solve_Succeeded" and worst["optimality_error"] > 1.0
    if policy == "apply":
        assert exact.failure == "" and np.max(np.abs(u - u_held)) > 5.0
    else:
        assert np.all(np.isnan(u)) and worst["status"] in exact.failure
    assert held.solver_stats()["unconverged"] == 0
    np.testing.assert_allclose(u_held, sat.lower[1:])  # the converged first move: on the bounds


#: The 50-state check: angles within +-60 deg, rates within +-10 rad/s, reference zero.
_STATE_BOUND = np.array([np.deg2rad(60.0)] * 3 + [10.0] * 3)
_OPTIMUM_RTOL = 1e-6


def _starts(rng: np.random.Generator) -> list[np.ndarray]:
    """IPOPT's starting points: zero, the 8 corners of the input box on both blocks, the 8
    corners on block 1 with the opposite corner on block 2, and 8 random points in the box."""
    corners = [np.where(np.array(bits) > 0, UPPER, LOWER) for bits in np.ndindex(2, 2, 2)]
    starts = [np.zeros((2, 3))]
    starts += [np.array([c, c]) for c in corners] + [np.array([c, LOWER + UPPER - c]) for c in corners]
    return starts + [rng.uniform(LOWER, UPPER, (2, 3)) for _ in range(8)]


@pytest.fixture(scope="module")
def cold_optima() -> tuple[np.ndarray, np.ndarray]:
    """50 seeded states and the multi-start IPOPT optimum of the default MPC's cold problem from each."""
    states = np.random.default_rng(2023).uniform(-_STATE_BOUND, _STATE_BOUND, (50, 6))
    ipopt = MPC(PRM, MPCConfig(solver="ipopt"), SAT)
    starts = _starts(np.random.default_rng(7))
    optima = np.zeros(len(states))
    for i, x in enumerate(states):
        costs = []
        for w0 in starts:
            ipopt.reset(ipopt.sample_time)
            ipopt.solve(x, REF, initial=w0, gyro_blocks=np.zeros((2, 3)))  # cold: f held at f(0) = 0
            costs.append(ipopt.last_cost)
        optima[i] = min(costs)
    return states, optima


def _cold_gaps(config: MPCConfig, states: np.ndarray, optima: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative cost gap to the optimum and whether solver_stats reported the solve, per state."""
    c = MPC(PRM, config, SAT)
    gaps, reported = np.zeros(len(states)), np.zeros(len(states), dtype=bool)
    for i, x in enumerate(states):
        c.reset(c.sample_time)
        c.solve(x, REF)
        np.testing.assert_array_equal(c.gyro_blocks, np.zeros((2, 3)))  # the problem IPOPT solved
        gaps[i] = (c.last_cost - optima[i]) / optima[i]
        reported[i] = c.solver_stats()["unconverged"] == 1
    return gaps, reported


@pytest.mark.slow
def test_default_solver_reaches_the_multistart_optimum_from_random_states(
    cold_optima: tuple[np.ndarray, np.ndarray],
) -> None:
    """Cold solves (right after reset) from 50 random states reach the best of 25 IPOPT starts
    to 1e-6 (relative) on at least 49, and every one that does not is reported."""
    states, optima = cold_optima
    gaps, reported = _cold_gaps(MPCConfig(), states, optima)
    assert np.all(gaps > -_OPTIMUM_RTOL)  # no solve beats the reference: the multi-start is sound
    assert np.sum(gaps <= _OPTIMUM_RTOL) >= 49, f"gaps {np.sort(gaps)[-3:]}"
    assert np.all(reported[gaps > _OPTIMUM_RTOL])


@pytest.mark.slow
def test_the_optimum_check_catches_a_solver_stopped_early(cold_optima: tuple[np.ndarray, np.ndarray]) -> None:
    """The same check fails a solver capped at 2 SQP iterations, and every miss is reported."""
    states, optima = cold_optima
    gaps, reported = _cold_gaps(MPCConfig(sqp_max_iter=2), states, optima)
    assert np.sum(gaps <= _OPTIMUM_RTOL) < 49
    assert np.all(reported[gaps > _OPTIMUM_RTOL])


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"Tz": 0.03}, r"mpc\.Tp = 0\.1 s must be a whole multiple .* of mpc\.Tz = 0\.03 s"),
        ({"Ts": 0.02}, r"mpc\.Tz = 0\.05 s must be a whole multiple .* of mpc\.Ts = 0\.02 s"),
        ({"Tz": 0.2}, r"mpc\.Tp = 0\.1 s must be a whole multiple \(>= 1\) of mpc\.Tz = 0\.2 s"),
        ({"Tp": -0.1}, r"mpc\.Tp: expected a finite number > 0 \(s\), got -0\.1"),
        ({"Q": (10.0, 10.0, 1.0, 0.0, 0.0)}, r"mpc\.Q: expected a list of 6 finite numbers"),
        ({"R": (1e-4, 0.0, 1e-4)}, r"mpc\.R\[1\]: expected a list of 3 finite numbers > 0"),
        ({"solver": "fmincon"}, r"mpc\.solver: expected one of 'sqpmethod', 'ipopt'"),
        ({"gyro_speed": "smooth"}, r"mpc\.gyro_speed: expected one of 'held', 'exact'"),
        ({"unconverged": "ignore"}, r"mpc\.unconverged: expected one of 'apply', 'fail'"),
    ],
)
def test_bad_config_raises_config_error(changes: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        MPCConfig(**changes)
    with pytest.raises(ConfigError, match=message):
        raw = {k: list(v) if isinstance(v, tuple) else v for k, v in changes.items()}
        from_dict(MPCConfig, raw, where="mpc")


def test_needs_bounds_and_the_sample_period() -> None:
    with pytest.raises(ConfigError, match="saturation bounds"):
        MPC(PRM, None, None)
    with pytest.raises(ConfigError, match=r"called every Ts = 0\.01 s"):
        MPC(PRM, None, SAT).reset(1e-3)


def test_a_failed_solve_fails_the_flight_with_the_solvers_reason_in_every_path() -> None:
    """Under unconverged = "fail" the first unconverged solve ends the flight: the attitude study, the
    closed loop and a campaign row report the same cause, time and reason, and the solver statistics."""
    from quadctl.outer_loop import OuterLoop
    from quadctl.sim.batch import simulate_batch
    from quadctl.sim.closed_loop import simulate_track
    from quadctl.sim.spec import RunSpec
    from quadctl.study import load_study
    from quadctl.trajectories import resolve_trajectory

    cfg = {"sqp_max_iter": 1, "unconverged": "fail"}
    att = simulate_attitude(make_controller("mpc", PRM, cfg, SAT), PRM, SAT, paper_initial_state(), 0.5, 1e-3)
    assert att.status == "failed" and att.outcome.cause == "controller_failure" and att.outcome.time == 0.0
    assert att.reason.startswith("controller failure: MPC solve at t = 0.0000 s did not converge")
    assert att.solver["unconverged"] == 1 and att.metrics["unconverged_solves"] == 1.0
    study = load_study("corrected")
    track = simulate_track(make_controller("mpc", PRM, cfg, SAT), OuterLoop(PRM, study.outer_loop), PRM, SAT,
                           resolve_trajectory("helix"), 0.5, 1e-3)
    spec = RunSpec(run_id="mpc-fail", campaign="t", controller="mpc", scenario="s", sample=0, seed=0,
                   controller_config=cfg, design=PRM, plant=PRM, saturation=SAT, outer_loop=study.outer_loop,
                   trajectory="helix", duration=0.5, dt=1e-3)
    row = simulate_batch([spec])[0]
    assert track.outcome.cause == row["cause"] == "controller_failure"
    assert track.reason == row["reason"] and row["t_end"] == track.outcome.time
    assert row["unconverged_solves"] == track.metrics["unconverged_solves"] >= 1.0
