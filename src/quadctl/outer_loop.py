"""The outer (velocity) loop of Section 2.2.6: eqs. (56)-(61).

The outer loop turns an inertial velocity reference v_ref = (X', Y', Z')_ref
(m/s, Z down) into the total thrust and the attitude reference of the inner
loop, in two parts:

1. **Velocity PIDs, eq. (56).** One PID per axis on the velocity error
   e = v_ref - v (m/s) gives the reference accelerations
   a = (a1, a2, a3) = (X'', Y'', Z'')_ref in m/s^2. Each is the parallel form
   Kp e + Ki/s e + Kd N s/(s + N) e of the MATLAB/Simulink PID block (N the
   derivative filter coefficient, 1/s), acting on the error as (56) prints.
2. **Dynamics inversion of eqs. (53)-(55) with psi_ref = 0, eq. (60).** With
   psi = 0 and no drag, (53)-(55) read::

       a1 = -s_theta c_phi U1 / m,   a2 = s_phi U1 / m,   a3 = g - c_theta c_phi U1 / m

   so c_phi U1/m (s_theta, c_theta) = (-a1, g - a3) and (U1/m)^2 =
   a1^2 + a2^2 + (g - a3)^2. Solving gives two equivalent forms:

   * ``"printed"``, eqs. (57)-(59), (61): beta = -sign(a1) (1 + ((g - a3)/a1)^2)^(-1/2),
     theta = asin(beta), U1 = m sqrt(a1^2/beta^2 + a2^2), phi = asin(m a2 / U1).
     (61) does not drop g - a3: beta^2 = a1^2 / (a1^2 + (g - a3)^2), so
     a1^2/beta^2 = a1^2 + (g - a3)^2. It divides by a1, which the paper keeps
     away from zero ("x_ref^1 is forced to have a lower bound different from
     zero in absolute value"): here |a1| is raised to ``ax_min`` keeping its
     sign (a1 = 0 counts as positive).
   * ``"nonsingular"`` (default): U1 = m sqrt(a1^2 + a2^2 + (g - a3)^2),
     theta = atan2(-a1, g - a3), phi = atan2(a2, sqrt(a1^2 + (g - a3)^2)) (the
     same angle as asin(m a2 / U1), better conditioned near +-90 deg). No
     division, so no bound on a1 is needed; it equals the printed form wherever
     that one is defined (a1 != 0, g - a3 > 0), to rounding (tested).

   Both forms first raise g - a3 to ``gz_min`` > 0. g - a3 is the vertical
   (upward, along -Z) component of the specific thrust the acceleration asks
   for; g - a3 <= 0 would need the thrust to point down (|theta| >= 90 deg,
   which the Euler-angle model cannot represent and fixed-pitch rotors cannot
   give upright). The bound keeps U1 > 0 and |theta| < 90 deg, and turns a
   request beyond the reachable set into the nearest reachable one. It is not
   a tilt limit: with the default 1e-3 m/s^2 it only acts on requests of a
   downward acceleration of about g or more. The printed form, taken
   literally, would use |g - a3| instead (it only sees (g - a3)^2), which
   reverses the vertical response there.

The inversion does not use the measured yaw: like the paper it assumes the
inner loop holds psi at psi_ref = 0.

Discretisation: the step is called every ``dt`` seconds (set by
:meth:`OuterLoop.reset`) with the error e_k = v_ref(t_k) - v(t_k), held over
[t_k, t_k + dt) (zero-order hold). The integral and the derivative filter are
discretised exactly for that held input (the step-invariant, "ZOH"
discretisation): the output at t_k is the continuous PID's output at t_k,
with integrator I_k = sum_{j<k} e_j dt and derivative-filter state f_k (the
first-order lag N/(s + N) of e)::

    a_k     = Kp e_k + Ki I_k + Kd N (e_k - f_k)
    I_{k+1} = I_k + dt e_k
    f_{k+1} = f_k + (1 - exp(-N dt)) (e_k - f_k)

so a constant error E from t = 0 gives exactly Kp E + Ki E t_k +
Kd N E exp(-N t_k): the continuous response, sampled. The update is stable for
any N dt (unlike forward Euler, which needs N dt < 2). Integrator and filter
start at zero on reset, as the Simulink block's default initial conditions:
an error present at t = 0 gives the derivative kick Kd N e_0 that decays with
time constant 1/N (with Table 1, 1 m/s^2 per m/s of error, over 10 ms). There
is no anti-windup: the paper states none.

``outer_step`` is the compiled step that the closed-loop simulator calls;
:class:`OuterLoop` calls the very same step from Python.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol

import numpy as np
from numba.extending import register_jitable

from quadctl._compile import kernel
from quadctl.config import param, position_tune, section
from quadctl.errors import ConfigError
from quadctl.params import ModelParams
from quadctl.records import as_vec3

#: Names accepted by :attr:`OuterLoopConfig.inversion`.
INVERSIONS: tuple[str, ...] = ("nonsingular", "printed")

#: Length of the outer loop's state array: integrators (3) then filter states (3).
STATE_SIZE = 6


@section("outer_loop")
class OuterLoopConfig:
    """Gains and options of the outer loop; defaults from Table 1.

    Per-axis tuples are ordered (X, Y, Z) in the inertial frame (Z down).
    """

    kp: tuple[float, float, float] = param(
        default=(8.0, 8.0, 8.0), unit="1/s", doc="proportional gain K_p of the velocity PIDs, eq. (56)", length=3,
        min=0.0, tune=position_tune(0.1, 100.0),
    )
    ki: tuple[float, float, float] = param(
        default=(8.5, 8.5, 8.5), unit="1/s^2", doc="integral gain K_i of the velocity PIDs, eq. (56)", length=3,
        min=0.0, tune=position_tune(0.01, 100.0),
    )
    kd: tuple[float, float, float] = param(
        default=(0.01, 0.01, 0.01), unit="-", doc="derivative gain K_d of the velocity PIDs, eq. (56)", length=3,
        min=0.0, tune=position_tune(1e-4, 1.0),
    )
    filter_coeff: tuple[float, float, float] = param(
        default=(100.0, 100.0, 100.0), unit="1/s",
        doc="derivative filter coefficient N: the derivative term is K_d N s / (s + N)", length=3, gt=0.0,
    )
    inversion: str = param(
        default="nonsingular",
        doc="dynamics inversion: 'nonsingular' (no division by a1) or 'printed' (eqs. 57-59, 61)", choices=INVERSIONS,
    )
    ax_min: float = param(
        default=1e-3, unit="m/s^2",
        doc="lower bound on |a1|, the x-acceleration reference, in the printed inversion (eq. 57 divides by it)",
        gt=0.0,
    )
    gz_min: float = param(
        default=1e-3, unit="m/s^2",
        doc="lower bound on g - a3, the upward component of the commanded specific thrust (both inversions)", gt=0.0,
    )


class OuterLoopParams(NamedTuple):
    """The tuple :func:`outer_step` reads; build it with :meth:`OuterLoop.reset`.

    ``alpha`` = 1 - exp(-N dt) per axis, the derivative-filter update weight
    for the call period ``dt`` (s).
    """

    mass: float
    gravity: float
    dt: float
    kp: tuple[float, float, float]
    ki: tuple[float, float, float]
    kd: tuple[float, float, float]
    filter_coeff: tuple[float, float, float]
    alpha: tuple[float, float, float]
    printed: bool
    ax_min: float
    gz_min: float


@register_jitable
def inversion_printed(a1, a2, a3, mass, gravity, ax_min, gz_min):  # noqa: ANN001, ANN201
    """(U1, phi_ref, theta_ref) in N, rad, rad from reference accelerations, eqs. (57)-(59), (61).

    a1, a2, a3 in m/s^2 (floats or arrays); |a1| is raised to ``ax_min`` keeping
    its sign (a1 = 0 counts as positive) and g - a3 to ``gz_min``, both in m/s^2.
    """
    s = np.copysign(1.0, a1)
    a1c = s * np.maximum(np.abs(a1), ax_min)
    gz = np.maximum(gravity - a3, gz_min)
    beta = -s / np.sqrt(1.0 + (gz / a1c) ** 2)  # (57)
    theta = np.arcsin(np.minimum(np.maximum(beta, -1.0), 1.0))  # (59)
    u = mass * np.sqrt(a1c**2 / beta**2 + a2**2)  # (61)
    phi = np.arcsin(np.minimum(np.maximum(mass * a2 / u, -1.0), 1.0))  # (58), B = a2
    return u, phi, theta


@register_jitable
def inversion_nonsingular(a1, a2, a3, mass, gravity, gz_min):  # noqa: ANN001, ANN201
    """(U1, phi_ref, theta_ref) in N, rad, rad: the division-free inverse of eqs. (53)-(55), psi = 0.

    U1 = m sqrt(a1^2 + a2^2 + gz^2), theta = atan2(-a1, gz),
    phi = atan2(a2, sqrt(a1^2 + gz^2)) with gz = max(g - a3, gz_min) (m/s^2).
    """
    gz = np.maximum(gravity - a3, gz_min)
    horizontal = np.sqrt(a1**2 + gz**2)  # c_phi U1 / m
    u = mass * np.sqrt(a1**2 + a2**2 + gz**2)
    theta = np.arctan2(-a1, gz)
    phi = np.arctan2(a2, horizontal)
    return u, phi, theta


@register_jitable
def _pid_axis(i: int, e: float, p: OuterLoopParams, state: np.ndarray) -> float:
    """Axis i of eq. (56): the acceleration (m/s^2) for error e (m/s); advances ``state`` by ``p.dt``."""
    f = state[3 + i]
    a = p.kp[i] * e + p.ki[i] * state[i] + p.kd[i] * p.filter_coeff[i] * (e - f)
    state[i] += p.dt * e
    state[3 + i] = f + p.alpha[i] * (e - f)
    return a


@register_jitable
def velocity_pid(e1, e2, e3, p, state):  # noqa: ANN001, ANN201
    """Reference accelerations (a1, a2, a3) in m/s^2 from velocity errors e = v_ref - v in m/s, eq. (56).

    ``p`` an :class:`OuterLoopParams`; ``state`` (6,) = (integrals of e in m,
    derivative-filter states in m/s), advanced by one period ``p.dt`` in place
    (exact ZOH discretisation, see the module docstring).
    """
    return _pid_axis(0, e1, p, state), _pid_axis(1, e2, p, state), _pid_axis(2, e3, p, state)


@kernel
def outer_step(t, x12, vref, p, state, out):  # noqa: ANN001, ANN201, ARG001
    """One outer-loop call, eqs. (56)-(61): write (U1, phi_ref, theta_ref, psi_ref) into ``out``.

    t (s, unused: the PIDs run at the fixed period ``p.dt``); x12 (12,) the
    plant state (velocities at x12[3:6], m/s); vref (3,) the inertial velocity
    reference in m/s; p an :class:`OuterLoopParams`; state (6,) updated in
    place; out (4,) receives U1 in N and the angles in rad (psi_ref = 0, eq. 60).
    """
    a1, a2, a3 = velocity_pid(vref[0] - x12[3], vref[1] - x12[4], vref[2] - x12[5], p, state)
    if p.printed:
        u, phi, theta = inversion_printed(a1, a2, a3, p.mass, p.gravity, p.ax_min, p.gz_min)
    else:
        u, phi, theta = inversion_nonsingular(a1, a2, a3, p.mass, p.gravity, p.gz_min)
    out[0] = u
    out[1] = phi
    out[2] = theta
    out[3] = 0.0


class OuterLoop:
    """The outer loop for one vehicle: builds the parameters and state of :func:`outer_step`.

    Call :meth:`reset` with the call period before a run; :meth:`command`
    then runs the compiled step once, and the simulator's compiled loop can
    call ``outer_step(t, x12, vref, loop.kernel_params, loop.state, out)``
    itself with the same tuple and state.
    """

    #: The loop's reference kind (:data:`quadctl.sim.pipeline.REFERENCE_KINDS`): the velocity reference.
    reference = "outer_loop"

    def __init__(self, prm: ModelParams, config: OuterLoopConfig | None = None) -> None:
        self.prm = prm
        self.config = OuterLoopConfig() if config is None else config
        self._params: OuterLoopParams | None = None
        self._state = np.zeros(STATE_SIZE)
        self._out = np.zeros(4)

    def reset(self, dt: float) -> None:
        """Clear integrators and filters; ``dt`` (s) is the period between calls."""
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or not dt > 0:
            raise ConfigError(f"outer-loop period dt must be a finite number of seconds > 0, got {dt!r}")
        c = self.config
        dt = float(dt)
        self._params = OuterLoopParams(
            mass=float(self.prm.mass),
            gravity=float(self.prm.gravity),
            dt=dt,
            kp=as_vec3(c.kp),
            ki=as_vec3(c.ki),
            kd=as_vec3(c.kd),
            filter_coeff=as_vec3(c.filter_coeff),
            alpha=as_vec3(-math.expm1(-float(n) * dt) for n in c.filter_coeff),
            printed=c.inversion == "printed",
            ax_min=float(c.ax_min),
            gz_min=float(c.gz_min),
        )
        self._state = np.zeros(STATE_SIZE)

    @property
    def kernel_params(self) -> OuterLoopParams:
        """The parameter tuple of :func:`outer_step` for the period given to :meth:`reset`."""
        if self._params is None:
            raise RuntimeError("OuterLoop.reset(dt) must be called first")
        return self._params

    @property
    def state(self) -> np.ndarray:
        """The state array (6,) that :func:`outer_step` updates in place (integrals, filter states)."""
        return self._state

    def command(self, t: float, x12: np.ndarray, vref: np.ndarray) -> np.ndarray:
        """(U1, phi_ref, theta_ref, psi_ref) in N, rad, rad, rad for state x12 (12,) and vref (3,) m/s."""
        x = np.asarray(x12, dtype=float)
        v = np.asarray(vref, dtype=float)
        outer_step(float(t), x, v, self.kernel_params, self._state, self._out)
        return self._out.copy()


class ReferenceLoop(Protocol):
    """What a flight needs of the loop that gives the attitude law its reference: the paper's
    :class:`OuterLoop`, or a stack's position part (:class:`quadctl.stacks.se3.SE3PositionLoop`)."""

    prm: ModelParams
    reference: str

    def reset(self, dt: float) -> None: ...  # noqa: D102

    @property
    def kernel_params(self) -> Any: ...  # noqa: D102

    @property
    def state(self) -> np.ndarray: ...  # noqa: D102


