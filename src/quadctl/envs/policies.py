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
* :class:`StackPolicy`: a whole control stack (the loop that gives the attitude reference,
  :func:`quadctl.outer_loop.outer_loop_for`, and the attitude law; ``se3``, or the paper's
  outer loop around ``smc`` or any compiled attitude law) as a policy of
  ``quadctl/Tracking-v0`` in its inputs mode: the loop of ``quadctl track`` with the
  policy's call in place of the simulation step.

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
from quadctl.outer_loop import OuterLoop, OuterLoopConfig, outer_loop_for
from quadctl.saturation import action_from_inputs
from quadctl.sim.common import controller_steps
from quadctl.sim.flight_params import NO_FLAT, RATE_REFERENCES, flat_reference
from quadctl.sim.pipeline import Setup, choose

#: Placeholders of :func:`_controller_loop` and :func:`_stack_loop`: the controller step and the flight loop's
#: reference stage, bound by :func:`quadctl._compile.specialise`.
STEP: Any = None
REFERENCE: Any = None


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


def _stack_loop(calls, times, every, dt, obs, vref, flat, oparams, ostates, o, prev, ref9, cparams, cstates,  # noqa: ANN001, ANN202
                u_att, u):  # noqa: ANN001
    """u[i] = (U1, U2, U3, U4) of the stack at observation i, as a step of the flight loop gives them.

    Vehicle i is at its call k = calls[i], time times[i]; the reference stage (the loop's ``REFERENCE``)
    reads row k of the per-call tables ``vref``, ``flat`` and writes o[i], ref9[i]; the attitude step runs
    when k is a multiple of ``every`` (its command u_att[i] held in between), on the last six states.
    """
    for i in range(obs.shape[0]):
        k = calls[i]
        xm = obs[i, :12].copy()
        REFERENCE(k, times[i], xm, vref, flat, oparams, ostates[i], o[i], prev[i], ref9[i], dt)
        if k % every == 0:
            STEP(times[i], xm[6:], ref9[i], cparams, cstates[i], u_att[i])
        u[i, 0] = o[i, 0]
        for j in range(3):
            u[i, 1 + j] = u_att[i, j]


def _tracking_task(env: Any) -> TrackingTask:
    """The task of a tracking environment (wrapped or not), or of the first of a Gymnasium vector env's."""
    task = getattr(env.unwrapped, "task", None)
    if task is None and hasattr(env.unwrapped, "envs"):  # gymnasium.vector.SyncVectorEnv of Tracking-v0
        task = getattr(env.unwrapped.envs[0].unwrapped, "task", None)
    if not isinstance(task, TrackingTask):
        raise ConfigError("a stack policy flies quadctl/Tracking-v0 (action_mode = 'inputs')")
    return task


