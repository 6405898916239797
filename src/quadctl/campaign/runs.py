"""The runs of a campaign: one :class:`~quadctl.sim.spec.RunSpec` per (controller, scenario, sample).

A run's spec is a pure function of the campaign and the run's (controller, scenario, sample):
its seed and sampled plant come from :mod:`quadctl.campaign.sampling` (deterministic seeds,
common random numbers across controllers), its models from the resolved campaign
(:mod:`quadctl.campaign.config`).

These are the runs of a track campaign (``campaign.kind = "track"``, :mod:`quadctl.campaign.kinds`);
an attitude campaign's are :mod:`quadctl.campaign.attitude`'s, from the same draws
(:func:`campaign_draws`).

**Streamed.** A sweep never builds every spec: :func:`check_draws` checks up front the draws that
could leave a parameter's physical range (only those of a scenario whose distributions are not bounded
away from it), and each chunk's specs are built where it runs (:func:`track_specs`,
:mod:`quadctl.campaign.plan`).

**Run ids.** ``f"{controller}/{scenario}/{sample:05d}"``, unique in a
campaign; the runs are listed controller by controller, then scenario by
scenario in file order, then by sample.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from quadctl.campaign.config import Campaign, Scenario
from quadctl.campaign.sampling import (
    allowed_range,
    draw_parameter_columns,
    draw_parameters,
    in_range,
    run_seed,
    run_seeds,
)
from quadctl.errors import ConfigError
from quadctl.params import VEHICLE_FIELDS, ModelParams
from quadctl.sim.spec import RunSpec


def run_id(controller: str, scenario: str, sample: int) -> str:
    """The id of a run: ``"pid/wind/00007"``."""
    return f"{controller}/{scenario}/{sample:05d}"


def _check_payload(scenario: Scenario, sample: int, plant: ModelParams) -> None:
    drop = scenario.disturbances.payload.mass
    if plant.mass + drop <= 0.0:
        raise ConfigError(
            f"scenario '{scenario.name}'.payload.mass = {drop:g} kg: sample {sample} would leave a mass of "
            f"{plant.mass + drop:.6g} kg (plant mass {plant.mass:.6g} kg); the vehicle must keep a mass > 0"
        )


def draw_run(campaign: Campaign, scen: Scenario, k: int) -> tuple[int, dict[str, float], ModelParams]:
    """(seed, sampled values, plant) of sample ``k`` of ``scen``; ConfigError if the plant is not physical."""
    nominal = campaign.nominal
    sampled = draw_parameters(campaign.settings.seed, scen, k, nominal)
    plant = nominal._replace(**sampled)
    _check_payload(scen, k, plant)
    return run_seed(campaign.settings.seed, scen.name, k), sampled, plant


def draw_runs(campaign: Campaign, scen: Scenario,
              samples: Sequence[int]) -> list[tuple[int, dict[str, float], ModelParams]]:
    """:func:`draw_run` of each of ``samples``, in their order (equal to it), its seeds and sampled values drawn
    as arrays (:func:`~quadctl.campaign.sampling.run_seeds`,
    :func:`~quadctl.campaign.sampling.draw_parameter_columns`); the ConfigError of :func:`draw_run` of the first
    sample whose plant is not physical."""
    k = np.asarray(samples, dtype=np.int64).reshape(-1)
    nominal = campaign.nominal
    columns = draw_parameter_columns(campaign.settings.seed, scen, k, nominal)
    seeds = run_seeds(campaign.settings.seed, scen.name, k).tolist()
    names = list(columns)
    values = list(zip(*(columns[p].tolist() for p in names), strict=True)) if names else [()] * k.size
    draws = []
    for sample, seed, row in zip(k.tolist(), seeds, values, strict=True):
        sampled = dict(zip(names, row, strict=True))
        plant = nominal._replace(**sampled)
        _check_payload(scen, sample, plant)
        draws.append((seed, sampled, plant))
    return draws


def _shared_fields(campaign: Campaign, controller: str, scen: Scenario) -> dict[str, Any]:
    """The fields of :func:`run_fields` that the runs of ``controller`` in ``scen`` share (all but their
    identity, seed, plant, sampled values and their copy of the controller's config)."""
    s = campaign.settings
    return {"campaign": s.name, "controller": controller, "scenario": scen.name, "design": campaign.design,
            "saturation": campaign.vehicle.saturation, "duration": s.duration, "dt": s.dt,
            "envelope": campaign.envelope, "plant_model": campaign.plant_model(scen)}


def run_fields(campaign: Campaign, controller: str, scen: Scenario, k: int,
               draw: tuple[int, dict[str, float], ModelParams]) -> dict[str, Any]:
    """The fields a run's spec has whatever the campaign's kind: its identifiers, the controller's gains, the
    design and the (sampled) plant, the saturation, the timing, the envelope, the sampled values and the rung of
    the plant ladder the run flies."""
    seed, sampled, plant = draw
    return {**_shared_fields(campaign, controller, scen), "run_id": run_id(controller, scen.name, k), "sample": k,
            "seed": seed, "controller_config": dict(campaign.controllers[controller]), "plant": plant,
            "sampled": dict(sampled)}


def _track_fields(campaign: Campaign, scen: Scenario) -> dict[str, Any]:
    """The fields of a track run's spec besides :func:`run_fields`' (shared by the runs of ``scen``)."""
    s = campaign.settings
    return {"outer_loop": campaign.outer_loop, "trajectory": campaign.flown_trajectory,
            "rate_reference": s.rate_reference, "disturbances": scen.disturbances, "transient_s": s.transient_s,
            "event": scen.event}


def _spec(campaign: Campaign, controller: str, scen: Scenario, k: int,
          draw: tuple[int, dict[str, float], ModelParams]) -> RunSpec:
    return RunSpec(**run_fields(campaign, controller, scen, k, draw), **_track_fields(campaign, scen))


_FIELDS = {f.name: f for f in VEHICLE_FIELDS}


def sampled_spec(campaign: Campaign, controller: str, scen: Scenario, k: int, sampled: dict[str, float],
                 seed: int) -> RunSpec:
    """The spec of run ``k`` of ``scen`` with ``controller`` whose uncertain parameters take the values ``sampled``
    (parameter name -> SI value) and whose seed is ``seed``, instead of the campaign's draws: what a search over the
    parameters flies (:mod:`quadctl.campaign.subset_simulation`). ConfigError naming the scenario and the
    parameter if a value is outside its physical range, or if the payload drop leaves no mass."""
    for p, value in sampled.items():
        if not in_range(value, _FIELDS[p]):
            raise ConfigError(f"scenario '{scen.name}'.uncertainty.{p}: {p} = {value:.6g} {_FIELDS[p].unit} is "
                              f"outside {allowed_range(_FIELDS[p])}; narrow the distribution or use truncnormal or "
                              "lognormal")
    plant = campaign.nominal._replace(**sampled)
    _check_payload(scen, k, plant)
    return _spec(campaign, controller, scen, k, (seed, dict(sampled), plant))


def draws_bounded(scen: Scenario, design: ModelParams) -> bool:
    """Whether no draw of ``scen`` can leave a parameter's physical range or leave the vehicle without mass
    after its payload drop: true when each distribution's lowest value (:meth:`~quadctl.campaign.sampling.
    Uncertainty.lowest`) is in range, so its draws need no check before a sweep."""
    lowest = {u.parameter: u.lowest(float(getattr(design, u.parameter))) for u in scen.uncertainty}
    if not all(in_range(v, _FIELDS[p]) for p, v in lowest.items()):
        return False
    return lowest.get("mass", design.mass) + scen.disturbances.payload.mass > 0.0


#: Samples :func:`check_draws` draws at a time.
CHECK_BLOCK = 65_536


def check_draws(campaign: Campaign) -> None:
    """ConfigError (naming the scenario, the parameter and the sample) if a draw of ``campaign`` leaves a
    parameter's physical range, checked before a sweep writes anything. Only the scenarios whose draws are not
    bounded (:func:`draws_bounded`) are drawn, :data:`CHECK_BLOCK` samples at a time (:func:`draw_runs`), nothing
    kept."""
    for scen in campaign.scenarios:
        if not draws_bounded(scen, campaign.design):
            for a in range(0, scen.samples, CHECK_BLOCK):
                draw_runs(campaign, scen, range(a, min(a + CHECK_BLOCK, scen.samples)))


def track_specs(campaign: Campaign, controller: str, scen: Scenario, samples: Iterable[int]) -> list[RunSpec]:
    """The specs of the runs ``samples`` of ``scen`` with ``controller`` (each equal to :func:`run_spec`'s):
    what a chunk of a track campaign flies. Drawn together (:func:`draw_runs`); the fields the runs share are
    made once and shared by their specs (each has its own copy of the controller's config)."""
    ks = list(samples)
    shared = {**_shared_fields(campaign, controller, scen), **_track_fields(campaign, scen)}
    config = campaign.controllers[controller]
    return [RunSpec(**shared, run_id=run_id(controller, scen.name, k), sample=k, seed=seed,
                    controller_config=dict(config), plant=plant, sampled=sampled)
            for k, (seed, sampled, plant) in zip(ks, draw_runs(campaign, scen, ks), strict=True)]


def campaign_draws(campaign: Campaign) -> list[tuple[str, Scenario, int, tuple[int, dict[str, float], ModelParams]]]:
    """(controller, scenario, sample, its draw: seed, sampled values, plant) of every run of ``campaign``, in run-id
    order; each scenario's samples are drawn once, for all the controllers. ConfigError if a plant is not
    physical."""
    draws = [(scen, k, d) for scen in campaign.scenarios
             for k, d in enumerate(draw_runs(campaign, scen, range(scen.samples)))]
    return [(c, scen, k, d) for c in campaign.settings.controllers for scen, k, d in draws]


def _track_only(campaign: Campaign) -> None:
    """ConfigError unless ``campaign`` flies closed-loop runs along a trajectory (kind 'track')."""
    if campaign.kind != "track":
        raise ConfigError(
            f"campaign {campaign.name!r} is of kind {campaign.kind!r}: its runs are attitude flights, which quadctl "
            "track --campaign and sweep-show do not fly (quadctl attitude flies one from a study file)"
        )


def build_run_specs(campaign: Campaign) -> list[RunSpec]:
    """Every run of the track campaign ``campaign``, in run-id order of controllers, scenarios, samples (an
    attitude campaign's: :func:`quadctl.campaign.attitude.build_attitude_specs`).

    Deterministic: the same campaign gives equal specs. Raises
    :class:`ConfigError` if a sampled plant is not physical, before anything
    is run, or if ``campaign`` is not a track campaign.
    """
    _track_only(campaign)
    return [_spec(campaign, c, scen, k, d) for c, scen, k, d in campaign_draws(campaign)]


def run_spec(campaign: Campaign, controller: str, scenario: str, sample: int) -> RunSpec:
    """The spec of one run of the track campaign ``campaign`` (equal to its entry of :func:`build_run_specs`).

    ConfigError naming the allowed values if the controller, the scenario or
    the sample index is not one of the campaign's, or if it is not a track campaign.
    """
    _track_only(campaign)
    names = campaign.settings.controllers
    if controller not in names:
        raise ConfigError(f"controller {controller!r} is not in the campaign; allowed: {', '.join(names)}")
    scen = next((sc for sc in campaign.scenarios if sc.name == scenario), None)
    if scen is None:
        allowed = ", ".join(sc.name for sc in campaign.scenarios)
        raise ConfigError(f"scenario {scenario!r} is not in the campaign; allowed: {allowed}")
    if isinstance(sample, bool) or not isinstance(sample, int) or not 0 <= sample < scen.samples:
        raise ConfigError(
            f"sample {sample!r} of scenario {scenario!r}: allowed 0 to {scen.samples - 1} ({scen.samples} samples)"
        )
    return _spec(campaign, controller, scen, sample, draw_run(campaign, scen, sample))


__all__ = ["CHECK_BLOCK", "build_run_specs", "campaign_draws", "check_draws", "draw_run", "draw_runs",
           "draws_bounded", "run_fields", "run_id", "run_spec", "sampled_spec", "track_specs"]
