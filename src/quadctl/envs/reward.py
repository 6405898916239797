"""The attitude task's reward: the paper's L2 terms (Table 3), weighted as Table 2's LQR weighs them.

Over each control period [t, t + T] the reward is::

    r = -( w_x sum_i  int_t^{t+T} (angle_i - angle_i,ref)^2 dt   +   w_u sum_j int_t^{t+T} U_j^2 dt )
        - P [the episode ends in failure in this period]

with i over (phi, theta, psi), j over (U2, U3, U4) as the plant received them, the
integrals computed by :mod:`quadctl.envs.attitude_plant` (trapezoidal rule over the
samples, inputs held over each step). Summed over an episode, the integrals are the
squares of the per-axis metrics ``L2_x_*`` and ``L2_u_*`` of Table 3
(:data:`quadctl.metrics.attitude.ATTITUDE_METRICS`), so the return is
-(w_x sum_i L2_x,i^2 + w_u sum_j L2_u,j^2) - P [failed].

**Weighting.** The defaults w_x = 1 1/(rad^2 s) and w_u = 1e-4 1/(N^2 s) (for U4
1/(N^2 m^2 s)) are Table 2's LQR weights on the angles and the inputs (Q = 1 on each
angle in the ``corrected`` reading, R = 1e-4 on each input, no weight on the rates): the
return is the negative of the LQR's quadratic cost, so on the linearised, unsaturated
plant the LQR is the optimal policy, and a learned policy competes with it on the
criterion it was designed for. Both L2 terms are reported apart at the end of each
episode (``info``), in Table 3's units, whatever the weights.

**Failure.** An episode that ends in failure (tilt beyond the envelope, Euler singularity,
non-finite state: :mod:`quadctl.outcome`) costs P = ``failure_penalty`` (dimensionless,
default 10) once, in its last period, so that ending an episode early never pays: with
the defaults an LQR episode from the paper's initial state costs about 0.06.
"""

from __future__ import annotations

import numpy as np


def attitude_reward(
    integrals: np.ndarray, angle_weight: float, input_weight: float, failed: np.ndarray, failure_penalty: float
) -> np.ndarray:
    """The reward (N,) of one period from its integrals (N, 6) (angles squared, then inputs squared)."""
    cost = angle_weight * integrals[:, :3].sum(axis=1) + input_weight * integrals[:, 3:].sum(axis=1)
    return -cost - failure_penalty * failed


__all__ = ["attitude_reward"]
