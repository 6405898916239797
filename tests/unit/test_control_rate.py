"""Each compiled attitude law at its own control rate: ``sample_time`` in its config, sample and hold.

The simulators call a law every ``sample_time`` (a multiple of the step dt), hold its command in between and
reset it with that period; these tests check the hold, the period the laws discretise with, the sampled closed
loop against an independent discrete-time model, the refusals, that 0 is the default bit for bit, the period
the compute time is reported against, and the discrete-time analysis.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from quadctl.cli import main
from quadctl.config import tunable_fields
from quadctl.controllers import controller_class, make_controller
from quadctl.controllers.base import AttitudeController, KernelController
from quadctl.controllers.lqr import LQR
from quadctl.errors import ConfigError
from quadctl.linearisation import jacobian
from quadctl.sim.attitude import paper_initial_state, simulate_attitude
from quadctl.study import load_study

STUDY = load_study("corrected")
PRM = STUDY.vehicle.model_params(STUDY.config.gyro)
SAT = STUDY.vehicle.saturation
DT = 1e-3
#: The compiled built-in laws that have a ``sample_time`` field.
LAWS = ("pid", "lqr", "fl", "smc", "geometric", "indi", "px4", "se3")


def _lqr_gain(ctrl: AttitudeController) -> np.ndarray:
    assert isinstance(ctrl, LQR)
    return np.asarray(ctrl.gain)


def _law(name: str, sample_time: float | None = None, **changes: object) -> AttitudeController:
    """The corrected preset's ``name``, with ``sample_time`` (None: the default config) and other changes."""
    base = make_controller(name, PRM, STUDY.controller_config(name), SAT).config
    if sample_time is not None:
        changes["sample_time"] = sample_time
    return make_controller(name, PRM, dataclasses.replace(base, **changes), SAT)


@pytest.mark.parametrize("name", LAWS)
def test_the_field_is_declared_in_seconds_with_default_0_and_is_not_tunable(name: str) -> None:
    cls = controller_class(name).Config
    field = {f.name: f for f in dataclasses.fields(cls)}["sample_time"]
    assert field.default == 0.0 and field.metadata["unit"] == "s" and field.metadata["min"] == 0.0
    assert "every simulation step" in field.metadata["doc"]
    assert "sample_time" not in tunable_fields(cls)
    assert _law(name).sample_time is None and _law(name, 0.0).sample_time is None
    assert _law(name, 0.01).sample_time == 0.01
    for bad in (-1e-3, math.inf, math.nan):
        with pytest.raises(ConfigError, match=rf"{name}\.sample_time: expected a finite number >= 0 \(s\)"):
            dataclasses.replace(_law(name).config, sample_time=bad)


def test_a_config_without_the_field_runs_every_step() -> None:
    """A kernel law whose config has no ``sample_time`` (a plugin's) has no sample time."""

    class Plain(KernelController):
        name = "plain"

        def _kernel_params(self, dt: float) -> None:  # noqa: ARG002
            return None

    ctrl = Plain(PRM)
    assert ctrl.sample_time is None and ctrl.sample_time_setting() == ""


