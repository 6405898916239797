"""The argument checks the plants' Python entry points share."""

from __future__ import annotations

import numpy as np

from quadctl.errors import ConfigError


def vector(a: object, size: int, what: str) -> np.ndarray:
    """``a`` as a contiguous float64 array of shape (size,) of finite numbers; ConfigError otherwise."""
    arr = np.asarray(a, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{what} must be {size} finite numbers, got shape {arr.shape}")
    return np.ascontiguousarray(arr)
