"""Nonlinear model predictive attitude controller, eq. (52) (Section 2.2.5, Table 2).

At each solve the controller minimises, over the inputs u = (U2, U3, U4) (N, N, N m),

    J = int_t^{t+Tp} (x_err' Q x_err + u' R u) dt + x_err(t+Tp)' P x_err(t+Tp),
    x_err = r - x_p,                                                     (52)

subject to the prediction model x_p' = f(x_p, u), x_p(t) = x(t) and
U_LB <= u <= U_UB. The choices the paper leaves open are made here as follows.

Prediction model
    ``prediction_model = "plant"``: the attitude subsystem, eqs.
    (12)-(17) with U1 = m g in the gyroscopic term,
    built by :func:`quadctl.symbolic.attitude_derivatives_expr` from the very
    functions the numba plant runs, and integrated over each sample interval Ts
    with ``substeps`` classic RK4 steps (the plant's integrator). The default 2
    keeps the one-interval error against a converged integration below 3e-5
    (rad, rad/s) from the paper's initial state (4e-4 with 1 substep); the
    Section 3.1 L2 figures differ by at most 6e-5 (relative) between 1, 2 and 4.
    ``prediction_model = "design"`` (default): eqs. (32)-(35), the same rotational
    dynamics with the Euler rates taken equal to the body rates, the model
    Section 2.2.5 names (:func:`quadctl.symbolic.attitude_design_expr`).

Gyroscopic rotor speed
    The gyroscopic term of eqs. (12)-(13) needs f(u) = w1 - w2 + w3 - w4 of
    eq. (19), w_i = sqrt(|(M_bd^-1 u)_i|), which is not differentiable where a
    rotor's squared speed crosses zero, well inside the bounds (with U1 = m g
    and the other inputs zero: at |U2| or |U3| = 2.9 N, |U4| = 0.26 N m); there
    the gradient is unbounded and IPOPT's exact Hessian reaches 1e20.
    ``gyro_speed = "held"`` (default) holds f per block j at f(m g, v_j), v the
    warm start (the previous plan shifted to the solve time; zeros, f = 0,
    after :meth:`MPC.reset`), a parameter of the solve computed by the same
    eq. (19) symbols (:func:`quadctl.symbolic.attitude_gyro_speed_expr`): the
    prediction model is then smooth (its right-hand side affine in u).
    ``gyro_speed = "exact"`` evaluates f at the decision variables, the
    previous reading.

    Numbers (Table 2, design model, the 50 random states of the unit test:
    angles within +-60 deg, rates within +-10 rad/s, solved cold, against the
    multi-start IPOPT optimum of the same problem): "exact" misses the
    optimum (1e-6 relative) on 19 of 50, 15 stopped unconverged (cost up to
    47 % high) and 4 converged to a worse point (up to 4 %), while 707 of the
    1250 IPOPT starts fail; "held" reaches it on 50 of 50 (worst gap 1.4e-10)
    in 3.1 iterations on average, 5 at most. What holding costs in fidelity:
    along the Section 3.1 run, the predictions of the applied plan with held
    f and with f of the plan itself differ in the rates by up to 1.3 rad/s
    over the horizon on the cold first solve (f held at 0 while the plan lies
    on the bounds), by at most 0.24 rad/s afterwards, by 0.013 rad/s (median)
    over the first 0.3 s and not at all once settled; Table 3's MPC figures
    move by at most 0.13 % (docs/reproduction.md). Holding f at the
    previously applied input on both blocks instead more than doubles that
    median (0.032 rad/s).

Constant input parametrisation
    The input is held constant over blocks of Tz: Tp / Tz blocks of three inputs
    (2 x 3 = 6 decision variables with Table 2). The prediction grid is Ts, so
    each block spans Tz / Ts grid intervals.

Receding horizon
    The paper applies the receding horizon "at each time Tz" while "Ts denotes the
    sampling time", and reports solves of about Ts on average. ``receding = "Ts"``
    (default) re-solves at every sample Ts and applies the first block's input
    until the next sample; the block grid moves with the solve time.
    ``receding = "Tz"`` re-solves every Tz / Ts samples and holds the first block
    over its whole length Tz. In both modes :attr:`MPC.sample_time` is Ts.

Reference
    r = (phi, theta, psi, p, q, r)_ref, the first six entries of the controller
    reference (rad, rad/s), held constant over the horizon.

Quadrature
    The state term of the integral is the trapezoidal rule on the Ts grid (the
    predicted states at t, t + Ts, ..., t + Tp); the input term is integrated
    exactly (the input is piecewise constant): Tz sum_j u_j' R u_j. The term at t
    does not depend on u but is kept, so that :meth:`MPC.cost` is the whole J.
    The terminal weight is P of Table 2 (eq. 52 prints Q there; the text names
    P as the third weight).

Solver
    The discretised J is a sum of squares ||res(w)||^2 of the decision vector w
    (single shooting), so its Gauss-Newton Hessian 2 J_res' J_res is positive
    definite (R > 0) and needs first derivatives only. ``solver = "sqpmethod"``
    (default) is CasADi's SQP with the QP solver qrqp and that Hessian passed as
    ``hess_lag`` (CasADi's sqpmethod offers "exact" or "limited-memory" only).
    ``solver = "ipopt"`` solves the same problem with IPOPT and its exact
    Hessian to a tight tolerance, as a reference. The solver is one CasADi
    ``nlpsol`` built at the first solve (so that :meth:`MPC.predict` and
    :meth:`MPC.cost` need none) and evaluated through a ``FunctionBuffer`` on
    numpy arrays bound then, so a call costs no argument conversion
    (converting numpy arrays to DM costs ~20 us each), and without the
    parameter multipliers lam_p (``calc_lam_p`` off: an extra gradient per solve).
    With ``gyro_speed = "exact"`` the Gauss-Newton iterations slow down near the
    kinks of eq. (19) and may stop at ``sqp_max_iter`` (see above).

    The three functions sqpmethod evaluates (J; J and its gradient; the
    Gauss-Newton Hessian) are generated as C and compiled once per problem,
    cached on disk (:mod:`quadctl.codegen`: where, the compiler), keyed by the
    serialised res(w; p) they are derived from and quadctl's source stamp;
    :attr:`MPC.codegen` says whether they were compiled, loaded or, with no C
    compiler, interpreted (the same bits, slower). The weights
    sqrt(c Ts q_i), sqrt(p_i), sqrt(Tz r_i) of the rows of res are entries of
    the solver's parameter vector, not constants of the code, so that new
    weights (a tuning run) reuse the library; which weights are zero (the rows
    left out) is part of the problem. Measured (Table 2): interpreted in
    CasADi's virtual machine these functions cost 0.02-0.03, 0.04-0.06 and
    0.09-0.11 ms per call (3 300, 6 300 and 13 300 instructions), 0.36 of the
    0.41 ms of a 2-iteration solve of the transient; compiled 1-2, 3 and 5-6
    us, 0.03 ms, and the solve 0.07 ms, of which the QP takes 0.008, the rest
    of sqpmethod 0.017 and the Python around it 0.013.

Unconverged solves
    Every solve's outcome is checked: the solver is built with CasADi's
    ``error_on_fail``, so a solve whose ``stats()["success"]`` is false raises
    after writing its iterate, and only then are its statistics read (a
    ``stats()`` call costs ~9 us, a solve ~100 us). Such a solve is counted
    (:meth:`MPC.solver_stats`: ``solves``, ``unconverged`` and the ``worst``
    one, with the time passed to :meth:`MPC.command`, the return status, the
    iterations, the cost and the first-order optimality error
    max |w - clip(w - grad J, U_LB, U_UB)|, 0 at a minimum) and then handled
    per ``unconverged``:

    * ``"apply"`` (default): the iterate, projected onto the input bounds, is
      applied and becomes the plan; the flight goes on.
    * ``"fail"``: the first unconverged solve fails the flight.

    When the policy fails the flight, or the iterate or its cost is not finite
    (whatever the policy), :attr:`MPC.failure` is set to a one-line reason
    naming the solve time, the status and the iterations, and from then on
    :meth:`MPC.command` returns NaN (the simulator turns a non-finite command
    and ``failure`` into a failed flight with that reason). ``failure`` is ""
    while the flight may go on; :meth:`MPC.reset` clears it and the counts.

Warm start
    The previous solution shifted by the time elapsed since it was computed: the
    new block j takes the mean of the previous plan over the samples it covers
    (with the last block extended), i.e. exactly [u_2, u_2] after a shift of one
    block; the first solve after :meth:`MPC.reset` starts from u = 0. The same
    shifted plan is where the held f(u) is evaluated (``gyro_speed = "held"``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from quadctl.codegen import compiled
from quadctl.config import Tune, param, section
from quadctl.controllers.base import AttitudeController
from quadctl.controllers.registry import register
from quadctl.errors import ConfigError
from quadctl.params import ModelParams, Saturation
from quadctl.symbolic import attitude_derivatives_expr, attitude_design_expr, attitude_gyro_speed_expr

#: Relative tolerance for "Ts divides Tz", "Tz divides Tp" and the call period.
_RATIO_TOL = 1e-9

_NX = 6  # (phi, theta, psi, p, q, r)
_NU = 3  # (U2, U3, U4)


def _weights(
    size: int, default: tuple[float, ...], doc: str, definite: bool = False, tune: Tune | None = None, **scaling: Any
) -> Any:
    """The field of a diagonal weight of the cost (52): ``size`` entries, >= 0 (> 0 if ``definite``).

    Dimensionless; tuned in the range ``tune`` if given; ``scaling`` how it follows the vehicle
    (``per_vehicle``, :mod:`quadctl.vehicle_scaling`).
    """
    bound = {"gt": 0.0} if definite else {"min": 0.0}
    return param(default=default, unit="-", doc=doc, length=size, **bound, **{} if tune is None else {"tune": tune},
                 **scaling)


@section("mpc")
class MPCConfig:
    """Parameters of the MPC attitude controller (Table 2) and of its solver.

    Constructing one checks every field (types, ranges, lengths) and that
    Ts divides Tz and Tz divides Tp; a violation raises
    :class:`~quadctl.errors.ConfigError` naming the field.
    """

    Ts: float = param(
        default=0.01, unit="s", doc="sample time: controller period and step of the prediction grid", gt=0.0,
    )
    Tp: float = param(default=0.1, unit="s", doc="prediction horizon", gt=0.0)
    Tz: float = param(
        default=0.05, unit="s", doc="control horizon: the input is held constant over blocks of Tz", gt=0.0,
    )
    Q: tuple[float, ...] = _weights(
        _NX, (10.0, 10.0, 1.0, 0.0, 0.0, 0.0),
        "state weights q1..q6 on the (phi, theta, psi, p, q, r) errors (tuned: the angles')",
        tune=Tune(1e-2, 1e4),
    )
    R: tuple[float, ...] = _weights(
        _NU, (1e-4, 1e-4, 1e-4),
        "input weights r1..r3 on (U2, U3, U4); > 0 keeps the Gauss-Newton Hessian definite",
        definite=True, tune=Tune(1e-7, 1.0), per_vehicle="input_weight",
    )
    P: tuple[float, ...] = _weights(
        _NX, (1.0, 1.0, 1.0, 0.0, 0.0, 0.0), "terminal weights p1..p6 on the state error at t + Tp"
    )
    substeps: int = param(default=2, unit="-", doc="RK4 steps per Ts interval in the prediction model", min=1)
    prediction_model: str = param(
        default="design", unit="-",
        doc="'plant': the attitude subsystem (12)-(17) the controllers are tested on; 'design': eqs. (32)-(35), "
        "Euler rates = body rates, the model Section 2.2.5 says the MPC is designed on",
        choices=("plant", "design"),
    )
    receding: str = param(
        default="Ts", unit="-", doc="re-solve every Ts, or every Tz holding the first block", choices=("Ts", "Tz"),
    )
    solver: str = param(
        default="sqpmethod", unit="-", doc="sqpmethod (qrqp, Gauss-Newton) or ipopt (exact Hessian, reference)",
        choices=("sqpmethod", "ipopt"),
    )
    gyro_speed: str = param(
        default="held", unit="-",
        doc="gyroscopic rotor speed f(u) of eq. (19) in the prediction: 'held', evaluated per block at the "
        "previous plan shifted to the solve time (a parameter of the solve, smooth in u); 'exact', at the "
        "decision variables, with the non-smooth sqrt(|.|) of eq. (19)",
        choices=("held", "exact"),
    )
    unconverged: str = param(
        default="apply", unit="-",
        doc="a solve the solver reports as not converged: 'apply' its iterate projected onto the input bounds "
        "(counted, see solver_stats); 'fail' the flight (failure set, command returns NaN)",
        choices=("apply", "fail"),
    )
    sqp_max_iter: int = param(default=20, unit="-", doc="sqpmethod: maximum SQP iterations per solve", min=1)
    sqp_tol: float = param(
        default=1e-6, unit="-", doc="sqpmethod: tolerance on the Lagrangian gradient (tol_du, tol_pr)", gt=0.0,
    )
    ipopt_tol: float = param(default=1e-10, unit="-", doc="ipopt: convergence tolerance", gt=0.0)

    def check(self, where: str) -> None:
        """Cross-field checks: Ts divides Tz and Tz divides Tp (integer ratios)."""
        _ratio(self.Tz, self.Ts, f"{where}.Tz", f"{where}.Ts")
        _ratio(self.Tp, self.Tz, f"{where}.Tp", f"{where}.Tz")

    @property
    def steps_per_block(self) -> int:
        """Ts intervals per input block, Tz / Ts."""
        return _ratio(self.Tz, self.Ts, "mpc.Tz", "mpc.Ts")

    @property
    def blocks(self) -> int:
        """Number of input blocks over the horizon, Tp / Tz."""
        return _ratio(self.Tp, self.Tz, "mpc.Tp", "mpc.Tz")


def _ratio(long: float, short: float, long_name: str, short_name: str) -> int:
    """long / short as an integer >= 1, or ConfigError."""
    n = int(round(long / short))
    if n < 1 or abs(n * short - long) > _RATIO_TOL * long:
        raise ConfigError(
            f"{long_name} = {long:g} s must be a whole multiple (>= 1) of {short_name} = {short:g} s; "
            f"the ratio is {long / short:g}"
        )
    return n


@register("mpc")
class MPC(AttitudeController):
    """Nonlinear MPC attitude stabiliser, eq. (52); see the module docstring for the choices.

    ``command`` returns (U2, U3, U4) in N, N, N m within the saturation bounds
    U_LB, U_UB of the vehicle, which the constructor requires.
    """

    Config = MPCConfig

    def __init__(
        self, prm: ModelParams, config: MPCConfig | None = None, saturation: Saturation | None = None
    ) -> None:
        super().__init__(prm, config, saturation)
        if saturation is None:
            raise ConfigError("the MPC controller needs the vehicle saturation bounds (U_LB, U_UB of eq. 52)")
        cfg: MPCConfig = self.config
        self._nb = cfg.blocks
        self._spb = cfg.steps_per_block
        lower, upper = saturation.arrays()
        self.u_lower = lower[1:].copy()
        self.u_upper = upper[1:].copy()

        nw = _NU * self._nb
        w = ca.SX.sym("w", nw)
        x0 = ca.SX.sym("x0", _NX)
        ref = ca.SX.sym("r", _NX)
        hold = ca.SX.sym("hold", nw)  # the blocks at which a held f(u) of eq. (19) is evaluated
        scale_values = self._residual_scales()
        scales = ca.SX.sym("scales", scale_values.size)  # the weights, parameters of the compiled code
        traj = self._predict_expr(x0, w, hold)
        res = scales * self._residual_errors(traj, ref, w)
        cost = ca.sumsqr(res)
        p = ca.vertcat(x0, ref, hold, scales)
        self._hold_at = slice(2 * _NX, 2 * _NX + nw)
        self._predict = ca.Function(
            "mpc_predict", [x0, w, hold], [ca.horzcat(*traj).T], ["x0", "w", "hold"], ["x"]
        )
        self._cost = ca.Function("mpc_cost", [w, p], [cost], ["w", "p"], ["J"])
        # J and its gradient at an unconverged solve's iterate (its cost and optimality error).
        self._check = ca.Function("mpc_check", [w, p], [cost, ca.gradient(cost, w)], ["w", "p"], ["J", "g"])
        # The solver is built at the first solve (:meth:`_solver_buffer`): predict and
        # cost need no solver, and building one may run the C compiler (seconds, once).
        self._problem = (w, p, res, cost)
        self._codegen = "not built yet"
        self._w0 = np.zeros(nw)
        self._p = np.concatenate([np.zeros(2 * _NX + nw), scale_values])
        self._lbx = np.tile(self.u_lower, self._nb)
        self._ubx = np.tile(self.u_upper, self._nb)
        self._w = np.zeros(_NU * self._nb)
        self._f = np.zeros(1)
        self._keep: list[np.ndarray] = []  # the buffer holds pointers: keep every array alive
        self._solver: ca.Function | None = None
        self._buffer: Any = None
        self._eval: Any = None

        self._every = 1 if cfg.receding == "Ts" else self._spb  # samples between solves
        self._shift = self._shift_matrix(self._every)
        self._plan = np.zeros((self._nb, _NU))
        self._nan = np.full(_NU, np.nan)
        self._calls = 0
        self.solves = 0
        self.failure = ""
        self._unconverged = 0
        self._worst: dict[str, Any] | None = None

    # -- problem ---------------------------------------------------------------------------

    def _predict_expr(self, x0: ca.SX, w: ca.SX, hold: ca.SX) -> list[ca.SX]:
        """Predicted states on the Ts grid, [x(t), x(t + Ts), ..., x(t + Tp)] (RK4, eqs. 12-17 or 32-35).

        With ``gyro_speed = "held"`` the rotor speed f(u) of eq. (19) in block j
        is that of ``hold``'s block j (U1 = m g), a parameter; with ``"exact"``
        that of ``w``'s block j.
        """
        cfg: MPCConfig = self.config
        xs = ca.SX.sym("x", _NX)
        us = ca.SX.sym("u", _NU)
        om = ca.SX.sym("omega_r")
        model = attitude_derivatives_expr if cfg.prediction_model == "plant" else attitude_design_expr
        f = ca.Function("f", [xs, us, om], [model(xs, us, self.prm, om)])
        h = cfg.Ts / cfg.substeps
        x = xs
        for _ in range(cfg.substeps):
            k1 = f(x, us, om)
            k2 = f(x + 0.5 * h * k1, us, om)
            k3 = f(x + 0.5 * h * k2, us, om)
            k4 = f(x + h * k3, us, om)
            x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        step = ca.Function("rk4_Ts", [xs, us, om], [x])
        speed = ca.Function("f_u", [us], [attitude_gyro_speed_expr(us, self.prm)])
        source = hold if cfg.gyro_speed == "held" else w
        traj = [x0]
        for k in range(self._nb * self._spb):
            j = k // self._spb
            block = slice(_NU * j, _NU * (j + 1))
            traj.append(step(traj[-1], w[block], speed(source[block])))
        return traj

    def _residual_rows(self) -> list[tuple[int, int, float]]:
        """The rows of res with ||res||^2 = J of eq. (52): (grid point k, entry i, weight) each.

        Trapezoidal state term at the grid points k = 0..Tp/Ts (entry i of the
        state error, weight c Ts q_i, c = 1/2 at both ends), the terminal term
        (k = Tp/Ts, weight p_i), then the exact input term (k = -1, entry i of
        w, weight Tz r); rows of zero weight are left out.
        """
        cfg: MPCConfig = self.config
        n = self._nb * self._spb
        rows = []
        for k in range(n + 1):
            c = 0.5 if k in (0, n) else 1.0
            rows += [(k, i, c * cfg.Ts * q) for i, q in enumerate(cfg.Q) if q > 0]
        rows += [(n, i, pw) for i, pw in enumerate(cfg.P) if pw > 0]
        rows += [(-1, _NU * j + i, cfg.Tz * rw) for j in range(self._nb) for i, rw in enumerate(cfg.R)]
        return rows

    def _residual_scales(self) -> np.ndarray:
        """sqrt of each weight of :meth:`_residual_rows`: res = scales * errors."""
        return np.array([np.sqrt(weight) for _, _, weight in self._residual_rows()])

    def _residual_errors(self, traj: list[ca.SX], ref: ca.SX, w: ca.SX) -> ca.SX:
        """The unweighted rows of res (:meth:`_residual_rows`): r_i - x_i(t + k Ts), or w_i."""
        return ca.vertcat(*[w[i] if k < 0 else ref[i] - traj[k][i] for k, i, _ in self._residual_rows()])

    def _solver_buffer(self) -> Any:
        """The solver's ``FunctionBuffer``, built with the solver at the first call.

        Its inputs and outputs are bound once to numpy arrays: a solve writes
        the state, reference and held blocks into _p and the warm start into
        _w0, evaluates, then reads _w and _f.
        """
        if self._buffer is not None:
            return self._buffer
        solver = self._build_solver(*self._problem)
        ins = {"x0": self._w0, "p": self._p, "lbx": self._lbx, "ubx": self._ubx}
        outs = {"x": self._w, "f": self._f}
        # Any: casadi's stubs give set_arg and set_res a byte size argument, which the binding takes from
        # the buffer itself (and refuses when given)
        buffer: Any
        buffer, self._eval = solver.buffer()
        for i, name in enumerate(solver.name_in()):
            arr = ins.get(name, np.zeros(solver.nnz_in(i)))
            self._keep.append(arr)
            buffer.set_arg(i, arr.data)  # arr.data: the memoryview of arr's buffer
        for i, name in enumerate(solver.name_out()):
            arr = outs.get(name, np.zeros(solver.nnz_out(i)))
            self._keep.append(arr)
            buffer.set_res(i, arr.data)
        self._solver = solver  # the buffer does not keep it alive
        self._buffer = buffer
        return buffer

    @property
    def codegen(self) -> str:
        """How sqpmethod's functions were obtained (:func:`quadctl.codegen.compiled`).

        ``"compiled"`` (the C compiler ran), ``"cached"`` (loaded from the
        cache), ``"interpreted: REASON"`` (CasADi's virtual machine: no
        compiler, or it failed); ``"not built yet"`` before the first solve,
        ``"not used (ipopt)"`` with ``solver = "ipopt"``.
        """
        return self._codegen

    def _build_solver(self, w: ca.SX, p: ca.SX, res: ca.SX, cost: ca.SX) -> ca.Function:
        """The nlpsol of the configured solver for min_w ||res(w; p)||^2 s.t. U_LB <= w <= U_UB."""
        cfg: MPCConfig = self.config
        # error_on_fail: an unsuccessful solve raises after writing its outputs, so the
        # status is read (stats(), ~9 us) only then.
        common: dict[str, Any] = {"print_time": False, "calc_lam_p": False, "error_on_fail": True}
        if cfg.solver == "ipopt":
            opts = {
                **common,
                "calc_f": True,  # J at the returned point, after the projection onto the bounds
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.tol": cfg.ipopt_tol,
                "ipopt.max_iter": 1000,
                "ipopt.honor_original_bounds": "yes",
            }
            self._codegen = "not used (ipopt)"
            return ca.nlpsol("mpc_ipopt", "ipopt", {"x": w, "p": p, "f": cost}, opts)
        nlp_fg, jac_fg, gauss_newton = self._sqp_functions(w, p, res, cost)
        opts = {
            **common,
            "no_nlp_grad": True,
            "qpsol": "qrqp",
            "qpsol_options": {
                "print_iter": False,
                "print_header": False,
                "print_info": False,
                "error_on_fail": False,
            },
            "hess_lag": gauss_newton,
            "jac_fg": jac_fg,
            "max_iter": cfg.sqp_max_iter,
            # CasADi's default stops at a minimum whose multipliers the last QP left
            # inaccurate (Search_Direction_Becomes_Too_Small after a step of 1e-14 N: 1 solve
            # in 1000 of the printed preset's Table 3 run); one more iteration corrects them.
            "min_step_size": 1e-16,
            "tol_du": cfg.sqp_tol,
            "tol_pr": cfg.sqp_tol,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
        }
        return ca.nlpsol("mpc_sqp", "sqpmethod", nlp_fg, opts)

    def _sqp_functions(
        self, w: ca.SX, p: ca.SX, res: ca.SX, cost: ca.SX
    ) -> tuple[ca.Function, ca.Function, ca.Function]:
        """sqpmethod's functions, compiled (:func:`quadctl.codegen.compiled`): J, (J, grad J), 2 J_res' J_res.

        The weights are entries of ``p``, so that a change of Q, R or P (a
        tuning run) reuses the compiled library; :attr:`codegen` says how
        the functions were obtained.
        """
        jac = ca.jacobian(res, w)
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", 0)
        none, no_jac = ca.SX(0, 1), ca.SX(0, w.numel())
        nlp_fg = ca.Function("mpc_nlp_fg", [w, p], [cost, none], ["x", "p"], ["f", "g"])
        jac_fg = ca.Function(
            "mpc_jac_fg", [w, p], [cost, ca.gradient(cost, w), none, no_jac],
            ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"],
        )
        gauss_newton = ca.Function(
            "mpc_hess_gn", [w, p, lam_f, lam_g], [ca.densify(2.0 * lam_f * (jac.T @ jac))],
            ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"],
        )
        # They are derived here from res alone: its serialisation keys the cache (12 ms
        # against 75 ms to generate their C source).
        fingerprint = ca.Function("mpc_res", [w, p], [res]).serialize()
        functions, self._codegen = compiled("quadctl_mpc", [nlp_fg, jac_fg, gauss_newton], fingerprint)
        return functions[0], functions[1], functions[2]

    def _shift_matrix(self, steps: int) -> np.ndarray:
        """(nb, nb) matrix mapping the previous blocks to the warm start after ``steps`` samples."""
        nb, spb = self._nb, self._spb
        s = np.zeros((nb, nb))
        for j in range(nb):
            for i in range(spb):
                s[j, min((steps + j * spb + i) // spb, nb - 1)] += 1.0 / spb
        return s

    # -- interface -------------------------------------------------------------------------

    @property
    def sample_time(self) -> float:
        """Ts (s): the controller is called every sample."""
        return self.config.Ts

    def reset(self, dt: float) -> None:
        """Forget the previous plan, the solver statistics and any failure.

        ``dt`` (s) must equal Ts, the period the warm-start shift assumes.
        """
        ts = self.config.Ts
        if not abs(dt - ts) <= _RATIO_TOL * ts:
            raise ConfigError(
                f"the MPC controller must be called every Ts = {ts:g} s, got a period of {dt!r} s"
            )
        self._plan[:] = 0.0
        self._p[self._hold_at] = 0.0
        self._calls = 0
        self.solves = 0
        self.failure = ""
        self._unconverged = 0
        self._worst = None

    def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """(U2, U3, U4) (N, N, N m): the first block of the plan, re-solved per ``receding``.

        NaN once :attr:`failure` is set (see ``unconverged`` in the module docstring).
        """
        if self._calls % self._every == 0 and not self.failure:
            self._solve(x, ref, t, None, None)
        self._calls += 1
        return self._nan.copy() if self.failure else self._plan[0].copy()

    def solve(
        self,
        x: np.ndarray,
        ref: np.ndarray,
        initial: np.ndarray | None = None,
        gyro_blocks: np.ndarray | None = None,
    ) -> np.ndarray:
        """Solve eq. (52) from state ``x`` (6,) for reference ``ref`` (>= 6,); the blocks (Tp/Tz, 3).

        The result becomes the plan. The warm start is the previous plan
        shifted by one solve period (Ts, or Tz with ``receding = "Tz"``), or
        zeros on the first solve after :meth:`reset`. The solver starts from
        ``initial`` (Tp/Tz, 3) if given, else from the warm start. With
        ``gyro_speed = "held"`` the rotor speed f(u) of eq. (19) is held per
        block at ``gyro_blocks`` (Tp/Tz, 3) if given, else at the warm start:
        ``initial`` changes where the solver starts, ``gyro_blocks`` the
        problem. The cost at the result is then :attr:`last_cost`. An
        unconverged solve is counted and handled per ``unconverged``; once
        :attr:`failure` is set the blocks are NaN.
        """
        return self._solve(x, ref, None, initial, gyro_blocks)

    def _solve(
        self,
        x: np.ndarray,
        ref: np.ndarray,
        t: float | None,
        initial: np.ndarray | None,
        gyro_blocks: np.ndarray | None,
    ) -> np.ndarray:
        """:meth:`solve`, recording ``t`` (s, None outside :meth:`command`) with an unconverged solve."""
        self._w0[:] = (self._shift @ self._plan).ravel() if self.solves else 0.0
        self._p[self._hold_at] = self._w0 if gyro_blocks is None else np.asarray(gyro_blocks, dtype=float).ravel()
        if initial is not None:
            self._w0[:] = np.asarray(initial, dtype=float).ravel()
        self._p[:_NX] = x
        self._p[_NX : 2 * _NX] = ref[:_NX]
        buffer = self._solver_buffer()
        try:
            self._eval()
        except RuntimeError:  # error_on_fail: the solver did not report success ...
            if buffer.stats().get("success", False):
                raise  # ... or something else went wrong
            self._unconverged_solve(t)
        self.solves += 1
        if self.failure:
            self._plan[:] = np.nan
        else:
            self._plan[:] = self._w.reshape(self._nb, _NU)
        return self._plan.copy()

    @property
    def gyro_blocks(self) -> np.ndarray:
        """(Tp/Tz, 3) inputs (N, N, N m) at which the last solve held f(u) of eq. (19); zeros after reset."""
        return self._p[self._hold_at].reshape(self._nb, _NU).copy()

    def _unconverged_solve(self, t: float | None) -> None:
        """Count an unconverged solve, keep the worst, project the iterate or fail per ``unconverged``."""
        stats = self._buffer.stats()
        self._unconverged += 1
        w = self._w
        finite = bool(np.all(np.isfinite(w)))
        np.clip(w, self._lbx, self._ubx, out=w)
        kkt = np.inf
        self._f[0] = np.nan
        if finite:
            cost, grad = (np.asarray(v).ravel() for v in self._check(w, self._p))
            self._f[0] = cost[0]
            finite = bool(np.isfinite(cost[0]))
            # First-order optimality error on the box: the step to the projected gradient point.
            kkt = float(np.max(np.abs(w - np.clip(w - grad, self._lbx, self._ubx))))
            kkt = kkt if finite and np.isfinite(kkt) else np.inf
        record = {
            "t": t,
            "status": str(stats.get("return_status", "")),
            "iterations": int(stats.get("iter_count", -1)),
            "cost": float(self._f[0]),
            "optimality_error": kkt,
        }
        if self._worst is None or kkt >= self._worst["optimality_error"]:
            self._worst = record
        if not finite or self.config.unconverged == "fail":
            at = "" if t is None else f" at t = {t:.4f} s"
            detail = "non-finite iterate or cost" if not finite else f"optimality error {kkt:.2e}"
            status, iterations = record["status"], record["iterations"]
            self.failure = f"MPC solve{at} did not converge: {status} after {iterations} iterations, {detail}"

    @property
    def last_cost(self) -> float:
        """J of eq. (52) at the last solution (-)."""
        return float(self._f[0])

    def last_stats(self) -> dict[str, Any]:
        """The CasADi solver statistics of the last solve (iterations, return status, timings)."""
        return self._solver_buffer().stats()

    def solver_stats(self) -> dict[str, Any]:
        """Counts since :meth:`reset`: ``solves``, ``unconverged`` and the ``worst`` unconverged solve.

        ``worst`` is None, or the unconverged solve of the largest first-order
        optimality error: ``t`` (s, the time passed to :meth:`command`; None
        for :meth:`solve`), the solver's return ``status``, its ``iterations``,
        the ``cost`` J of the applied (projected) iterate and its
        ``optimality_error`` max |w - clip(w - grad J(w), U_LB, U_UB)| (N, N m;
        0 at a minimum; inf where not finite: a non-finite iterate, or a kink
        of the exact f(u) with ``gyro_speed = "exact"``).
        """
        worst = None if self._worst is None else dict(self._worst)
        return {"solves": self.solves, "unconverged": self._unconverged, "worst": worst}

    def _hold(self, gyro_blocks: np.ndarray | None) -> np.ndarray:
        """The held blocks of f(u): ``gyro_blocks`` flattened, or those of the last solve."""
        if gyro_blocks is None:
            return self._p[self._hold_at].copy()
        return np.asarray(gyro_blocks, dtype=float).reshape(-1)

    def cost(
        self, x: np.ndarray, ref: np.ndarray, blocks: np.ndarray, gyro_blocks: np.ndarray | None = None
    ) -> float:
        """J of eq. (52) (-) from state ``x`` (6,), reference ``ref`` (>= 6,), input blocks (Tp/Tz, 3).

        ``gyro_blocks`` (Tp/Tz, 3): the inputs at which the held f(u) of eq.
        (19) is evaluated (``gyro_speed = "held"``); default those of the last
        solve (zeros before the first: f = 0).
        """
        w = np.asarray(blocks, dtype=float).reshape(-1)
        p = self._p.copy()
        p[:_NX] = np.asarray(x, float)
        p[_NX : 2 * _NX] = np.asarray(ref, float)[:_NX]
        p[self._hold_at] = self._hold(gyro_blocks)
        return float(self._cost(w, p))

    def predict(self, x: np.ndarray, blocks: np.ndarray, gyro_blocks: np.ndarray | None = None) -> np.ndarray:
        """The prediction model's states on the Ts grid, (Tp/Ts + 1, 6), from ``x`` with input blocks.

        ``gyro_blocks`` as in :meth:`cost`.
        """
        w = np.asarray(blocks, dtype=float).reshape(-1)
        return self._predict(np.asarray(x, float), w, self._hold(gyro_blocks)).full()


__all__ = ["MPC", "MPCConfig"]
