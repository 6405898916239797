"""``quadctl rare``: small failure probabilities of a campaign's controllers by subset simulation."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from quadctl.cli.common import command, confidence_level, emit, plugin_option, quiet_option
from quadctl.errors import ConfigError


def _number(text: str) -> float:
    """An argparse type: a number (its finiteness is checked with the failure event, naming the option)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _whole(text: str) -> int:
    """An argparse type: a whole number (its range is checked against p0, naming the option)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def _chosen(given: Sequence[str] | None, allowed: Sequence[str], option: str) -> list[str]:
    """The names ``given`` (all of ``allowed`` if none), each one of ``allowed`` (ConfigError otherwise)."""
    for name in given or ():
        if name not in allowed:
            raise ConfigError(f"{option} {name}: not in the campaign; allowed: {', '.join(allowed)}")
    return list(dict.fromkeys(given)) if given else list(allowed)


def _scenarios(campaign: Any, given: Sequence[str] | None) -> list[Any]:
    """The scenarios to estimate over: those named (each checked, ConfigError if unusable), else every usable
    one of the campaign (the others named on stderr); ConfigError if none is usable."""
    from quadctl.campaign.subset_simulation import check_scenario

    by_name = {s.name: s for s in campaign.scenarios}
    names = _chosen(given, list(by_name), "--scenario")
    usable = []
    for name in names:
        try:
            check_scenario(campaign, by_name[name])
        except ConfigError as exc:
            if given:
                raise
            print(f"quadctl: note: skipped: {exc}", file=sys.stderr)
            continue
        usable.append(by_name[name])
    if not usable:
        raise ConfigError(f"campaign {campaign.name!r}: no scenario subset simulation can estimate over (it needs "
                          "[scenario.uncertainty] and no random draws in flight: no turbulence, sensor noise or IMU)")
    return usable


def _levels(levels: Sequence[Any]) -> str:
    return ", ".join(f"{lv.threshold:.4g} ({lv.probability:.3g})" for lv in levels)


def rare_text(title: str, results: Sequence[dict[str, Any]]) -> str:
    """The text table of ``quadctl rare``: a line per controller and scenario, then each pair's levels."""
    head = (f"{'controller':<12} {'scenario':<14} {'p_F':>9} {'c.o.v.':>7} {'interval':>21} {'levels':>6} "
            f"{'runs':>7} {'MC runs':>9}")
    lines = [title, "", head, "-" * len(head)]
    for r in results:
        res = r["result"]
        mc = res.equivalent_runs()
        interval = f"[{res.interval[0]:.2e}, {res.interval[1]:.2e}]"
        mark = "" if res.reached else "  (not reached)"
        lines.append(f"{r['controller']:<12} {r['scenario']:<14} {res.probability:>9.3g} {res.cov:>7.2f} "
                     f"{interval:>21} {len(res.levels):>6} {res.runs:>7} "
                     f"{(f'{mc:.3g}' if math.isfinite(mc) else '-'):>9}{mark}")
    lines += ["", "levels, threshold (conditional probability), in the response's unit (negated for --below):"]
    lines += [f"  {r['controller']}/{r['scenario']}: {_levels(r['result'].levels)}" for r in results]
    lines += [f"  {r['controller']}/{r['scenario']}: {r['result'].note}" for r in results if r["result"].note]
    lines += ["", "c.o.v.: Au and Beck's bound for correlated levels; interval: lognormal approximation with that "
              "c.o.v.; MC runs: plain Monte Carlo runs for the same c.o.v."]
    return "\n".join(lines) + "\n"


