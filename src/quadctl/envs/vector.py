"""The vectorised attitude environment: N vehicles of ``quadctl/Attitude-v0`` in one compiled call per thread.

:class:`AttitudeVectorEnv` is a :class:`gymnasium.vector.VectorEnv` over an
:class:`~quadctl.envs.fleet.AttitudeFleet` of N vehicles: one ``step`` flies every
vehicle over one control period, the substeps inside the compiled kernel
(:mod:`quadctl.envs.attitude_plant`), disjoint ranges of vehicles on ``threads`` threads
(default: the CPUs this process may use), then resets the vehicles whose episode ended.
``gymnasium.make_vec("quadctl/Attitude-v0", num_envs=N)`` builds it (the registered
``vector_entry_point``).

**Autoreset: same step** (:attr:`gymnasium.vector.AutoresetMode.SAME_STEP`, declared in
``metadata["autoreset_mode"]``). A vehicle whose episode ends in a step is reset within
that step: the step returns the first observation of its next episode, the reward,
terminated and truncated of the episode that ended, and in ``info`` the ended episode's
last observation (``info["final_obs"]``, an object array) and info
(``info["final_info"]``, the single environment's end-of-episode info, batched), each
with its mask (``info["_final_obs"]``, ``info["final_info"]["_L2_x"]``...), and the new
episode's seed (``info["episode_seed"]`` with ``info["_episode_seed"]``). No action is
wasted on a reset step. A non-finite action of any vehicle refuses the whole step with a
ConfigError naming the vehicles, nothing flown (as the single environment does).

**Seeding.** ``reset(seed=s)`` seeds vehicle i as ``quadctl/Attitude-v0`` seeded with
s + i (a list gives one seed per vehicle; None draws fresh ones), and each vehicle's
later episodes draw from its own generator, as a single environment's do after
``reset()``: vehicle i flies exactly the episodes of a single environment reset with
seed s + i and then reset after each episode (tested). ``reset`` options apply to every
vehicle; ``state`` and ``reference`` may also be (N, 6) and (N, 3).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadctl.envs.attitude import RENDER_MODES, RESET_OPTIONS, ansi_line, attitude_spaces, check_render_mode
from quadctl.envs.attitude_task import AttitudeTask
from quadctl.envs.fleet import AttitudeFleet
from quadctl.envs.task import check_options, checked_actions
from quadctl.errors import ConfigError
from quadctl.sim.batch import default_threads


def _per_vehicle(options: dict[str, Any], key: str, n: int, size: int) -> list[np.ndarray | None]:
    """A reset option as one value (size,) per vehicle: given once for all, or (n, size)."""
    if options.get(key) is None:
        return [None] * n
    v = np.asarray(options[key], dtype=float)
    if v.shape == (size,):
        v = np.tile(v, (n, 1))
    if v.shape != (n, size) or not np.all(np.isfinite(v)):
        raise ConfigError(f"reset option {key!r} must be {size} or ({n}, {size}) finite numbers, got shape {v.shape}")
    return list(v)


def _seeds(seed: int | Sequence[int] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(n)]
    seeds: list[int | None] = list(seed)
    if len(seeds) != n:
        raise ConfigError(f"reset: {len(seeds)} seeds given for {n} vehicles")
    return seeds


class AttitudeVectorEnv(VectorEnv):
    """N vehicles of the attitude task, same-step autoreset (module docstring)."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": RENDER_MODES}

    def __init__(
        self, num_envs: int = 1, render_mode: str | None = None, threads: int | None = None, **options: Any
    ) -> None:
        self.task = AttitudeTask.build(options)
        self.fleet = AttitudeFleet(self.task, num_envs, default_threads() if threads is None else threads)
        self.num_envs = self.fleet.n
        self.render_mode = check_render_mode(render_mode)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.task.config.control_period}
        self.single_observation_space, self.single_action_space = attitude_spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] = []

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode on every vehicle (seeding and options: module docstring)."""
        n = self.num_envs
        seeds = _seeds(seed, n)
        super().reset(seed=seeds[0])
        opts = check_options(options, RESET_OPTIONS)
        states = _per_vehicle(opts, "state", n, 6)
        references = _per_vehicle(opts, "reference", n, 3)
        self._rngs = [seeding.np_random(s)[0] for s in seeds]
        for i in range(n):
            self.fleet.begin(i, self._rngs[i], states[i], references[i])
        return self.fleet.observe(), {"episode_seed": self.fleet.seeds.copy(), "_episode_seed": np.ones(n, bool)}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Fly every vehicle over one control period; reset those whose episode ended (same step)."""
        if not self._rngs:
            raise RuntimeError("call reset() before step()")
        n = self.num_envs
        actions = checked_actions(actions, (n, 3))
        rewards, terminated, truncated = self.fleet.fly(actions)
        obs = self.fleet.observe()
        done = np.flatnonzero(terminated | truncated)
        infos: dict[str, Any] = {}
        if done.size:
            infos = self._final_infos(obs, done)
            for i in done:
                self.fleet.begin(int(i), self._rngs[i])
            obs[done] = self.fleet.observe(done)
            infos["episode_seed"] = self.fleet.seeds.copy()
            infos["_episode_seed"] = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def _final_infos(self, obs: np.ndarray, done: np.ndarray) -> dict[str, Any]:
        """The SAME_STEP infos of the episodes that ended: final observations and infos, with masks."""
        n = self.num_envs
        mask = np.zeros(n, dtype=bool)
        mask[done] = True
        final_obs = np.full(n, None, dtype=object)
        final_info: dict[str, Any] = {}
        for i in done:
            final_obs[i] = obs[i].copy()
            for key, value in self.fleet.episode_info(int(i)).items():
                if key not in final_info:
                    final_info[key] = np.zeros(n, dtype=object if isinstance(value, str) else type(value))
                    final_info[f"_{key}"] = mask
                final_info[key][i] = value
        return {"final_obs": final_obs, "_final_obs": mask, "final_info": final_info}

    def render(self) -> tuple[str, ...] | None:
        """The ``"ansi"`` line of each vehicle, or None without a render mode."""
        if self.render_mode is None:
            return None
        a = self.fleet.arrays
        dt = self.task.plant.dt
        return tuple(ansi_line(a.step[i] * dt, self.fleet.views[i], a.u[i]) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:  # noqa: ARG002  (gymnasium's VectorEnv interface)
        """Stop the fleet's threads."""
        self.fleet.close()


__all__ = ["AttitudeVectorEnv"]
