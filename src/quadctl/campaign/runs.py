"""The runs of a campaign: one :class:`~quadctl.sim.spec.RunSpec` per (controller, scenario, sample).

A run's spec is a pure function of the campaign and the run's (controller, scenario, sample):
its seed and sampled plant come from :mod:`quadctl.campaign.sampling` (deterministic seeds,
common random numbers across controllers), its models from the resolved campaign
(:mod:`quadctl.campaign.config`).

**Run ids.** ``f"{controller}/{scenario}/{sample:05d}"``, unique in a
campaign; the runs are listed controller by controller, then scenario by
scenario in file order, then by sample.
"""

from __future__ import annotations

from quadctl.campaign.config import Campaign, Scenario
from quadctl.campaign.sampling import draw_parameters, run_seed
from quadctl.errors import ConfigError
from quadctl.params import ModelParams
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


def _draw(campaign: Campaign, scen: Scenario, k: int) -> tuple[int, dict[str, float], ModelParams]:
    """(seed, sampled values, plant) of sample ``k`` of ``scen``; ConfigError if the plant is not physical."""
    design = campaign.design
    sampled = draw_parameters(campaign.settings.seed, scen, k, design)
    plant = design._replace(**sampled)
    _check_payload(scen, k, plant)
    return run_seed(campaign.settings.seed, scen.name, k), sampled, plant


def _spec(campaign: Campaign, controller: str, scen: Scenario, k: int,
          draw: tuple[int, dict[str, float], ModelParams]) -> RunSpec:
    s = campaign.settings
    seed, sampled, plant = draw
    return RunSpec(
        run_id=run_id(controller, scen.name, k),
        campaign=s.name,
        controller=controller,
        scenario=scen.name,
        sample=k,
        seed=seed,
        controller_config=dict(campaign.controllers[controller]),
        design=campaign.design,
        plant=plant,
        saturation=campaign.vehicle.saturation,
        outer_loop=campaign.outer_loop,
        trajectory=campaign.flown_trajectory,
        duration=s.duration,
        dt=s.dt,
        rate_reference=s.rate_reference,
        disturbances=scen.disturbances,
        envelope=campaign.envelope,
        sampled=dict(sampled),
        transient_s=s.transient_s,
        event=scen.event,
        plant_model=campaign.plant_model(scen),
    )


def build_run_specs(campaign: Campaign) -> list[RunSpec]:
    """Every run of ``campaign``, in run-id order of controllers, scenarios, samples.

    Deterministic: the same campaign gives equal specs. Raises
    :class:`ConfigError` if a sampled plant is not physical, before anything
    is run.
    """
    draws = [(scen, k, _draw(campaign, scen, k)) for scen in campaign.scenarios for k in range(scen.samples)]
    return [_spec(campaign, c, scen, k, d) for c in campaign.settings.controllers for scen, k, d in draws]


def run_spec(campaign: Campaign, controller: str, scenario: str, sample: int) -> RunSpec:
    """The spec of one run of ``campaign`` (equal to its entry of :func:`build_run_specs`).

    ConfigError naming the allowed values if the controller, the scenario or
    the sample index is not one of the campaign's.
    """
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
    return _spec(campaign, controller, scen, sample, _draw(campaign, scen, sample))


__all__ = ["build_run_specs", "run_id", "run_spec"]
