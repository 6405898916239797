"""The attitude-controller interface and the registry of controllers by name.

An attitude controller maps the measured attitude state and the attitude
reference to the inputs (U2, U3, U4). It is the inner loop of Section 2.2:

* ``x``   (6,) measured (phi, theta, psi, p, q, r) in rad and rad/s;
* ``ref`` (9,) reference (phi, theta, psi) in rad, rates (p, q, r) in rad/s and
  rate derivatives (p', q', r') in rad/s^2 (zero in the attitude study);
* returns (U2, U3, U4) in N, N, N m, *before* saturation: the simulator
  saturates (Section 2.2) and the controller may know its bounds (MPC).

To add a controller, subclass :class:`AttitudeController`, implement
``reset`` and ``command``, and register it (:mod:`quadctl.controllers.registry`)::

    @register("pd")
    class PD(AttitudeController):
        Config = PDConfig                 # its gains: a config section (quadctl.config.section)

        def __init__(self, prm, config=None, saturation=None): ...
        def reset(self, dt): ...
        def command(self, t, x, ref): ...

A controller that also exposes :meth:`AttitudeController.kernel` (a
numba-compiled step) is called from the simulators' compiled loops directly;
one without it is called from the same compiled loops through a Python
callback (:mod:`quadctl.sim.python_step`), with identical semantics (tested).

A controller that cannot produce a command (a solver that failed, under its
policy) returns non-finite values and says why in :attr:`AttitudeController.failure`;
the simulators then end the flight as failed with that reason.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from quadctl.config import param, section
from quadctl.errors import ConfigError
from quadctl.params import ModelParams, Saturation
from quadctl.records import check_record


def sample_time_field() -> Any:
    """The ``sample_time`` config field of a compiled attitude law: its call period, in s, 0 = every step.

    The law is called every ``sample_time`` seconds and its command held in between (sample and
    hold; :attr:`KernelController.sample_time`); it must be a multiple of the simulation step dt
    (:func:`quadctl.sim.common.controller_steps`). Not tunable: a rate is a design choice, not a gain.
    """
    return param(
        default=0.0, unit="s",
        doc="call period Ts of the law: it runs every Ts and its command is held in between (sample and "
        "hold), its integrators and filters discretised at Ts; a multiple of the simulation step dt; "
        "0: every simulation step (the default)",
        min=0.0,
    )


@dataclass(frozen=True)
class ControllerKernel:
    """A compiled controller step for the simulators' compiled loops.

    ``step(t, x, ref, params, state, u_out)`` is a numba function that writes
    (U2, U3, U4) into ``u_out`` and updates the float64 array ``state`` (its
    integrators and filters) in place. ``params`` is a named parameter record
    (a ``NamedTuple``, :mod:`quadctl.records`) that the step reads by field
    name; ``state`` the initial state after ``reset``.
    """

    step: Callable[..., None]
    params: Any
    state: np.ndarray


@section("controllers")
class NoSettings:
    """The settings of a controller that has none."""


class AttitudeController(ABC):
    """Base class of attitude controllers (the inner loop).

    Subclasses set ``name`` (registry key) and ``Config`` (a config section,
    :func:`quadctl.config.section`, of gains with Table 2 defaults; by default
    :class:`NoSettings`) and are built as ``Cls(prm, config, saturation)``.
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type[Any]] = NoSettings

    def __init__(self, prm: ModelParams, config: Any = None, saturation: Saturation | None = None) -> None:
        self.prm = prm
        self.config = self.Config() if config is None else config
        self.saturation = saturation

    @property
    def sample_time(self) -> float | None:
        """Sample time in s, or None to run at every simulation step."""
        return None

    def sample_time_setting(self) -> str:
        """The config entry that sets :attr:`sample_time` (e.g. ``pid.sample_time``), for messages; '' if none
        is known."""
        return ""

    @abstractmethod
    def reset(self, dt: float) -> None:
        """Clear the internal state before a run; ``dt`` is the period (s) between calls."""

    @abstractmethod
    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """(U2, U3, U4) for measured state ``x`` (6,) and reference ``ref`` (9,) at time t (s)."""

    def kernel(self) -> ControllerKernel | None:
        """The compiled step for fast loops, or None (the default): then the loops call :meth:`command`."""
        return None

    #: Why the controller could not give a command ('' while it can); see the module docstring.
    failure: str = ""

    def solver_stats(self) -> dict[str, Any] | None:
        """Counts of the controller's optimisation solves since :meth:`reset` (None: it solves nothing).

        A dict with at least ``solves`` and ``unconverged`` (ints) and ``worst``
        (None, or a description of the worst unconverged solve).
        """
        return None


