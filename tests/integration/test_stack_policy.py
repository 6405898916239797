"""Control stacks as policies of quadctl/Tracking-v0 (quadctl.envs.policies.StackPolicy), and the env's
attitude controllers: equivalence with the closed-loop simulator, resets, refusals."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import quadctl.envs  # noqa: F401  (registers the environments)
from quadctl.controllers import make_controller
from quadctl.envs.policies import OuterLoopPolicy, StackPolicy
from quadctl.errors import ConfigError
from quadctl.outer_loop import OuterLoop, OuterLoopConfig, outer_loop_for
from quadctl.sim.closed_loop import TrackRun, simulate_track
from quadctl.trajectories import resolve_trajectory

pytestmark = pytest.mark.integration

#: The Python blocks of docs/envs.md, each run as a script in a fresh process.
DOC_BLOCKS = re.findall(r"```python\n(.*?)```",
                        (Path(__file__).resolve().parents[2] / "docs" / "envs.md").read_text(encoding="utf-8"),
                        flags=re.S)

DT = 1e-3
DURATION = 2.0

#: The states agree to this (m, m/s, rad, rad/s) with simulate_track's when the policy's action is scaled to
#: [-1, 1] and back by the environment (each input rounded by up to one unit in the last place; measured
#: 3e-16 to 2e-15 over 2-3 s with the zero rate reference, 5e-13 with the derivative one, whose backward
#: differences divide that rounding by dt^2). Given unscaled (env.fly), the states are the same to the bit.
STATE_ATOL = 1e-9

#: The compiled built-in attitude laws, and the stack whose attitude part is one.
ATTITUDE_LAWS = ("pid", "lqr", "fl", "smc", "geometric", "indi", "px4")


def tracking_env(**options: object) -> gym.Env:
    base: dict[str, object] = {"action_mode": "inputs", "dt": DT, "control_period": DT, "duration": DURATION,
                               "trajectory": "circle"}
    return gym.make("quadctl/Tracking-v0", **{**base, **options})


def fly_episode(env: gym.Env, policy, seed: int = 0, unscaled: bool = False):  # noqa: ANN001, ANN201
    """One episode: the states (n+1, 12), the rewards (n,) and the last info."""
    obs, _ = env.reset(seed=seed)
    policy.reset()
    states, rewards = [obs[:12]], []
    while True:
        if unscaled:
            obs, reward, terminated, truncated, info = env.unwrapped.fly(policy.commands(obs)[0])
        else:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
        states.append(obs[:12])
        rewards.append(reward)
        if terminated or truncated:
            return np.array(states), np.array(rewards), info


def simulated(env: gym.Env, controller: str, rate_reference: str = "zero", paper_outer: bool = False,
              config: dict | None = None) -> TrackRun:
    """``quadctl track``'s flight of the env's trajectory, vehicle and preset gains (with ``config`` on top)
    from the env's start; ``paper_outer``: under the paper's outer loop whatever the controller."""
    task = env.unwrapped.task
    study, design = task.vehicle.study, task.vehicle.design
    ctrl = make_controller(controller, design, {**study.controller_config(controller), **(config or {})},
                           study.vehicle.saturation)
    outer = OuterLoop(design, study.outer_loop) if paper_outer else outer_loop_for(ctrl, design, study.outer_loop)
    x0 = np.zeros(12)
    x0[:3] = task.pref[0]
    return simulate_track(ctrl, outer, design, study.vehicle.saturation, resolve_trajectory(task.trajectory),
                          task.config.duration, task.config.dt, x0=x0, rate_reference=rate_reference)


@pytest.mark.parametrize("controller, rate_reference", [("se3", "zero"), ("smc", "zero"), ("smc", "derivative")])
def test_stack_policy_flies_the_states_of_simulate_track(controller: str, rate_reference: str) -> None:
    """At control_period = dt (one plant step per action) the policy is the closed loop of `quadctl track`."""
    env = tracking_env()
    policy = StackPolicy(env, controller, rate_reference=rate_reference)
    run = simulated(env, controller, rate_reference)
    states, _, info = fly_episode(env, policy)
    assert info["status"] == "ok" and states.shape == run.x.shape
    assert np.abs(states - run.x).max() <= STATE_ATOL
    assert np.abs(run.x[-1, :3] - run.pref[-1]).max() < 0.5  # it tracks the circle: not a trivial agreement
    exact, _, _ = fly_episode(env, policy, unscaled=True)
    np.testing.assert_array_equal(exact, run.x)


def test_an_attitude_law_with_a_sample_time_runs_every_so_many_calls() -> None:
    """A law called every Ts = 4 dt (its command held in between) flies as in simulate_track."""
    env = tracking_env()
    if not hasattr(make_controller("smc", env.unwrapped.task.vehicle.design).config, "sample_time"):
        pytest.skip("smc has no sample_time setting")
    config = {"sample_time": 4 * DT}
    policy = StackPolicy(env, "smc", config=config)
    assert policy.every == 4
    states, _, _ = fly_episode(env, policy, unscaled=True)
    np.testing.assert_array_equal(states, simulated(env, "smc", config=config).x)


def test_se3_differs_from_the_paper_stack() -> None:
    """The equivalence test can fail: se3's position part is not the paper's outer loop around its SO(3) law."""
    env = tracking_env()
    states, _, _ = fly_episode(env, StackPolicy(env, "se3"))
    assert np.abs(states - simulated(env, "se3", paper_outer=True).x).max() > 1e-3


def test_a_coarser_period_flies_the_stack_at_the_policy_rate() -> None:
    """At 10 ms the stack still tracks (its loops run at the control period), and config reaches the gains."""
    env = tracking_env(control_period=0.01)
    _, rewards, info = fly_episode(env, StackPolicy(env, "se3"))
    assert info["status"] == "ok" and info["position_error_rms"] < 0.3
    _, softer, _ = fly_episode(env, StackPolicy(env, "se3", config={"k_x": [1.0, 1.0, 1.0]}))
    assert softer.sum() != rewards.sum()


def test_reset_clears_the_integrators() -> None:
    """Two episodes of one seed give the same rewards; a reset that kept the loops' state would not."""
    env = tracking_env(control_period=0.01, scenario={"wind": {"type": "constant", "velocity": [2.0, 0.0, 0.0]}})
    policy = StackPolicy(env, "smc")
    _, first, _ = fly_episode(env, policy, seed=3)
    _, second, _ = fly_episode(env, policy, seed=3)
    np.testing.assert_array_equal(first, second)
    assert np.abs(policy._ostates).max() > 0.0  # noqa: SLF001  (the outer loop's integrators did move)


