"""quadctl: quadrotor simulation and attitude-controller comparison.

The model and study follow Rinaldi, Primatesta, Guglieri, "A Comparative Study
for Control of Quadrotor UAVs", Applied Sciences 13(6):3464, 2023.
"""

from __future__ import annotations

from typing import Any

from quadctl.errors import ConfigError, QuadctlError, SimulationDiverged
from quadctl.params import ModelParams, Saturation, Vehicle, builtin_vehicle, load_vehicle


def __getattr__(name: str) -> Any:
    """``__version__``, read from the installed metadata when first asked for (importlib.metadata is slow)."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("quadctl")
        except PackageNotFoundError:  # running from a source tree without install
            value = "0+unknown"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module 'quadctl' has no attribute {name!r}")

__all__ = [
    "ConfigError",
    "ModelParams",
    "QuadctlError",
    "Saturation",
    "SimulationDiverged",
    "Vehicle",
    "__version__",
    "builtin_vehicle",
    "load_vehicle",
]