def flies_outer_loop(controller: object) -> bool:
    """Whether ``controller`` (a controller or its class) flies under the paper's outer loop: it is not a
    control stack with its own position part (a ``position_loop`` method)."""
    return not callable(getattr(controller, "position_loop", None))


def outer_loop_for(controller: object, prm: ModelParams, config: OuterLoopConfig | None = None) -> ReferenceLoop:
    """The loop that gives ``controller`` its attitude reference on the design model ``prm``: a control
    stack's own position part (its ``position_loop(prm)``, e.g. :class:`quadctl.stacks.se3.SE3PositionLoop`),
    else the paper's outer loop with ``config``. Either has ``reset(dt)``, ``kernel_params``, ``state``,
    ``prm`` and ``reference`` (the loop's reference kind)."""
    if flies_outer_loop(controller):
        return OuterLoop(prm, config)
    loop: ReferenceLoop = controller.position_loop(prm)  # type: ignore[attr-defined]
    return loop


__all__ = [
    "INVERSIONS",
    "OuterLoop",
    "OuterLoopConfig",
    "OuterLoopParams",
    "ReferenceLoop",
    "STATE_SIZE",
    "flies_outer_loop",
    "inversion_nonsingular",
    "inversion_printed",
    "outer_loop_for",
    "outer_step",
    "velocity_pid",
]