def test_a_policy_not_reset_with_its_episode_is_refused() -> None:
    env = tracking_env(control_period=0.01, duration=1.0)
    policy = StackPolicy(env, "se3")
    fly_episode(env, policy)
    obs, _ = env.reset(seed=1)
    with pytest.raises(ConfigError, match="call reset"):
        policy(obs)


def test_a_batch_flies_the_vehicles_of_single_policies() -> None:
    """On (N, 18) observations each row is the single policy's action; reset(mask) restarts one vehicle."""
    env = tracking_env(control_period=0.01, duration=1.0)
    n = 3
    batch = StackPolicy(env, "smc", num_envs=n)
    singles = [StackPolicy(env, "smc") for _ in range(n)]
    envs = [tracking_env(control_period=0.01, duration=1.0) for _ in range(n)]
    obs = np.array([e.reset(seed=i, options={"state": [0.1 * i, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]})[0]
                    for i, e in enumerate(envs)])
    for step in range(30):
        actions = batch(obs)
        for i, e in enumerate(envs):
            np.testing.assert_array_equal(actions[i], singles[i](obs[i]))
            obs[i] = e.step(actions[i])[0]
        if step == 14:  # vehicle 1 starts a new episode
            obs[1] = envs[1].reset(seed=5)[0]
            batch.reset(np.array([False, True, False]))
            singles[1].reset()


def test_refusals() -> None:
    with pytest.raises(ConfigError, match="'mpc' has no compiled step"):
        StackPolicy(tracking_env(), "mpc")
    with pytest.raises(ConfigError, match="use action_mode = 'inputs'"):
        StackPolicy(tracking_env(action_mode="attitude"), "se3")
    with pytest.raises(ConfigError, match="outer_loop does not apply"):
        StackPolicy(tracking_env(), "se3", outer_loop=OuterLoopConfig())
    with pytest.raises(ConfigError, match="rate_reference 'derived' is unknown"):
        StackPolicy(tracking_env(), "smc", rate_reference="derived")
    with pytest.raises(ConfigError, match="flies quadctl/Tracking-v0"):
        StackPolicy(gym.make("quadctl/Attitude-v0"), "smc")


@pytest.mark.parametrize("controller", [*ATTITUDE_LAWS, "se3"])
def test_the_env_flies_every_compiled_attitude_law(controller: str) -> None:
    """Attitude mode around each compiled built-in law: the outer-loop policy flies the helix's first second."""
    env = gym.make("quadctl/Tracking-v0", controller=controller, duration=1.0)
    _, _, info = fly_episode(env, OuterLoopPolicy(env))
    assert info["status"] == "ok" and info["velocity_rms"] < 1.0  # measured 0.3 (lqr) to 0.6 (pid)


def test_se3_as_the_env_attitude_controller_flies_its_so3_part() -> None:
    """controller = "se3" in attitude mode is the paper's outer loop around se3's attitude part."""
    env = gym.make("quadctl/Tracking-v0", controller="se3", control_period=DT, duration=DURATION, trajectory="circle")
    states, _, _ = fly_episode(env, OuterLoopPolicy(env))
    np.testing.assert_allclose(states, simulated(env, "se3", paper_outer=True).x, rtol=0.0, atol=STATE_ATOL)


@pytest.mark.parametrize("index", range(len(DOC_BLOCKS)))
def test_the_envs_doc_python_blocks_run(index: int, tmp_path: Path) -> None:
    script = tmp_path / "block.py"
    script.write_text(DOC_BLOCKS[index], encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
