"""The attitude controllers by name: the paper's five, a policy's wrapper, and any a user registers.

:func:`register` makes a controller class available by name to every command
and campaign. The built-ins are registered when first asked for (so that
``quadctl --help`` does not import CasADi for the MPC); :func:`controller_names`
lists them without importing them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from quadctl.config import from_dict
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
        if name in CONTROLLERS and CONTROLLERS[name] is not cls:
            raise ConfigError(f"controller name {name!r} is already registered by {CONTROLLERS[name].__module__}")
        cls.name = name
        CONTROLLERS[name] = cls
        return cls

    return deco


def controller_names() -> list[str]:
    """Every available controller name: the built-ins and the registered ones."""
    return sorted(set(BUILTIN_CONTROLLERS) | set(CONTROLLERS))


def controller_class(name: str) -> type[AttitudeController]:
    """The class registered as ``name`` (importing a built-in on first use); ConfigError if unknown."""
    if name not in CONTROLLERS and name in BUILTIN_CONTROLLERS:
        importlib.import_module(BUILTIN_CONTROLLERS[name])
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; allowed: {', '.join(controller_names())}")
    return CONTROLLERS[name]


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


__all__ = ["BUILTIN_CONTROLLERS", "CONTROLLERS", "controller_class", "controller_names", "make_controller", "register"]
