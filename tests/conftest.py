"""Shared fixtures for the quadctl test suite.

The physical constants the tests compare against are transcribed here from
Table 1 of Rinaldi, Primatesta, Guglieri (2023), not read from the code, so
that a test of the built-in vehicle is a test against the paper.
"""

from __future__ import annotations

import fcntl
import pickle
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

from quadctl.params import ModelParams, Vehicle, builtin_vehicle

# Hypothesis: the first call of a numba kernel may compile (or load its cache),
# so no per-example deadline; a modest number of examples keeps the suite fast.
settings.register_profile(
    "quadctl",
    deadline=None,
    database=None,  # no .hypothesis folder in the working tree
    max_examples=60,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
settings.load_profile("quadctl")

#: Table 1 of the paper, in SI units (K_d^R in kg m^2/s, K_d^L in kg/s).
TABLE1: dict[str, float] = {
    "mass": 0.60,
    "gravity": 9.81,
    "thrust_coeff": 3.60e-6,
    "drag_coeff": 1.60e-7,
    "Ix": 5.20e-3,
    "Iy": 5.20e-3,
    "Iz": 9.40e-3,
    "rotor_inertia": 4.20e-5,
    "arm_length": 0.20,
    "rot_drag": 0.15,
    "lin_drag": 0.15,
}

#: An asymmetric rigid body (Ix < Iy < Iz, all distinct) for tumbling tests.
ASYMMETRIC_INERTIA: dict[str, float] = {"Ix": 4.0e-3, "Iy": 6.5e-3, "Iz": 9.4e-3}


@pytest.fixture(scope="session")
def vehicle() -> Vehicle:
    """The default built-in vehicle (Table 1 with the text's saturation)."""
    return builtin_vehicle()


@pytest.fixture(scope="session")
def prm(vehicle: Vehicle) -> ModelParams:
    """Kernel parameters of the built-in vehicle, gyroscopic sign of the vector form."""
    return vehicle.model_params()


@pytest.fixture(scope="session")
def prm_printed(vehicle: Vehicle) -> ModelParams:
    """Kernel parameters with the gyroscopic sign of eq. (13) as printed."""
    return vehicle.model_params(gyro="printed")


@pytest.fixture(scope="session")
def prm_nodrag(prm: ModelParams) -> ModelParams:
    """Built-in vehicle with both linear drags (K_d^L, K_d^R) set to zero."""
    return prm._replace(rot_drag=0.0, lin_drag=0.0)


@pytest.fixture(scope="session")
def prm_asym_nodrag(prm: ModelParams) -> ModelParams:
    """Drag-free vehicle with three distinct principal inertias."""
    return prm._replace(rot_drag=0.0, lin_drag=0.0, **ASYMMETRIC_INERTIA)


@pytest.fixture(scope="session")
def table1() -> dict[str, float]:
    """Table 1 of the paper (physical parameters), transcribed in this file."""
    return dict(TABLE1)


@pytest.fixture(scope="session")
def table3_folder(tmp_path_factory: pytest.TempPathFactory, worker_id: str) -> tuple[Path, dict[str, Any]]:
    """Table 3 under both presets over 2 s as ``run_table3`` writes it (figures, series, JSON), and its results;
    shared by the attitude study's tests and the report's.

    Made once per test run: under pytest-xdist the first worker to ask writes it (with its results pickled
    beside it) in the run's base folder, under a lock, and the others read it (about 17 s of CPU each).
    """
    from quadctl.experiments.attitude_study import run_table3

    if worker_id == "master":  # not under xdist: this process is the run
        out = tmp_path_factory.mktemp("table3")
        return out, run_table3(out, overrides={"duration": 2.0})
    shared = tmp_path_factory.getbasetemp().parent  # this run's folder, one per run, shared by its workers
    out, done = shared / "table3", shared / "table3.pickle"
    with (shared / "table3.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            results = run_table3(out, overrides={"duration": 2.0})
            done.write_bytes(pickle.dumps(results))
        return out, pickle.loads(done.read_bytes())
