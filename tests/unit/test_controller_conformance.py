"""Every registered attitude controller honours the interface of quadctl.controllers.base."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import pytest
from numba import njit

from quadctl import builtin_vehicle
from quadctl.config import describe, from_dict, param, section
from quadctl.controllers import (
    CONTROLLERS,
    AttitudeController,
    ControllerKernel,
    controller_class,
    controller_names,
    make_controller,
)
from quadctl.errors import ConfigError
from quadctl.sim.attitude import paper_initial_state, simulate_attitude

VEHICLE = builtin_vehicle()
PRM = VEHICLE.model_params()
NAMES = controller_names()


def test_the_five_paper_controllers_are_registered() -> None:
    assert {"pid", "lqr", "fl", "smc", "mpc"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_config_is_a_documented_frozen_dataclass_with_valid_defaults(name: str) -> None:
    cls = controller_class(name)
    assert cls.name == name and issubclass(cls, AttitudeController)
    assert dataclasses.is_dataclass(cls.Config)
    cfg = from_dict(cls.Config, {}, where=name)  # the defaults validate
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(cfg, dataclasses.fields(cfg)[0].name, 0)
    for field, _default, unit, doc in describe(cls.Config):
        assert doc, f"{name}.{field} has no doc"
        assert unit, f"{name}.{field} has no unit"
    with pytest.raises(ConfigError, match=f"{name}.no_such_gain"):
        make_controller(name, PRM, {"no_such_gain": 1.0}, VEHICLE.saturation)
    assert cls.__doc__ and cls.command.__doc__ is not None


@pytest.mark.parametrize("name", NAMES)
def test_command_shape_reset_and_determinism(name: str) -> None:
    c = make_controller(name, PRM, None, VEHICLE.saturation)
    ts = c.sample_time
    assert ts is None or ts > 0
    period = ts or 1e-3
    x = paper_initial_state()
    ref = np.zeros(9)
    c.reset(period)
    u1 = [c.command(k * period, x, ref) for k in range(3)]
    c.reset(period)
    u2 = [c.command(k * period, x, ref) for k in range(3)]
    for a, b in zip(u1, u2):
        assert a.shape == (3,) and np.all(np.isfinite(a))
        np.testing.assert_array_equal(a, b)  # reset clears all internal state
    # at the reference with zero rates the command is (nearly) zero
    c.reset(period)
    u0 = c.command(0.0, np.zeros(6), ref)
    assert np.all(np.abs(u0) < 1e-6)


@pytest.mark.parametrize("name", NAMES)
def test_kernel_and_python_engines_agree(name: str) -> None:
    c = make_controller(name, PRM, None, VEHICLE.saturation)
    c.reset(c.sample_time or 1e-3)
    kern = c.kernel()
    if kern is None:
        pytest.skip(f"{name} has no compiled kernel (runs in the Python loop)")
    assert isinstance(kern, ControllerKernel)
    runs = [
        simulate_attitude(c, PRM, VEHICLE.saturation, paper_initial_state(), 1.0, 1e-3, engine=e)
        for e in ("compiled", "python")
    ]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    np.testing.assert_array_equal(runs[0].u, runs[1].u)


@section("controllers.user-pd")
class PDConfig:
    """The gains of the README's user controllers."""

    kp: float = param(default=2.0, unit="N/rad", doc="angle gain")
    kd: float = param(default=0.2, unit="N s/rad", doc="rate gain")


def test_a_user_controller_in_one_class_runs_in_both_studies() -> None:
    """The README's example: one class, registered, flies the attitude study and the helix."""
    from quadctl.controllers import register
    from quadctl.experiments.attitude_study import run_attitude
    from quadctl.experiments.closed_loop_study import run_track
    from quadctl.study import load_study

    @register("user-pd")
    class PD(AttitudeController):
        """A plain PD on each axis."""

        Config = PDConfig

        def reset(self, dt: float) -> None:
            pass

        def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
            return self.config.kp * (ref[:3] - x[:3]) + self.config.kd * (ref[3:6] - x[3:6])

    try:
        study = load_study("corrected", overrides={"duration": 3.0}, track_overrides={"duration": 5.0})
        att = run_attitude(study, "user-pd")
        assert att.run.status == "ok" and att.metrics["L2_x"] < 1.0
        assert att.run.compute_time_s.size == 3000  # called through the Python step at every step
        flight = run_track(study, "helix", "user-pd")
        assert flight.run.status == "ok"
        assert max(flight.metrics[f"velocity_rms_{a}"] for a in "xyz") < 0.3
        cfg = make_controller("user-pd", PRM, {"kp": 3.0}, VEHICLE.saturation).config
        assert cfg.kp == 3.0
    finally:
        CONTROLLERS.pop("user-pd")


class _PDParams(NamedTuple):
    kp: float
    kd: float


@njit(cache=True)
def _user_pd_step(t, x, ref, params, state, u_out):  # noqa: ANN001, ANN202, ARG001
    for i in range(3):
        u_out[i] = params.kp * (ref[i] - x[i]) + params.kd * (ref[3 + i] - x[3 + i])


def test_a_user_kernel_controller_runs_compiled_and_in_the_batch() -> None:
    """The README's compiled example: a numba step and a KernelController flies every engine alike."""
    from quadctl.controllers import KernelController, register
    from quadctl.sim.batch import flight_of_spec, simulate_batch
    from quadctl.sim.spec import RunSpec
    from quadctl.study import load_study

    @register("user-pd-compiled")
    class CompiledPD(KernelController):
        Config = PDConfig
        _step = _user_pd_step

        def _kernel_params(self, dt: float) -> _PDParams:
            return _PDParams(self.config.kp, self.config.kd)

    try:
        c = make_controller("user-pd-compiled", PRM, {"kp": 2.5}, VEHICLE.saturation)
        runs = [
            simulate_attitude(c, PRM, VEHICLE.saturation, paper_initial_state(), 2.0, 1e-3, engine=e)
            for e in ("compiled", "python")
        ]
        np.testing.assert_array_equal(runs[0].x, runs[1].x)
        assert runs[0].status == "ok" and np.max(np.abs(runs[0].x[-1, :3])) < np.deg2rad(20.0)
        study = load_study("corrected")
        prm = study.vehicle.model_params(study.config.gyro)
        spec = RunSpec(
            run_id="user-1", campaign="test", controller="user-pd-compiled", scenario="nominal", sample=0,
            seed=1, controller_config={"kp": 2.5, "kd": 0.2}, design=prm, plant=prm,
            saturation=study.vehicle.saturation, outer_loop=study.outer_loop, trajectory="helix", duration=3.0,
            dt=1e-3,
        )
        row = simulate_batch([spec], final_state=True)[0]
        flight = flight_of_spec(spec)
        assert row["status"] == flight.status == "ok", (row["reason"], flight.reason)
        assert row["final_state"].tobytes() == flight.x[-1].tobytes()
    finally:
        CONTROLLERS.pop("user-pd-compiled")
