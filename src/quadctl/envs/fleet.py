"""A fleet of N attitude vehicles and their episodes: what the single and the vectorised env share.

:class:`AttitudeFleet` holds the arrays of :mod:`quadctl.envs.attitude_plant` for N
vehicles of one :class:`~quadctl.envs.attitude_task.AttitudeTask`, starts an episode for
any of them (:meth:`AttitudeFleet.begin`, seeded per episode: :mod:`quadctl.envs.task`),
flies all of them over one control period in compiled code (:meth:`AttitudeFleet.fly`:
disjoint ranges of vehicles on a pool of threads, the kernel releasing the GIL), and
reports rewards, outcomes, observations and each finished episode's metrics.
``quadctl/Attitude-v0`` is a fleet of one; the vectorised environment a fleet of N, so
both fly the same code.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from itertools import pairwise
from typing import Any

import numpy as np

from quadctl._compile import kernel
from quadctl.disturbances import IDLE_STREAM
from quadctl.envs.attitude_plant import FleetArrays, fleet_kernel
from quadctl.envs.attitude_task import AttitudeTask
from quadctl.envs.reward import attitude_reward
from quadctl.envs.task import draw_episode
from quadctl.errors import ConfigError
from quadctl.metrics.attitude import ANGLES, INPUTS
from quadctl.outcome import OK, outcome
from quadctl.plants.ladder import EULER
from quadctl.saturation import inputs_from_action
from quadctl.sim.plants import attitude_envelope, attitude_state, attitude_view_into, plant_state
from quadctl.sim.stages import loop_state


@kernel
def attitude_views(x, views):  # noqa: ANN001, ANN202
    """Each row of ``views`` (N, 6) the attitude view of the 13-state row of ``x`` (N, 13), roll and yaw continuous
    with the row's previous view (:func:`quadctl.sim.plants.attitude_view_into`)."""
    for i in range(x.shape[0]):
        attitude_view_into(x[i], views[i], False)


#: Fewest vehicles worth handing to one thread (below it, a period is flown on the calling thread).
MIN_VEHICLES_PER_THREAD = 32


