"""Gymnasium environments on the paper's plant, single and vectorised, registered on import.

* ``quadctl/Attitude-v0`` (:mod:`quadctl.envs.attitude`): the attitude study of
  Section 3.1; ``gymnasium.make_vec("quadctl/Attitude-v0", num_envs=N)`` gives the
  vectorised form (:mod:`quadctl.envs.vector`), N vehicles per compiled call;
* ``quadctl/Tracking-v0`` (:mod:`quadctl.envs.tracking`): the outer loop's job of
  Section 3.2 on the 12-state model, around any compiled attitude controller or
  on the inputs directly;
* :mod:`quadctl.envs.policies`: the built-in controllers and control stacks as policies of
  these environments, to compare a learned policy with them on the same plant and metrics
  (:class:`quadctl.controllers.policy.PolicyController` flies a policy in the simulators
  and campaigns).

Importing this package registers the environments with Gymnasium. Gymnasium 1.x reads
no plugin entry points, so a fresh process imports it first, or names it in the id:
``gymnasium.make("quadctl.envs:quadctl/Attitude-v0")``.
"""

from __future__ import annotations

import gymnasium

from quadctl.envs.attitude import AttitudeEnv
from quadctl.envs.tracking import TrackingEnv
from quadctl.envs.vector import AttitudeVectorEnv

#: The registered environment ids.
ATTITUDE_ID = "quadctl/Attitude-v0"
TRACKING_ID = "quadctl/Tracking-v0"

if ATTITUDE_ID not in gymnasium.registry:
    gymnasium.register(
        id=ATTITUDE_ID,
        entry_point="quadctl.envs.attitude:AttitudeEnv",
        vector_entry_point="quadctl.envs.vector:AttitudeVectorEnv",
    )
if TRACKING_ID not in gymnasium.registry:
    gymnasium.register(id=TRACKING_ID, entry_point="quadctl.envs.tracking:TrackingEnv")

__all__ = ["ATTITUDE_ID", "TRACKING_ID", "AttitudeEnv", "AttitudeVectorEnv", "TrackingEnv"]
