"""Robustness margins: where each controller fails along an axis of disturbance, with confidence.

``quadctl margins MARGINS.toml`` (docs/margins.md). For each controller and each axis of the file (wind speed,
payload, inertia or mass error, delay, rotor lag, loss of a rotor, a body torque), a sequential search finds
the intensity at which the probability of a successful flight falls below a level p, with an interval.
One concept per module: :mod:`~quadctl.margins.stats` (Wilson intervals, a level's verdict),
:mod:`~quadctl.margins.search` (the bisection and its sampling, independent of any flight),
:mod:`~quadctl.margins.config` (the margins file, and the flights of a level from the campaign engine),
:mod:`~quadctl.margins.runner` (the searches on a backend, the resumable log, the outputs),
:mod:`~quadctl.margins.linear` (the linear delay margin beside the simulated one) and
:mod:`~quadctl.margins.figures` (the robustness profiles).

The package stands above the campaign engine: it builds campaign run specs and flies them with it.
"""
