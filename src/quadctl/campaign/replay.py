"""One run of a campaign flown again as a single logged flight, with its figures and time series.

``quadctl track --campaign FILE --scenario NAME [--sample K]`` flies a run of
a campaign file; ``quadctl sweep-show OUT RUN_ID`` one stored run of a sweep,
rebuilt from the folder's manifest (the campaign file's text, the folder it
was in, the plugins' text), so that it needs neither the original campaign
file nor the plugin files, only the vehicle and trajectory files it names
(unchanged: their hashes are checked). A run depends on its
:class:`~quadctl.sim.spec.RunSpec` only, so the replay gives the stored row's
metrics (:func:`row_differences` says which differ, if any).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadctl.campaign.config import Campaign, campaign_from_dict
from quadctl.campaign.runs import run_id, run_spec
from quadctl.campaign.storage import MANIFEST, StorageError, make_manifest, read_results, require_manifest
from quadctl.errors import ConfigError
from quadctl.experiments.closed_loop_study import TrackResult
from quadctl.files import parse_toml
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.metrics.flight import FLIGHT_METRICS
from quadctl.plugins import Plugin, ensure_loaded
from quadctl.sim.spec import RunSpec
from quadctl.study import Study, StudyConfig, TrackConfig
from quadctl.trajectories import resolve_trajectory

#: Metrics that measure the computer, not the flight: not compared between a run and its replay.
TIMING_METRICS: tuple[str, ...] = ("sim_wall_time_s", "setup_time_s")


@dataclass
class Replay:
    """A run flown again: its spec, the flight (logged), and the study view the writers and printers use."""

    spec: RunSpec
    result: TrackResult
    study: Study

    def summary(self) -> dict[str, Any]:
        """The JSON object of the flight, with the run's identity (campaign, run id, scenario, sample)."""
        s = self.spec
        return {"campaign": s.campaign, "run_id": s.run_id, "scenario": s.scenario, "sample": s.sample,
                "seed": s.seed, "sampled": dict(s.sampled), "event": None if s.event is None else list(s.event),
                **self.result.summary(self.study)}


def study_of(campaign: Campaign, controller: str, plant: str | None = None) -> Study:
    """The campaign's settings as a :class:`Study` (what the single-flight writers and printers read); ``plant``
    the rung its run flies (default: ``campaign.plant``)."""
    s = campaign.settings
    return Study(
        preset=s.preset,
        config=StudyConfig(vehicle=campaign.vehicle.name, gyro=campaign.gyro, plant=plant or s.plant),
        controllers={controller: dict(campaign.controllers[controller])},
        vehicle=campaign.vehicle,
        track=TrackConfig(duration=s.duration, dt=s.dt, controller=controller, rate_reference=s.rate_reference,
                          transient_s=s.transient_s),
        outer_loop=campaign.outer_loop,
        envelope=campaign.envelope,
    )


def fly(campaign: Campaign, spec: RunSpec) -> Replay:
    """Fly ``spec`` (a run of ``campaign``) with the time series logged."""
    from quadctl.controllers import make_controller
    from quadctl.outer_loop import outer_loop_for
    from quadctl.sim.closed_loop import simulate_track

    ctrl = make_controller(spec.controller, spec.design, spec.controller_config, spec.saturation)
    trajectory = resolve_trajectory(spec.trajectory)
    outer = outer_loop_for(ctrl, spec.design, spec.outer_loop)
    run = simulate_track(ctrl, outer, spec.plant, spec.saturation, trajectory,
                         spec.duration, spec.dt, **spec.track_options())
    study = study_of(campaign, spec.controller, spec.plant_model.kind)
    result = TrackResult(controller=spec.controller, preset=study.preset, run=run, trajectory=trajectory)
    return Replay(spec, result, study)


def campaign_run(campaign: Campaign, scenario: str, controller: str | None = None, sample: int = 0) -> RunSpec:
    """A run of a campaign file by scenario, controller (default: the campaign's only one) and sample."""
    names = campaign.settings.controllers
    if controller is None:
        if len(names) != 1:
            raise ConfigError(f"--controller: the campaign compares {', '.join(names)}; name one")
        controller = names[0]
    return run_spec(campaign, controller, scenario, sample)


def _load_stored_plugins(manifest: dict[str, Any], path: Path) -> list[Any]:
    """Import the plugins recorded in a manifest (read from ``path``) from their stored text; their records."""
    records = manifest.get("plugins", [])
    if not isinstance(records, list):
        raise StorageError(f"{path}: plugins is not a list of the plugins' records")
    ensure_loaded([Plugin(**{k: str(r.get(k, "")) for k in ("module", "path", "sha256", "source")})
                   for r in records if isinstance(r, dict)])
    return records


