"""``quadctl/Attitude-v0``: the attitude study of Section 3.1 as a Gymnasium environment.

The task of Table 3: bring the attitude from a large initial error (the paper's is 20 deg
on each angle and 10 rad/s on each rate) to the reference, on the nonlinear attitude
subsystem, eqs. (12)-(17), through the input saturation; or on another rung of the plant
ladder (``plant``: the quaternion rigid body, or rotor aerodynamics), whose attitude the
observation reads as its Euler view (:mod:`quadctl.sim.plants`).

* **Observation** (9,), float64: (phi, theta, psi, p, q, r, phi_ref, theta_ref, psi_ref)
  in rad, rad/s, rad (:func:`quadctl.controllers.policy.attitude_observation`); with
  sensor noise the measured angles and rates.
* **Action** (3,), float64 in [-1, 1]: (U2, U3, U4) scaled to the saturation bounds of
  the vehicle (:func:`quadctl.saturation.inputs_from_action`; an action outside [-1, 1]
  is clipped, which is the saturation), held for one control period; a non-finite
  action is refused with a ConfigError (a ValueError), nothing flown (docs/envs.md).
* **Step**: one control period (``control_period``, 0.01 s by default) of
  ``control_period / dt`` RK4 steps of the plant (:mod:`quadctl.envs.attitude_plant`).
* **Reward**: the paper's L2 terms weighted as Table 2's LQR weighs them, minus a
  penalty on failure (:mod:`quadctl.envs.reward`).
* **terminated** when the flight fails (:mod:`quadctl.outcome`: tilt beyond the
  envelope, Euler singularity, non-finite state); **truncated** at ``duration``.
* **info**: ``episode_seed`` at reset; at the end of an episode its metrics ``L2_x``,
  ``L2_u`` and their per-axis terms (Table 3's names and units), ``t_end``, ``status``,
  ``cause`` and ``episode_seed``.
* **reset options**: ``state`` (6,) the initial attitude state (rad, rad/s; default:
  drawn uniformly within ``initial_angles_deg``, ``initial_rates``), ``reference`` (3,)
  the angle reference (rad; default ``reference_deg``).
* **make options**: the fields of :class:`~quadctl.envs.attitude_task.AttitudeEnvConfig`
  and ``scenario`` / ``campaign`` / ``envelope`` (:mod:`quadctl.envs.task`).
* **Render modes**: ``"ansi"`` (one line of text per call).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quadctl.controllers.policy import ATTITUDE_ACTION, ATTITUDE_OBSERVATION
from quadctl.envs.attitude_task import AttitudeTask
from quadctl.envs.fleet import AttitudeFleet
from quadctl.envs.task import check_options, checked_actions, option_vector
from quadctl.errors import ConfigError

#: The render modes of the attitude environments.
RENDER_MODES: list[str] = ["ansi"]

#: The reset options of the attitude environments.
RESET_OPTIONS: tuple[str, ...] = ("state", "reference")


def attitude_spaces() -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one vehicle of the attitude task."""
    obs = spaces.Box(-np.inf, np.inf, shape=(len(ATTITUDE_OBSERVATION),), dtype=np.float64)
    act = spaces.Box(-1.0, 1.0, shape=(len(ATTITUDE_ACTION),), dtype=np.float64)
    return obs, act


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if it is one of :data:`RENDER_MODES` or None; ConfigError otherwise."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ConfigError(f"render_mode {render_mode!r} is unknown; allowed: {', '.join(RENDER_MODES)}")
    return render_mode


def ansi_line(t: float, x: np.ndarray, u: np.ndarray) -> str:
    """One line of text: time (s), angles (deg), rates (rad/s), inputs (N, N m)."""
    angles = " ".join(f"{v:+7.2f}" for v in np.degrees(x[:3]))
    rates = " ".join(f"{v:+7.2f}" for v in x[3:6])
    inputs = " ".join(f"{v:+6.3f}" for v in u)
    return f"t = {t:7.3f} s  angles [deg] {angles}  rates [rad/s] {rates}  U2..U4 {inputs}"


class AttitudeEnv(gym.Env[np.ndarray, np.ndarray]):
    """The attitude task of Section 3.1 for one vehicle (module docstring)."""

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES, "render_fps": 100}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.task = AttitudeTask.build(options)
        self.render_mode = check_render_mode(render_mode)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.task.config.control_period}
        self.observation_space, self.action_space = attitude_spaces()
        self.fleet = AttitudeFleet(self.task, 1)
        self._running = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (options: ``state``, ``reference``; module docstring)."""
        super().reset(seed=seed)
        opts = check_options(options, RESET_OPTIONS)
        self.fleet.begin(0, self.np_random, option_vector(opts, "state", 6), option_vector(opts, "reference", 3))
        self._running = True
        return self.fleet.observe()[0], {"episode_seed": int(self.fleet.seeds[0])}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Fly one control period with ``action`` (3,)."""
        if not self._running:
            raise RuntimeError("the episode has ended (or not begun): call reset()")
        rewards, terminated, truncated = self.fleet.fly(checked_actions(action, (3,)).reshape(1, 3))
        done = bool(terminated[0] or truncated[0])
        info = self.fleet.episode_info(0) if done else {}
        self._running = not done
        return self.fleet.observe()[0], float(rewards[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self) -> str | None:
        """The ``"ansi"`` line of the current state, or None without a render mode."""
        if self.render_mode is None:
            return None
        a = self.fleet.arrays
        return ansi_line(a.step[0] * self.task.plant.dt, self.fleet.views[0], a.u[0])

    def close(self) -> None:
        """Release the fleet."""
        self.fleet.close()


__all__ = ["RENDER_MODES", "RESET_OPTIONS", "AttitudeEnv", "ansi_line", "attitude_spaces", "check_render_mode"]