class StackPolicy:
    """A control stack as a policy of a tracking environment in inputs mode (module docstring).

    Each call is one step of the flight loop of ``quadctl track`` (:func:`quadctl.sim.pipeline.fly_steps`)
    for the observed state: the reference stage the loop flies for the controller (the stack's own
    position part, :func:`quadctl.stacks.se3.se3_reference`, or the paper's outer loop,
    :func:`quadctl.sim.stages.outer_loop_reference`; chosen by :func:`quadctl.sim.pipeline.choose`), then
    the attitude law's compiled step (at every call, or every Ts / control_period calls for a law with a
    sample time), giving u = (U1, U2, U3, U4) -> the action that scales to it (clipped: the saturation).
    With ``control_period = dt`` the environment flies the very states of
    :func:`quadctl.sim.closed_loop.simulate_track` (to the rounding of the action's scaling; tested).

    ``env`` the environment (``action_mode = "inputs"``); ``controller`` a registered name (built with the
    preset's gains and ``config`` on top, by name) or a built controller with a compiled step;
    ``outer_loop`` the paper's outer-loop gains (default: the preset's; refused for a stack with its own
    position part); ``rate_reference`` the inner loop's rate reference under the paper's outer loop
    (``"zero"``, the environment's and ``quadctl track``'s default, or ``"derivative"``); ``num_envs`` the
    batch size (default: the environment's).

    **Time.** The reference at a call is the trajectory's (``env.task.trajectory``) at the call's time,
    t = (calls since :meth:`reset`) x control_period on the environment's step grid (the flat outputs a
    position stack needs, :meth:`~quadctl.trajectories.Trajectory.flat`, and v_ref); the observation's
    v_ref and p_ref are checked against it, so a policy not reset with its episode gives a ConfigError
    rather than a flight against the wrong reference. Call :meth:`reset` at the start of each episode
    (``reset(mask)`` for the vehicles that were reset).
    """

    def __init__(
        self,
        env: Any,
        controller: str | AttitudeController = "se3",
        config: dict[str, Any] | None = None,
        outer_loop: OuterLoopConfig | None = None,
        rate_reference: str = "zero",
        num_envs: int | None = None,
    ) -> None:
        task = _tracking_task(env)
        cfg = task.config
        if cfg.action_mode != "inputs":
            raise ConfigError("a stack policy gives the inputs (U1, U2, U3, U4): use action_mode = 'inputs' "
                              f"(the environment's is {cfg.action_mode!r}; OuterLoopPolicy flies the attitude mode)")
        if rate_reference not in RATE_REFERENCES:
            raise ConfigError(f"rate_reference {rate_reference!r} is unknown; allowed: {', '.join(RATE_REFERENCES)}")
        self.period = cfg.control_period
        self.n = int(num_envs if num_envs is not None else getattr(env.unwrapped, "num_envs", 1))
        study = task.vehicle.study
        design = task.vehicle.design
        if isinstance(controller, AttitudeController):
            if config is not None:
                raise ConfigError("config applies to a controller given by name, not to a built one")
            ctrl = controller
        else:
            merged = {**study.controller_config(controller), **(config or {})}
            ctrl = make_controller(controller, design, merged, study.vehicle.saturation)
        python_only = ConfigError(
            f"controller {ctrl.name!r} has no compiled step; a stack policy flies compiled attitude laws (pid, lqr, "
            "fl, smc, geometric, indi, px4, se3 or another compiled one)")
        if type(ctrl).kernel is AttitudeController.kernel:  # refused before a reset that may refuse the period
            raise python_only
        self.every = controller_steps(ctrl, self.period)
        ctrl.reset(self.every * self.period)
        kern = ctrl.kernel()
        if kern is None:
            raise python_only
        self.loop = outer_loop_for(ctrl, design, study.outer_loop if outer_loop is None else outer_loop)
        if outer_loop is not None and self.loop.reference != OuterLoop.reference:
            raise ConfigError(f"controller {ctrl.name!r} closes the position loop itself ({self.loop.reference!r}): "
                              "outer_loop does not apply to it")
        self.loop.reset(self.period)
        fp = task.nominal._replace(rate_mode=RATE_REFERENCES[rate_reference])
        reference = choose(Setup("vehicle", self.loop.reference, kern.step, fp))["reference"]
        self._loop = specialise(_stack_loop, STEP=kern.step, REFERENCE=reference.functions["REFERENCE"])
        self._kernel = kern
        self._initial = kern.state.copy()
        self._ostate0 = self.loop.state.copy()
        # The references at the calls' times: rows 0, substeps, 2 substeps, ... of the environment's grid.
        sub = task.substeps
        self._vref = np.ascontiguousarray(task.vref[::sub])
        self._pref = np.ascontiguousarray(task.pref[::sub])
        self._times = np.arange(self._vref.shape[0]) * sub * cfg.dt
        self._flat = (np.ascontiguousarray(flat_reference(task.trajectory, cfg.dt, task.steps)[::sub])
                      if self.loop.reference == "se3" else NO_FLAT)
        self._lower, self._upper = task.action_lower, task.action_upper
        self.name = ctrl.name
        self._calls = np.zeros(self.n, dtype=np.int64)
        self._cstates = np.tile(self._initial, (self.n, 1))
        self._ostates = np.tile(self._ostate0, (self.n, 1))
        self._o = np.zeros((self.n, 4))
        self._prev = np.zeros((self.n, 6))
        self._ref9 = np.zeros((self.n, 9))
        self._u_att = np.zeros((self.n, 3))

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Clear the stack's state (integrators, filters, held references and command) and clock of the
        vehicles in ``mask`` (default: all) for a new episode."""
        rows = np.arange(self.n) if mask is None else np.flatnonzero(np.asarray(mask).reshape(self.n))
        self._calls[rows] = 0
        self._cstates[rows] = self._initial
        self._ostates[rows] = self._ostate0
        for a in (self._o, self._prev, self._ref9, self._u_att):
            a[rows] = 0.0

    def commands(self, obs: np.ndarray) -> np.ndarray:
        """The stack's inputs (N, 4), (U1, U2, U3, U4) in N, N, N, N m, before saturation."""
        obs = np.ascontiguousarray(obs, dtype=float).reshape(self.n, 18)
        calls = self._calls
        last = self._vref.shape[0] - 1
        if calls.max() > last:
            raise ConfigError(f"the stack policy was called {int(calls.max())} times since its reset, beyond the "
                              f"episode's {last} periods: call reset() (reset(mask)) when episodes restart")
        expected = np.concatenate([self._vref[calls], self._pref[calls]], axis=1)
        off = np.abs(obs[:, 12:18] - expected).max(axis=1) > 1e-9 * (1.0 + np.abs(expected).max(axis=1))
        if off.any():
            i = int(np.flatnonzero(off)[0])
            raise ConfigError(f"vehicle {i}: the observation's reference is not the trajectory's at the policy's "
                              f"time t = {self._times[calls[i]]:g} s: call reset() (reset(mask)) when episodes "
                              "restart")
        u = np.empty((self.n, 4))
        self._loop(calls, self._times[calls], self.every, self.period, obs, self._vref, self._flat,
                   self.loop.kernel_params, self._ostates, self._o, self._prev, self._ref9, self._kernel.params,
                   self._cstates, self._u_att, u)
        self._calls += 1
        return u

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action (4,) or (N, 4) of the observation (18,) or (N, 18): the inputs, scaled and clipped."""
        single = np.ndim(obs) == 1
        action = np.clip(action_from_inputs(self.commands(obs), self._lower, self._upper), -1.0, 1.0)
        return action[0] if single else action


__all__ = ["ControllerPolicy", "OuterLoopPolicy", "StackPolicy"]
