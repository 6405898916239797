"""Trajectories, eqs. (62)-(64), user trajectories and CSV files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quadctl.config import from_dict
from quadctl.errors import ConfigError
from quadctl.trajectories import (
    TRAJECTORIES,
    AscentHelix,
    ComplexAscentHelix,
    PiecewiseLinearVelocity,
    SplinePosition,
    Trajectory,
    from_callable,
    from_csv,
    resolve_trajectory,
)

T = np.linspace(0.0, 20.0, 2001)


def finite_difference(traj: Trajectory, t: np.ndarray, h: float = 1e-5) -> np.ndarray:
    return (traj.position(t + h) - traj.position(t - h)) / (2 * h)


# --- eqs. (62)-(64) -----------------------------------------------------------------------------


def test_defaults_are_table_1() -> None:
    for cls in (AscentHelix, ComplexAscentHelix):
        h = cls()
        assert (h.fx, h.fy, h.climb_rate, h.start) == (1.0, 1.0, -1.0, (0.0, 0.0, 0.0))


@pytest.mark.parametrize(("fx", "fy", "a"), [(1.0, 1.0, -1.0), (1.3, 0.7, -0.4)])
def test_helix_velocity_is_eqs_62_64(fx: float, fy: float, a: float) -> None:
    v = AscentHelix(fx=fx, fy=fy, climb_rate=a).velocity(T)
    assert v.shape == (T.size, 3)
    np.testing.assert_allclose(v[:, 0], -fx * np.sin(fx * T), atol=1e-15)
    np.testing.assert_allclose(v[:, 1], fy * np.cos(fy * T), atol=1e-15)
    np.testing.assert_array_equal(v[:, 2], a)


@pytest.mark.parametrize(("fx", "fy", "a"), [(1.0, 1.0, -1.0), (1.3, 0.7, -0.4)])
def test_complex_helix_velocity_is_eqs_62_64_as_printed(fx: float, fy: float, a: float) -> None:
    v = ComplexAscentHelix(fx=fx, fy=fy, climb_rate=a).velocity(T)
    x_printed = -fx * np.sin(fx * T) - 2 * fx * np.sin(fx * T) * np.cos(fx * T)
    y_printed = fy * np.cos(fy * T) + 2 * fy * np.cos(fy * T) * np.sin(fy * T)
    np.testing.assert_allclose(v[:, 0], x_printed, atol=1e-14)
    np.testing.assert_allclose(v[:, 1], y_printed, atol=1e-14)
    np.testing.assert_array_equal(v[:, 2], a)


@pytest.mark.parametrize(
    "traj",
    [
        AscentHelix(),
        AscentHelix(fx=1.3, fy=0.7, climb_rate=-0.4, start=(1.0, -2.0, -3.0)),
        ComplexAscentHelix(),
        ComplexAscentHelix(fx=0.6, fy=2.1, climb_rate=0.3, start=(0.5, 0.0, -1.0)),
    ],
)
def test_helix_position_is_the_integral_of_velocity(traj: Trajectory) -> None:
    np.testing.assert_allclose(traj.position(0.0)[0], traj.start, atol=1e-15)
    np.testing.assert_allclose(finite_difference(traj, T), traj.velocity(T), atol=1e-8)
    # and the closed form equals the generic numerical integral of the base class
    np.testing.assert_allclose(Trajectory.position(traj, T[::50]), traj.position(T[::50]), atol=1e-11)


def test_helix_is_a_circle_of_unit_radius() -> None:
    p = AscentHelix().position(T)
    np.testing.assert_allclose(np.hypot(p[:, 0] + 1.0, p[:, 1]), 1.0, atol=1e-14)
    np.testing.assert_allclose(p[:, 2], -T, atol=1e-14)


def test_scalar_time_gives_one_row() -> None:
    assert AscentHelix().velocity(0.5).shape == (1, 3)
    assert AscentHelix().position(0.5).shape == (1, 3)
    with pytest.raises(ValueError, match="1-D"):
        AscentHelix().velocity(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        AscentHelix().position([0.0, np.nan])


def test_helix_parameters_from_dict() -> None:
    h = from_dict(AscentHelix, {"fx": 2, "start": [1, 2, 3]}, where="trajectory")
    assert h.fx == 2.0 and h.start == (1.0, 2.0, 3.0)
    with pytest.raises(ConfigError, match="trajectory.fy"):
        from_dict(AscentHelix, {"fy": 0.0}, where="trajectory")


# --- user trajectories --------------------------------------------------------------------------


def expected_cos_sin(t: np.ndarray) -> np.ndarray:
    """Position of v = (cos t, sin t, -1) from the origin."""
    return np.column_stack((np.sin(t), 1 - np.cos(t), -t))


def test_from_callable_vectorized() -> None:
    traj = from_callable(lambda t: (np.cos(t), np.sin(t), -1.0), "arc")
    t = np.array([3.0, 0.0, -1.0, math.pi / 2, 3.0, 7.25])  # unsorted, repeated, negative
    assert traj.name == "arc"
    np.testing.assert_allclose(traj.velocity(t), np.column_stack((np.cos(t), np.sin(t), -np.ones_like(t))))
    np.testing.assert_allclose(traj.position(t), expected_cos_sin(t), atol=1e-12)


def test_from_callable_scalar_function_and_start() -> None:
    def fn(t: float) -> tuple[float, float, float]:
        return math.cos(t), math.sin(t), -1.0

    traj = from_callable(fn, "arc", start=(1.0, 2.0, 3.0), vectorized=False)
    t = np.linspace(0, 4, 9)
    np.testing.assert_allclose(traj.position(t), expected_cos_sin(t) + (1.0, 2.0, 3.0), atol=1e-12)


@pytest.mark.parametrize(
    "bad",
    [lambda t: (t, t), lambda t: 1.0, lambda t: ("a", "b", "c"), lambda t: (t, t, np.array([1.0, 2.0]))],
)
def test_from_callable_bad_return_raises(bad: object) -> None:
    with pytest.raises(ConfigError, match=r"'bad'.*\(vx, vy, vz\)"):
        from_callable(bad, "bad").velocity(np.linspace(0, 1, 5))  # type: ignore[arg-type]


def test_from_callable_non_finite_raises() -> None:
    traj = from_callable(lambda t: (np.where(t > 0.5, 0.0, np.nan), 0 * t, 0 * t), "log")
    with pytest.raises(ConfigError, match="'log'.*not finite at t = 0"):
        traj.velocity(np.array([1.0, 0.0]))


def test_user_subclass_gets_a_numerical_position() -> None:
    class Ramp(Trajectory):
        name = "ramp"

        def velocity(self, t: float | np.ndarray) -> np.ndarray:
            t = np.atleast_1d(np.asarray(t, float))
            return np.column_stack((t, t**2, np.exp(-t)))

    t = np.linspace(0, 3, 7)
    expected = np.column_stack((t**2 / 2, t**3 / 3, 1 - np.exp(-t)))
    np.testing.assert_allclose(Ramp().position(t), expected, atol=1e-13)


# --- CSV files ----------------------------------------------------------------------------------


def write(tmp_path: Path, text: str, name: str = "traj.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_csv_velocity_form(tmp_path: Path) -> None:
    path = write(tmp_path, " t , vx, vy ,vz\n0,0,1,-1\n1,2,1,-1\n\n3,2,-1,-0.5\n")
    traj = from_csv(path)
    assert isinstance(traj, PiecewiseLinearVelocity) and traj.name == "traj"
    np.testing.assert_array_equal(traj.velocity([0.0, 1.0, 3.0]), [[0, 1, -1], [2, 1, -1], [2, -1, -0.5]])
    np.testing.assert_allclose(traj.velocity([0.5, 2.0]), [[1, 1, -1], [2, 0, -0.75]])
    # exact integral of the piecewise-linear velocity: trapezoids at the samples, quadratic between
    np.testing.assert_allclose(traj.position([0.0, 0.5, 1.0, 3.0]), [[0, 0, 0], [0.25, 0.5, -0.5], [1, 1, -1],
                                                                      [5, 1, -2.5]], atol=1e-15)
    t = np.linspace(0.01, 2.99, 300)
    np.testing.assert_allclose(finite_difference(traj, t[np.abs(t - 1.0) > 1e-3], 1e-6),
                               traj.velocity(t[np.abs(t - 1.0) > 1e-3]), atol=1e-8)


def test_csv_columns_in_any_order(tmp_path: Path) -> None:
    a = from_csv(write(tmp_path, "t,vx,vy,vz\n0,1,2,3\n1,4,5,6\n", "a.csv"))
    b = from_csv(write(tmp_path, "vz,t,vy,vx\n3,0,2,1\n6,1,5,4\n", "b.csv"))
    np.testing.assert_array_equal(a.velocity([0.0, 0.3, 1.0]), b.velocity([0.0, 0.3, 1.0]))


def test_csv_position_form(tmp_path: Path) -> None:
    t = np.linspace(0.0, 4.0, 9)
    p = np.column_stack((t**3 - 2 * t, 0.5 * t**2, -t))  # cubics: the not-a-knot spline is exact
    body = "\n".join(",".join(repr(float(v)) for v in row) for row in np.column_stack((t, p)))
    traj = from_csv(write(tmp_path, "t,x,y,z\n" + body + "\n"), name="cubic")
    assert isinstance(traj, SplinePosition) and traj.name == "cubic"
    np.testing.assert_allclose(traj.position(t), p, atol=1e-12)
    np.testing.assert_allclose(traj.start, p[0])
    tq = np.linspace(0.0, 4.0, 101)
    np.testing.assert_allclose(traj.velocity(tq), np.column_stack((3 * tq**2 - 2, tq, -np.ones_like(tq))),
                               atol=1e-11)
    inner = tq[1:-1]
    np.testing.assert_allclose(finite_difference(traj, inner, 1e-6), traj.velocity(inner), atol=1e-7)


def test_csv_two_position_rows_is_a_straight_line(tmp_path: Path) -> None:
    traj = from_csv(write(tmp_path, "t,x,y,z\n0,0,0,0\n2,2,-4,-1\n"))
    np.testing.assert_allclose(traj.velocity([0.0, 1.0, 2.0]), [[1, -2, -0.5]] * 3, atol=1e-15)


def test_csv_outside_the_time_range_raises(tmp_path: Path) -> None:
    traj = from_csv(write(tmp_path, "t,vx,vy,vz\n0,1,0,0\n0.3,1,0,0\n"))
    # a time grid that overshoots the end by rounding is accepted
    assert traj.velocity(0.1 * 3).shape == (1, 3)
    for t in (0.31, -0.1):
        with pytest.raises(ConfigError, match=r"traj\.csv.*0 s <= t <= 0\.3 s"):
            traj.velocity(t)
        with pytest.raises(ConfigError, match=r"traj\.csv"):
            traj.position(t)


BAD_FILES = [
    ("decreasing time", "t,vx,vy,vz\n0,0,0,0\n1,0,0,0\n0.5,0,0,0\n", r"line 4, column 't'.*strictly incr"),
    ("repeated time", "t,vx,vy,vz\n0,0,0,0\n1,0,0,0\n1,0,0,0\n", r"line 4, column 't'.*not greater than 1 s"),
    ("first time not 0", "t,vx,vy,vz\n0.5,0,0,0\n1,0,0,0\n", r"line 2, column 't'.*must be 0 s"),
    ("missing column", "t,vx,vy\n0,0,0\n1,0,0\n", r"line 1: missing column\(s\) vz"),
    ("missing time", "vx,vy,vz\n0,0,0\n1,0,0\n", r"line 1: missing column 't'"),
    ("no value columns", "t\n0\n1\n", r"line 1: missing columns vx, vy, vz"),
    ("mixed forms", "t,vx,vy,vz,x\n0,0,0,0,0\n1,0,0,0,0\n", r"line 1: columns vx, vy, vz, x mix"),
    ("duplicate column", "t,vx,vy,vz,vx\n0,0,0,0,0\n1,0,0,0,0\n", r"line 1: column 'vx' appears more"),
    ("unknown column", "t,vx,vy,vz,speed\n0,0,0,0,0\n1,0,0,0,0\n", r"line 1: unknown column 'speed'; all"),
    ("NaN", "t,vx,vy,vz\n0,0,0,0\n1,0,nan,0\n", r"line 3, column 'vy': nan is not finite.*m/s"),
    ("inf", "t,x,y,z\n0,0,0,0\n1,0,0,-inf\n", r"line 3, column 'z': -inf is not finite.*\(m\)"),
    ("non-number", "t,vx,vy,vz\n0,0,0,0\n1,0,abc,0\n", r"line 3, column 'vy': 'abc' is not a number"),
    ("empty cell", "t,vx,vy,vz\n0,0,0,0\n1,0,,0\n", r"line 3, column 'vy': '' is not a number"),
    ("non-number time", "t,vx,vy,vz\n0,0,0,0\n1s,0,0,0\n", r"line 3, column 't': '1s' is not a num.*\(s\)"),
    ("short row", "t,vx,vy,vz\n0,0,0,0\n1,0,0\n", r"line 3: 3 field\(s\), expected 4"),
    ("one row", "t,vx,vy,vz\n0,0,0,0\n", r"1 data row\(s\); at least 2"),
    ("header only", "t,vx,vy,vz\n", r"0 data row\(s\); at least 2"),
    ("empty file", "", r"empty file"),
]


@pytest.mark.parametrize(("case", "text", "message"), BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_csv_raises_config_error_naming_the_field(
    tmp_path: Path, case: str, text: str, message: str
) -> None:
    path = write(tmp_path, text, "bad.csv")
    with pytest.raises(ConfigError, match=r"bad\.csv: .*" + message):
        from_csv(path)


def test_line_numbers_count_blank_lines(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"line 5, column 'vx'"):
        from_csv(write(tmp_path, "t,vx,vy,vz\n0,0,0,0\n\n1,0,0,0\n2,x,0,0\n"))


def test_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="trajectory file .*nope.csv: no such file"):
        from_csv(tmp_path / "nope.csv")


def test_tabulated_constructors_check_their_arrays() -> None:
    with pytest.raises(ConfigError, match="strictly increasing"):
        PiecewiseLinearVelocity("v", np.array([0.0, 0.0]), np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="samples of shape"):
        SplinePosition("p", np.array([0.0, 1.0]), np.zeros((2, 2)))


# --- registry -----------------------------------------------------------------------------------


def test_registry_and_resolve(tmp_path: Path) -> None:
    assert set(TRAJECTORIES) == {"helix", "complex-helix", "circle", "figure-eight", "lissajous", "waypoints",
                                 "hover"}
    assert [resolve_trajectory(n).name for n in ("circle", "figure-eight", "lissajous")] == [
        "circle", "figure-eight", "lissajous"]
    assert isinstance(resolve_trajectory("helix"), AscentHelix)
    assert isinstance(resolve_trajectory("complex-helix"), ComplexAscentHelix)
    assert resolve_trajectory("helix").name == "helix"
    assert resolve_trajectory("complex-helix").name == "complex-helix"
    path = write(tmp_path, "t,vx,vy,vz\n0,0,0,0\n1,0,0,0\n", "mine.csv")
    assert resolve_trajectory(path).name == "mine"
    assert resolve_trajectory(str(path)).name == "mine"
    h = AscentHelix(fx=2.0)
    assert resolve_trajectory(h) is h


def test_resolve_unknown_name_lists_allowed() -> None:
    allowed = "circle, complex-helix, figure-eight, helix, hover, lissajous, waypoints"
    with pytest.raises(ConfigError, match=rf"'spiral'.*{allowed}"):
        resolve_trajectory("spiral")


def test_resolve_missing_csv_raises(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="missing.csv: no such file"):
        resolve_trajectory(str(tmp_path / "missing.csv"))


# --- flat outputs -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["helix", "complex-helix", "circle", "figure-eight", "lissajous", "waypoints"])
def test_the_closed_form_flat_outputs_are_the_derivatives_of_the_position(name: str) -> None:
    """Each built-in's flat outputs (closed forms): position and velocity equal position() and velocity(),
    and each derivative equals central differences of the one before (acceleration, jerk, snap), the base
    class's default (differences of the velocity) agrees to 1e-6 of each derivative's scale, yaw 0."""
    traj = resolve_trajectory(name)
    t = np.linspace(0.3, 9.7, 37)
    f = traj.flat(t)
    assert f.shape == (t.size, 18)
    assert np.allclose(f[:, 0:3], traj.position(t), atol=1e-14)
    assert np.allclose(f[:, 3:6], traj.velocity(t), atol=1e-14)
    h = 1e-5
    up, down = traj.flat(t + h), traj.flat(t - h)
    for order in range(1, 5):
        cols, prev = slice(3 * order, 3 * order + 3), slice(3 * order - 3, 3 * order)
        scale = max(1.0, float(np.max(np.abs(f[:, cols]))))
        assert np.allclose((up[:, prev] - down[:, prev]) / (2 * h), f[:, cols], atol=1e-6 * scale), order
    default = Trajectory.flat(traj, t)
    for order in range(5):
        cols = slice(3 * order, 3 * order + 3)
        scale = max(1.0, float(np.max(np.abs(f[:, cols]))))
        assert np.allclose(default[:, cols], f[:, cols], atol=1e-6 * scale), order
    assert np.all(f[:, 15:] == 0.0)


def test_the_default_flat_outputs_of_a_user_trajectory() -> None:
    """A callable trajectory gets its flat outputs by differences: for v = (cos 2t, 0, -0.5) the acceleration,
    jerk and snap are -2 sin 2t, -4 cos 2t, 8 sin 2t (to 1e-6)."""
    traj = from_callable(lambda t: (np.cos(2 * t), 0 * t, -0.5 + 0 * t), "wave")
    t = np.linspace(0.5, 3.0, 11)
    f = traj.flat(t)
    assert np.allclose(f[:, 6], -2 * np.sin(2 * t), atol=1e-6)
    assert np.allclose(f[:, 9], -4 * np.cos(2 * t), atol=1e-6)
    assert np.allclose(f[:, 12], 8 * np.sin(2 * t), atol=1e-6)
    assert np.allclose(f[:, 8:15:3], 0.0, atol=1e-9)


def test_the_minimum_snap_path_solves_its_quadratic_programme() -> None:
    """Through its waypoints at their times, at rest at both ends, and the optimum of the programme it states:
    the snap's integral minimised under those constraints and continuity of derivatives 1..3 only, solved here
    as a QP from its KKT system, has the same pieces (to 1e-8) and cost; its derivatives 4..6 come out
    continuous by themselves, as the class builds them."""
    import math

    from quadctl.trajectories import MinimumSnap

    t = np.array([0.0, 1.5, 2.5, 4.5, 6.0])
    p = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, -0.5], [1.5, 1.5, -1.0], [0.0, 2.0, -0.5], [-0.5, 0.0, 0.0]])
    path = MinimumSnap("test", t, p)
    assert np.allclose(path.position(t), p, atol=1e-12)
    for order in (1, 2, 3):
        assert np.allclose(path.derivative(np.array([0.0, t[-1]]), order), 0.0, atol=1e-9)
    m, n_c = t.size - 1, 8
    h = np.diff(t)

    def row(tau: float, order: int) -> np.ndarray:
        return np.array([math.factorial(i) / math.factorial(i - order) * tau ** (i - order) if i >= order else 0.0
                         for i in range(n_c)])

    q = np.zeros((n_c * m, n_c * m))  # the cost c^T Q c = int snap^2 per axis
    for j in range(m):
        for a in range(4, n_c):
            for b in range(4, n_c):
                k = math.factorial(a) / math.factorial(a - 4) * math.factorial(b) / math.factorial(b - 4)
                q[n_c * j + a, n_c * j + b] = k * h[j] ** (a + b - 7) / (a + b - 7)
    cons, rhs = [], []
    for j in range(m):
        for tau, point in ((0.0, p[j]), (h[j], p[j + 1])):
            r = np.zeros(n_c * m)
            r[n_c * j:n_c * (j + 1)] = row(tau, 0)
            cons.append(r)
            rhs.append(point)
    for j in range(m - 1):
        for order in (1, 2, 3):
            r = np.zeros(n_c * m)
            r[n_c * j:n_c * (j + 1)] = row(h[j], order)
            r[n_c * (j + 1):n_c * (j + 2)] = -row(0.0, order)
            cons.append(r)
            rhs.append(np.zeros(3))
    for order in (1, 2, 3):
        for j, tau in ((0, 0.0), (m - 1, h[-1])):
            r = np.zeros(n_c * m)
            r[n_c * j:n_c * (j + 1)] = row(tau, order)
            cons.append(r)
            rhs.append(np.zeros(3))
    a_eq, b_eq = np.array(cons), np.array(rhs)
    kkt = np.block([[2 * q, a_eq.T], [a_eq, np.zeros((len(cons), len(cons)))]])
    solution = np.linalg.solve(kkt, np.vstack([np.zeros((n_c * m, 3)), b_eq]))[: n_c * m]
    assert np.allclose(solution.reshape(m, n_c, 3), path._coeffs, atol=1e-8)
    qp_cost = float(sum(solution[:, k] @ q @ solution[:, k] for k in range(3)))
    assert path.snap_cost() == pytest.approx(qp_cost, rel=1e-9)
    for order in (4, 5, 6):  # the optimum is smoother than the constraints asked
        left = path.derivative(t[1:-1] - 1e-9, order)
        right = path.derivative(t[1:-1] + 1e-9, order)
        assert np.allclose(left, right, atol=1e-5 * max(1.0, float(np.max(np.abs(left))))), order


def test_the_built_in_waypoints_path_is_flown_by_the_se3_stack() -> None:
    """quadctl track --trajectory waypoints --controller se3: ok, within 5 cm RMS of the path."""
    from quadctl.experiments.closed_loop_study import run_track
    from quadctl.study import load_study

    run = run_track(load_study("corrected"), "waypoints", "se3").run
    err = np.linalg.norm(run.x[:, :3] - run.pref, axis=1)
    assert run.status == "ok" and float(np.sqrt(np.mean(err**2))) < 0.05


def test_tabulated_trajectories_give_flat_outputs_up_to_their_ends() -> None:
    """A table's flat outputs are its own closed forms and defined at both ends (the SE(3) stack samples t = 0):
    the spline's derivatives (jerk piecewise constant, snap 0), the piecewise-linear velocity's slope; a user
    trajectory that ends is differenced inside [0, end_time]."""
    t = np.array([0.0, 1.0, 2.0, 3.0])
    p = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, -0.2], [1.5, 1.5, -0.4], [1.0, 2.0, 0.0]])
    spline = SplinePosition("s", t, p)
    ts = np.array([0.0, 0.4, 1.7, 3.0])
    f = spline.flat(ts)
    h = 1e-6
    assert np.allclose(f[:, 0:3], spline.position(ts)) and np.allclose(f[:, 3:6], spline.velocity(ts))
    inner = np.array([0.4, 1.7])
    assert np.allclose((spline.velocity(inner + h) - spline.velocity(inner - h)) / (2 * h), spline.flat(inner)[:, 6:9],
                       atol=1e-6)
    assert np.all(f[:, 12:] == 0.0)
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, -0.5], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    linear = PiecewiseLinearVelocity("v", t, v)
    g = linear.flat(np.array([0.0, 0.5, 2.5, 3.0]))
    assert np.allclose(g[:, 6:9], [[1.0, 0.0, -0.5], [1.0, 0.0, -0.5], [-1.0, -1.0, 0.0], [-1.0, -1.0, 0.0]])

    class Ends(Trajectory):
        name = "ends"
        end_time = 2.0

        def velocity(self, t: float | np.ndarray) -> np.ndarray:
            t = np.atleast_1d(np.asarray(t, dtype=float))
            assert np.all((t >= 0.0) & (t <= 2.0)), "asked outside [0, end_time]"
            return np.column_stack((np.sin(t), 0 * t, 0 * t))

        def position(self, t: float | np.ndarray) -> np.ndarray:
            t = np.atleast_1d(np.asarray(t, dtype=float))
            return np.column_stack((1 - np.cos(t), 0 * t, 0 * t))

    e = Ends().flat(np.array([0.0, 1.0, 2.0]))
    assert e[1, 6] == pytest.approx(math.cos(1.0), abs=1e-6) and np.isfinite(e).all()


def test_hover_holds_the_origin_with_every_flat_output_zero() -> None:
    traj = resolve_trajectory("hover")
    t = np.linspace(0.0, 50.0, 101)
    assert np.array_equal(traj.position(t), np.zeros((101, 3)))
    assert np.array_equal(traj.velocity(t), np.zeros((101, 3)))
    assert np.array_equal(traj.flat(t), np.zeros((101, 18)))
