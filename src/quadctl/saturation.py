"""Input saturation: each U_i clipped to [U_i^LB, U_i^UB] before the plant (Section 2.2).

The bounds come from the vehicle (:class:`quadctl.params.Saturation`); the
built-in ``rinaldi2023`` uses the text's 3 m g, 1.5 m g, m g L with U1 >= 0,
``rinaldi2023-table1`` the rounded values printed in Table 1.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable


@register_jitable
def saturate(u, lower, upper):  # noqa: ANN001, ANN201
    """u clipped element-wise to [lower, upper]; arrays of the same shape."""
    return np.minimum(np.maximum(u, lower), upper)


@register_jitable
def saturate_into(u, lower, upper, out):  # noqa: ANN001, ANN201
    """Write u clipped to [lower, upper] into ``out`` (1-D arrays); the allocation-free form."""
    for i in range(u.shape[0]):
        out[i] = min(max(u[i], lower[i]), upper[i])


@register_jitable
def is_saturated(u, lower, upper):  # noqa: ANN001, ANN201
    """Boolean mask of the entries of u outside or on the bounds."""
    return (u <= lower) | (u >= upper)


def _centre_and_half_range(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    return 0.5 * (lower + upper), 0.5 * (upper - lower)


def inputs_from_action(action: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The inputs of a normalised action: u = c + h clip(a, -1, 1), c and h the centre and half range.

    ``action`` (..., m) in [-1, 1] maps affinely onto [lower, upper] (finite bounds, units of the
    inputs); an action outside [-1, 1] is clipped first, which is the saturation of Section 2.2.
    """
    c, h = _centre_and_half_range(lower, upper)
    return c + h * np.clip(action, -1.0, 1.0)


def action_from_inputs(u: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The normalised action (u - c) / h of inputs u (..., m): the inverse of :func:`inputs_from_action`.

    Not clipped: inputs beyond the bounds give actions beyond [-1, 1]. The round trip
    u -> action -> u reproduces u within bounds to a rounding (one unit in the last place).
    """
    c, h = _centre_and_half_range(lower, upper)
    return (np.asarray(u, dtype=float) - c) / h


__all__ = ["action_from_inputs", "inputs_from_action", "is_saturated", "saturate", "saturate_into"]
