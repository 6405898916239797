"""Exceptions raised by quadctl.

Every error a user can cause (a bad config value, an unknown name, a
diverging simulation) is a :class:`QuadctlError`; the command line turns it
into one message on stderr and exit code 2, without a traceback.
"""

from __future__ import annotations


class QuadctlError(Exception):
    """Base class of the errors a user can cause."""


class ConfigError(QuadctlError, ValueError):
    """A configuration value is missing, of the wrong type or out of range.

    The message names the field (with its source file when known) and what
    is allowed.
    """


class MissingDependency(QuadctlError, ImportError):
    """A command needs a package of an optional extra that is not installed.

    The message names the extra to install (``pip install 'quadctl[report]'``).
    """


class SimulationDiverged(QuadctlError, RuntimeError):
    """A simulation left the region where the model is valid.

    Raised with the time and the reason (non-finite state, Euler
    singularity at theta = +-90 deg, ...).
    """
