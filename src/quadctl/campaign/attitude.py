"""The runs of an attitude campaign: the Section 3.1 attitude loop for each controller x scenario x sample.

A campaign of ``kind = "attitude"`` (:mod:`quadctl.campaign.kinds`) flies the attitude study's loop
(:func:`quadctl.sim.attitude.simulate_attitude`: the attitude subsystem, eqs. (12)-(17), with U1 = m g,
through the input saturation) for every run: from the scenario's initial attitude state, tracking its
attitude reference (:class:`~quadctl.references.AttitudeReference`; constant: regulation to zero) and
rejecting its body moment (:class:`~quadctl.disturbances.Torque`), the controller built on the nominal
design, the plant with the run's sampled parameters. The run's draws (the uncertain parameters, an
initial state sampled per component) come from :mod:`quadctl.campaign.sampling`, common to the
controllers; its ``seed`` (the track runs' wind and noise seed) is recorded but draws nothing, since
the attitude loop has neither.

An :class:`AttitudeSpec` is the whole of a run; :func:`fly` flies it logged, which is
:func:`~quadctl.sim.attitude.simulate_attitude` itself, and :func:`attitude_row` makes its result row:
the identifiers, the sampled parameters, the outcome (``status``, ``cause``, ``reason`` of
:mod:`quadctl.outcome`, as every attitude flight reports them: a run that leaves the envelope is
failed), every metric of :data:`~quadctl.metrics.attitude.ATTITUDE_METRICS` (accumulated in the loop)
and of :data:`~quadctl.metrics.tracking.TRACKING_METRICS`, measured from the logged angles by
:func:`quadctl.references.tracking_metrics` exactly as ``quadctl attitude`` measures a study with the
same reference (all NaN for a constant reference). A row is the logged flight's numbers to the last bit
(tested); the log costs the loop nothing measurable (:mod:`quadctl.sim.pipeline`) and a 20 s run at 1 ms
holds 2.7 MB of it for the time of the run.

A chunk's runs are flown one after the other (:func:`attitude_rows`) with one controller per
configuration, which the simulator resets before each run (as the tuner flies its states); a worker
process is the unit of parallelism. Where the loops come from: :func:`attitude_loops_cached`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadctl.campaign.config import Campaign, Scenario
from quadctl.campaign.runs import campaign_draws, draw_runs, run_fields
from quadctl.campaign.sampling import draw_initial_state
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController
from quadctl.disturbances import Envelope, Torque
from quadctl.errors import ConfigError
from quadctl.metrics.tracking import TRACKING_METRICS
from quadctl.params import ModelParams, Saturation
from quadctl.plants.ladder import EULER_PLANT, PlantModel
from quadctl.references import AttitudeReference, tracking_metrics
from quadctl.sim.attitude import AttitudeRun, simulate_attitude
from quadctl.sim.spec import IDENTIFIERS, PARAM_PREFIX, RunSpec


@dataclass(frozen=True)
class AttitudeSpec:
    """One attitude flight of a campaign (angles in rad, rates in rad/s, times in s).

    ``design`` the nominal parameters the controller is built on, ``plant`` the (possibly sampled)
    parameters of the simulated attitude subsystem; ``initial_state`` (phi, theta, psi, p, q, r) at
    t = 0; ``reference`` the attitude reference it tracks, ``torque`` the body moment it rejects,
    ``envelope`` its tilt limit; ``sampled`` the sampled parameter values for the row; ``seed`` the run's
    seed (an identifier: the attitude loop draws nothing); ``plant_model`` the rung of the plant ladder it flies
    (:mod:`quadctl.plants.ladder`).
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
    duration: float
    dt: float
    initial_state: tuple[float, ...]
    reference: AttitudeReference = AttitudeReference()
    torque: Torque = Torque()
    envelope: Envelope = Envelope()
    sampled: dict[str, float] = field(default_factory=dict)
    plant_model: PlantModel = EULER_PLANT


#: A run of a campaign of either kind.
CampaignSpec = RunSpec | AttitudeSpec


def _spec(campaign: Campaign, controller: str, scen: Scenario, k: int,
          draw: tuple[int, dict[str, float], ModelParams]) -> AttitudeSpec:
    assert scen.attitude is not None  # every scenario of an attitude campaign has its reference and state
    return AttitudeSpec(**run_fields(campaign, controller, scen, k, draw),
                        initial_state=draw_initial_state(campaign.settings.seed, scen.name, k,
                                                         scen.attitude.initial_state),
                        reference=scen.attitude.reference, torque=scen.disturbances.torque)


