"""The simulated delay margin of LQR and PID at hover, for a small perturbation, against the linear one from each
loop's phase margin and crossover (issue 24; docs/margins.md, "Linear and simulated delay margins").

The study is the shipped example, examples/margins_delay.toml: the vehicle holds the origin (``trajectory =
"hover"``) against a body moment of 1 mN m about each axis from t = 0, in 20 s flights at dt = 0.5 ms, and a
flight fails when its attitude error RMS over the last 10 s exceeds 0.05 deg, so that a growing oscillation fails
and a decaying one passes long before either meets the envelope. The linear margins are computed here from the
hover Jacobian (quadctl.linearisation) and each controller's law with python-control, independently of
quadctl.analysis; the loop sampled at dt, with the delay as a line of D steps, gives the first unstable D, the
boundary the simulated search should find up to its criterion's detection lag.

Measured (about 10 s with the engine compiled, 30-40 s more the first time): LQR 7.75 ms in [7.5, 8.0] against
PM / omega_c = 7.78 ms (yaw; sampled loop unstable from 8.0 ms), PID 100.25 ms in [100.0, 100.5] against 99.41 ms
(yaw; sampled loop unstable from 97.0 ms); with the envelope as the only criterion 45.25 ms and 213.25 ms.
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.linalg import expm

from quadctl.controllers import make_controller
from quadctl.files import read_toml
from quadctl.linearisation import jacobian
from quadctl.margins.config import Margins, load_margins, margins_from_dict
from quadctl.margins.runner import MarginsReport, run_margins
from quadctl.trajectories import resolve_trajectory

pytestmark = pytest.mark.integration

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "margins_delay.toml"
AXES = ("roll", "pitch", "yaw")
#: The agreement issue 24 asks for, of the simulated margin with the linear PM / omega_c.
AGREEMENT = 0.15


@pytest.fixture(autouse=True)
def _one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QUADCTL_THREADS", "1")  # the machine is shared: one engine thread


def _axis_models(margins: Margins, controller: str) -> tuple[Any, list[tuple[np.ndarray, np.ndarray]]]:
    """The controller as the flights build it, and per axis the hover plant (angle, rate) <- its input: (a, b),
    2 x 2 and 2 x 1, after checking that the axes decouple at hover (no entry of A or B couples two axes)."""
    c = margins.campaign
    ctrl = make_controller(controller, c.design, c.controllers[controller], c.vehicle.saturation)
    a, b = jacobian(c.design, attitude=True)
    models = []
    for i in range(3):
        own = [i, 3 + i]
        others = [j for j in range(6) if j not in own]
        assert np.allclose(a[np.ix_(own, others)], 0.0) and np.allclose(a[np.ix_(others, own)], 0.0)
        assert np.allclose(np.delete(b[own], i, axis=1), 0.0)
        models.append((a[np.ix_(own, own)], b[own][:, [i]]))
    return ctrl, models


def _law(ctrl: Any, controller: str, i: int) -> tuple[list[float], list[float]]:
    """Axis i's law u = C(s) e on its angle error, as a transfer function (numerator, denominator in s); the LQR's
    static gain on (angle, rate) as a PD, checked to act on that axis's states only."""
    if controller == "lqr":
        k = np.asarray(ctrl.gain, dtype=float)
        own = [i, 3 + i]
        assert np.allclose(np.delete(k[i], own), 0.0, atol=1e-9 * np.abs(k[i]).max())
        return [k[i, 3 + i], k[i, i]], [1.0]  # u = -K x = (k_angle + k_rate s) e, e = -angle
    cfg = ctrl.config
    assert controller == "pid" and cfg.derivative == "filtered_error"
    kp, ki, kd, n = cfg.kp[i], cfg.ki[i], cfg.kd[i], cfg.filter_coeff
    # kp + ki / s + kd n s / (s + n) = ((kp + kd n) s^2 + (kp n + ki) s + ki n) / (s (s + n))
    return [kp + kd * n, kp * n + ki, ki * n], [1.0, n, 0.0]


