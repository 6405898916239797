"""A fair comparison: every controller tuned by the same optimizer, Pareto fronts of error against effort.

``quadctl tune TUNE.toml`` (docs/fair-comparison.md). One concept per module:
:mod:`~quadctl.tuning.space` (the unit cube the optimizer moves in, from the tunable
parameters a controller's config declares with :class:`quadctl.config.Tune`), :mod:`~quadctl.tuning.config`
(the tuning file), :mod:`~quadctl.tuning.evaluate` (a candidate's batch of
flights and its score), :mod:`~quadctl.tuning.optimize` (CMA-ES per controller
and budget, the log that makes a tuning resumable), :mod:`~quadctl.tuning.results`
(fronts, rankings, presets, figures) and :mod:`~quadctl.tuning.runner` (the
order of work and the output folder).

The package stands above the controllers: it imports them, they never import it.
"""
