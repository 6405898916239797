"""What the Gymnasium environments do with an action that is not a finite number: refuse it, fly nothing.

The behaviour is one for both tasks and for the vector environment (docs/envs.md says why it is an
error and not a failed episode): ``step`` raises a ConfigError, a ValueError, naming the action (or
the vehicles); nothing is flown, so a twin environment seeded alike that never saw the bad action
returns the same observations and rewards afterwards, to the bit (state, clock and random streams
untouched, sensor noise and sampled plant included).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import quadctl.envs  # noqa: F401  (registers the environments)
from quadctl.errors import ConfigError

pytestmark = pytest.mark.integration

NOISY = {"sensor_noise": {"angles": 0.01, "rates": 0.1},
         "uncertainty": {"Ix": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}}}
ENVS: dict[str, tuple[str, int, dict[str, Any]]] = {"attitude": ("quadctl/Attitude-v0", 3, {"duration": 0.5, "scenario": NOISY}),
        "tracking": ("quadctl/Tracking-v0", 4, {"duration": 0.5, "scenario": {"sensor_noise": {"angles": 0.01}}})}
BAD = [np.nan, np.inf, -np.inf]


def _env(kind: str) -> tuple[gym.Env, int]:
    env_id, size, options = ENVS[kind]
    return gym.make(env_id, **options), size


@pytest.mark.parametrize("kind", sorted(ENVS))
@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
def test_a_non_finite_action_is_refused_and_nothing_is_flown(kind: str, bad: float) -> None:
    """Each entry in turn non-finite: ConfigError (a ValueError) each time; then the episode goes on exactly as a
    twin's that never saw the bad actions (it was a NaN reward for Attitude-v0, a failed episode for
    Tracking-v0)."""
    env, size = _env(kind)
    twin, _ = _env(kind)
    env.reset(seed=3)
    twin.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(3):
        action = rng.uniform(-0.3, 0.3, size)
        for i in range(size):
            wrong = action.copy()
            wrong[i] = bad
            with pytest.raises(ConfigError, match=r"is not finite; nothing was flown") as info:
                env.step(wrong)
            assert isinstance(info.value, ValueError)
        got, want = env.step(action), twin.step(action)
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:4] == want[1:4] and np.isfinite(float(got[1]))


@pytest.mark.parametrize(("action", "needle"), [
    ([0.0, 0.0], "expected shape (3,), got shape (2,)"),
    (np.zeros((2, 3)), "expected shape (3,), got shape (2, 3)"),
    (["a", "b", "c"], "expected 3 numbers"),
    (None, "expected shape (3,), got shape ()"),
])
def test_an_action_of_another_shape_or_kind_is_refused(action: object, needle: str) -> None:
    """Not three numbers: one clear ConfigError, not numpy's reshape error."""
    env, _ = _env("attitude")
    env.reset(seed=0)
    with pytest.raises(ConfigError) as info:
        env.step(action)
    assert needle in str(info.value)


def test_the_vector_env_refuses_the_step_naming_the_vehicles() -> None:
    """One vehicle's NaN refuses the whole step (nothing flown for any vehicle), naming it; the vehicles then fly
    as a twin vector env's that never saw it, autoresets included."""
    env = gym.make_vec("quadctl/Attitude-v0", num_envs=4, duration=0.05, scenario=NOISY, threads=1)
    twin = gym.make_vec("quadctl/Attitude-v0", num_envs=4, duration=0.05, scenario=NOISY, threads=1)
    env.reset(seed=5)
    twin.reset(seed=5)
    rng = np.random.default_rng(1)
    for k in range(8):  # 5 periods an episode: autoresets on the way
        actions = rng.uniform(-0.5, 0.5, (4, 3))
        wrong = actions.copy()
        wrong[[1, 3], k % 3] = BAD[k % 3]
        with pytest.raises(ConfigError, match=r"actions of vehicle\(s\) \[1, 3\] are not finite"):
            env.step(wrong)
        got, want = env.step(actions), twin.step(actions)
        for a, b in zip(got[:4], want[:4], strict=True):
            np.testing.assert_array_equal(a, b)
        assert np.all(np.isfinite(got[1]))
