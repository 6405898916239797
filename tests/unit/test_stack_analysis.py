"""The linear analysis of a whole control stack at hover (quadctl.analysis.analyse_stack) against linear closed
loops built here by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadctl.analysis import STACK_AXES, LoopAnalysis, analyse, analyse_stack, linear_stack
from quadctl.cli import main
from quadctl.controllers import make_controller
from quadctl.controllers.base import AttitudeController
from quadctl.errors import ConfigError
from quadctl.linearisation import jacobian
from quadctl.outer_loop import OuterLoopConfig, outer_loop_for
from quadctl.params import ModelParams
from quadctl.stacks.se3 import command as se3_command
from quadctl.study import load_study
from quadctl.trajectories import FLAT_COLUMNS

DT = 1e-3


def _built(name: str, **gains: object) -> tuple[AttitudeController, ModelParams]:
    study = load_study("corrected")
    prm = study.vehicle.model_params(study.config.gyro)
    return make_controller(name, prm, {**study.controller_config(name), **gains}, study.vehicle.saturation), prm


def _relative(got: np.ndarray, want: np.ndarray) -> float:
    """The largest difference of two sets of poles, matched one to one (the assignment of least total
    distance: sorting mixes up near-equal repeated poles), relative to the largest pole."""
    from scipy.optimize import linear_sum_assignment

    assert got.shape == want.shape, (got, want)
    distance = np.abs(got[:, None] - want[None, :])
    rows, cols = linear_sum_assignment(distance)
    return float(distance[rows, cols].max() / np.abs(want).max())


def _se3_by_hand(ctrl: AttitudeController, prm: ModelParams) -> np.ndarray:
    """du/dx (4, 12) of the SE(3) stack at hover, derived from Lee's law in the model's frames (stacks/se3.py).

    With x_d = 0, psi_d = 0: A = -k_x e_x - k_v e_v - m g e_3, and R e_3 = (theta, -phi, 1) to first order, so
    f = -A . R e_3 = m g + k_x,z Z + k_v,z Z'. b_3d = -A / |A| = (eps_x, eps_y, 1) with eps = (k_x e_x + k_v e_v)
    / (m g) horizontally; R_d e_3 = (theta_d, -phi_d, 1) gives theta_d = eps_x, phi_d = -eps_y, and psi_d = 0
    (b_1d = (1, 0, -eps_x)). Omega_d = 0 (no reference jerk), e_R = the angle error (phi - phi_d, theta -
    theta_d, psi), e_Omega = Omega, the J(...) and gyroscopic terms second order: M = -k_R e_R - k_Omega Omega,
    and U2, U3, U4 = M_x / L, M_y / L, M_z.
    """
    c = ctrl.config
    kx, kv, kr, kw = (np.asarray(v, dtype=float) for v in (c.k_x, c.k_v, c.k_R, c.k_Omega))
    mg, arm = prm.mass * prm.gravity, prm.arm_length
    j = np.zeros((4, 12))
    j[0, 2], j[0, 5] = kx[2], kv[2]
    j[1, 6], j[1, 9] = -kr[0] / arm, -kw[0] / arm  # roll: -k_R (phi - phi_d) / L, phi_d = -(k_x Y + k_v Y') / mg
    j[1, 1], j[1, 4] = -kr[0] * kx[1] / (mg * arm), -kr[0] * kv[1] / (mg * arm)
    j[2, 7], j[2, 10] = -kr[1] / arm, -kw[1] / arm  # pitch: theta_d = (k_x X + k_v X') / mg
    j[2, 0], j[2, 3] = kr[1] * kx[0] / (mg * arm), kr[1] * kv[0] / (mg * arm)
    j[3, 8], j[3, 11] = -kr[2], -kw[2]
    return j


def _paper_stack_by_hand(ctrl: AttitudeController, prm: ModelParams, oc: OuterLoopConfig) -> np.ndarray:
    """The closed loop (18, 18) on (x, integrals, filter states) of the paper's outer loop (eqs. 56-61) around
    LQR, linearised here: a = K_p e + K_i I + K_d N (e - f), I' = e, f' = N (e - f), e = -v; the nonsingular
    inversion at a = 0 gives U1 = m g - m a3, theta_ref = -a1 / g, phi_ref = a2 / g, psi_ref = 0 (unit gain
    from a to the accelerations through the hover Jacobian: X'' = -g theta, Y'' = g phi, Z'' = -U1 / m); LQR
    u = K (ref - x_att)."""
    kp, ki, kd, n = (np.asarray(v, dtype=float) for v in (oc.kp, oc.ki, oc.kd, oc.filter_coeff))
    a, b = jacobian(prm)
    closed = np.zeros((18, 18))
    closed[:12, :12] = a
    acc = np.zeros((3, 18))  # the reference accelerations as rows over the state
    for i in range(3):
        acc[i, 3 + i] = -(kp[i] + kd[i] * n[i])
        acc[i, 12 + i] = ki[i]
        acc[i, 15 + i] = -kd[i] * n[i]
        closed[12 + i, 3 + i] = -1.0
        closed[15 + i, 3 + i], closed[15 + i, 15 + i] = -n[i], -n[i]
    ref = np.zeros((6, 18))
    ref[0], ref[1] = acc[1] / prm.gravity, -acc[0] / prm.gravity
    att = np.zeros((6, 18))
    att[:, 6:12] = np.eye(6)
    u = np.vstack([-prm.mass * acc[2], np.asarray(ctrl.gain) @ (ref - att)])  # type: ignore[attr-defined]
    closed[:12] += b @ u
    return closed


def _without_positions(poles: np.ndarray) -> np.ndarray:
    """The poles of a hand-built loop but the three exact zeros of the unread positions."""
    order = np.argsort(np.abs(poles))
    assert np.all(np.abs(poles[order[:3]]) < 1e-9), poles[order[:3]]
    return poles[order[3:]]


# -- (a) the SE(3) stack ------------------------------------------------------------------------------------


def test_the_se3_stacks_poles_are_those_of_the_law_linearised_by_hand() -> None:
    ctrl, prm = _built("se3")
    res = analyse_stack(ctrl, outer_loop_for(ctrl, prm), dt=DT)
    a, b = jacobian(prm)
    want = np.linalg.eigvals(a + b @ _se3_by_hand(ctrl, prm))
    assert _relative(res.poles, want) <= 1e-6  # measured 1.7e-11
    assert res.stable and res.stack == "se3" and res.unregulated == () and res.poles.size == 12
    assert tuple(loop.axis for loop in res.axes) == STACK_AXES


def test_the_se3_stack_flown_is_the_static_command_of_eq_16() -> None:
    """The law analysed (the flight loop's se3_reference then the SO(3) step) is, at hover, the central
    differences of se3_command (f, M) with the moments as inputs (M_x / L, M_y / L, M_z)."""
    ctrl, prm = _built("se3")
    loop = outer_loop_for(ctrl, prm)
    stack = linear_stack(ctrl, loop, DT)
    assert stack.law.a.size == 0 and stack.states == ()
    scale = np.array([1.0, prm.arm_length, prm.arm_length, 1.0])
    ref, h = np.zeros(len(FLAT_COLUMNS)), 1e-6
    jac = np.column_stack([(se3_command(h * e, ref, loop.kernel_params) - se3_command(-h * e, ref, loop.kernel_params))
                           / (2 * h) for e in np.eye(12)]) / scale[:, None]
    assert np.abs(-stack.law.d - jac).max() <= 1e-6 * np.abs(jac).max()


# -- (b) the paper's stack ----------------------------------------------------------------------------------


def test_the_paper_stack_with_lqr_is_the_loop_built_by_hand() -> None:
    ctrl, prm = _built("lqr")
    oc = load_study("corrected").outer_loop
    res = analyse_stack(ctrl, outer_loop_for(ctrl, prm, oc), dt=DT)
    want = _without_positions(np.linalg.eigvals(_paper_stack_by_hand(ctrl, prm, oc)))
    assert _relative(res.poles, want) <= 1e-6  # measured 2.6e-12
    assert res.stable and res.stack == "outer_loop" and res.unregulated == ("X", "Y", "Z")


@pytest.mark.parametrize("name", ["lqr", "pid", "fl", "px4"])
def test_without_the_outer_loop_the_stack_has_the_attitude_analysis_poles(name: str) -> None:
    """The block of the stack's closed loop on the attitude states and the attitude law's states (the outer
    loop's states and its path to the reference removed) has the poles of ``analyse`` (FL's analytic law on its
    design model; its previous command, which acts on nothing at hover, dropped from the stack)."""
    ctrl, prm = _built(name)
    stack = linear_stack(ctrl, outer_loop_for(ctrl, prm, load_study("corrected").outer_loop), DT)
    rows = [*range(6, 12), *(12 + j for j, s in enumerate(stack.states) if s.startswith(f"{name}["))]
    block = stack.closed_loop()[np.ix_(rows, rows)]
    assert _relative(np.linalg.eigvals(block), analyse(ctrl).poles) <= 1e-6


def test_the_outer_loops_poles_are_those_of_its_velocity_pid() -> None:
    """Per axis the outer loop closes its PID C(s) = K_p + K_i / s + K_d N s / (s + N) around 1 / (s + c)
    (c = K_d^L / m, the drag), the inversion giving unit gain: vertically exactly (U1 acts directly), the roots
    of s (s + c)(s + N) + (K_p s + K_i)(s + N) + K_d N s^2 (s^2 + K_p s + K_i when drag and K_d are
    neglected); horizontally through the attitude loop's T(s) = theta / theta_ref, to first order in its lag
    tau = -T'(0) the roots of (1 + K_d - K_p tau) s^2 + (c + K_p - K_i tau) s + K_i: the slow one to second
    order in tau s, the fast one only roughly (K_p tau = 0.24 with LQR's 30 ms lag)."""
    ctrl, prm = _built("lqr")
    oc = load_study("corrected").outer_loop
    res = analyse_stack(ctrl, outer_loop_for(ctrl, prm, oc), dt=DT)
    assert res.stable
    kp, ki, kd, n = oc.kp[2], oc.ki[2], oc.kd[2], oc.filter_coeff[2]
    c = prm.lin_drag / prm.mass
    cubic = np.roots(np.polyadd(np.polymul([1.0, c, 0.0], [1.0, n]),
                                np.polyadd(np.polymul([kp, ki], [1.0, n]), [kd * n, 0.0, 0.0])))
    poles = res.poles
    for root in cubic:  # measured 1e-12
        assert np.min(np.abs(poles - root)) <= 1e-6 * abs(root), (root, poles)
    assert np.allclose(np.sort(cubic.real)[1:], np.sort(np.roots([1.0, kp, ki]).real), rtol=0.05)
    a, b = jacobian(prm, attitude=True)
    k = np.asarray(ctrl.gain)
    closed, into = a - b @ k, b @ k[:, 1]  # theta_ref enters the pitch angle's error
    assert float(-np.linalg.solve(closed, into)[1]) == pytest.approx(1.0)  # T(0) = -C A^-1 B = 1
    tau = float(np.linalg.solve(closed, np.linalg.solve(closed, into))[1])  # -T'(0) = C A^-2 B
    assert 0.02 < tau < 0.04  # measured 30.3 ms
    slow, fast = sorted(np.roots([1.0 + kd - kp * tau, c + kp - ki * tau, ki]).real, reverse=True)
    horizontal = [p for p in poles if abs(p.imag) < 1e-9 and np.min(np.abs(cubic - p)) > 1e-6 * abs(p)]
    nearest = [horizontal[int(np.argmin(np.abs(np.asarray(horizontal) - r)))] for r in (slow, fast)]
    assert abs(nearest[0] - slow) <= 2e-3 * abs(slow)  # measured 5e-5
    assert abs(nearest[1] - fast) <= 0.1 * abs(fast)  # measured 8 %: -9.98 for -9.21
    assert sum(abs(p - nearest[0]) < 1e-9 * abs(slow) for p in poles) == 2  # X and Y


# -- (c) unstable stacks ------------------------------------------------------------------------------------


def test_an_se3_stack_with_a_weak_attitude_gain_is_reported_unstable() -> None:
    ctrl, prm = _built("se3", k_R=[0.01, 0.01, 1.0])
    res = analyse_stack(ctrl, outer_loop_for(ctrl, prm), dt=DT)
    a, b = jacobian(prm)
    want = np.linalg.eigvals(a + b @ _se3_by_hand(ctrl, prm))
    assert _relative(res.poles, want) <= 1e-6
    assert np.max(want.real) > 0.1 and not res.stable  # measured +0.17 1/s
    assert "NOT asymptotically stable" in res.format()


def test_a_paper_stack_with_a_destabilising_velocity_integral_gain_is_reported_unstable() -> None:
    ctrl, prm = _built("lqr")
    oc = OuterLoopConfig(ki=(1000.0, 1000.0, 8.5))
    res = analyse_stack(ctrl, outer_loop_for(ctrl, prm, oc), dt=DT)
    want = _without_positions(np.linalg.eigvals(_paper_stack_by_hand(ctrl, prm, oc)))
    assert _relative(res.poles, want) <= 1e-6
    assert np.max(want.real) > 1.0 and not res.stable  # measured +7.0 1/s


# -- the command line and the files -------------------------------------------------------------------------


def test_analyze_stack_prints_json_and_refuses_a_python_only_law(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "--controller", "lqr", "--stack", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["stack"] == "outer_loop" and d["stable"] is True and list(d["axes"]) == list(STACK_AXES)
    assert d["unregulated"] == ["X", "Y", "Z"] and len(d["poles"]) == 15  # 9 plant states, 6 outer-loop states
    assert main(["analyze", "--controller", "mpc", "--stack"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'mpc' cannot be linearised" in err[0] and "Python-only law" in err[0], err


def test_a_stack_with_a_sampled_attitude_law_is_refused_naming_its_setting() -> None:
    ctrl, prm = _built("pid", sample_time=0.01)
    with pytest.raises(ConfigError, match=r"multirate .* pid\.sample_time = 0"):
        analyse_stack(ctrl, outer_loop_for(ctrl, prm), dt=DT)


def test_a_stack_analysis_reads_back_from_its_json() -> None:
    ctrl, prm = _built("se3")
    res = analyse_stack(ctrl, outer_loop_for(ctrl, prm), "corrected", "rinaldi2023", DT)
    back = LoopAnalysis.from_json(json.loads(json.dumps(res.to_json(curves=True))))
    assert back.stack == "se3" and tuple(loop.axis for loop in back.axes) == STACK_AXES
    np.testing.assert_allclose(back.poles, res.poles)
    assert back.format() == res.format()
