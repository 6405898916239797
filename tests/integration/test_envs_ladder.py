"""The Gymnasium environments on every rung of the plant ladder and on any vehicle (``plant``, ``vehicle`` options).

On rung 2 (the quaternion rigid body, the same forces as rung 1) the observation, the Euler view of the plant's
state, is rung 1's along the same actions; on rung 3 a short rollout of the paper's stack flies.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import quadctl.envs  # noqa: F401  (registers the environments)
from quadctl.envs.policies import ControllerPolicy, OuterLoopPolicy
from quadctl.errors import ConfigError
from quadctl.plants.ladder import PLANT_NAMES

pytestmark = pytest.mark.integration

#: Where rung 2's observation may differ from rung 1's: the two integrate the same forces, their gap is RK4's
#: truncation error on the two state forms (tests/integration/test_plant_ladder.py), 9e-9 over 0.5 s of random
#: tracking actions at dt = 1 ms, ~16x smaller at dt = 0.5 ms, where the test flies.
VIEW_TOL = 1e-9


def _rollout(env_id: str, plant: str, periods: int, **options: object) -> tuple[np.ndarray, dict]:
    """The observations of ``periods`` periods of a fixed sequence of actions from a fixed initial state."""
    env = gym.make(env_id, plant=plant, **options)
    size = env.action_space.shape[0]
    state = {"state": [0.3, -0.2, 0.1, 1.0, -1.0, 0.5]} if size == 3 else None
    obs, _ = env.reset(seed=3, options=state)
    rng = np.random.default_rng(5)
    seen, info = [obs], {}
    for _ in range(periods):
        obs, _, terminated, truncated, info = env.step(rng.uniform(-0.2, 0.2, size) + (0.5 if size == 4 else 0.0)
                                                       * np.eye(size)[0])
        seen.append(obs)
        if terminated or truncated:
            break
    env.close()
    return np.array(seen), info


@pytest.mark.parametrize("env_id", ["quadctl/Attitude-v0", "quadctl/Tracking-v0"])
@pytest.mark.parametrize("plant", PLANT_NAMES)
def test_reset_and_step_on_every_rung(env_id: str, plant: str) -> None:
    obs, _ = _rollout(env_id, plant, 5, duration=1.0, vehicle="crazyflie")
    assert obs.shape[0] == 6 and np.all(np.isfinite(obs))


@pytest.mark.parametrize("env_id", ["quadctl/Attitude-v0", "quadctl/Tracking-v0"])
def test_rigid_body_observation_is_the_euler_one(env_id: str) -> None:
    euler, _ = _rollout(env_id, "euler", 50, duration=1.0, dt=5e-4)
    body, _ = _rollout(env_id, "rigid_body", 50, duration=1.0, dt=5e-4)
    assert euler.shape == body.shape
    np.testing.assert_allclose(body, euler, rtol=0.0, atol=VIEW_TOL)


@pytest.mark.parametrize("vehicle", ["rinaldi2023", "crazyflie"])
def test_a_rollout_on_the_aero_rung(vehicle: str) -> None:
    """The paper's outer loop around SMC flies 3 s of the helix on rung 3 in the tracking env; LQR regulates the
    attitude env's initial error on it."""
    env = gym.make("quadctl/Tracking-v0", plant="aero", vehicle=vehicle, duration=3.0)
    policy = OuterLoopPolicy(env.unwrapped)
    obs, _ = env.reset(seed=0)
    policy.reset()
    done, info = False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    assert info["status"] == "ok" and info["position_error_rms"] < 0.2, info
    env.close()
    env = gym.make("quadctl/Attitude-v0", plant="aero", vehicle=vehicle, duration=2.0)
    controller = ControllerPolicy(env.unwrapped, "lqr")
    obs, _ = env.reset(seed=0, options={"state": [0.3, -0.2, 0.1, 1.0, -1.0, 0.5]})
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(controller(obs))
        done = terminated or truncated
    assert info["status"] == "ok" and np.all(np.abs(obs[:3]) < 0.02), (info, obs)
    env.close()


def test_an_unknown_rung_and_a_conflicting_scenario_are_refused() -> None:
    with pytest.raises(ConfigError, match="plant"):
        gym.make("quadctl/Attitude-v0", plant="wings")
    with pytest.raises(ConfigError, match="give the rung once"):
        gym.make("quadctl/Tracking-v0", plant="aero", scenario={"plant": "rigid_body"})
