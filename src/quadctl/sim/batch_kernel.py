"""The batch's compiled driver: runs that share one flight but their plant, flown by one call.

The runs of a campaign's chunk usually differ only by their sampled plant and their seed: one
controller, one configuration, one loop (:mod:`quadctl.sim.pipeline`). Called from Python, each
run's call of the loop costs about 55 us of argument typing and boxing (its records are nested
tuples), 25 times the five steps of a short flight. :func:`group_kernel` returns a compiled driver
that flies runs ``lo`` to ``hi`` of such a group in one call instead: for each, the flight record
with the run's plant (:func:`~quadctl.sim.flight_params.with_plants`, from a row of ``plants`` and
of ``payloads``: the plant before and after the payload step), fresh copies of the controller's,
the outer loop's and the loop's states, the plant's initial state, then the loop itself (bound as a
global, a direct call), whose results go to preallocated arrays: the steps reached, the outcome
code, the accumulators (:func:`quadctl.metrics.flight.write_sums`) and the final state. Nothing is
allocated in Python per run. The driver releases the GIL, so a batch's threads fly disjoint ranges
of a group at once; it is compiled once per loop and cached on disk
(:func:`quadctl._compile.specialise`).

A run's flight is the one :func:`quadctl.sim.closed_loop.fly` would fly from the same records, bit
for bit: the same loop, called with the same values (tests/integration/test_batch.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import config
from numba.np.unsafe.ndarray import to_fixed_tuple as _numba_fixed_tuple

from quadctl._compile import specialise
from quadctl.metrics.flight import write_sums, zero_sample_sums, zero_step_sums
from quadctl.params import ModelParams
from quadctl.sim.flight_params import LOG_WIDTH, with_plants
from quadctl.sim.stages import LoopState

#: Numbers in one row of a group's ``plants``: the fields of :class:`~quadctl.params.ModelParams`, in order.
PLANT_SIZE = len(ModelParams._fields)



def _python_fixed_tuple(row: np.ndarray, size: int) -> tuple[float, ...]:
    """The row as a tuple of its ``size`` floats: numba's ``to_fixed_tuple`` where the driver runs as Python
    (``NUMBA_DISABLE_JIT=1``), where numba's intrinsic is not usable."""
    return tuple(float(v) for v in row[:size])


to_fixed_tuple: Any = _python_fixed_tuple if getattr(config, "DISABLE_JIT", False) else _numba_fixed_tuple


#: The flight loop a driver calls, bound by :func:`group_kernel`.
RUN: Any = None


def _fly_group(lo, hi, cparams, cstate, oparams, ostate, fp, sp, sig, rng, plants, payloads, x0, st,  # noqa: ANN001, ANN202
               sums, reached, codes, finals, senses):  # noqa: ANN001
    """Fly runs lo..hi-1 of a group from rest; write each one's steps, code, sums, final state and final sensors'
    state (an IMU's and its estimator's, whose metrics it holds) at its row."""
    log = np.zeros((1, LOG_WIDTH))  # a sink: the runs keep no log
    o, ref9, prev, u_att, delay_line, w_rotor, sensed = st
    for i in range(lo, hi):
        run = with_plants(fp, ModelParams(*to_fixed_tuple(plants[i], PLANT_SIZE)),
                          ModelParams(*to_fixed_tuple(payloads[i], PLANT_SIZE)))
        x = x0.copy()
        state = LoopState(o.copy(), ref9.copy(), prev.copy(), u_att.copy(), delay_line.copy(), w_rotor.copy(),
                          sensed.copy())
        k, _, code, samples, steps = RUN(cparams, cstate.copy(), oparams, ostate.copy(), run, sp, sig, rng, x, state,
                                         log, 0, fp.n_steps, 0, zero_sample_sums(), zero_step_sums())
        reached[i] = k
        codes[i] = code
        write_sums(samples, steps, sums[i])
        finals[i] = x
        senses[i] = state.sensed


def group_kernel(loop: Any) -> Any:
    """The driver ``kernel(lo, hi, cparams, cstate, oparams, ostate, fp, sp, sig, rng, plants, payloads, x0, st,
    sums, reached, codes, finals, senses)`` of the compiled loop ``loop`` (a :class:`~quadctl.sim.pipeline.Loop`'s
    kernel), made once per loop."""
    return specialise(_fly_group, RUN=loop)


__all__ = ["PLANT_SIZE", "group_kernel"]