def linear_margins(margins: Margins, controller: str) -> dict[str, float]:
    """PM / omega_c (s) of each axis's loop at hover, broken at its plant input, by python-control: the smallest
    over every gain crossover of the loop (returnall)."""
    ct = pytest.importorskip("control")
    ctrl, models = _axis_models(margins, controller)
    out = {}
    for i, (a, b) in enumerate(models):
        plant = ct.ss2tf(ct.ss(a, b, [[1.0, 0.0]], [[0.0]]))  # angle <- input
        num, den = _law(ctrl, controller, i)
        loop = ct.tf(num, den) * plant
        _gm, pm, _sm, _wpc, wgc, _wms = ct.stability_margins(loop, returnall=True)
        pm, wgc = np.atleast_1d(pm), np.atleast_1d(wgc)
        keep = np.isfinite(pm) & np.isfinite(wgc) & (wgc > 0)
        assert keep.any(), (controller, AXES[i])
        out[AXES[i]] = float(min(math.radians(p) / w for p, w in zip(pm[keep], wgc[keep], strict=True)))
    return out


def sampled_radius(margins: Margins, controller: str, axis: int) -> Any:
    """radius(d, gain): the spectral radius of axis ``axis``'s loop as the simulators fly it, with the command of
    step k applied at step k + d, times ``gain`` (:func:`sampled_boundary`)."""
    dt = margins.settings.dt
    ctrl, models = _axis_models(margins, controller)
    a, b = models[axis]
    block = np.zeros((3, 3))
    block[:2, :2], block[:2, 2:] = a, b
    e = expm(block * dt)
    ad, bd = e[:2, :2], e[:2, 2]
    if controller == "lqr":
        k = np.asarray(ctrl.gain, dtype=float)[axis]
        nc, ac, bc, cc, dc = 0, np.zeros((0, 0)), np.zeros((0, 2)), np.zeros(0), -k[[axis, 3 + axis]]
    else:
        cfg = ctrl.config
        kp, ki, kd, n = cfg.kp[axis], cfg.ki[axis], cfg.kd[axis], cfg.filter_coeff
        alpha = math.exp(-n * dt)
        # states (I, z), e = -angle: I' = I + dt e, z' = alpha z + (1 - alpha) e, u = kp e + ki I + kd n (e - z)
        nc, ac = 2, np.diag([1.0, alpha])
        bc = np.array([[-dt, 0.0], [-(1.0 - alpha), 0.0]])
        cc, dc = np.array([ki, -kd * n]), np.array([-(kp + kd * n), 0.0])

    def radius(d: int, gain: float = 1.0) -> float:
        size = 2 + nc + d
        m = np.zeros((size, size))
        command = np.zeros(size)  # u_k as a row of the state (x, xc, u_{k-1} .. u_{k-d})
        command[:2], command[2:2 + nc] = dc, cc
        applied = command if d == 0 else np.eye(size)[2 + nc + d - 1]
        m[:2, :2] = ad
        m[:2] += gain * np.outer(bd, applied)
        m[2:2 + nc, 2:2 + nc], m[2:2 + nc, :2] = ac, bc
        if d:
            m[2 + nc] = command
            for j in range(1, d):
                m[2 + nc + j, 2 + nc + j - 1] = 1.0
        return float(np.abs(np.linalg.eigvals(m)).max())

    return radius


