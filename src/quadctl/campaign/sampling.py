"""The runs of a campaign: deterministic seeds, sampled plants, one :class:`RunSpec` each.

**Seeds.** Every random number of a run comes from a
:class:`numpy.random.SeedSequence` with the campaign's ``seed`` as entropy
and a spawn key that names what it is for::

    (scenario key, sample, STREAM_RUN)                  -> the run's seed (wind, sensor noise)
    (scenario key, sample, STREAM_PARAMETER, field)     -> the draw of one uncertain parameter

where the scenario key is a 64-bit hash of the scenario's *name* (not its
position, so adding, removing or reordering scenarios leaves the draws of the
others unchanged) and ``field`` the parameter's index in
:data:`~quadctl.params.VEHICLE_FIELDS` (so making another parameter uncertain
leaves the draws of the others unchanged). The controller is not part of any
key: **common random numbers**, every controller flies sample i of a scenario
with the same plant and the same wind and noise, so controllers are compared
on identical draws.

**Plants.** The sampled values replace the nominal ones in the plant's
:class:`~quadctl.params.ModelParams`; the controllers and the outer loop are
built on the nominal design, as a controller designed for the nominal vehicle
would fly the real one.

**Run ids.** ``f"{controller}/{scenario}/{sample:05d}"``, unique in a
campaign; the runs are listed controller by controller, then scenario by
scenario in file order, then by sample.
"""

from __future__ import annotations

import hashlib

import numpy as np

from quadctl.campaign.config import Campaign, Scenario, allowed_range, in_range
from quadctl.sim.spec import RunSpec
from quadctl.errors import ConfigError
from quadctl.params import VEHICLE_FIELDS, ModelParams

#: Spawn-key tags of the two kinds of stream.
STREAM_RUN = 0
STREAM_PARAMETER = 1

_FIELD_INDEX: dict[str, int] = {f.name: i for i, f in enumerate(VEHICLE_FIELDS)}
_SPEC = {f.name: f for f in VEHICLE_FIELDS}


def scenario_key(name: str) -> int:
    """A 64-bit integer from a scenario's name (the first 8 bytes of its SHA-256, little-endian)."""
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "little")


def run_id(controller: str, scenario: str, sample: int) -> str:
    """The id of a run: ``"pid/wind/00007"``."""
    return f"{controller}/{scenario}/{sample:05d}"


def run_seed(campaign_seed: int, scenario: str, sample: int) -> int:
    """The seed of sample ``sample`` of ``scenario``: an integer in [0, 2^63), a signed 64-bit column."""
    ss = np.random.SeedSequence(campaign_seed, spawn_key=(scenario_key(scenario), sample, STREAM_RUN))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def draw_parameters(
    campaign_seed: int, scenario: Scenario, sample: int, nominal: ModelParams
) -> dict[str, float]:
    """The sampled plant values of sample ``sample`` of ``scenario``: parameter name -> value (SI).

    Raises :class:`ConfigError` naming the scenario's field if a draw leaves
    the parameter's physical range (possible with an unbounded normal).
    """
    key = scenario_key(scenario.name)
    values: dict[str, float] = {}
    for unc in scenario.uncertainty:
        p = unc.parameter
        ss = np.random.SeedSequence(campaign_seed, spawn_key=(key, sample, STREAM_PARAMETER, _FIELD_INDEX[p]))
        value = unc.draw(np.random.default_rng(ss), float(getattr(nominal, p)))
        if not in_range(value, _SPEC[p]):
            raise ConfigError(
                f"scenario '{scenario.name}'.uncertainty.{p}: sample {sample} draws {p} = {value:.6g} "
                f"{_SPEC[p].unit}, outside {allowed_range(_SPEC[p])}; narrow the distribution or use "
                "truncnormal or lognormal"
            )
        values[p] = value
    return values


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


__all__ = [
    "STREAM_PARAMETER",
    "STREAM_RUN",
    "build_run_specs",
    "draw_parameters",
    "run_id",
    "run_seed",
    "run_spec",
    "scenario_key",
]
