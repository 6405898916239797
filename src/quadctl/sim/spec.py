"""One closed-loop run, fully specified (:class:`RunSpec`), and the row of results it gives.

A campaign (sampling, storage, scheduling) builds :class:`RunSpec` objects;
the batched engine (:func:`quadctl.sim.batch.simulate_batch`) turns each into
one result row with the columns :data:`ROW_COLUMNS`. A run depends on its spec
only, so its result is the same whether it runs alone, in a batch, resumed,
or on a cluster.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from quadctl.disturbances import Disturbances, Envelope
from quadctl.metrics.flight import DEFAULT_TRANSIENT_S, FLIGHT_METRICS
from quadctl.outer_loop import OuterLoopConfig
from quadctl.params import ModelParams, Saturation
from quadctl.plants.ladder import EULER_PLANT, PlantModel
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
    ``transient_s`` and ``event`` (start, end), in s, are the metric windows
    (:mod:`quadctl.metrics.flight`). ``plant_model`` is the rung of the plant
    ladder the vehicle is flown on (:class:`~quadctl.plants.ladder.PlantModel`;
    default the paper's Euler model), whatever model ``design`` the controllers
    were built on.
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
    transient_s: float = DEFAULT_TRANSIENT_S
    event: tuple[float, float] | None = None
    plant_model: PlantModel = EULER_PLANT

    def track_options(self) -> dict[str, Any]:
        """The keyword options of :func:`quadctl.sim.closed_loop.simulate_track` this run is flown with."""
        return {"rate_reference": self.rate_reference, "disturbances": self.disturbances, "envelope": self.envelope,
                "seed": self.seed, "transient_s": self.transient_s, "event": self.event,
                "plant_model": self.plant_model}


#: The spec fields copied into every row.
IDENTIFIERS: tuple[str, ...] = ("run_id", "campaign", "controller", "scenario", "sample", "seed")
#: Prefix of the sampled values' keys in a row.
PARAM_PREFIX = "param_"
#: Text columns of a row: the outcome (quadctl.outcome): "ok"/"failed", the cause, the one-line reason.
OUTCOME_COLUMNS: tuple[str, ...] = ("status", "cause", "reason")
#: Columns of a result row besides the identifiers and sampled values: the outcome, then every flight metric.
RESULT_COLUMNS: tuple[str, ...] = (*OUTCOME_COLUMNS, *FLIGHT_METRICS.names)


_IDENTIFIER_VALUES = operator.attrgetter(*IDENTIFIERS)


def identifier_values(specs: Sequence[Any]) -> dict[str, list[Any]]:
    """The identifiers of ``specs`` (runs of either kind: :class:`RunSpec`, an attitude run's spec), a list per
    identifier in :data:`IDENTIFIERS` order, the specs' order in each (one lookup of the six per spec)."""
    values = list(zip(*map(_IDENTIFIER_VALUES, specs), strict=True)) or [()] * len(IDENTIFIERS)
    return {name: list(v) for name, v in zip(IDENTIFIERS, values, strict=True)}


def param_column(name: str) -> str:
    """The row column of a sampled parameter: ``param_mass``."""
    return f"{PARAM_PREFIX}{name}"


__all__ = [
    "IDENTIFIERS",
    "OUTCOME_COLUMNS",
    "PARAM_PREFIX",
    "RESULT_COLUMNS",
    "RunSpec",
    "identifier_values",
    "param_column",
]