def test_a_pid_at_10_ms_on_a_1_ms_plant_holds_its_command_over_blocks_of_10_steps() -> None:
    """The logged commands are constant over each block [10 j, 10 j + 10) and change only at the call instants
    10 j (in every block of the first 0.5 s, while the PID is still moving)."""
    run = simulate_attitude(_law("pid", 0.01), PRM, SAT, paper_initial_state(), 0.5, DT)
    assert run.status == "ok" and run.controller_period == pytest.approx(0.01, rel=1e-12)
    u = run.u_cmd[:-1]  # the last sample repeats the one before (no call)
    k = np.arange(len(u))
    assert np.array_equal(u, u[10 * (k // 10)])  # held: each row equals its block's first row
    changes = np.flatnonzero(np.any(u[1:] != u[:-1], axis=1)) + 1
    assert np.array_equal(changes, np.arange(10, len(u), 10))  # a change at every call instant, and only there
    assert not np.array_equal(u, simulate_attitude(_law("pid"), PRM, SAT, paper_initial_state(), 0.5, DT).u_cmd[:-1])


@pytest.mark.parametrize("name", LAWS)
def test_every_law_is_reset_with_its_call_period(name: str) -> None:
    """The commands the simulator logs at the call instants are those of the law reset to its sample time and
    called with the logged states there (bit for bit); for a law that discretises (PID, INDI, PX4), reset to the
    simulation step instead they are not, so the replay tells the two periods apart."""
    ts, n = 0.005, 300
    x0 = 0.3 * paper_initial_state()
    run = simulate_attitude(_law(name, ts), PRM, SAT, x0, n * DT, DT)
    calls = np.arange(0, min(len(run.t) - 1, n), 5)

    def replay(period: float) -> np.ndarray:
        ctrl = _law(name, ts)
        ctrl.reset(period)
        return np.array([ctrl.command(run.t[k], run.x[k], np.zeros(9)) for k in calls])

    assert np.array_equal(replay(ts), run.u_cmd[calls])
    if name in ("pid", "indi", "px4"):
        assert np.max(np.abs(replay(DT) - run.u_cmd[calls])) > 1e-3


def _discrete_plant(ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma): the hover linearisation of the attitude model with a zero-order hold at ts (scipy)."""
    a, b = jacobian(PRM, attitude=True)
    phi, gamma, *_ = scipy.signal.cont2discrete((a, b, np.eye(6), np.zeros((6, 3))), ts, method="zoh")
    return phi, gamma


#: The initial perturbation (rad, rad/s), of scale eps = 1e-4: the model's nonlinear terms (products of angles
#: and rates, the gyroscopic term's f(u) times a rate) are O(eps^2), so the flight leaves the linear loop by
#: O(eps^2) while any error of the linear model (a wrong hold, period or gain) moves it by O(eps).
X0_SMALL = 1e-4 * np.array([1.0, -0.7, 0.5, 0.3, 0.2, -0.4])
#: The tolerance on the largest deviation from the linear loop, relative to the largest state reached: the
#: O(eps^2) terms measured 1e-3 relative at eps = 1e-4 for the LQR (whose rates peak at 50 times the initial
#: angles: (50 eps)^2 / (50 eps) ~ 5e-3 is the scale) and 2e-5 for the geometric law. RK4's own error on the
#: held-input plant (fastest open-loop mode the drag, 29 1/s: (0.029)^5 / 120 per 1 ms step) is far below.
REL_TOL = 2e-3


def _deviation(ctrl: AttitudeController, ts: float, closed: np.ndarray, calls: int, scale: float = 1.0
               ) -> tuple[float, float]:
    """(max |x_sim - x_lin| at the calls, max |x_lin|) from ``scale * X0_SMALL``: the flight at the calls against
    the linear loop ``closed`` (its first 6 states the attitude's, the law's own states zero at the start)."""
    x0 = scale * X0_SMALL
    run = simulate_attitude(ctrl, PRM, SAT, x0, calls * ts, DT)
    assert run.status == "ok"
    sim = run.x[:: round(ts / DT)][: calls + 1]
    out = [np.concatenate([x0, np.zeros(closed.shape[0] - 6)])]
    for _ in range(calls):
        out.append(closed @ out[-1])
    lin = np.array(out)[:, :6]
    return float(np.max(np.abs(sim - lin))), float(np.max(np.abs(lin)))


def _check_sampled_loop(make: object, ts: float, right: np.ndarray, wrong: np.ndarray, calls: int = 60) -> None:
    """The flight follows ``right`` to :data:`REL_TOL` with a deviation quadratic in the perturbation (eps / 10
    divides it by 100 +- 30 %: no linear-order mismatch), and not ``wrong``."""
    dev, peak = _deviation(make(), ts, right, calls)  # type: ignore[operator]
    assert dev <= REL_TOL * peak, (dev, peak)
    dev_small, _ = _deviation(make(), ts, right, calls, 0.1)  # type: ignore[operator]
    assert 70.0 <= dev / dev_small <= 130.0, (dev, dev_small)
    dev_wrong, _ = _deviation(make(), ts, wrong, calls)  # type: ignore[operator]
    assert dev_wrong > 10 * REL_TOL * peak, (dev_wrong, peak)


@pytest.mark.parametrize("name", ["lqr", "geometric"])
def test_the_sampled_static_laws_fly_the_discrete_closed_loop(name: str) -> None:
    """At Ts = 10 ms the states at the call instants are x_{k+1} = (Phi - Gamma K) x_k, with (Phi, Gamma) the
    hover linearisation held over Ts (scipy's cont2discrete) and K the law's gain: LQR's designed K
    (u = -K x), the geometric law's K = [diag(k_R / L, k_R / L, k_R) | diag(k_Omega / L, k_Omega / L, k_Omega)]
    at hover (Lee et al. 2010). The same K closed every 1 ms is not the flight."""
    ts = 0.01
    ctrl = _law(name, ts)
    if name == "lqr":
        k = _lqr_gain(ctrl)
    else:
        c, scale = ctrl.config, np.array([PRM.arm_length, PRM.arm_length, 1.0])
        k = np.hstack([np.diag(np.asarray(c.k_R) / scale), np.diag(np.asarray(c.k_Omega) / scale)])
    phi, gamma = _discrete_plant(ts)
    assert np.max(np.abs(np.linalg.eigvals(phi - gamma @ k))) < 1.0  # a stable loop: the check is not vacuous
    phi1, gamma1 = _discrete_plant(DT)
    _check_sampled_loop(lambda: _law(name, ts), ts, phi - gamma @ k, np.linalg.matrix_power(phi1 - gamma1 @ k, 10))


def test_the_sampled_pid_flies_the_discrete_closed_loop_of_its_integrator_and_filter_at_ts() -> None:
    """The PID at Ts = 10 ms with its discrete states written out here (integral I_{k+1} = I_k + Ts e_k, filter
    z_{k+1} = a z_k + (1 - a) e_k with a = exp(-N Ts), u = Kp e + Ki I + Kd N (e - z), e = -angle; both from
    zero, Simulink's default): the flight's states at the calls are the augmented linear loop's. The same PID
    discretised at the 1 ms step but held over 10 ms is not."""
    ts = 0.01
    c = _law("pid", ts).config
    phi, gamma = _discrete_plant(ts)

    def closed_loop(period: float) -> np.ndarray:
        alpha = math.exp(-c.filter_coeff * period)
        kp, ki, kdn = (np.diag(np.asarray(v, dtype=float)) for v in (c.kp, c.ki, np.asarray(c.kd) * c.filter_coeff))
        sel = np.hstack([np.eye(3), np.zeros((3, 3))])  # the angles: e = -sel x
        u_x, u_i, u_z = -(kp + kdn) @ sel, ki, -kdn  # u = -(Kp + Kd N) sel x + Ki I - Kd N z
        top = np.hstack([phi + gamma @ u_x, gamma @ u_i, gamma @ u_z])
        integ = np.hstack([-period * sel, np.eye(3), np.zeros((3, 3))])
        filt = np.hstack([-(1.0 - alpha) * sel, np.zeros((3, 3)), alpha * np.eye(3)])
        return np.vstack([top, integ, filt])

    _check_sampled_loop(lambda: _law("pid", ts), ts, closed_loop(ts), closed_loop(DT))


@pytest.mark.parametrize("name", LAWS)
@pytest.mark.parametrize(("ts", "what"), [(0.0015, "not a multiple of"), (0.0005, "smaller than")])
def test_a_sample_time_that_is_no_multiple_of_the_step_is_one_error_naming_it(name: str, ts: float,
                                                                               what: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{name}\.sample_time = {ts:g} s is {what} the simulation step "
                       r"dt = 0\.001 s; allowed: 0 \(every step\) or a multiple of dt"):
        simulate_attitude(_law(name, ts), PRM, SAT, paper_initial_state(), 0.1, DT)


@pytest.mark.parametrize("command", [["attitude"], ["track", "--trajectory", "helix"]])
def test_the_commands_refuse_it_with_one_line_and_exit_2(command: list[str], tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "rate.toml"
    config.write_text("[controllers.lqr]\nsample_time = 0.0025\n", encoding="utf-8")
    capsys.readouterr()
    assert main([*command, "--controller", "lqr", "--config", str(config), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lqr.sample_time = 0.0025 s is not a multiple of the simulation step" in err[0], err


@pytest.mark.parametrize("name", LAWS)
def test_sample_time_0_or_dt_flies_bit_identical_to_the_default(name: str) -> None:
    x0 = 0.5 * paper_initial_state()
    default = simulate_attitude(_law(name), PRM, SAT, x0, 0.3, DT)
    for ts in (0.0, DT):
        run = simulate_attitude(_law(name, ts), PRM, SAT, x0, 0.3, DT)
        assert np.array_equal(run.x, default.x) and np.array_equal(run.u_cmd, default.u_cmd), ts
        assert run.controller_period == default.controller_period == DT


def test_the_compute_time_is_reported_against_the_configured_period(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """quadctl attitude --json with pid.sample_time = 0.01: the period is 10 ms, the replay makes one call per
    period (20 over 0.2 s), and the share of the period is the time per call over 10 ms."""
    config = tmp_path / "rate.toml"
    config.write_text("[controllers.pid]\nsample_time = 0.01\n", encoding="utf-8")
    capsys.readouterr()
    assert main(["attitude", "--controller", "pid", "--config", str(config), "--duration", "0.2", "--json",
                 "--quiet"]) == 0
    stats = json.loads(capsys.readouterr().out)["compute_time_ms"]
    assert stats["period_ms"] == pytest.approx(10.0, rel=1e-12)
    assert stats["replayed_calls"] == 20
    assert stats["share_of_period"] == pytest.approx(stats["replayed_ms_per_call"] / 10.0, rel=1e-9)


# --------------------------------------------------------------------------- the analysis in discrete time
def test_the_sampled_lqr_is_analysed_in_discrete_time_with_the_poles_of_phi_minus_gamma_k() -> None:
    from quadctl.analysis import analyse

    ts = 0.01
    ctrl = _law("lqr", ts)
    res = analyse(ctrl, "corrected", "v", DT)
    phi, gamma = _discrete_plant(ts)
    want = np.sort_complex(np.linalg.eigvals(phi - gamma @ _lqr_gain(ctrl)))
    got = np.sort_complex(np.exp(res.poles * ts))  # the reported s = ln(z) / Ts
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    assert res.sample_time == ts and res.stable and all(loop.hold_phase_deg is None for loop in res.axes)
    assert max(loop.omega.max() for loop in res.axes) <= math.pi / ts * (1 + 1e-12)  # up to the Nyquist frequency


def test_the_sampled_margins_are_those_of_the_loops_frequency_response() -> None:
    """The roll loop of the LQR at 10 ms built here (ZOH plant, gain K, the other two axes closed): its phase at
    the unit-gain crossing, on a fine grid of exp(j w Ts), is the reported phase margin (to 0.05 deg)."""
    from quadctl.analysis import analyse

    ts = 0.01
    ctrl = _law("lqr", ts)
    roll = analyse(ctrl).axes[0]
    phi, gamma = _discrete_plant(ts)
    k = _lqr_gain(ctrl)
    # broken at U2: the other inputs closed, u2 injected; L = K_0 (zI - Phi + Gamma_{12} K_{12})^-1 Gamma_0
    closed = phi - gamma[:, 1:] @ k[1:]
    w = np.logspace(-1, math.log10(math.pi / ts), 20000)[:-1]
    loop = np.array([k[0] @ np.linalg.solve(np.exp(1j * wi * ts) * np.eye(6) - closed, gamma[:, 0]) for wi in w])
    i = int(np.flatnonzero(np.diff(np.sign(np.abs(loop) - 1.0)))[0])
    assert roll.gain_crossover == pytest.approx(w[i], rel=1e-3)
    assert roll.phase_margin == pytest.approx(180.0 + math.degrees(np.angle(loop[i])), abs=0.05)


def test_the_sampled_gain_margin_is_the_gain_that_destabilises_the_discrete_loop() -> None:
    """The LQR at 10 ms: scaling its roll (and, apart, its yaw) gain row by k, the discrete closed loop
    Phi - Gamma K_k built here loses stability at k = the reported gain margin. With the hold, a loop of
    relative degree one crosses -180 deg at the Nyquist frequency itself (z = -1), where the margin is."""
    from quadctl.analysis import analyse

    ts = 0.01
    ctrl = _law("lqr", ts)
    res = analyse(ctrl)
    phi, gamma = _discrete_plant(ts)
    k = _lqr_gain(ctrl)

    def stable(row: int, factor: float) -> bool:
        scaled = k.copy()
        scaled[row] *= factor
        return bool(np.max(np.abs(np.linalg.eigvals(phi - gamma @ scaled))) < 1.0)

    for row in (0, 2):
        low, high = 1.0, 100.0
        assert stable(row, low) and not stable(row, high)
        for _ in range(60):
            mid = math.sqrt(low * high)
            low, high = (mid, high) if stable(row, mid) else (low, mid)
        margin_db = 20.0 * math.log10(low)
        assert res.axes[row].gain_margin_db == pytest.approx(margin_db, abs=1e-6), row
        assert res.axes[row].phase_crossover == pytest.approx(math.pi / ts)


def test_the_pids_discrete_law_is_its_own_step_at_ts() -> None:
    """The PID's continuous law held over Ts (zero-order hold) is the linearisation of its compiled step reset to
    Ts: it discretises its integrator and filter at its period exactly so."""
    from quadctl.analysis import _pid_law, sampled_matrices, zero_order_hold

    ts = 0.01
    ctrl = _law("pid", ts)
    held, step = zero_order_hold(_pid_law(ctrl), ts), sampled_matrices(ctrl, ts)
    assert held.a.shape == step.a.shape == (6, 6)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(step.a)), np.sort(np.linalg.eigvals(held.a)), atol=1e-9)
    for w in np.logspace(-1, math.log10(math.pi / ts), 9):  # the same C (zI - A)^-1 B + D, states ordered apart
        z = np.exp(1j * w * ts)
        g_held, g_step = (m.c @ np.linalg.solve(z * np.eye(6) - m.a, m.b) + m.d for m in (held, step))
        assert np.max(np.abs(g_step - g_held)) <= 1e-6 * np.max(np.abs(g_held)), w


@pytest.mark.parametrize("name", ["indi", "px4", "geometric"])
def test_the_other_compiled_laws_are_analysed_sampled(name: str) -> None:
    """INDI's finite difference has no continuous equivalent but a discrete one: at 5 ms it is analysed; PX4's
    cascade and the geometric law too."""
    from quadctl.analysis import analyse

    res = analyse(_law(name, 0.005), "corrected", "v", DT)
    assert res.sample_time == 0.005 and res.stable and np.all(np.isfinite(res.poles))


def test_analyze_with_a_sample_time_prints_the_sampled_loop_and_refuses_a_bad_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "rate.toml"
    config.write_text("[controllers.pid]\nsample_time = 0.01\n", encoding="utf-8")
    capsys.readouterr()
    assert main(["analyze", "--controller", "pid", "--config", str(config), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sample_time"] == 0.01 and d["stable"] is True and "zero-order hold at Ts = 0.01 s" in d["plant"]
    config.write_text("[controllers.pid]\nsample_time = 0.0015\n", encoding="utf-8")
    assert main(["analyze", "--controller", "pid", "--config", str(config)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pid.sample_time = 0.0015 s is not a multiple" in err[0], err
