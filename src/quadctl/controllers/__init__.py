"""Attitude controllers (the inner loop), registered by name.

Built-ins: ``pid`` (eq. 27), ``lqr`` (eqs. 28-31), ``fl`` (eqs. 36-38),
``smc`` (eqs. 43-47), ``mpc`` (eq. 52), ``geometric`` (the SO(3) law of Lee et al. 2010, beyond the
paper), and ``policy`` (a learned policy flown as an
attitude controller, :mod:`quadctl.controllers.policy`), each imported when first used. See
:mod:`quadctl.controllers.base` for the interface a new controller implements
and :mod:`quadctl.controllers.registry` for registering it.
"""

from __future__ import annotations

import importlib
from typing import Any

from quadctl.controllers.base import AttitudeController, ControllerKernel, KernelController
from quadctl.controllers.registry import (
    BUILTIN_CONTROLLERS,
    CONTROLLERS,
    controller_class,
    controller_names,
    make_controller,
    register,
)

_CLASSES = {"PID": "pid", "LQR": "lqr", "FL": "fl", "SMC": "smc", "MPC": "mpc", "Geometric": "geometric"}


def __getattr__(name: str) -> Any:
    """The built-in controller classes (``PID``, ``LQR``, ``FL``, ``SMC``, ``MPC``, ``Geometric``), imported on
    first use."""
    if name in _CLASSES:
        module = importlib.import_module(BUILTIN_CONTROLLERS[_CLASSES[name]])
        return getattr(module, name)
    raise AttributeError(f"module 'quadctl.controllers' has no attribute {name!r}")


__all__ = [
    "AttitudeController",
    "BUILTIN_CONTROLLERS",
    "CONTROLLERS",
    "ControllerKernel",
    "FL",
    "Geometric",
    "KernelController",
    "LQR",
    "MPC",
    "PID",
    "SMC",
    "controller_class",
    "controller_names",
    "make_controller",
    "register",
]
