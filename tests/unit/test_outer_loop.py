"""The outer loop, eqs. (56)-(61): inversion forms, exact inverse, PID discretisation, kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from scipy import signal

from quadctl.config import from_dict
from quadctl.errors import ConfigError
from quadctl.model import translational_dynamics
from quadctl.outer_loop import (
    OuterLoop,
    OuterLoopConfig,
    inversion_nonsingular,
    inversion_printed,
    outer_step,
    velocity_pid,
)
from quadctl.params import builtin_vehicle

PRM = builtin_vehicle().model_params()
M, G = PRM.mass, PRM.gravity
AX_MIN = OuterLoopConfig().ax_min
GZ_MIN = OuterLoopConfig().gz_min

# Accelerations where the printed form is defined as printed: |a1| >= ax_min
# (the paper's bound) and g - a3 >= gz_min > 0.
a1_defined = st.floats(-40.0, 40.0).filter(lambda v: abs(v) >= AX_MIN)
a2_any = st.floats(-40.0, 40.0)
a3_reachable = st.floats(-40.0, G - GZ_MIN)


def forward_53_55(u: float, phi: float, theta: float) -> tuple[float, float, float]:
    """Eqs. (53)-(55) with psi = 0, written out independently of the package."""
    a1 = -(math.sin(0.0) * math.sin(phi) + math.cos(0.0) * math.sin(theta) * math.cos(phi)) * u / M
    a2 = -(math.sin(theta) * math.sin(0.0) * math.cos(phi) - math.sin(phi) * math.cos(0.0)) * u / M
    a3 = G - math.cos(theta) * math.cos(phi) * u / M
    return a1, a2, a3


def forward_model(u: float, phi: float, theta: float) -> tuple[float, float, float]:
    """Eqs. (9)-(11) of quadctl.model with drag zero, at rest, psi = 0."""
    prm = PRM._replace(lin_drag=0.0)
    return translational_dynamics(
        0.0, 0.0, 0.0, math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), 0.0, 1.0, u, prm
    )


def invert(form: str, a1: float, a2: float, a3: float) -> tuple[float, float, float]:
    if form == "printed":
        return inversion_printed(a1, a2, a3, M, G, AX_MIN, GZ_MIN)
    return inversion_nonsingular(a1, a2, a3, M, G, GZ_MIN)


# --- dynamics inversion, eqs. (57)-(61) ---------------------------------------------------------


@settings(max_examples=500, deadline=None)
@given(a1=a1_defined, a2=a2_any, a3=a3_reachable)
def test_printed_and_nonsingular_agree_where_printed_is_defined(a1: float, a2: float, a3: float) -> None:
    up, phip, thp = inversion_printed(a1, a2, a3, M, G, AX_MIN, GZ_MIN)
    un, phin, thn = inversion_nonsingular(a1, a2, a3, M, G, GZ_MIN)
    assert up == pytest.approx(un, rel=1e-12)
    # asin near +-1 (one component dominating) loses about sqrt(eps) in the angle, not in its sine
    assert thp == pytest.approx(thn, abs=1e-7)
    assert phip == pytest.approx(phin, abs=1e-7)
    assert math.sin(thp) == pytest.approx(math.sin(thn), rel=1e-12, abs=1e-15)
    assert math.sin(phip) == pytest.approx(math.sin(phin), rel=1e-12, abs=1e-15)


def test_forms_agree_on_a_grid_as_arrays() -> None:
    a1, a2, a3 = np.meshgrid(
        np.r_[-20.0:-0.001:25j, 0.001:20.0:25j], np.linspace(-20, 20, 21), np.linspace(-20, G - 0.01, 21)
    )
    up, phip, thp = inversion_printed(a1, a2, a3, M, G, AX_MIN, GZ_MIN)
    un, phin, thn = inversion_nonsingular(a1, a2, a3, M, G, GZ_MIN)
    np.testing.assert_allclose(up, un, rtol=1e-12)
    np.testing.assert_allclose(thp, thn, atol=1e-7)
    np.testing.assert_allclose(phip, phin, atol=1e-7)
    np.testing.assert_allclose(np.sin(thp), np.sin(thn), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.sin(phip), np.sin(phin), rtol=1e-12, atol=1e-15)


def test_printed_61_keeps_g_minus_a3_inside_beta() -> None:
    """a1^2 / beta^2 = a1^2 + (g - a3)^2, so (61) is the full thrust magnitude."""
    a1, a2, a3 = 1.5, -0.7, -2.0
    beta = -np.sign(a1) * (1 + ((G - a3) / a1) ** 2) ** -0.5
    assert a1**2 / beta**2 == pytest.approx(a1**2 + (G - a3) ** 2, rel=1e-14)
    u, _, _ = inversion_printed(a1, a2, a3, M, G, AX_MIN, GZ_MIN)
    assert u == pytest.approx(M * math.sqrt(a1**2 + a2**2 + (G - a3) ** 2), rel=1e-14)


@pytest.mark.parametrize("form", ["printed", "nonsingular"])
@settings(max_examples=300, deadline=None)
@given(a1=a1_defined, a2=a2_any, a3=a3_reachable)
def test_inversion_is_an_exact_inverse_of_53_55(form: str, a1: float, a2: float, a3: float) -> None:
    u, phi, theta = invert(form, a1, a2, a3)
    assert u > 0 and abs(theta) < math.pi / 2 and abs(phi) <= math.pi / 2
    scale = 1.0 + abs(a1) + abs(a2) + abs(a3)
    for forward in (forward_53_55, forward_model):
        got = forward(u, phi, theta)
        np.testing.assert_allclose(got, (a1, a2, a3), atol=1e-10 * scale)


@pytest.mark.parametrize("form", ["printed", "nonsingular"])
def test_unreachable_vertical_request_maps_to_nearest_reachable(form: str) -> None:
    """g - a3 below gz_min: a1 and a2 are kept, a3 becomes g - gz_min (thrust stays upward)."""
    a1, a2 = 0.8, -0.4
    for a3 in (G, G + 3.0, 50.0):
        u, phi, theta = invert(form, a1, a2, a3)
        np.testing.assert_allclose(forward_53_55(u, phi, theta), (a1, a2, G - GZ_MIN), atol=1e-9)


@pytest.mark.parametrize("form", ["printed", "nonsingular"])
@pytest.mark.parametrize(
    "acc",
    [(0.0, 0.0, G), (-0.0, 0.0, G), (0.0, 0.0, 0.0), (0.0, 5.0, G), (0.0, 1e6, -1e6), (1e-12, 0.0, G + 1.0),
     (1e6, 1e6, 1e6), (0.0, -40.0, G)],
)
def test_degenerate_inputs_stay_finite(form: str, acc: tuple[float, float, float]) -> None:
    u, phi, theta = invert(form, *acc)
    assert np.isfinite([u, phi, theta]).all()
    assert u > 0
    assert abs(theta) <= math.pi / 2 and abs(phi) <= math.pi / 2


def test_printed_bound_on_a1_keeps_its_sign() -> None:
    """|a1| below ax_min is raised to ax_min with its sign; a1 = 0 counts as positive (theta <= 0)."""
    _, _, th_pos = inversion_printed(1e-9, 0.0, 0.0, M, G, AX_MIN, GZ_MIN)
    _, _, th_zero = inversion_printed(0.0, 0.0, 0.0, M, G, AX_MIN, GZ_MIN)
    _, _, th_neg = inversion_printed(-1e-9, 0.0, 0.0, M, G, AX_MIN, GZ_MIN)
    assert th_pos == th_zero == pytest.approx(-math.atan2(AX_MIN, G), rel=1e-12)
    assert th_neg == pytest.approx(math.atan2(AX_MIN, G), rel=1e-12)


def test_inversions_compile_and_match_python() -> None:
    @njit
    def both(a1, a2, a3):  # noqa: ANN001, ANN202
        printed = inversion_printed(a1, a2, a3, M, G, AX_MIN, GZ_MIN)
        return printed, inversion_nonsingular(a1, a2, a3, M, G, GZ_MIN)

    for acc in [(1.0, -2.0, -3.0), (0.0, 0.0, G), (-4.0, 0.5, 12.0)]:
        (cp, cn) = both(*acc)
        np.testing.assert_allclose(cp, invert("printed", *acc), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(cn, invert("nonsingular", *acc), rtol=1e-14, atol=1e-15)


# --- velocity PIDs, eq. (56), and their discretisation -----------------------------------------


def pid_sequence(config: OuterLoopConfig, dt: float, errors: np.ndarray) -> np.ndarray:
    """Reference accelerations (n, 3) of velocity_pid for a sequence of errors (n, 3)."""
    loop = OuterLoop(PRM, config)
    loop.reset(dt)
    return np.array([velocity_pid(*e, loop.kernel_params, loop.state) for e in errors])


E = np.array([0.3, -0.2, -0.5])


def test_proportional_step() -> None:
    cfg = OuterLoopConfig(kp=(8.0, 3.0, 1.5), ki=(0.0,) * 3, kd=(0.0,) * 3)
    a = pid_sequence(cfg, 0.01, np.tile(E, (50, 1)))
    np.testing.assert_allclose(a, np.tile(np.array(cfg.kp) * E, (50, 1)), rtol=1e-15)


def test_integral_ramp() -> None:
    dt = 0.01
    cfg = OuterLoopConfig(kp=(0.0,) * 3, ki=(8.5, 2.0, 1.0), kd=(0.0,) * 3)
    a = pid_sequence(cfg, dt, np.tile(E, (200, 1)))
    t = dt * np.arange(200)[:, None]
    np.testing.assert_allclose(a, np.array(cfg.ki) * E * t, rtol=1e-12, atol=1e-15)


def test_derivative_filter_is_the_sampled_continuous_first_order_response() -> None:
    """Constant error E from t = 0: Kd N s/(s + N) gives Kd N E exp(-N t), sampled exactly."""
    dt = 0.002
    cfg = OuterLoopConfig(
        kp=(0.0,) * 3, ki=(0.0,) * 3, kd=(0.01, 0.02, 0.05), filter_coeff=(100.0, 30.0, 250.0)
    )
    a = pid_sequence(cfg, dt, np.tile(E, (300, 1)))
    t = dt * np.arange(300)[:, None]
    kd, n = np.array(cfg.kd), np.array(cfg.filter_coeff)
    np.testing.assert_allclose(a, kd * n * E * np.exp(-n * t), rtol=1e-12, atol=1e-15)


def test_derivative_filter_matches_zoh_discretisation_for_any_held_input() -> None:
    """For a piecewise-constant error the update is the exact (ZOH) discretisation of Kd N s/(s+N)."""
    dt, kd, n = 0.01, 0.01, 100.0
    rng = np.random.default_rng(0)
    e = rng.normal(size=400)
    cfg = OuterLoopConfig(kp=(0.0,) * 3, ki=(0.0,) * 3, kd=(kd,) * 3, filter_coeff=(n,) * 3)
    a = pid_sequence(cfg, dt, np.column_stack((e, 2 * e, -e)))
    # Kd N s/(s + N) = Kd N - Kd N^2/(s + N): x' = -N x + N e, y = -Kd N x + Kd N e
    ss = tuple(np.array([[v]]) for v in (-n, n, -kd * n, kd * n))
    ad, bd, cd, dd, _ = signal.cont2discrete(ss, dt, method="zoh")
    _, y, _ = signal.dlsim((ad, bd, cd, dd, dt), e)
    np.testing.assert_allclose(a[:, 0], y[:, 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a[:, 1], 2 * y[:, 0], rtol=1e-10, atol=1e-12)


def test_derivative_filter_stable_for_large_n_dt() -> None:
    """N dt = 5: forward Euler would diverge; the exact update decays."""
    cfg = OuterLoopConfig(kp=(0.0,) * 3, ki=(0.0,) * 3, kd=(0.01,) * 3, filter_coeff=(100.0,) * 3)
    a = pid_sequence(cfg, 0.05, np.tile(E, (40, 1)))
    assert np.all(np.abs(a[1:]) <= np.abs(a[:-1]))
    np.testing.assert_allclose(a[-1], 0.0, atol=1e-12)


def test_full_pid_through_the_compiled_step() -> None:
    """Constant error: out recovered through (53)-(55) is Kp E + Ki E t + Kd N E exp(-N t)."""
    dt, steps = 0.01, 60
    cfg = OuterLoopConfig()
    loop = OuterLoop(PRM, cfg)
    loop.reset(dt)
    v = np.array([0.1, 0.4, 0.2])
    x12 = np.zeros(12)
    x12[3:6] = v
    t = dt * np.arange(steps)
    kp, ki, kd, n = (np.array(getattr(cfg, k)) for k in ("kp", "ki", "kd", "filter_coeff"))
    for tk in t:
        out = loop.command(tk, x12, v + E)
        assert out[3] == 0.0  # psi_ref, eq. (60)
        expected = kp * E + ki * E * tk + kd * n * E * np.exp(-n * tk)
        np.testing.assert_allclose(forward_53_55(*out[:3]), expected, rtol=1e-10, atol=1e-12)


# --- compiled step and the OuterLoop wrapper ----------------------------------------------------


def test_hover_gives_mg_and_level_attitude() -> None:
    for inversion in ("nonsingular", "printed"):
        loop = OuterLoop(PRM, OuterLoopConfig(inversion=inversion))
        loop.reset(0.01)
        out = loop.command(0.0, np.zeros(12), np.zeros(3))
        assert out[0] == pytest.approx(M * G, rel=1e-6 if inversion == "printed" else 1e-15)
        np.testing.assert_allclose(out[1:], 0.0, atol=2e-4)


def test_step_forms_agree_in_closed_loop_signals() -> None:
    loops = [OuterLoop(PRM, OuterLoopConfig(inversion=k)) for k in ("nonsingular", "printed")]
    for loop in loops:
        loop.reset(0.01)
    rng = np.random.default_rng(1)
    for k in range(100):
        x12 = rng.normal(scale=0.5, size=12)
        vref = np.array([1.0, 0.5, -1.0])
        a, b = (loop.command(0.01 * k, x12, vref) for loop in loops)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


@njit
def _run(p, state, x12, vrefs, outs):  # noqa: ANN001, ANN202
    for k in range(vrefs.shape[0]):
        outer_step(k * p.dt, x12, vrefs[k], p, state, outs[k])


def test_step_runs_inside_a_numba_loop_like_command() -> None:
    dt = 0.01
    t = dt * np.arange(200)
    vrefs = np.column_stack((-np.sin(t), np.cos(t), -np.ones_like(t)))
    x12 = np.zeros(12)
    x12[3:6] = (0.2, -0.1, 0.3)
    a = OuterLoop(PRM)
    a.reset(dt)
    outs = np.empty((t.size, 4))
    _run(a.kernel_params, a.state, x12, vrefs, outs)
    b = OuterLoop(PRM)
    b.reset(dt)
    expected = np.array([b.command(tk, x12, vr) for tk, vr in zip(t, vrefs, strict=True)])
    np.testing.assert_array_equal(outs, expected)
    np.testing.assert_array_equal(a.state, b.state)


def test_reset_clears_state() -> None:
    loop = OuterLoop(PRM)
    loop.reset(0.01)
    first = loop.command(0.0, np.zeros(12), E)
    loop.command(0.01, np.zeros(12), E)
    assert np.any(loop.state != 0)
    loop.reset(0.01)
    np.testing.assert_array_equal(loop.state, 0.0)
    np.testing.assert_array_equal(loop.command(0.0, np.zeros(12), E), first)


def test_kernel_params_follow_config_and_vehicle() -> None:
    loop = OuterLoop(PRM, OuterLoopConfig(kp=(1.0, 2.0, 3.0), filter_coeff=(50.0, 100.0, 200.0)))
    loop.reset(0.02)
    p = loop.kernel_params
    assert (p.mass, p.gravity, p.dt) == (M, G, 0.02)
    assert p.kp == (1.0, 2.0, 3.0) and p.printed is False
    np.testing.assert_allclose(p.alpha, 1 - np.exp(-np.array([50.0, 100.0, 200.0]) * 0.02))


def test_defaults_are_table_1() -> None:
    c = OuterLoopConfig()
    assert c.kp == (8.0,) * 3 and c.ki == (8.5,) * 3 and c.kd == (0.01,) * 3
    assert c.filter_coeff == (100.0,) * 3 and c.inversion == "nonsingular"


@pytest.mark.parametrize(
    ("raw", "field"),
    [
        ({"inversion": "exact"}, "outer.inversion"),
        ({"kp": [8, 8]}, "outer.kp"),
        ({"ki": [8.5, -1, 8.5]}, "outer.ki[1]"),
        ({"filter_coeff": [0, 100, 100]}, "outer.filter_coeff[0]"),
        ({"ax_min": 0.0}, "outer.ax_min"),
        ({"gz_min": "1"}, "outer.gz_min"),
        ({"gains": 1}, "outer.gains"),
    ],
)
def test_config_validation_names_the_field(raw: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        from_dict(OuterLoopConfig, raw, where="outer")


def test_config_from_dict_accepts_lists() -> None:
    c = from_dict(OuterLoopConfig, {"kp": [1, 2, 3], "inversion": "printed"}, where="outer")
    assert c.kp == (1.0, 2.0, 3.0) and c.inversion == "printed"


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf"), True])
def test_reset_rejects_bad_period(dt: float) -> None:
    with pytest.raises(ConfigError, match="dt"):
        OuterLoop(PRM).reset(dt)


def test_command_before_reset_raises() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        OuterLoop(PRM).command(0.0, np.zeros(12), np.zeros(3))