class AttitudeFleet:
    """N vehicles of ``task``, flown on ``threads`` threads (module docstring)."""

    def __init__(self, task: AttitudeTask, n: int, threads: int = 1) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f"num_envs must be an integer >= 1, got {n!r}")
        self.task = task
        self.n = int(n)
        p = task.plant
        self.arrays = FleetArrays(
            x=np.zeros((self.n, 6 if p.rung == EULER else 13)),
            o=np.zeros((self.n, 4)),
            ref=np.zeros((self.n, 9)),
            u=np.zeros((self.n, 3)),
            plant=np.tile(np.array(p.design, dtype=float), (self.n, 1)),
            step=np.zeros(self.n, dtype=np.int64),
            code=np.zeros(self.n, dtype=np.int64),
            delay_line=np.zeros((self.n, max(p.delay_steps, 1), 4)),
            rotor_speed=np.zeros((self.n, 4)),
            integrals=np.zeros((self.n, 6)),
        )
        self._kernel, self._stage_params = fleet_kernel(p)
        #: Each vehicle's Euler view (N, 6) of its state (the state itself on rung 1).
        self.views = np.zeros((self.n, 6))
        #: Each episode's integrals so far (N, 6): summed period integrals (quadctl.envs.reward).
        self.totals = np.zeros((self.n, 6))
        #: Each vehicle's episode seed.
        self.seeds = np.zeros(self.n, dtype=np.int64)
        self._noise_rngs: list[np.random.Generator | None] = [None] * self.n
        self._bounds = task.initial_bounds()
        noise = task.scenario.disturbances.sensor_noise
        self._noise = (float(noise.angles), float(noise.rates))
        self._chunks = self._ranges(max(1, min(int(threads), self.n // MIN_VEHICLES_PER_THREAD)))
        self._pool = ThreadPoolExecutor(max_workers=len(self._chunks)) if len(self._chunks) > 1 else None

    def _ranges(self, threads: int) -> list[tuple[int, int]]:
        edges = np.linspace(0, self.n, threads + 1).round().astype(int)
        return [(int(a), int(b)) for a, b in pairwise(edges)]

    def begin(
        self, i: int, rng: np.random.Generator, state: np.ndarray | None = None, reference: np.ndarray | None = None
    ) -> None:
        """Start a new episode for vehicle i: its initial state (``state``, else drawn from ``rng``), then
        its episode draws (:func:`quadctl.envs.task.draw_episode`), from the same ``rng``."""
        task = self.task
        a = self.arrays
        x0 = rng.uniform(-self._bounds, self._bounds) if state is None else np.asarray(state, dtype=float)
        if attitude_state(x0) != OK or attitude_envelope(x0, None, task.plant) != OK:
            raise ConfigError(f"initial attitude state {x0.tolist()} is outside the flight envelope or not finite")
        episode = draw_episode(rng, task.scenario, task.vehicle.design)
        fp = task.plant
        # U1: the plant's m g (Section 3.1); with rotors the design model's hover thrust, which the allocation knows
        thrust = fp.hover[0] if fp.motors.active else episode.plant.mass * episode.plant.gravity
        start = loop_state(fp)
        a.x[i] = plant_state(x0, fp.rung)
        self.views[i] = x0
        a.o[i] = (thrust, 0.0, 0.0, 0.0)
        a.ref[i] = 0.0
        a.ref[i, :3] = task.reference() if reference is None else reference
        a.plant[i] = episode.plant
        a.step[i] = 0
        a.code[i] = OK
        a.delay_line[i] = start.delay_line
        a.delay_line[i, :, 0] = thrust  # U1 is constant: the delay never holds another
        a.rotor_speed[i] = start.w_rotor
        self.totals[i] = 0.0
        self.seeds[i] = episode.seed
        self._noise_rngs[i] = episode.noise_rng

    def fly(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fly one control period with ``actions`` (N, 3); (rewards, terminated, truncated), each (N,)."""
        return self.fly_inputs(inputs_from_action(actions, self.task.lower, self.task.upper))

    def fly_inputs(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`fly` with the commands (N, 3) in N, N, N m within the saturation bounds (an action's meaning)."""
        task = self.task
        cfg = task.config
        a = self.arrays
        a.u[:] = inputs
        args = (task.plant, self._stage_params, a, task.substeps, IDLE_STREAM)
        if self._pool is None:
            self._kernel(0, self.n, *args)
        else:
            for f in [self._pool.submit(self._kernel, lo, hi, *args) for lo, hi in self._chunks]:
                f.result()
        self.totals += a.integrals
        if task.plant.rung == EULER:
            self.views[:] = a.x
        else:
            attitude_views(a.x, self.views)
        terminated = a.code != OK
        truncated = (a.step >= task.steps) & ~terminated
        rewards = attitude_reward(a.integrals, cfg.angle_weight, cfg.input_weight, terminated, cfg.failure_penalty)
        return rewards, terminated, truncated

    def observe(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The observations (len(rows), 9) of vehicles ``rows`` (default all): measured state, angle reference.

        With sensor noise the measured angles and rates carry white noise of the scenario's
        standard deviations, drawn per observation from each episode's noise stream, each
        group (angles, rates) only when its standard deviation is > 0.
        """
        a = self.arrays
        rows = np.arange(self.n) if rows is None else np.asarray(rows)
        obs = np.concatenate([self.views[rows], a.ref[rows, :3]], axis=1)
        if self._noise != (0.0, 0.0):
            for row, j in zip(obs, rows, strict=True):
                rng = self._noise_rngs[j]
                assert rng is not None
                for first, sigma in zip((0, 3), self._noise, strict=True):
                    if sigma > 0.0:
                        row[first:first + 3] += sigma * rng.standard_normal(3)
        return obs

    def episode_info(self, i: int) -> dict[str, Any]:
        """Vehicle i's finished episode: its outcome, seed and L2 metrics (names and units of Table 3's)."""
        a = self.arrays
        dt = self.task.plant.dt
        l2 = np.sqrt(self.totals[i])
        info: dict[str, Any] = {
            "L2_x": float(l2[:3].sum()),
            "L2_u": float(l2[3:].sum()),
            **{f"L2_x_{name}": float(v) for name, v in zip(ANGLES, l2[:3], strict=True)},
            **{f"L2_u_{name}": float(v) for name, v in zip(INPUTS, l2[3:], strict=True)},
            "t_end": float(a.step[i] * dt),
        }
        result = outcome(int(a.code[i]), a.step[i] * dt)
        info["status"] = result.status
        info["cause"] = result.cause
        info["episode_seed"] = int(self.seeds[i])
        return info

    def close(self) -> None:
        """Stop the fleet's threads."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


__all__ = ["MIN_VEHICLES_PER_THREAD", "AttitudeFleet"]
