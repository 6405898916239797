"""``quadctl vehicle``, ``metrics``, ``controllers``: what the package knows, shown and validated."""

from __future__ import annotations

import argparse
import json
from typing import Any

from quadctl.cli.common import command, emit, plugin_option
from quadctl.errors import ConfigError


def cmd_vehicle(args: argparse.Namespace) -> int:
    """Show and validate a vehicle's parameters and sources; ``--list`` one line per built-in vehicle."""
    from quadctl.params import builtin_vehicle, builtin_vehicles, resolve_vehicle

    if args.list:
        for name in builtin_vehicles():
            v = builtin_vehicle(name)
            print(f"{name:<20} {v.layout:<5} {v.mass:>7.4g} kg  L {v.arm_length:<6.4g} m  {v.source.citation}")
        return 0
    if args.name is not None and args.vehicle is not None:
        raise ConfigError(f"give the vehicle once: {args.name!r} or --vehicle {args.vehicle!r}")
    v = resolve_vehicle(args.name if args.name is not None else args.vehicle)
    emit(json.dumps(v.to_dict(), indent=2) if args.json else v.text())
    return 0


def cmd_metrics(args: argparse.Namespace) -> int:
    """Every reported metric: name, unit, meaning, source, window."""
    import quadctl.metrics as metrics

    emit(metrics.markdown() if args.markdown else metrics.text())
    return 0


def cmd_controllers(args: argparse.Namespace) -> int:
    """Every available controller: origin, compiled step, config fields and the values flown by default.

    Each field shows the value quadctl attitude flies under the preset (--preset, default corrected) and,
    where it differs, the printed preset's (Table 2).
    """
    from quadctl.controllers import controller_names
    from quadctl.controllers.registry import card_text, describe_controller
    from quadctl.presets import DEFAULT_PRESET

    preset = args.preset or DEFAULT_PRESET
    cards = [describe_controller(n, preset) for n in controller_names()]
    if args.json:
        emit(json.dumps(cards, indent=2))
        return 0
    print(f"values: what quadctl attitude flies with --preset {preset}"
          + (" (the default)" if preset == DEFAULT_PRESET else "")
          + ("; (printed: v) where the printed preset, Table 2, differs" if preset != "printed" else ""))
    print()
    for card in cards:
        emit(card_text(card) + "\n")
    print("set any field in a --config file as [controllers.NAME] field = value; "
          "add controllers with --plugin FILE.py|MODULE (docs/plugins.md)")
    return 0


def add_commands(sub: Any) -> None:
    """The subcommands of this group."""
    p = command(sub, "vehicle", cmd_vehicle)
    p.add_argument("name", nargs="?", default=None, help="built-in name or TOML file (default: rinaldi2023)")
    p.add_argument("--vehicle", default=None, help="the same, as an option")
    p.add_argument("--list", action="store_true",
                   help="list the built-in vehicles: name, rotor layout, mass, arm length, source")
    p.add_argument("--json", action="store_true", help="print as JSON")

    p = command(sub, "metrics", cmd_metrics)
    p.add_argument("--markdown", action="store_true", help="as docs/metrics.md")

    from quadctl.presets import DEFAULT_PRESET, PRESETS

    p = command(sub, "controllers", cmd_controllers)
    p.add_argument("--preset", default=None, choices=PRESETS,
                   help=f"show the values flown under this preset (default {DEFAULT_PRESET})")
    p.add_argument("--json", action="store_true", help="print as JSON")
    plugin_option(p)
