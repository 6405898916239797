"""The Gymnasium environments (quadctl.envs): Gymnasium's checks, equivalence with the engine, options."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quadctl.envs  # noqa: F401  (registers the environments)
from quadctl.controllers import make_controller
from quadctl.controllers.policy import MLPPolicy
from quadctl.envs.policies import ControllerPolicy, OuterLoopPolicy
from quadctl.errors import ConfigError
from quadctl.experiments.attitude_study import run_attitude
from quadctl.experiments.closed_loop_study import run_track
from quadctl.saturation import action_from_inputs
from quadctl.sim.attitude import paper_initial_state, simulate_attitude
from quadctl.study import load_study

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]

#: A scenario with every random part an attitude env takes: noise, uncertainty, delay, rotors.
RANDOM_SCENARIO = {
    "sensor_noise": {"angles": 0.01, "rates": 0.1},
    "uncertainty": {"Ix": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}},
    "delay": 0.002,
    "motors": {"tau": 0.02},
}

#: The L2 metrics agree to this relative tolerance with the simulators'. Not to the last bit
#: for two reasons: the policy's action is the command scaled to [-1, 1] and back, which
#: rounds each input by up to one unit in the last place; and the environment sums each
#: control period's integrals in turn where the simulator sums the whole run at once (measured:
#: 7e-16 relative).
L2_RTOL = 1e-12


def run_episode(env: gym.Env, policy, state: np.ndarray | None = None) -> dict:  # noqa: ANN001
    """One episode of ``policy`` from ``state``; its end-of-episode info."""
    obs, _ = env.reset(seed=0, options=None if state is None else {"state": state})
    if hasattr(policy, "reset"):
        policy.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return info


@pytest.mark.parametrize(
    "env_id, options",
    [
        ("quadctl/Attitude-v0", {"duration": 1.0}),
        ("quadctl/Attitude-v0", {"duration": 1.0, "scenario": RANDOM_SCENARIO}),
        ("quadctl/Tracking-v0", {"duration": 1.0}),
        ("quadctl/Tracking-v0", {"duration": 1.0, "action_mode": "inputs", "scenario": {
            "wind": {"type": "dryden", "altitude": 10.0, "w20": 5.0}, "payload": {"time": 0.5, "mass": 0.1},
            **RANDOM_SCENARIO}}),
    ],
)
def test_gymnasium_env_checker_passes(env_id: str, options: dict) -> None:
    env = gym.make(env_id, **options)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")
        check_env(env.unwrapped)


def test_make_in_a_fresh_process() -> None:
    script = (
        "import gymnasium as gym\n"
        "env = gym.make('quadctl.envs:quadctl/Attitude-v0')\n"  # Gymnasium 1.x: the module named in the id
        "obs, info = env.reset(seed=0)\n"
        "import quadctl.envs\n"
        "env = gym.make('quadctl/Attitude-v0')\n"
        "envs = gym.make_vec('quadctl/Attitude-v0', num_envs=3)\n"
        "assert type(envs.unwrapped).__name__ == 'AttitudeVectorEnv'\n"
        "print(envs.reset(seed=0)[0].shape, env.reset(seed=0)[0].shape)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "(3, 9) (9,)" in proc.stdout


def test_lqr_policy_gives_quadctl_attitude_l2_metrics() -> None:
    """The LQR as a policy at the simulation step reproduces `quadctl attitude --controller lqr`."""
    study = load_study("corrected")
    expected = run_attitude(study, "lqr").metrics
    env = gym.make("quadctl/Attitude-v0", control_period=study.config.dt, dt=study.config.dt,
                   duration=study.config.duration)
    info = run_episode(env, ControllerPolicy(env, "lqr"), study.config.initial_state())
    assert info["status"] == "ok" and info["t_end"] == pytest.approx(study.config.duration)
    for name in ("L2_x", "L2_u", "L2_x_phi", "L2_x_psi", "L2_u_U2", "L2_u_U4"):
        assert info[name] == pytest.approx(expected[name], rel=L2_RTOL, abs=0.0), name


def test_outer_loop_policy_gives_quadctl_track_flight_metrics() -> None:
    """The outer loop as a policy around the env's SMC reproduces `quadctl track` (Section 3.2's loop)."""
    study = load_study("corrected", track_overrides={"duration": 2.0})
    expected = run_track(study, "helix", None).metrics
    env = gym.make("quadctl/Tracking-v0", control_period=study.track.dt, duration=2.0)
    info = run_episode(env, OuterLoopPolicy(env))
    for name in ("velocity_rms", "position_error_rms", "attitude_error_rms_deg", "L2_U1", "L2_U3"):
        assert info[name] == pytest.approx(expected[name], rel=L2_RTOL, abs=0.0), name


def test_vectorised_env_flies_the_episodes_of_single_envs() -> None:
    """Vehicle i of make_vec(seed=s) is the single env seeded s + i and reset after each episode."""
    n, steps, seed = 4, 60, 11
    options = {"duration": 0.2, "scenario": RANDOM_SCENARIO}
    envs = gym.make_vec("quadctl/Attitude-v0", num_envs=n, **options)
    singles = [gym.make("quadctl/Attitude-v0", **options) for _ in range(n)]
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, info = envs.reset(seed=seed)
    single_obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array(single_obs))
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, (n, 3))
        obs, rewards, terminated, truncated, info = envs.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, single_info = env.step(actions[i])
            assert (r, te, tr) == (rewards[i], terminated[i], truncated[i])
            if te or tr:
                ended += 1
                np.testing.assert_array_equal(info["final_obs"][i], o)
                assert info["final_info"]["L2_x"][i] == single_info["L2_x"]
                o, reset_info = env.reset()
                assert info["episode_seed"][i] == reset_info["episode_seed"]
            np.testing.assert_array_equal(obs[i], o)
    assert ended >= n  # every vehicle went through at least one autoreset


def test_policy_controller_flies_a_policy_in_the_simulator_and_a_campaign(tmp_path: Path) -> None:
    """A linear policy equal to the LQR, flown as the `policy` controller, gives the LQR's metrics."""
    study = load_study("corrected")
    prm = study.vehicle.model_params(study.config.gyro)
    sat = study.vehicle.saturation
    lqr = make_controller("lqr", prm, study.controller_config("lqr"), sat)
    lower, upper = sat.arrays()
    gain = lqr.gain / upper[1:, None]  # u = -K (x - ref): in actions, a = -(K / h) x + (K / h)[:, :3] ref
    weights = np.hstack([-gain, gain[:, :3]])
    policy = MLPPolicy((weights,), (np.zeros(3),))
    path = tmp_path / "lqr_policy.npz"
    policy.save(path)
    controller = make_controller("policy", prm, {"path": str(path), "control_period": study.config.dt}, sat)
    run = simulate_attitude(controller, prm, sat, paper_initial_state(), 2.0, study.config.dt)
    expected = simulate_attitude(lqr, prm, sat, paper_initial_state(), 2.0, study.config.dt)
    assert run.metrics["L2_x"] == pytest.approx(expected.metrics["L2_x"], rel=1e-9)
    assert run.metrics["L2_u"] == pytest.approx(expected.metrics["L2_u"], rel=1e-9)
    np.testing.assert_allclose(action_from_inputs(run.u_cmd[:5], lower[1:], upper[1:]),
                               np.clip(policy(np.hstack([run.x[:5], np.zeros((5, 3))])), -1.0, 1.0), rtol=1e-12)

    from quadctl.campaign.config import campaign_from_dict
    from quadctl.campaign.runs import build_run_specs
    from quadctl.sim.batch import simulate_batch

    raw = {
        "campaign": {"name": "policy", "controllers": ["policy"], "samples": 1, "duration": 2.0},
        "controllers": {"policy": {"path": str(path)}},
        "scenario": [{"name": "nominal"}],
    }
    rows = simulate_batch(build_run_specs(campaign_from_dict(raw, tmp_path, {})))
    assert rows[0]["status"] == "ok" and rows[0]["controller"] == "policy"


