"""``quadctl/Tracking-v0``: the outer loop's job of Section 3.2 as a Gymnasium environment.

Follow a velocity reference (the helices of eqs. 62-64, or a user trajectory) with the
12-state model, eqs. (9)-(19), or another rung of the plant ladder (``plant``: the
quaternion rigid body, or rotor aerodynamics), under a campaign scenario.

* **Observation** (18,), float64: the measured state x (12,), on every rung the Euler view
  of the plant's state (:mod:`quadctl.sim.plants`) (m, m/s, rad, rad/s; with
  sensor noise the velocities, angles and rates carry it), then the velocity reference
  v_ref(t) (3,) in m/s and the reference position p_ref(t) (3,) in m, Z down.
* **Action** (4,), float64 in [-1, 1]: the outer loop's output or the inputs, each scaled
  to its bounds (:mod:`quadctl.envs.tracking_task`), held for one control period; a
  non-finite action is refused with a ConfigError (a ValueError), nothing flown (docs/envs.md).
* **Step**: one control period of plant steps (:mod:`quadctl.envs.tracking_plant`).
* **Reward**: :mod:`quadctl.envs.tracking_task`. **terminated** when the flight fails
  (:mod:`quadctl.outcome`, including the envelope's distance limit); **truncated** at
  ``duration``.
* **info**: ``episode_seed`` at reset; at the end of an episode every flight metric of
  :data:`quadctl.metrics.flight.FLIGHT_METRICS` (those of ``quadctl track`` and of a
  campaign row) with ``status``, ``cause`` and ``episode_seed``.
* **reset options**: ``state`` (12,), the initial state (default: hover at the
  trajectory's start).
* **Render modes**: ``"ansi"``.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from quadctl.envs.attitude import check_render_mode
from quadctl.envs.task import check_options, checked_actions, draw_episode, option_vector
from quadctl.envs.tracking_plant import hold_action, loop_disturbances, plant_loop
from quadctl.envs.tracking_task import TrackingTask
from quadctl.errors import ConfigError
from quadctl.metrics.flight import FLIGHT_METRICS, FlightSums, zero_sample_sums, zero_step_sums
from quadctl.outcome import OK, outcome
from quadctl.plants.ladder import EULER
from quadctl.saturation import inputs_from_action
from quadctl.sim.flight_params import Signals, flight_params, no_log, sample_wind
from quadctl.sim.plants import plant_state, vehicle_view_into
from quadctl.sim.stages import loop_state


class TrackingEnv(gym.Env[np.ndarray, np.ndarray]):
    """The tracking task of Section 3.2 for one vehicle (module docstring)."""

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 100}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.task = TrackingTask.build(options)
        self.render_mode = check_render_mode(render_mode)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.task.config.control_period}
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(18,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float64)
        kern = self.task.controller.kernel()
        assert kern is not None  # TrackingTask refuses controllers without one
        self._controller = kern
        self._inputs = self.task.config.action_mode == "inputs"
        self._disturbances = loop_disturbances(self.task.scenario.disturbances)
        self._t_grid = np.arange(self.task.steps + 1) * self.task.config.dt
        self._running = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (option ``state``; module docstring)."""
        super().reset(seed=seed)
        task = self.task
        opts = check_options(options, ("state",))
        x = option_vector(opts, "state", 12)
        if x is None:
            x = np.zeros(12)
            x[:3] = task.pref[0]
        nominal = task.nominal
        self._episode = draw_episode(self.np_random, task.scenario, task.vehicle.design)
        self._fp = flight_params(
            self._episode.plant, task.vehicle.design, task.vehicle.study.vehicle.saturation, nominal.dt,
            nominal.n_steps, nominal.every, "zero", self._disturbances, task.envelope, nominal.windows,
            task.config.plant_model(task.vehicle),
        )
        self._signals = Signals(task.vref, task.pref, sample_wind(task.scenario.disturbances, self._t_grid,
                                                                  self._episode.wind_rng))
        self._loop = plant_loop(self._fp, None if self._inputs else self._controller.step, self._disturbances)
        self._x = plant_state(x, self._fp.rung)
        self._view = x.copy()  # the Euler view of the plant's state (the state itself on rung 1)
        self._st = loop_state(self._fp)
        self._cstate = self._controller.state.copy()
        self._wall = 0.0
        self._k, self._call_in, self._samples, self._steps = 0, 0, zero_sample_sums(), zero_step_sums()
        self._fly(0)  # the first sample: checked and counted
        if self._code != OK:
            raise ConfigError(f"initial state {x.tolist()} is outside the flight envelope or not finite")
        self._running = True
        return self._observe(), {"episode_seed": self._episode.seed}

    def _observe(self) -> np.ndarray:
        """The measured state (the Euler view of the plant's) with the reference at the current step (module
        docstring)."""
        x = self._view.copy()
        noise = self.task.scenario.disturbances.sensor_noise
        rng = self._episode.noise_rng
        for first, sigma in ((3, noise.velocity), (6, noise.angles), (9, noise.rates)):
            if sigma > 0.0:
                x[first:first + 3] += sigma * rng.standard_normal(3)
        return np.concatenate([x, self.task.vref[self._k], self.task.pref[self._k]])

    def _fly(self, substeps: int) -> None:
        """Fly ``substeps`` plant steps with the command held in the loop state (none: check the first sample)."""
        start = time.perf_counter()
        self._k, self._call_in, self._code, self._samples, self._steps = self._loop.kernel(
            self._controller.params, self._cstate, (), np.zeros(0), self._fp, self._loop.params, self._signals,
            self._episode.noise_rng, self._x, self._st, no_log(), self._k, self._k + substeps, self._call_in,
            self._samples, self._steps,
        )
        if self._fp.rung != EULER:
            vehicle_view_into(self._x, self._view, False)
        else:
            self._view = self._x
        self._wall += time.perf_counter() - start

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Fly one control period with ``action`` (4,)."""
        task = self.task
        return self.fly(inputs_from_action(checked_actions(action, (4,)), task.action_lower, task.action_upper))

    def fly(self, command: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """:meth:`step` with the action's meaning, unscaled: ``command`` (4,) in N and rad (attitude mode) or
        N, N, N, N m (inputs mode)."""
        if not self._running:
            raise RuntimeError("the episode has ended (or not begun): call reset()")
        task = self.task
        cfg = task.config
        before = self._samples
        hold_action(self._st, np.asarray(command, dtype=float), self._inputs)
        self._fly(task.substeps)
        terminated = self._code != OK
        truncated = self._k >= task.steps and not terminated
        cost = (cfg.velocity_weight * (self._samples.sv_flight - before.sv_flight)
                + cfg.position_weight * (self._samples.sd2 - before.sd2)) * cfg.dt
        reward = -cost - cfg.failure_penalty * terminated
        self._running = not (terminated or truncated)
        info = {} if self._running else self.episode_info()
        return self._observe(), float(reward), bool(terminated), bool(truncated), info

    def episode_info(self) -> dict[str, Any]:
        """The episode's flight metrics (:data:`~quadctl.metrics.flight.FLIGHT_METRICS`), outcome and seed."""
        dt = self.task.config.dt
        sums = FlightSums(self._samples, self._steps, dt, int(self._k), 0, self._wall, 0.0)
        result = outcome(int(self._code), self._k * dt)
        return {**FLIGHT_METRICS.compute(sums), "status": result.status, "cause": result.cause,
                "episode_seed": self._episode.seed}

    def render(self) -> str | None:
        """One line of text: time, position (m), velocity and its reference (m/s), or None."""
        if self.render_mode is None:
            return None
        x, k = self._view, self._k
        vref = self.task.vref[k]
        return (f"t = {k * self.task.config.dt:7.3f} s  position [m] {x[0]:+8.3f} {x[1]:+8.3f} {x[2]:+8.3f}  "
                f"velocity [m/s] {x[3]:+7.3f} {x[4]:+7.3f} {x[5]:+7.3f}  reference {vref[0]:+7.3f} "
                f"{vref[1]:+7.3f} {vref[2]:+7.3f}")


__all__ = ["TrackingEnv"]