def cmd_rare(args: argparse.Namespace) -> int:
    """Estimate small failure probabilities of a campaign's controllers by subset simulation.

    For each controller and scenario of the campaign file (or those named), the probability of the failure
    event METRIC > X (--above) or < X (--below), or of a failed run (--metric status), over the scenario's
    uncertain parameters, by subset simulation (Au and Beck 2001; docs/campaigns.md, "Rare failures"): the
    estimate, its coefficient of variation, an approximate interval, the levels, the runs flown and the runs
    plain Monte Carlo would need. Writes OUT/rare.json and OUT/rare.txt with --out. Exit 0 done, 2 bad input
    (nothing written), 130 interrupted.
    """
    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.subset_simulation import (
        P0,
        ScenarioSpace,
        check_campaign,
        estimate,
        failure_event,
        min_per_level,
    )
    from quadctl.files import atomic_write_json, atomic_write_text, check_output_folder, make_folder

    campaign = load_campaign(args.campaign)
    check_campaign(campaign)
    event = failure_event(args.metric, args.above, args.below)
    step = round(1 / P0)
    if args.per_level < min_per_level() or args.per_level % step:
        raise ConfigError(f"--per-level {args.per_level}: allowed a multiple of {step} (1 / p0, p0 = {P0:g}) and at "
                          f"least {min_per_level()} (2 / p0)")
    if args.max_levels < 1:
        raise ConfigError(f"--max-levels {args.max_levels}: allowed a whole number >= 1")
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed {args.seed}: allowed a whole number >= 0")
    out = check_output_folder(args.out) if args.out else None
    controllers = _chosen(args.controller, list(campaign.settings.controllers), "--controller")
    scenarios = _scenarios(campaign, args.scenario)
    seed = campaign.settings.seed if args.seed is None else args.seed
    title = (f"rare {campaign.name}: P({event.describe()}) by subset simulation, p0 = {P0:g}, {args.per_level} "
             f"runs per level, seed {seed}, {args.confidence:g} intervals")
    print(title, file=sys.stderr)
    results = []
    for controller in controllers:
        for scen in scenarios:
            space = ScenarioSpace(campaign, controller, scen)
            start = time.perf_counter()
            res = estimate(space, event, per_level=args.per_level, max_levels=args.max_levels, seed=seed,
                           confidence=args.confidence)
            print(f"  {controller}/{scen.name}: p_F = {res.probability:.3g} (c.o.v. {res.cov:.2f}) from {res.runs} "
                  f"runs in {time.perf_counter() - start:.1f} s", file=sys.stderr)
            results.append({"controller": controller, "scenario": scen.name, "parameters": list(space.parameters),
                            "result": res, "worst": space.values(res.worst)})
    text = rare_text(title, results)
    emit(text)
    if out is not None:
        make_folder(out)
        atomic_write_json(out / "rare.json", {
            "campaign": campaign.name, "event": event.describe(), "metric": event.metric,
            "threshold": None if event.metric == "status" else event.threshold,
            "direction": None if event.metric == "status" else ("above" if event.above else "below"),
            "method": "subset simulation (Au and Beck 2001), modified Metropolis-Hastings", "seed": seed,
            "results": [{"controller": r["controller"], "scenario": r["scenario"], "parameters": r["parameters"],
                         **r["result"].to_json(), "worst_parameters": r["worst"]} for r in results]})
        atomic_write_text(out / "rare.txt", text)
        print(f"rare.json and rare.txt in {Path(out)}/", file=sys.stderr)
    return 0


def add_commands(sub: Any) -> None:
    """``quadctl rare``."""
    from quadctl.campaign.subset_simulation import DEFAULT_MAX_LEVELS, DEFAULT_PER_LEVEL

    p = command(sub, "rare", cmd_rare)
    p.add_argument("campaign", metavar="CAMPAIGN.toml", help="the campaign file")
    p.add_argument("--metric", required=True, metavar="NAME",
                   help="a numeric result column (e.g. position_error_max), or status (the run failed)")
    p.add_argument("--above", type=_number, default=None, metavar="X", help="failure: the metric above X")
    p.add_argument("--below", type=_number, default=None, metavar="X", help="failure: the metric below X")
    p.add_argument("--controller", action="extend", nargs="+", default=None, metavar="C",
                   help="these controllers only (default: the campaign's)")
    p.add_argument("--scenario", action="extend", nargs="+", default=None, metavar="S",
                   help="these scenarios only (default: each one with uncertain parameters and no random draws)")
    p.add_argument("--per-level", type=_whole, default=DEFAULT_PER_LEVEL, metavar="N",
                   help=f"runs per level, a multiple of 10 and >= 20 (default {DEFAULT_PER_LEVEL})")
    p.add_argument("--seed", type=_whole, default=None, metavar="K",
                   help="seed of the subset simulation's random numbers (default: the campaign's seed)")
    p.add_argument("--max-levels", type=_whole, default=DEFAULT_MAX_LEVELS, metavar="L",
                   help=f"stop after L levels (default {DEFAULT_MAX_LEVELS}: p_F down to 1e-{DEFAULT_MAX_LEVELS})")
    p.add_argument("--out", default=None, metavar="DIR", help="write DIR/rare.json and DIR/rare.txt")
    p.add_argument("--confidence", type=confidence_level, default=0.95, metavar="LEVEL",
                   help="level of the approximate (lognormal) interval of each estimate (default 0.95)")
    plugin_option(p)
    quiet_option(p)