class KernelController(AttitudeController):
    """An attitude controller defined by one compiled step function.

    Subclasses implement :meth:`_kernel_params` (the named record the step
    reads, a ``NamedTuple`` checked against its annotations by
    :func:`quadctl.records.check_record`) and :meth:`_initial_state`, and set
    ``_step``. ``command`` then calls the very same compiled step, so the
    Python and compiled loops agree by construction.

    A config with a ``sample_time`` field (:func:`sample_time_field`) sets the call period: the
    simulators call the step every ``sample_time`` s and reset it with that period, so that
    :meth:`_kernel_params` discretises at it; 0, or a config without the field (a plugin's), runs it
    at every simulation step.
    """

    _step: ClassVar[Callable[..., None]]

    def __init__(self, prm: ModelParams, config: Any = None, saturation: Saturation | None = None) -> None:
        super().__init__(prm, config, saturation)
        self._dt: float | None = None
        self._params: Any = None
        self._state = np.zeros(0)
        self._u = np.zeros(3)

    @property
    def sample_time(self) -> float | None:
        """The config's ``sample_time`` (s) when it is > 0, else None (every simulation step)."""
        ts = float(getattr(self.config, "sample_time", 0.0) or 0.0)
        return ts if ts > 0.0 else None

    def sample_time_setting(self) -> str:
        """``NAME.sample_time`` when the config has that field, else ''."""
        return f"{self.name}.sample_time" if hasattr(self.config, "sample_time") else ""

    @abstractmethod
    def _kernel_params(self, dt: float) -> Any:
        """The parameter record (a NamedTuple) of the step for call period dt (s)."""

    def _initial_state(self, dt: float) -> np.ndarray:  # noqa: ARG002  (the interface: a state may depend on dt)
        """The internal state after reset (default: none)."""
        return np.zeros(0)

    def reset(self, dt: float) -> None:
        """Clear the internal state before a run; ``dt`` is the period (s) between calls."""
        if not dt > 0:
            raise ConfigError(f"controller period dt must be > 0 s, got {dt!r}")
        self._dt = dt
        params = self._kernel_params(dt)
        check_record(params, self.name or type(self).__name__)
        self._params = params
        self._state = np.asarray(self._initial_state(dt), dtype=float).copy()

    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """(U2, U3, U4) for measured state ``x`` (6,) and reference ``ref`` (9,) at time t (s)."""
        if self._dt is None:
            raise RuntimeError(f"{type(self).__name__}.reset(dt) must be called before command()")
        step = type(self)._step  # noqa: SLF001  (the class's own step, unbound: read through the class)
        step(float(t), np.asarray(x, float), np.asarray(ref, float), self._params, self._state, self._u)
        return self._u.copy()

    def kernel(self) -> ControllerKernel:
        """The compiled step with its parameters and state, for the compiled loops."""
        if self._dt is None:
            raise RuntimeError(f"{type(self).__name__}.reset(dt) must be called before kernel()")
        return ControllerKernel(type(self)._step, self._params, self._state)  # noqa: SLF001  (as in command)


__all__ = ["AttitudeController", "ControllerKernel", "KernelController", "sample_time_field"]
