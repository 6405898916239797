"""One run of a campaign, fully specified: what the batched engine receives.

The campaign layer (sampling, storage, scheduling) builds :class:`RunSpec`
objects; the batched engine (:func:`quadctl.sim.batch.simulate_batch`) turns
each into one result row. A run depends on its spec only, so its result is
the same whether it runs alone, in a batch, resumed, or on a cluster.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from quadctl.disturbances import Disturbances, Envelope
from quadctl.outer_loop import OuterLoopConfig
from quadctl.params import ModelParams, Saturation
from quadctl.trajectories import Trajectory


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop flight of a campaign.

    ``design`` are the nominal parameters the controllers and the outer loop
    are built on; ``plant`` the (possibly sampled) parameters of the simulated
    vehicle. ``seed`` drives every random draw of the run (wind, noise).
    ``sampled`` records the sampled parameter values for the result row.
    ``trajectory`` is a built-in name, a CSV path, or a :class:`Trajectory`
    (a campaign reads its CSV trajectory once and the object travels with
    the runs, so workers on other machines need no access to the file).
    """

    run_id: str
    campaign: str
    controller: str
    scenario: str
    sample: int
    seed: int
    controller_config: dict[str, Any]
    design: ModelParams
    plant: ModelParams
    saturation: Saturation
    outer_loop: OuterLoopConfig
    trajectory: str | Trajectory
    duration: float
    dt: float
    rate_reference: str = "zero"
    disturbances: Disturbances = field(default_factory=Disturbances)
    envelope: Envelope = field(default_factory=Envelope)
    sampled: dict[str, float] = field(default_factory=dict)


#: Columns of a result row besides the spec's identifiers and sampled values.
RESULT_COLUMNS: tuple[str, ...] = (
    "status",          # "ok" or "failed"
    "reason",          # why a run failed ("" if ok)
    "t_end",           # s, time reached (duration, or the failure time)
    "velocity_rms_x", "velocity_rms_y", "velocity_rms_z",  # m/s, after the transient
    "velocity_rms",    # m/s, norm of the three
    "position_error_rms",  # m
    "position_error_max",  # m
    "L2_U1", "L2_U2", "L2_U3", "L2_U4",  # L2 norms of the applied inputs
    "peak_U1", "peak_U2", "peak_U3", "peak_U4",
    "saturated_fraction",  # share of steps with any input saturated
    "max_tilt_deg",
    "attitude_error_rms_deg",  # deg, the attitude controller's tracking of the outer loop's reference
    "sim_wall_time_s",
)


__all__ = ["RESULT_COLUMNS", "RunSpec"]
