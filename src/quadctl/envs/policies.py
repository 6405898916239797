"""The paper's controllers as policies of the environments: the baselines a learned policy meets.

* :class:`ControllerPolicy`: an attitude controller (``pid``, ``lqr``, ``fl``, ``smc``,
  ``mpc`` or any registered one, with the preset's gains) as a policy of
  ``quadctl/Attitude-v0``: observation -> the controller's command -> the action that
  scales to it. Controllers with a compiled step run it for every vehicle in one
  compiled loop; the others (the MPC) through ``command``. Works on one observation
  (9,) or a batch (N, 9) of a vectorised environment.
* :class:`OuterLoopPolicy`: the outer loop of Section 2.2.6, eqs. (56)-(61), with the
  preset's gains, as a policy of ``quadctl/Tracking-v0`` in its attitude mode: the
  paper's architecture when the environment's attitude controller is SMC.

A policy is called every control period with the observation the environment gave, the
controller reset with that period (its sample time, if it has one, must equal it). The
controllers' internal state (integrators, filters) is per vehicle: call
:meth:`ControllerPolicy.reset` at the start of each episode (``reset(mask)`` with the
vehicles that were reset, e.g. ``terminated | truncated`` in a vectorised loop).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadctl._compile import specialise
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController
from quadctl.envs.attitude_task import AttitudeTask
from quadctl.envs.tracking_task import TrackingTask
from quadctl.errors import ConfigError
from quadctl.outer_loop import OuterLoop, OuterLoopConfig
from quadctl.saturation import action_from_inputs

#: Placeholder of :func:`_controller_loop`: the controller step, bound by :func:`quadctl._compile.specialise`.
STEP: Any = None


def _controller_loop(times, obs, params, states, u):  # noqa: ANN001, ANN202
    """u[i] = the controller step's command at observation i (state obs[i, :6], reference obs[i, 6:9])."""
    ref = np.zeros(9)
    ui = np.empty(3)
    for i in range(obs.shape[0]):
        for j in range(3):
            ref[j] = obs[i, 6 + j]
        STEP(times[i], obs[i, :6].copy(), ref, params, states[i], ui)
        for j in range(3):
            u[i, j] = ui[j]


class ControllerPolicy:
    """An attitude controller as a policy of an attitude environment (module docstring).

    ``env`` the environment (single or vectorised; its task gives the vehicle, the preset's
    gains and the control period); ``controller`` a registered name or a built controller;
    ``config`` gains on top of the preset's (by name only); ``num_envs`` the batch size
    (default: the environment's).
    """

    def __init__(
        self,
        env: Any,
        controller: str | AttitudeController = "lqr",
        config: dict[str, Any] | None = None,
        num_envs: int | None = None,
    ) -> None:
        task: AttitudeTask = env.unwrapped.task
        self.period = task.config.control_period
        self.n = int(num_envs if num_envs is not None else getattr(env.unwrapped, "num_envs", 1))
        study = task.vehicle.study

        def build() -> AttitudeController:
            if isinstance(controller, AttitudeController):
                return controller
            merged = {**study.controller_config(controller), **(config or {})}
            return make_controller(controller, task.vehicle.design, merged, study.vehicle.saturation)

        first = build()
        if first.sample_time is not None and abs(first.sample_time - self.period) > 1e-9 * self.period:
            raise ConfigError(
                f"controller {first.name!r} has the sample time {first.sample_time:g} s; the environment acts every "
                f"{self.period:g} s (set control_period = {first.sample_time:g})"
            )
        first.reset(self.period)
        self._lower, self._upper = task.lower, task.upper
        self._kernel = first.kernel()
        self._calls = np.zeros(self.n)
        if self._kernel is not None:
            self._loop = specialise(_controller_loop, STEP=self._kernel.step)
            self._initial = self._kernel.state.copy()
            self._states = np.tile(self._initial, (self.n, 1))
        else:
            if isinstance(controller, AttitudeController) and self.n > 1:
                raise ConfigError("a controller without a compiled step serves one vehicle: pass its name instead")
            self._controllers = [first] + [build() for _ in range(self.n - 1)]
            for c in self._controllers[1:]:
                c.reset(self.period)
        self.name = first.name

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Clear the controllers' state of the vehicles in ``mask`` (default: all) for a new episode."""
        rows = np.arange(self.n) if mask is None else np.flatnonzero(np.asarray(mask).reshape(self.n))
        self._calls[rows] = 0.0
        if self._kernel is not None:
            self._states[rows] = self._initial
        else:
            for i in rows:
                self._controllers[i].reset(self.period)

    def commands(self, obs: np.ndarray) -> np.ndarray:
        """The controllers' commands (N, 3), (U2, U3, U4) in N, N, N m, before saturation."""
        obs = np.ascontiguousarray(obs, dtype=float).reshape(self.n, 9)
        times = self._calls * self.period
        u = np.empty((self.n, 3))
        if self._kernel is not None:
            self._loop(times, obs, self._kernel.params, self._states, u)
        else:
            for i, c in enumerate(self._controllers):
                u[i] = c.command(times[i], obs[i, :6], np.concatenate([obs[i, 6:9], np.zeros(6)]))
        self._calls += 1.0
        return u

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action (3,) or (N, 3) of the observation (9,) or (N, 9): the command, scaled and clipped."""
        single = np.ndim(obs) == 1
        action = np.clip(action_from_inputs(self.commands(obs), self._lower, self._upper), -1.0, 1.0)
        return action[0] if single else action


class OuterLoopPolicy:
    """The outer loop (eqs. 56-61) as a policy of a tracking environment in attitude mode.

    Observation (18,) -> (U1, phi_ref, theta_ref, psi_ref) of :func:`quadctl.outer_loop.outer_step`
    on the observed velocity and its reference, scaled to the action and clipped. The
    loop's integrators and filters run at the control period; :meth:`reset` clears them.
    ``config`` replaces the preset's outer-loop gains.
    """

    def __init__(self, env: Any, config: OuterLoopConfig | None = None) -> None:
        task: TrackingTask = env.unwrapped.task
        if task.config.action_mode != "attitude":
            raise ConfigError(
                "the outer-loop policy gives (U1, phi_ref, theta_ref, psi_ref): use action_mode = 'attitude'")
        self.period = task.config.control_period
        self.outer = OuterLoop(task.vehicle.design, task.vehicle.study.outer_loop if config is None else config)
        self._lower, self._upper = task.action_lower, task.action_upper
        self.reset()

    def reset(self) -> None:
        """Clear the outer loop's integrators and filters for a new episode."""
        self.outer.reset(self.period)
        self._calls = 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action (4,) of the observation (18,)."""
        obs = np.asarray(obs, dtype=float)
        o = self.outer.command(self._calls * self.period, obs[:12], obs[12:15])
        self._calls += 1
        return np.clip(action_from_inputs(o, self._lower, self._upper), -1.0, 1.0)


__all__ = ["ControllerPolicy", "OuterLoopPolicy"]
