"""A policy as an attitude controller: a learned (or any) map from observation to action.

The attitude task of Section 3.1 as a learner sees it (``quadctl/Attitude-v0``,
:mod:`quadctl.envs`):

* **observation** (9,) = (phi, theta, psi, p, q, r, phi_ref, theta_ref, psi_ref): the
  measured attitude state (rad, rad/s) and the angle reference (rad),
  :func:`attitude_observation`;
* **action** (3,) in [-1, 1]: (U2, U3, U4) scaled to the vehicle's saturation bounds,
  u = c + h a (:func:`quadctl.saturation.inputs_from_action`), clipped to [-1, 1] first,
  which is the saturation.

:class:`PolicyController` wraps a policy (any callable observation -> action, e.g.
:class:`MLPPolicy`) as an :class:`~quadctl.controllers.base.AttitudeController`
registered as ``policy``, so the simulators, the CLI and campaigns evaluate a policy
exactly as they evaluate the paper's five controllers, on the same plant and metrics.
It is called every ``control_period`` seconds (its sample time), its command held in
between. A campaign names the policy's file in ``[controllers.policy] path = ...``
(a file written by :meth:`MLPPolicy.save`; relative paths from the working directory).

:class:`MLPPolicy` is the small parametrised policy of the training example
(``examples/train_attitude_cma.py``): a multilayer perceptron with tanh hidden layers and
a linear output, no hidden layer being a linear policy a = W o + b; its parameters are
one flat vector (:meth:`MLPPolicy.from_vector`), the form a black-box optimiser such as
CMA-ES searches.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.config import param, section
from quadctl.controllers.base import AttitudeController
from quadctl.controllers.registry import register
from quadctl.errors import ConfigError
from quadctl.params import ModelParams, Saturation
from quadctl.saturation import inputs_from_action

#: Names of the attitude task's observation, in order (units: rad, rad/s, rad).
ATTITUDE_OBSERVATION: tuple[str, ...] = ("phi", "theta", "psi", "p", "q", "r", "phi_ref", "theta_ref", "psi_ref")
#: Names of the attitude task's action, in order: each scaled to its saturation bounds.
ATTITUDE_ACTION: tuple[str, ...] = ("U2", "U3", "U4")


def attitude_observation(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The observation (..., 9) of the attitude state x (..., 6) and the reference ref (..., >= 3)."""
    x = np.asarray(x, dtype=float)
    ref = np.asarray(ref, dtype=float)
    return np.concatenate([x, ref[..., :3]], axis=-1)


