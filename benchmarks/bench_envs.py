"""Benchmark of the Gymnasium environments (issue 14): environment-steps per second.

The vectorised attitude environment (``gymnasium.make_vec("quadctl/Attitude-v0",
num_envs=N)``) with actions every 10 ms over a 1 ms plant (10 RK4 substeps per
environment step) is stepped with random actions (``action_space.sample()``, included in
the timing) for a number of steps, same-step autoreset included: random actions tip
most vehicles over within a second, so many vehicles are reset in every step. Beside it
the single environment (``gymnasium.make("quadctl/Attitude-v0")``, with Gymnasium's
wrappers as ``make`` gives it) is stepped the same way, resetting after each episode, and
so is ``quadctl/Tracking-v0`` (the helix, SMC attitude controller inside the period) with
the outer loop as its policy (:class:`quadctl.envs.policies.OuterLoopPolicy`, included in
the timing), which keeps it flying.

Printed, as medians of several repetitions after an untimed warm-up (which loads or
compiles the kernel and starts the threads):

* ``env-steps/s``: environment steps (vehicles x steps) per second of wall time;
* ``wall``: the wall time of one repetition; ``cpu``: this process's CPU time over it,
  and ``cpu/wall``, about 2 when both cores worked, lower when something else took one;
* ``env-steps/cpu-s``: environment steps per second of CPU time, the cost per core;
* ``resets/step``: the episodes that ended (and were reset) per step, averaged.

Run: python benchmarks/bench_envs.py [--num-envs 1024] [--steps 200] [--repeats 5] [--threads N]
Target (issue 14): >= 2e5 env-steps/s for N = 1024 on 2 cores.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import quadctl.envs  # noqa: F401  (registers the environments)

CONTROL_PERIOD = 0.01
DT = 1e-3


def timed(run: Callable[[], int], repeats: int) -> dict[str, float]:
    """Medians of ``repeats`` calls of ``run`` (which returns the environment steps it took)."""
    walls, cpus, steps = [], [], 0
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        steps = run()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    return {"wall": wall, "cpu": cpu, "rate": steps / wall, "cpu_rate": steps / cpu}


def vector_run(n: int, steps: int, threads: int | None) -> tuple[Callable[[], int], list[float]]:
    """A repetition of ``steps`` steps of the vectorised environment, and the resets it counts."""
    envs = gym.make_vec("quadctl/Attitude-v0", num_envs=n, control_period=CONTROL_PERIOD, dt=DT, threads=threads)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    resets: list[float] = []

    def run() -> int:
        done = 0
        for _ in range(steps):
            _, _, terminated, truncated, _ = envs.step(envs.action_space.sample())
            done += int(np.count_nonzero(terminated | truncated))
        resets.append(done / steps)
        return n * steps

    return run, resets


def single_run(steps: int) -> Callable[[], int]:
    """A repetition of ``steps`` steps of one environment, reset after each episode."""
    env = gym.make("quadctl/Attitude-v0", control_period=CONTROL_PERIOD, dt=DT)
    env.reset(seed=0)
    env.action_space.seed(0)

    def run() -> int:
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        return steps

    return run


def tracking_run(steps: int) -> Callable[[], int]:
    """A repetition of ``steps`` steps of the tracking environment flown by the outer loop, reset after each
    episode."""
    from quadctl.envs.policies import OuterLoopPolicy

    env = gym.make("quadctl/Tracking-v0", control_period=CONTROL_PERIOD, dt=DT)
    policy = OuterLoopPolicy(env)
    state = {"obs": env.reset(seed=0)[0]}

    def run() -> int:
        for _ in range(steps):
            obs, _, terminated, truncated, _ = env.step(policy(state["obs"]))
            if terminated or truncated:
                obs, _ = env.reset()
                policy.reset()
            state["obs"] = obs
        return steps

    return run


def line(name: str, r: dict[str, float], extra: str = "") -> str:
    return (f"{name:<24} {r['rate']:>12.3g} env-steps/s   wall {r['wall']:7.3f} s   cpu {r['cpu']:7.3f} s "
            f"(cpu/wall {r['cpu'] / r['wall']:.2f})   {r['cpu_rate']:>10.3g} env-steps/cpu-s{extra}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=200, help="steps per repetition (vectorised)")
    parser.add_argument("--single-steps", type=int, default=5000, help="steps per repetition (single)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="threads of the vectorised env (default: CPUs)")
    args = parser.parse_args()
    print(f"quadctl/Attitude-v0: actions every {CONTROL_PERIOD * 1e3:g} ms over a {DT * 1e3:g} ms plant "
          f"({round(CONTROL_PERIOD / DT)} substeps), random actions, autoreset included")
    run, resets = vector_run(args.num_envs, args.steps, args.threads)
    run()  # warm-up: kernel loaded or compiled, threads started
    vec = timed(run, args.repeats)
    print(line(f"vector N = {args.num_envs}", vec, f"   resets/step {statistics.median(resets[1:]):.1f}"))
    single = single_run(args.single_steps)
    single()
    one = timed(single, args.repeats)
    print(line("single (gymnasium.make)", one))
    tracking = tracking_run(args.single_steps)
    tracking()
    print(line("Tracking-v0 (outer loop)", timed(tracking, args.repeats)))
    print(f"vectorised / single: {vec['rate'] / one['rate']:.0f}x; target >= 2e5 env-steps/s: "
          f"{'met' if vec['rate'] >= 2e5 else 'NOT met'}")


if __name__ == "__main__":
    main()
