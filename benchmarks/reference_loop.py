"""A minimal closed loop written for comparison: the ceiling quadctl's compiled flight is measured against.

The same closed loop as quadctl's flight loop (:mod:`quadctl.sim.pipeline`) on the
nominal plant -- the outer loop (eqs. 56-61), the attitude controller's step
at every simulation step, saturation, RK4 of the 12-state model with the
input and eq. (19)'s rotor-speed term held over the step -- and nothing else:
no log, no metrics, no checks, no disturbance machinery, every array a
local; it releases the GIL, so a batch of them flies in threads as
quadctl's batch does. It calls the very physics functions quadctl flies (the outer loop's
step, the controller's step, the held-input derivatives), so both fly the
same equations and must end in the same state (checked by the benchmarks);
what the ratio of their times measures is the cost of quadctl's loop around
the physics.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadctl.integrate import rk4_step_inplace
from quadctl.model import derivatives_held, hold
from quadctl.outer_loop import outer_step


def reference_flight(step):  # noqa: ANN001, ANN201
    """The reference flight compiled for the controller step ``step`` (bound at compile time, as quadctl binds it).

    Returns ``fly(cparams, cstate, oparams, prm, lower, upper, vref, dt, n_steps, x)``,
    which flies n_steps from x (12,), advanced in place: the outer loop,
    ``step``, saturation, RK4.
    """
    if step not in _FLIGHTS:
        _FLIGHTS[step] = _compile_flight(step)
    return _FLIGHTS[step]


_FLIGHTS: dict = {}


def _compile_flight(step):  # noqa: ANN001, ANN202
    @njit(error_model="numpy", nogil=True)
    def fly(cparams, cstate, oparams, prm, lower, upper, vref, dt, n_steps, x):  # noqa: ANN001, ANN202
        ostate = np.zeros(6)
        o = np.zeros(4)
        ref9 = np.zeros(9)
        u_att = np.zeros(3)
        u = np.zeros(4)
        work = np.empty((5, 12))
        xa = x[6:12]
        for k in range(n_steps):
            t = k * dt
            outer_step(t, x, vref[k], oparams, ostate, o)
            for i in range(3):
                ref9[i] = o[1 + i]
            step(t, xa, ref9, cparams, cstate, u_att)
            u[0] = min(max(o[0], lower[0]), upper[0])
            for i in range(3):
                u[1 + i] = min(max(u_att[i], lower[1 + i]), upper[1 + i])
            rk4_step_inplace(derivatives_held, x, hold(u, prm, 0.0, 0.0, 0.0), prm, dt, work)
        return x

    return fly


__all__ = ["reference_flight"]