def sampled_boundary(margins: Margins, controller: str, axis: int, most: int) -> int:
    """The fewest steps D of delay that make axis ``axis``'s loop unstable as the simulators fly it: the plant with
    a zero-order hold at dt, the law discretised as the controller's step (the PID's forward-Euler integrator and
    its filter z_{k+1} = alpha z_k + (1 - alpha) e_k, D_k = kd N (e_k - z_k)), the command of step k applied at
    step k + D; the D, found by bisection, whose spectral radius exceeds 1 while D - 1's does not."""
    radius = sampled_radius(margins, controller, axis)
    stable, unstable = 0, most  # bisection: stable at 0, unstable at ``most``
    assert radius(stable) < 1.0 < radius(unstable), (controller, most)
    while unstable - stable > 1:
        mid = (stable + unstable) // 2
        stable, unstable = (mid, unstable) if radius(mid) < 1.0 else (stable, mid)
    return unstable


def _run(margins: Margins, out: Path) -> MarginsReport:
    return run_margins(margins, out, workers=1, stream=io.StringIO())


@pytest.mark.slow
def test_the_hover_delay_margins_of_lqr_and_pid_are_their_linear_ones(tmp_path: Path) -> None:
    """Within 15 % of the smallest axis's PM / omega_c, on a bracket one step of dt wide; not within 15 % of another
    axis's (the comparison can fail), and far from it with the envelope as the only criterion (the helix's gap).

    What is derivable is asserted too. The linear margins computed here are quadctl.analysis's (the margins file's
    ``linear_delay_margins``). The sampled loop with a delay line is stable below D* steps and unstable from D* on;
    every level below D* passes (a decaying oscillation stays under the bound) and the first failing level lies
    within 5 % of D* dt: the criterion's detection lag, a growing oscillation needing time to pass the bound
    (LQR's grows at 5.6 1/s one step past D*, failing at once; PID's by about 0.03 1/s per ms of delay,
    caught 3.5 ms past it in 20 s flights). The PID's PM / omega_c lies above D* dt by more than the hold
    dt / 2: its derivative filter, discretised, has (1 + N dt / 2) times the continuous gain
    (docs/margins.md)."""
    margins = load_margins(EXAMPLE)
    dt = margins.settings.dt
    report = _run(margins, tmp_path / "out")
    simulated = {}
    for controller in ("lqr", "pid"):
        lin = linear_margins(margins, controller)
        axis = min(lin, key=lambda k: lin[k])
        assert axis == "yaw", lin  # at hover the yaw loop sets both margins
        linear = lin[axis]
        reported = report.linear[controller]
        assert reported.axis == axis and reported.delay_margin_s == pytest.approx(linear, rel=1e-4)
        r = report.result(controller, "delay")
        lo, hi = r.interval
        assert r.outcome.status == "bracketed" and r.margin is not None and lo is not None and hi is not None
        assert hi - lo == pytest.approx(dt), (lo, hi)  # the bracket is one step of the delay's grid
        assert abs(r.margin - linear) <= AGREEMENT * linear, (controller, r.margin, linear)
        for other in ("roll", "pitch"):  # the comparison can fail: another axis's margin is not the simulated one
            assert abs(r.margin - lin[other]) > AGREEMENT * lin[other], (controller, other, r.margin, lin[other])
        boundary = sampled_boundary(margins, controller, AXES.index(axis), int(round(1.2 * linear / dt)))
        assert lo >= (boundary - 1) * dt - 1e-12, (controller, lo, boundary)  # no stable sampled loop fails
        assert hi <= 1.05 * boundary * dt, (controller, hi, boundary)  # a growing one is caught within 5 %
        assert reported.sampled_s is not None and (boundary - 1) * dt <= reported.sampled_s <= boundary * dt
        simulated[controller] = r.margin
    # LQR's static law: its sampled margin is PM / omega_c less the hold; the PID's filter costs more
    assert report.linear["lqr"].sampled_s == pytest.approx(report.linear["lqr"].with_hold_s, rel=1e-3)
    pid = report.linear["pid"]
    assert pid.sampled_s is not None and pid.with_hold_s - pid.sampled_s > 3.0 * dt
    # with the envelope as the only criterion the saturated oscillation flies on: margins far above the linear
    raw = read_toml(EXAMPLE, "margins file")
    del raw["success"]
    raw["axis"][0]["range"] = [0.0, 0.3]  # PID's envelope margin lies beyond the example's range
    envelope = _run(margins_from_dict(raw, EXAMPLE), tmp_path / "envelope")
    for controller, factor in (("lqr", 4.0), ("pid", 1.5)):
        r = envelope.result(controller, "delay")
        assert r.outcome.status == "bracketed" and r.margin is not None
        assert r.margin > factor * simulated[controller], (controller, r.margin, simulated[controller])