@pytest.mark.parametrize(
    "options, message",
    [
        ({"scenario": "gusty"}, "scenario 'gusty' is unknown"),
        ({"scenario": "nope", "campaign": str(ROOT / "examples" / "robustness.toml")}, "scenario 'nope' is unknown in"),
        ({"scenario": {"wnd": {"type": "constant"}}}, "unknown key scenario.wnd"),
        ({"control_period": -0.01}, "attitude_env.control_period: expected a finite number > 0"),
        ({"control_period": 0.0025}, "control_period = 0.0025 s is not a whole multiple of attitude_env.dt"),
        ({"duration": 1.005}, "duration = 1.005 s is not a whole multiple of attitude_env.control_period"),
        ({"contrl_period": 0.01}, "unknown key attitude_env.contrl_period"),
        ({"scenario": {"delay": 0.0015}}, "delay = 0.0015 s is not a whole number of steps of env.dt"),
        ({"scenario": {"wind": {"type": "constant", "velocity": [1, 0, 0]}}}, "fly it in quadctl/Tracking-v0"),
        ({"render_mode": "human"}, "render_mode 'human' is unknown"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode='human'")
def test_bad_options_are_refused_at_make(options: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace(".", r"\.").replace("(", r"\(")):
        gym.make("quadctl/Attitude-v0", **options)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"controller": "mpc"}, "'mpc' has no compiled step"),
        ({"control_period": 0.0015}, "tracking_env.control_period = 0.0015 s is not a whole multiple"),
        ({"trajectory": "spiral"}, "trajectory 'spiral' is neither a known name"),
    ],
)
def test_bad_tracking_options_are_refused_at_make(options: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        gym.make("quadctl/Tracking-v0", **options)


def test_bad_reset_options_are_refused() -> None:
    env = gym.make("quadctl/Attitude-v0")
    with pytest.raises(ConfigError, match="unknown reset option 'sate'"):
        env.reset(options={"sate": np.zeros(6)})
    with pytest.raises(ConfigError, match="reset option 'state' must be 6 finite numbers"):
        env.reset(options={"state": np.zeros(5)})
    with pytest.raises(ConfigError, match="outside the flight envelope"):
        env.reset(options={"state": [1.6, 0, 0, 0, 0, 0]})
    envs = gym.make_vec("quadctl/Attitude-v0", num_envs=2)
    with pytest.raises(ConfigError, match=r"must be 3 or \(2, 3\) finite numbers"):
        envs.reset(options={"reference": np.zeros((3, 3))})


@pytest.mark.slow
def test_the_example_trains_a_policy_quickly(tmp_path: Path) -> None:
    """The CMA-ES example runs end to end (a tiny budget; the trained result is the slow test's)."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "train_attitude_cma.py"), "--generations", "2", "--states", "2",
         "--episode", "0.2", "--out", str(tmp_path / "p.npz")],
        capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "LQR, quadctl attitude" in proc.stdout and (tmp_path / "p.npz").exists()


@pytest.mark.slow
def test_the_example_policy_stabilises_the_paper_initial_state(tmp_path: Path) -> None:
    """With its defaults, the example's policy regulates the paper's initial state about as well as LQR."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "train_attitude_cma.py"), "--out", str(tmp_path / "p.npz")],
        capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    rows = {line[:34].strip(): line[34:].split() for line in proc.stdout.splitlines() if ", " in line[:34]}
    status, l2x, l2u = rows["policy, quadctl attitude"]
    _, lqr_l2x, _ = rows["LQR, quadctl attitude"]
    assert status == "ok" and float(l2x) < 1.5 * float(lqr_l2x) and float(l2u) < 10.0


def test_an_attitude_campaigns_scenario_is_refused_by_the_environments() -> None:
    """An environment would fly neither its attitude reference nor its initial state: one message, not a silent
    other flight."""
    example = Path(__file__).resolve().parents[2] / "examples" / "attitude_campaign.toml"
    with pytest.raises(ConfigError, match="attitude campaign's.*track campaigns"):
        gym.make("quadctl/Tracking-v0", campaign=str(example), scenario="roll-step")