@dataclass(frozen=True)
class MLPPolicy:
    """a = W_L tanh(... tanh(W_1 o + b_1) ...) + b_L: tanh hidden layers, a linear output.

    ``weights[i]`` has shape (out_i, in_i) and ``biases[i]`` (out_i,). Works on one
    observation (d,) or a batch (N, d). No hidden layer: the linear policy a = W o + b.
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]

    @staticmethod
    def sizes_of(n_obs: int, n_act: int, hidden: Sequence[int] = ()) -> tuple[int, ...]:
        """The layer sizes (n_obs, *hidden, n_act)."""
        return (int(n_obs), *(int(h) for h in hidden), int(n_act))

    @staticmethod
    def parameter_count(sizes: Sequence[int]) -> int:
        """How many numbers a policy of these layer sizes has (weights and biases)."""
        return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:]))

    @classmethod
    def from_vector(cls, theta: np.ndarray, sizes: Sequence[int]) -> MLPPolicy:
        """The policy of layer sizes ``sizes`` whose weights then biases, layer by layer, are ``theta``."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (cls.parameter_count(sizes),):
            raise ConfigError(
                f"a policy of layer sizes {tuple(sizes)} has {cls.parameter_count(sizes)} parameters, "
                f"got a vector of shape {theta.shape}"
            )
        weights, biases, at = [], [], 0
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            weights.append(theta[at:at + n_in * n_out].reshape(n_out, n_in))
            at += n_in * n_out
            biases.append(theta[at:at + n_out].copy())
            at += n_out
        return cls(tuple(weights), tuple(biases))

    @classmethod
    def zeros(cls, sizes: Sequence[int]) -> MLPPolicy:
        """The policy of all-zero parameters: action 0 (the middle of the bounds) for every observation."""
        return cls.from_vector(np.zeros(cls.parameter_count(sizes)), sizes)

    @property
    def sizes(self) -> tuple[int, ...]:
        """The layer sizes (n_obs, *hidden, n_act)."""
        return (self.weights[0].shape[1], *(w.shape[0] for w in self.weights))

    def vector(self) -> np.ndarray:
        """The parameters as one flat vector (the layout of :meth:`from_vector`)."""
        return np.concatenate([v for w, b in zip(self.weights, self.biases) for v in (w.ravel(), b)])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action (n_act,) or (N, n_act) of the observation (n_obs,) or (N, n_obs)."""
        h = np.asarray(obs, dtype=float)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ w.T + b
            if i < last:
                h = np.tanh(h)
        return h

    def save(self, path: str | Path) -> None:
        """Write the policy to an ``.npz`` file (:meth:`load` reads it back)."""
        arrays = {f"weight_{i}": w for i, w in enumerate(self.weights)}
        arrays.update({f"bias_{i}": b for i, b in enumerate(self.biases)})
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> MLPPolicy:
        """The policy saved in ``path`` by :meth:`save`; ConfigError naming the file otherwise."""
        try:
            with np.load(path) as data:
                n = sum(1 for k in data.files if k.startswith("weight_"))
                policy = cls(tuple(data[f"weight_{i}"] for i in range(n)), tuple(data[f"bias_{i}"] for i in range(n)))
        except (OSError, KeyError, ValueError) as exc:
            raise ConfigError(f"policy file {path}: cannot read a policy saved by MLPPolicy.save ({exc})") from None
        if n == 0:
            raise ConfigError(f"policy file {path}: holds no layer")
        return policy


@section("policy")
class PolicyConfig:
    """Where the policy comes from and how often it acts."""

    path: str = param(
        default="", unit="-",
        doc="policy file written by MLPPolicy.save; '' is the untrained policy (all parameters 0: no control)",
    )
    control_period: float = param(
        default=0.01, unit="s", doc="time between two actions (the sample time; a multiple of the simulation step)",
        gt=0.0,
    )


@register("policy")
class PolicyController(AttitudeController):
    """A policy (observation -> action of the attitude task) flown as an attitude controller.

    ``policy`` (keyword) takes precedence over ``config.path``: any callable mapping the
    observation (9,) of :func:`attitude_observation` to the action (3,). Stateless
    policies only (the policy is called as it is; reset does not reach it).
    """

    Config = PolicyConfig

    def __init__(
        self,
        prm: ModelParams,
        config: PolicyConfig | None = None,
        saturation: Saturation | None = None,
        policy: Callable[[np.ndarray], Any] | None = None,
    ) -> None:
        super().__init__(prm, config, saturation)
        if saturation is None:
            raise ConfigError("policy: the policy controller needs the vehicle's saturation bounds to scale its actions")
        lower, upper = saturation.arrays()
        if not (np.all(np.isfinite(lower[1:])) and np.all(np.isfinite(upper[1:]))):
            raise ConfigError("policy: actions are scaled to the saturation bounds, which must be finite for U2-U4")
        self._lower, self._upper = lower[1:], upper[1:]
        if policy is not None:
            self.policy = policy
        elif self.config.path:
            self.policy = MLPPolicy.load(self.config.path)
        else:
            self.policy = MLPPolicy.zeros(MLPPolicy.sizes_of(len(ATTITUDE_OBSERVATION), len(ATTITUDE_ACTION)))

    @property
    def sample_time(self) -> float:
        """The policy's control period (s)."""
        return self.config.control_period

    def reset(self, dt: float) -> None:
        """Nothing to clear: the policy is stateless."""

    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """(U2, U3, U4) in N, N, N m: the policy's action at the observation of (x, ref), scaled and clipped."""
        action = np.asarray(self.policy(attitude_observation(x, ref)), dtype=float)
        if action.shape != (len(ATTITUDE_ACTION),):
            raise ConfigError(f"policy: the policy must return an action of shape (3,), got {action.shape}")
        return inputs_from_action(action, self._lower, self._upper)


__all__ = [
    "ATTITUDE_ACTION",
    "ATTITUDE_OBSERVATION",
    "MLPPolicy",
    "PolicyConfig",
    "PolicyController",
    "attitude_observation",
]