def build_attitude_specs(campaign: Campaign) -> list[AttitudeSpec]:
    """Every run of the attitude campaign ``campaign``, in run-id order (:mod:`quadctl.campaign.runs`).

    Deterministic: the same campaign gives equal specs. Raises :class:`~quadctl.errors.ConfigError` if a
    sampled plant is not physical, before anything is run, or if ``campaign`` is not an attitude campaign.
    """
    if campaign.kind != "attitude":
        raise ConfigError(f"campaign {campaign.name!r} is a {campaign.kind} campaign; its runs are "
                          "quadctl.campaign.runs.build_run_specs'")
    return [_spec(campaign, c, scen, k, d) for c, scen, k, d in campaign_draws(campaign)]


def attitude_specs(campaign: Campaign, controller: str, scen: Scenario, samples: Iterable[int]) -> list[AttitudeSpec]:
    """The specs of the runs ``samples`` of ``scen`` with ``controller`` (each equal to its entry of
    :func:`build_attitude_specs`): what a chunk of an attitude campaign flies (drawn together,
    :func:`~quadctl.campaign.runs.draw_runs`)."""
    ks = list(samples)
    return [_spec(campaign, controller, scen, k, d) for k, d in zip(ks, draw_runs(campaign, scen, ks), strict=True)]


def fly(spec: AttitudeSpec, controller: AttitudeController | None = None) -> AttitudeRun:
    """The run of ``spec``, logged: :func:`~quadctl.sim.attitude.simulate_attitude` of its controller (built on
    ``spec.design``, or ``controller``, one built so: the simulator resets it), its plant, initial state,
    reference, torque and envelope, at its step and for its duration."""
    ctrl = controller or make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
    return simulate_attitude(ctrl, spec.plant, spec.saturation, np.asarray(spec.initial_state), spec.duration,
                             spec.dt, envelope=spec.envelope, torque=spec.torque, reference=spec.reference,
                             plant_model=spec.plant_model)


def attitude_row(spec: AttitudeSpec, run: AttitudeRun) -> dict[str, Any]:
    """The result row of ``spec`` flown as ``run``: the columns of :data:`quadctl.campaign.kinds.KIND_COLUMNS`
    ``["attitude"]`` after the identifiers and the sampled values (``param_<name>``)."""
    row: dict[str, Any] = {name: getattr(spec, name) for name in IDENTIFIERS}
    row.update({PARAM_PREFIX + key: value for key, value in spec.sampled.items()})
    row.update({"status": run.outcome.status, "cause": run.outcome.cause, "reason": run.outcome.reason})
    row.update(run.metrics)
    measured = tracking_metrics(spec.reference, run.t, run.x[:, :3]) if spec.reference.active else {}
    row.update(TRACKING_METRICS.compute(measured))
    return row


def attitude_rows(specs: Sequence[AttitudeSpec]) -> list[dict[str, Any]]:
    """The rows of ``specs``, flown one after the other in this thread, in their order; one controller is built
    per (name, config, design, saturation) and reset by the simulator before each of its runs."""
    from quadctl.sim.batch import _frozen

    controllers: dict[Any, AttitudeController] = {}
    rows = []
    for spec in specs:
        key = (spec.controller, _frozen(spec.controller_config), spec.design, spec.saturation)
        if key not in controllers:
            controllers[key] = make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
        rows.append(attitude_row(spec, fly(spec, controllers[key])))
    return rows


def attitude_loops_cached(controller: str, specs: Sequence[AttitudeSpec]) -> bool:
    """Whether the loops the attitude runs ``specs`` fly with the controller ``controller`` (one per reference
    kind, held or moving, and torque, none or some: :func:`quadctl.sim.attitude.attitude_loop`) are compiled and
    cached on disk for the current sources (False: the first run compiles them, tens of seconds each)."""
    from quadctl._compile import is_cached
    from quadctl.controllers import KernelController, controller_class
    from quadctl.sim.attitude import attitude_loop
    from quadctl.sim.flight_params import attitude_flight_params
    from quadctl.sim.python_step import python_step

    cls = controller_class(controller)
    step = cls._step if issubclass(cls, KernelController) else python_step
    for spec in specs:
        fp = attitude_flight_params(spec.plant, spec.saturation, spec.dt, 1, 1, spec.envelope,
                                    plant_model=spec.plant_model)
        if not is_cached(attitude_loop(step, fp, spec.torque, spec.reference.active).kernel):
            return False
    return True


__all__ = [
    "AttitudeSpec",
    "CampaignSpec",
    "attitude_loops_cached",
    "attitude_row",
    "attitude_rows",
    "attitude_specs",
    "build_attitude_specs",
    "fly",
]