def test_the_whole_stacks_margins_at_hover_are_its_sampled_axis_loops() -> None:
    """quadctl.margins.linear.stack_margins linearises LQR's whole stack (outer loop included) at hover, sampled at
    dt, with all four inputs delayed or scaled together. At hover the outer loop is slow beside the attitude loop,
    so its margins are the smallest axis loop's, computed here apart (one axis, its hold, its delay line): the
    delay the last D before the first unstable one (to the step), the gain the first unstable factor (to 1e-3,
    found here by bisection on the axis loops)."""
    from quadctl.margins.linear import stack_margins

    margins = load_margins(EXAMPLE)
    dt = margins.settings.dt
    stable, gain, delay = stack_margins(margins, "lqr")
    boundary = sampled_boundary(margins, "lqr", AXES.index("yaw"), 40)
    assert stable and delay == pytest.approx((boundary - 1) * dt, abs=1e-12), (delay, boundary)
    firsts = []
    for axis in range(3):
        radius = sampled_radius(margins, "lqr", axis)
        lo, hi = 1.0, 2.0
        while radius(0, hi) < 1.0:
            lo, hi = hi, 2.0 * hi
        while hi - lo > 1e-6 * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if radius(0, mid) >= 1.0 else (mid, hi)
        firsts.append(hi)
    assert gain == pytest.approx(min(firsts), rel=1e-3), (gain, firsts)


def test_the_example_hovers_and_a_sampled_law_keeps_its_hold() -> None:
    """The example is the one docs/margins.md shows; its flights hold the origin (``trajectory = "hover"``: zero
    velocity over the whole flight, named so in the study's identity); a law analysed in discrete time
    (``sample_time = dt``) has the hold in its phase margin already, so its ``with_hold_s`` is its margin, not
    that less dt / 2, and is the continuous law's ``sampled_s``."""
    from quadctl.margins.linear import linear_delay_margin

    doc = (EXAMPLE.parents[1] / "docs" / "margins.md").read_text(encoding="utf-8")
    assert EXAMPLE.read_text(encoding="utf-8") in re.findall(r"```toml\n(.*?)```", doc, re.S)
    margins = load_margins(EXAMPLE)
    spec = margins.spec("pid", margins.axes[0], 3, 0)
    trajectory = resolve_trajectory(spec.trajectory)
    assert trajectory.name == "hover"
    t = np.linspace(0.0, margins.settings.duration, 11)
    assert np.array_equal(trajectory.velocity(t), np.zeros((11, 3)))
    assert np.array_equal(trajectory.position(t), np.zeros((11, 3)))
    assert margins.identity()["campaign"]["trajectory"] == "hover" and spec.disturbances.delay == pytest.approx(0.0015)
    raw = read_toml(EXAMPLE, "margins file")
    raw["margins"]["controllers"] = ["lqr"]
    continuous = linear_delay_margin(margins_from_dict(raw, EXAMPLE), "lqr")
    raw["controllers"] = {"lqr": {"sample_time": raw["margins"]["dt"]}}
    sampled = linear_delay_margin(margins_from_dict(raw, EXAMPLE), "lqr")
    assert sampled.with_hold_s == sampled.delay_margin_s == sampled.sampled_s
    assert continuous.sampled_s == pytest.approx(sampled.delay_margin_s, rel=1e-9)
    assert continuous.with_hold_s == pytest.approx(continuous.delay_margin_s - raw["margins"]["dt"] / 2.0)

