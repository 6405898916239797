"""Train a small attitude policy with CMA-ES on the vectorised environment, and compare it with LQR.

The task is the attitude study of Section 3.1 (``quadctl/Attitude-v0``: actions every
10 ms over a 1 ms plant). The policy is :class:`quadctl.controllers.policy.MLPPolicy`:
linear by default (a = W o + b, 30 parameters), a tiny MLP with ``--hidden 8``. CMA-ES
(the ``cma`` package) searches its parameters; a candidate's fitness is its mean return
over episodes of ``--episode`` seconds from a fixed set of initial states, corners of the
box of Section 3.1 (angles +-20 deg, rates +-10 rad/s) including the paper's own, all
candidates and states flown at once by one vectorised environment.

The trained policy then flies the paper's initial state for 10 s, beside the LQR:

* in the environment (both at 100 Hz; the LQR through
  :class:`quadctl.envs.policies.ControllerPolicy`);
* in the attitude study's simulator as an attitude controller
  (:class:`quadctl.controllers.policy.PolicyController`), beside ``quadctl attitude
  --controller lqr`` (the LQR at every 1 ms step, the corrected preset).

It prints L2_x and L2_u (Table 3's metrics) for each and saves the policy (``--out``),
which ``quadctl attitude --controller policy --config FILE`` flies with
``[controllers.policy] path = "policy.npz"`` in FILE.

Run: pip install -e '.[examples]' && python examples/train_attitude_cma.py [--generations 300] [--hidden 0]
"""

from __future__ import annotations

import argparse
import time

import cma
import gymnasium as gym
import numpy as np

import quadctl.envs  # noqa: F401  (registers the environments)
from quadctl.controllers import make_controller
from quadctl.controllers.policy import ATTITUDE_ACTION, ATTITUDE_OBSERVATION, MLPPolicy, PolicyController
from quadctl.envs.policies import ControllerPolicy
from quadctl.sim.attitude import paper_initial_state, simulate_attitude
from quadctl.study import load_study

CONTROL_PERIOD = 0.01  # s


def corner_states(count: int, seed: int) -> np.ndarray:
    """The paper's initial state and ``count - 1`` other corners of its box, drawn without repetition."""
    signs = np.array(np.meshgrid(*[[1.0, -1.0]] * 6, indexing="ij")).reshape(6, -1).T  # 64 corners, first all +
    rng = np.random.default_rng(seed)
    picked = np.concatenate([[0], 1 + rng.choice(len(signs) - 1, count - 1, replace=False)])
    return signs[picked] * paper_initial_state()


def mean_returns(envs: gym.vector.VectorEnv, policies: list[MLPPolicy], states: np.ndarray, steps: int) -> np.ndarray:
    """Each policy's mean return over one episode from each of ``states``, all flown at once."""
    n_states = len(states)
    obs, _ = envs.reset(seed=0, options={"state": np.tile(states, (len(policies), 1))})
    returns = np.zeros(envs.num_envs)
    alive = np.ones(envs.num_envs, dtype=bool)
    for _ in range(steps):
        actions = np.concatenate([p(obs[c * n_states:(c + 1) * n_states]) for c, p in enumerate(policies)])
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        returns += rewards * alive  # an ended episode's vehicle is reset: its next episode does not count
        alive &= ~(terminated | truncated)
        if not alive.any():
            break
    return returns.reshape(len(policies), n_states).mean(axis=1)


def train(args: argparse.Namespace) -> MLPPolicy:
    """CMA-ES on the policy's parameters; the best policy found."""
    sizes = MLPPolicy.sizes_of(len(ATTITUDE_OBSERVATION), len(ATTITUDE_ACTION), [args.hidden] if args.hidden else [])
    es = cma.CMAEvolutionStrategy(np.zeros(MLPPolicy.parameter_count(sizes)), args.sigma,
                                  {"seed": args.seed, "verbose": -9})
    states = corner_states(args.states, args.seed)
    envs = gym.make_vec("quadctl/Attitude-v0", num_envs=es.popsize * len(states), control_period=CONTROL_PERIOD,
                        duration=args.episode)
    steps = round(args.episode / CONTROL_PERIOD)
    start = time.perf_counter()
    for generation in range(args.generations):
        thetas = es.ask()
        fitness = mean_returns(envs, [MLPPolicy.from_vector(t, sizes) for t in thetas], states, steps)
        es.tell(thetas, (-fitness).tolist())  # CMA-ES minimises
        if generation % 10 == 0 or generation == args.generations - 1:
            print(f"generation {generation:4d}  best mean return {-es.result.fbest:.5f}  "
                  f"({time.perf_counter() - start:.1f} s)")
    envs.close()
    return MLPPolicy.from_vector(es.result.xbest, sizes)


def env_metrics(policy: object, reset_policy: object = None) -> dict[str, float]:
    """The end-of-episode info of one 10 s episode from the paper's initial state."""
    env = gym.make("quadctl/Attitude-v0", control_period=CONTROL_PERIOD)
    obs, _ = env.reset(seed=0, options={"state": paper_initial_state()})
    if reset_policy is not None:
        reset_policy()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return info


def compare(policy: MLPPolicy) -> list[tuple[str, str, float, float]]:
    """(name, status, L2_x, L2_u) of the trained policy and LQR, in the environment and the simulator."""
    rows = []
    env = gym.make("quadctl/Attitude-v0", control_period=CONTROL_PERIOD)
    lqr = ControllerPolicy(env, "lqr")
    for name, pol, reset in (("policy, env 100 Hz", policy, None), ("LQR, env 100 Hz", lqr, lqr.reset)):
        info = env_metrics(pol, reset)
        rows.append((name, info["status"], info["L2_x"], info["L2_u"]))
    study = load_study("corrected")
    cfg = study.config
    prm = study.vehicle.model_params(cfg.gyro)
    sat = study.vehicle.saturation
    controllers = (
        ("policy, quadctl attitude", PolicyController(prm, None, sat, policy=policy)),
        ("LQR, quadctl attitude", make_controller("lqr", prm, study.controller_config("lqr"), sat)),
    )
    for name, ctrl in controllers:
        run = simulate_attitude(ctrl, prm, sat, cfg.initial_state(), cfg.duration, cfg.dt)
        rows.append((name, run.status, run.metrics["L2_x"], run.metrics["L2_u"]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=300)
    parser.add_argument("--hidden", type=int, default=0, help="hidden units (0: a linear policy)")
    parser.add_argument("--states", type=int, default=8, help="initial states per candidate")
    parser.add_argument("--episode", type=float, default=2.0, help="training episode length, s")
    parser.add_argument("--sigma", type=float, default=1.0, help="CMA-ES initial step size")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default="policy.npz")
    args = parser.parse_args()
    policy = train(args)
    policy.save(args.out)
    print(f"policy saved to {args.out}")
    print(f"{'from the paper initial state, 10 s':<34}{'status':>8}{'L2_x':>10}{'L2_u':>10}")
    for name, status, l2x, l2u in compare(policy):
        print(f"{name:<34}{status:>8}{l2x:>10.4f}{l2u:>10.4f}")


if __name__ == "__main__":
    main()
