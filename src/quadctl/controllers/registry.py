"""The attitude controllers by name: the paper's five, a policy's wrapper, and any a user registers.

:func:`register` makes a controller class available by name to every command
and campaign. The built-ins are registered when first asked for (so that
``quadctl --help`` does not import CasADi for the MPC), and so are the
controllers installed packages declare as entry points (:mod:`quadctl.plugins`);
:func:`controller_names` lists them all without importing them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from quadctl.config import from_dict, is_section
from quadctl.controllers.base import AttitudeController
from quadctl.errors import ConfigError
from quadctl.params import ModelParams, Saturation

#: The registered controller classes by name (the built-ins appear once imported).
CONTROLLERS: dict[str, type[AttitudeController]] = {}

#: The built-in controllers: name -> the module that registers it.
BUILTIN_CONTROLLERS: dict[str, str] = {
    "pid": "quadctl.controllers.pid",
    "lqr": "quadctl.controllers.lqr",
    "fl": "quadctl.controllers.fl",
    "smc": "quadctl.controllers.smc",
    "mpc": "quadctl.controllers.mpc",
    "policy": "quadctl.controllers.policy",
}


def register(name: str) -> Callable[[type[AttitudeController]], type[AttitudeController]]:
    """Class decorator: make a controller available by ``name`` (CLI, campaigns)."""

    def deco(cls: type[AttitudeController]) -> type[AttitudeController]:
        builtin = BUILTIN_CONTROLLERS.get(name)
        if builtin is not None and cls.__module__ != builtin:  # whether or not the built-in is imported yet
            raise ConfigError(f"controller name {name!r} is already registered by {builtin} (a built-in); "
                              "choose another name")
        if name in CONTROLLERS and CONTROLLERS[name] is not cls:
            raise ConfigError(f"controller name {name!r} is already registered by {CONTROLLERS[name].__module__}")
        if not is_section(cls.Config):
            raise ConfigError(f"controller {name!r}: its Config {cls.Config.__qualname__} is not a config section; "
                              f'declare it with @quadctl.config.section("controllers.{name}") (docs/plugins.md)')
        cls.name = name
        CONTROLLERS[name] = cls
        return cls

    return deco


def controller_names() -> list[str]:
    """Every available controller name: the built-ins, the installed entry points, the registered ones."""
    from quadctl.plugins import entry_points

    return sorted(set(BUILTIN_CONTROLLERS) | set(entry_points()) | set(CONTROLLERS))


def _load_entry_point(name: str) -> None:
    """Import the entry point ``name`` of an installed package; a class it names is registered as ``name``."""
    from quadctl.plugins import entry_points

    ep = entry_points().get(name)
    if ep is None:
        return
    try:
        obj = ep.load()
    except Exception as exc:  # noqa: BLE001  (an installed package's code: any exception is its own)
        raise ConfigError(f"controller {name!r}: its entry point {ep.value} raised {type(exc).__name__}: {exc}") from None
    if isinstance(obj, type) and issubclass(obj, AttitudeController) and name not in CONTROLLERS:
        register(name)(obj)
    if name not in CONTROLLERS:
        raise ConfigError(f"controller {name!r}: its entry point {ep.value} registers no controller of that name")


def controller_class(name: str) -> type[AttitudeController]:
    """The class registered as ``name`` (importing a built-in or an entry point on first use).

    ConfigError if no controller has that name, listing the available ones.
    """
    if not isinstance(name, str):
        raise ConfigError(f"controller: expected a name, got {name!r}")
    if name not in CONTROLLERS and name in BUILTIN_CONTROLLERS:
        importlib.import_module(BUILTIN_CONTROLLERS[name])
    if name not in CONTROLLERS:
        _load_entry_point(name)
    if name not in CONTROLLERS:
        raise ConfigError(
            f"unknown controller {name!r}; allowed: {', '.join(controller_names())} "
            "(or load one with --plugin FILE.py|MODULE)"
        )
    return CONTROLLERS[name]


@dataclass(frozen=True)
class Origin:
    """Where a controller comes from: ``kind`` built-in, entry point, plugin or module; ``where`` its source."""

    kind: str
    where: str


def controller_origin(name: str) -> Origin:
    """Where the controller ``name`` comes from (importing it if needed)."""
    from quadctl.plugins import entry_points, plugin_of

    cls = controller_class(name)
    if name in BUILTIN_CONTROLLERS and cls.__module__ == BUILTIN_CONTROLLERS[name]:
        return Origin("built-in", cls.__module__)
    eps = entry_points()
    if name in eps:
        dist = getattr(eps[name], "dist", None)
        return Origin("entry point", f"{eps[name].value}" + (f" ({dist.name})" if dist is not None else ""))
    plugin = plugin_of(cls)
    if plugin is not None:
        return Origin("plugin", plugin.label)
    return Origin("module", cls.__module__)


def describe_controller(name: str) -> dict[str, Any]:
    """A controller's card for ``quadctl controllers``: origin, compiled or not, summary, config fields.

    A controller whose code cannot be imported is described by the error (``"error"``), not raised.
    """
    import dataclasses

    from quadctl.config import allowed, describe_tunable
    from quadctl.controllers.base import KernelController

    try:
        cls = controller_class(name)
        origin = controller_origin(name)
    except ConfigError as exc:
        return {"name": name, "error": str(exc)}
    fields = [
        {"name": f.name, "default": list(f.default) if isinstance(f.default, tuple) else f.default,
         "unit": f.metadata.get("unit", "-"), "allowed": allowed(f), "doc": f.metadata.get("doc", "")}
        for f in (dataclasses.fields(cls.Config) if dataclasses.is_dataclass(cls.Config) else ())
    ]
    doc = (cls.__doc__ or "").strip().split("\n")[0]
    return {"name": name, "origin": origin.kind, "source": origin.where,
            "compiled": issubclass(cls, KernelController), "doc": doc, "config": fields,
            "tunable": describe_tunable(cls.Config)}


def _default_text(v: Any) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, list) else (
        f"{v:g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v))


def card_text(card: dict[str, Any]) -> str:
    """A controller's card (:func:`describe_controller`) as ``quadctl controllers`` prints it."""
    if "error" in card:
        return f"{card['name']}  (cannot be loaded: {card['error']})\n"
    step = "compiled step" if card["compiled"] else "Python step (called from the compiled loop)"
    lines = [f"{card['name']}  {card['origin']} {card['source']}; {step}"]
    if card["doc"]:
        lines.append(f"  {card['doc']}")
    for f in card["config"]:
        unit = "" if f["unit"] in ("-", "") else f" {f['unit']}"
        lines.append(f"    {f['name']:<20} = {_default_text(f['default']):<28}{unit:<12} {f['doc']}")
    if card.get("tunable"):
        lines.append("  tunable (quadctl tune): " + ", ".join(
            f"{t['name']} [{t['low']:g}, {t['high']:g}] {t['scale']}" for t in card["tunable"]))
    return "\n".join(lines) + "\n"


def make_controller(
    name: str,
    prm: ModelParams,
    config: dict[str, Any] | Any | None = None,
    saturation: Saturation | None = None,
) -> AttitudeController:
    """Build a registered controller by name; ``config`` a dict of gains or a Config."""
    cls = controller_class(name)
    if config is None or isinstance(config, dict):
        config = from_dict(cls.Config, config, where=name)
    return cls(prm, config, saturation)


__all__ = [
    "BUILTIN_CONTROLLERS",
    "CONTROLLERS",
    "Origin",
    "card_text",
    "controller_class",
    "controller_names",
    "controller_origin",
    "describe_controller",
    "make_controller",
    "register",
]
