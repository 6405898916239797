"""``quadctl attitude`` and ``track``: one flight, printed, and written with ``--out``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.cli.common import (
    check_flight,
    command,
    emit,
    figure_files,
    figure_options,
    flight_options,
    raise_if_failed,
    sample_index,
    write_report,
)
from quadctl.errors import ConfigError, QuadctlError


def cmd_attitude(args: argparse.Namespace) -> int:
    """One attitude controller through the Section 3.1 experiment."""
    from quadctl.experiments.attitude_study import run_attitude, write_attitude_outputs
    from quadctl.experiments.printout import attitude_text
    from quadctl.presets import DEFAULT_PRESET
    from quadctl.study import load_study

    args.preset = args.preset or DEFAULT_PRESET
    study = load_study(args.preset, args.config, {"duration": args.duration, "dt": args.dt, "vehicle": args.vehicle,
                                                  "plant": args.plant})
    check_flight(args, study.config.duration, study.config.dt)
    res = run_attitude(study, args.controller)
    summary = res.summary(study)
    run = res.run
    refs = run.ref_table if run.ref_table is not None else np.tile(run.ref, (run.x.shape[0], 1))
    _add_call_time(summary, study, res.controller, run, run.x[:, :6], refs)
    files = write_attitude_outputs(res, study, Path(args.out), figure_files(args)) if args.out else []
    return _finish(args, res.run, summary, attitude_text(res, study, summary), files,
                   f"{args.controller} ({args.preset})")


def _add_call_time(summary: dict[str, Any], study: Any, name: str, run: Any, xs: np.ndarray, refs: np.ndarray) -> None:
    """Into ``summary["compute_time_ms"]``, for a compiled controller (its calls not timed in the loop): the
    CPU time per call of its step replayed on the flight's inputs (:func:`quadctl.sim.call_time.call_time`),
    ``replayed_ms_per_call``, and its share of the controller's period, ``share_of_period``; for every
    controller its period, ``period_ms``."""
    from quadctl.controllers import make_controller
    from quadctl.sim.call_time import call_time

    stats = summary.get("compute_time_ms")
    if not isinstance(stats, dict):
        return
    stats["period_ms"] = 1e3 * float(run.controller_period)
    if stats["run"]["calls"]:
        return
    prm = study.vehicle.model_params(study.config.gyro)
    ctrl = make_controller(name, prm, study.controller_config(name), study.vehicle.saturation)
    period = float(run.controller_period)
    every = max(1, int(round(period / run.dt)))
    end = len(run.t) - 1  # the last sample is not a call
    per_call = call_time(ctrl, period, run.t[:end:every], xs[:end:every], refs[:end:every])
    if per_call is not None:
        stats["replayed_ms_per_call"] = 1e3 * per_call
        stats["replayed_calls"] = len(run.t[:end:every])
        stats["share_of_period"] = per_call / period


def _finish(args: argparse.Namespace, run: Any, summary: dict[str, Any], text: str, files: list[Path],
            what: str) -> int:
    """Print a flight's summary (``--json``: the JSON object alone; else its text and the files' footer), then
    exit 3 if it failed, after its files were written."""
    from quadctl.experiments.printout import footer

    if args.json:
        print(json.dumps(summary))
    else:
        emit(text)
        print(footer(run, args.out, files))
    raise_if_failed(run, what, args.out, files)
    return 0


def _campaign_flight(args: argparse.Namespace) -> Any:
    """The run of ``--campaign FILE --scenario NAME [--sample K]`` flown logged (a campaign Replay)."""
    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.replay import campaign_run, fly

    given = [f"--{o.replace('_', '-')}" for o in ("trajectory", "preset", "config", "duration", "dt", "vehicle",
                                                  "plant") if getattr(args, o) is not None]
    if given:
        raise QuadctlError(f"{', '.join(given)}: with --campaign the campaign file sets these; drop them")
    if args.scenario is None:
        raise QuadctlError("--campaign needs --scenario NAME (one of the campaign's scenarios)")
    campaign = load_campaign(args.campaign)
    spec = campaign_run(campaign, args.scenario, args.controller, args.sample)
    check_flight(args, spec.duration, spec.dt)
    return fly(campaign, spec)


def _track_flight(args: argparse.Namespace) -> tuple[Any, Any, dict[str, Any]]:
    """(the flight's TrackResult, its Study, its JSON summary) of a track command."""
    from quadctl.experiments.closed_loop_study import run_track
    from quadctl.presets import DEFAULT_PRESET
    from quadctl.study import load_study

    if args.campaign is not None:
        replay = _campaign_flight(args)
        return replay.result, replay.study, replay.summary()
    if args.scenario is not None or args.sample != 0:
        raise QuadctlError("--scenario and --sample choose a run of a campaign: give --campaign FILE too")
    if args.trajectory is None:
        raise QuadctlError("--trajectory: required (helix, complex-helix or a CSV file), or --campaign FILE")
    study = load_study(args.preset or DEFAULT_PRESET, args.config,
                       overrides={"vehicle": args.vehicle, "plant": args.plant},
                       track_overrides={"duration": args.duration, "dt": args.dt})
    check_flight(args, study.track.duration, study.track.dt)
    res = run_track(study, args.trajectory, args.controller)
    return res, study, res.summary(study)


def cmd_track(args: argparse.Namespace) -> int:
    """One closed-loop flight: outer loop + attitude controller (Section 3.2).

    Fly a trajectory with the paper's architecture, or one run of a campaign file (--campaign FILE
    --scenario NAME [--sample K]) with its wind, payload, noise and sampled plant.
    """
    from quadctl.experiments.closed_loop_study import write_track_outputs
    from quadctl.experiments.printout import track_text

    if args.report and not args.out:
        raise ConfigError("--report needs --out: the report is built from the flight's files")
    res, study, summary = _track_flight(args)
    run = res.run
    refs = np.zeros((run.x.shape[0], 9))
    refs[:, :3] = run.att_ref
    _add_call_time(summary, study, res.controller, run, run.x[:, 6:12], refs)
    files = write_track_outputs(res, study, Path(args.out), files=figure_files(args)) if args.out else []
    if args.report:
        write_report(Path(args.out))
    return _finish(args, res.run, summary, track_text(res, study, summary), files,
                   f"{res.controller} on {res.trajectory.name}")


def add_commands(sub: Any) -> None:
    """The subcommands of this group."""
    p = command(sub, "attitude", cmd_attitude)
    p.add_argument("--controller", required=True, metavar="NAME",
                   help="pid, lqr, fl, smc, mpc, policy, or a plugin's (quadctl controllers lists them)")
    flight_options(p, "simulated horizon in s (default 10)", "the figure, CSV and JSON")
    figure_options(p)

    p = command(sub, "track", cmd_track)
    p.add_argument("--trajectory", default=None,
                   help="helix, complex-helix, circle, figure-eight, lissajous, waypoints, or a CSV file "
                   "(t,vx,vy,vz or t,x,y,z)")
    p.add_argument("--controller", default=None, metavar="NAME",
                   help="inner loop (default: the preset's track.controller, smc; quadctl controllers lists them)")
    p.add_argument("--campaign", default=None, metavar="FILE.toml", help="fly a run of this campaign file")
    p.add_argument("--scenario", default=None, metavar="NAME", help="the campaign's scenario to fly")
    p.add_argument("--sample", type=sample_index, default=0, metavar="K", help="the scenario's sample (default 0)")
    flight_options(p, "flight time in s (default 20)", "figures, CSV and JSON")
    p.add_argument("--report", action="store_true", help="also write OUT/report.html (needs --out)")
    figure_options(p)