def stored_campaign(out: Path) -> Campaign:
    """The campaign of a sweep's output folder, rebuilt from its manifest and checked against it."""
    manifest = require_manifest(out)
    text, base = manifest.get("campaign_toml"), manifest.get("campaign_dir")
    if not isinstance(text, str) or not text or not isinstance(base, str):
        raise StorageError(f"{out / MANIFEST}: it does not hold the campaign file (a sweep of an older quadctl)")
    records = _load_stored_plugins(manifest, out / MANIFEST)
    raw = parse_toml(text, out / MANIFEST, "the campaign file stored in")
    if isinstance(raw.get("campaign"), dict) and records:
        raw["campaign"].pop("plugins", None)  # loaded from the manifest's copies above
    sources = {"campaign": hashlib.sha256(text.encode("utf-8")).hexdigest()}
    try:
        campaign = campaign_from_dict(raw, Path(base), sources)
    except ConfigError as exc:
        raise ConfigError(f"{out}: the stored campaign no longer loads: {exc}") from None
    here, there = make_manifest(campaign)["sources"], manifest.get("sources", {})
    changed = sorted(k for k in set(here) | set(there) if here.get(k) != there.get(k))
    if changed:
        raise StorageError(f"{out}: files of the campaign changed since the sweep: {', '.join(changed)}")
    return campaign


def named_run(campaign: Campaign, text: str) -> RunSpec:
    """The spec of the run ``text`` names, in any form the outputs print; its ``run_id`` is the canonical id
    (:func:`quadctl.campaign.runs.run_id`).

    ``CONTROLLER/SCENARIO/SAMPLE`` with the sample's digits padded or not (``pid/gust/2``,
    ``pid/gust/00002``: the ``run_id`` column, the report's tables, the printouts), or the name of the
    folder ``sweep-show`` writes it to (``pid_gust_00002``). ConfigError if ``text`` has none of these
    forms or names no run of ``campaign`` (the allowed controllers, scenarios or samples named).
    """
    text = text.strip()
    parts = text.split("/")
    if len(parts) == 3 and parts[2].isdigit() and parts[2].isascii():
        controller, scenario, sample = parts[0], parts[1], int(parts[2])
    else:
        found = _folder_name_match(campaign, text)
        if found is None:
            raise ConfigError(f"run id {text!r}: expected CONTROLLER/SCENARIO/SAMPLE, e.g. "
                              f"{run_id(campaign.settings.controllers[0], campaign.scenarios[0].name, 0)}")
        controller, scenario, sample = found
    return run_spec(campaign, controller, scenario, sample)


def _folder_name_match(campaign: Campaign, text: str) -> tuple[str, str, int] | None:
    """(controller, scenario, sample) of ``text`` read as a folder name CONTROLLER_SCENARIO_SAMPLE, if it is one.

    Names may hold underscores themselves, so the campaign's names are matched; a name that two
    (controller, scenario) pairs could spell is not guessed (None).
    """
    head, _, digits = text.rpartition("_")
    if not (digits.isdigit() and digits.isascii()):
        return None
    pairs = [(c, s.name) for c in campaign.settings.controllers for s in campaign.scenarios
             if head == f"{c}_{s.name}"]
    return (pairs[0][0], pairs[0][1], int(digits)) if len(pairs) == 1 else None


def stored_run(out: Path, text: str) -> tuple[Campaign, RunSpec]:
    """The campaign and the spec of the run ``text`` names (:func:`named_run`) of a sweep's folder."""
    campaign = stored_campaign(out)
    return campaign, named_run(campaign, text)


def stored_row(out: Path, spec: RunSpec) -> dict[str, Any] | None:
    """The stored row of the run ``spec``, or None if that run has not been run yet."""
    import pyarrow.compute as pc

    table = read_results(out)
    rows = table.filter(pc.equal(table.column("run_id"), spec.run_id)).to_pylist()
    return rows[0] if rows else None


def row_differences(replay: Replay, row: dict[str, Any]) -> list[str]:
    """The metrics (and status) where the replay differs from the stored row: 'name: stored x, replay y' (the
    estimator's too, for a run with an IMU)."""
    got = replay.result.metrics
    diffs = []
    if row["status"] != replay.result.run.status:
        diffs.append(f"status: stored {row['status']}, replay {replay.result.run.status}")
    for name in (*FLIGHT_METRICS.names, *ESTIMATOR_METRICS.names):
        if name in TIMING_METRICS:
            continue
        a, b = row.get(name), got.get(name)
        if a is None or b is None:
            continue
        same = (math.isnan(a) and math.isnan(b)) or a == b
        if not same:
            diffs.append(f"{name}: stored {a!r}, replay {b!r}")
    return diffs


__all__ = [
    "TIMING_METRICS",
    "Replay",
    "campaign_run",
    "fly",
    "named_run",
    "row_differences",
    "stored_campaign",
    "stored_row",
    "stored_run",
    "study_of",
]
