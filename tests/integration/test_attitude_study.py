"""The attitude study of Section 3.1 end to end: presets, grid of initial states, outputs."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from quadctl.controllers import make_controller
from quadctl.experiments.attitude_study import PAPER_ORDER, run_attitude
from quadctl.sim.attitude import simulate_attitude
from quadctl.study import load_study

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("name", PAPER_ORDER)
def test_corrected_controllers_stabilise_a_grid_of_initial_states(name: str) -> None:
    """Angles +-60 deg and rates +-10 rad/s; every sign combination for the compiled
    controllers (64 runs), a 16-run subset for the MPC (Python loop)."""
    study = load_study("corrected")
    prm = study.vehicle.model_params(study.config.gyro)
    sat = study.vehicle.saturation
    c = make_controller(name, prm, study.controller_config(name), sat)
    horizon = 20.0 if name == "pid" else 3.0
    grid = list(itertools.product(itertools.product(np.deg2rad([-60.0, 60.0]), repeat=3),
                                  itertools.product([-10.0, 10.0], repeat=3)))
    if name == "mpc":
        grid = grid[::4]
    failures = []
    for angles, rates in grid:
        run = simulate_attitude(c, prm, sat, np.array([*angles, *rates]), horizon, 1e-3)
        tail = run.x[-1000:]
        if run.status != "ok" or np.abs(tail[:, :3]).max() > np.deg2rad(1.0) or np.abs(tail[:, 3:]).max() > 0.1:
            failures.append((np.rad2deg(angles).round(), rates, run.status, run.reason))
    assert not failures, failures


@pytest.mark.parametrize("preset", ["printed", "corrected"])
def test_every_controller_keeps_its_command_within_saturation(preset: str) -> None:
    study = load_study(preset, overrides={"duration": 3.0})
    lower, upper = (a[1:] for a in study.vehicle.saturation.arrays())
    for name in PAPER_ORDER:
        run = run_attitude(study, name).run
        assert run.status == "ok"
        assert np.all(run.u >= lower) and np.all(run.u <= upper)


def test_table3_writes_figures_series_and_metrics(table3_folder: tuple[Path, Any]) -> None:
    tmp_path, results = table3_folder
    assert set(results) == {"printed", "corrected"}
    for preset in results:
        for i, name in enumerate(PAPER_ORDER):
            stem = tmp_path / f"fig{4 + i:02d}_{name}_{preset}"
            assert stem.with_suffix(".png").stat().st_size > 10_000
            data = np.loadtxt(stem.with_suffix(".csv"), delimiter=",", skiprows=1)
            assert data.shape == (2001, 13)
        for overlay in ("angles", "inputs"):  # the five controllers on one figure
            assert (tmp_path / f"overlay_{overlay}_{preset}.png").stat().st_size > 10_000
    d = json.loads((tmp_path / "table3.json").read_text())
    assert d["paper"]["smc"] == {"L2_u": 4.35, "L2_x": 0.36}
    assert d["results"]["corrected"]["lqr"]["metrics"]["L2_x"] == results["corrected"]["lqr"].metrics["L2_x"]
    text = (tmp_path / "table3.txt").read_text()
    assert "ranking by L2_x, paper    : smc, lqr, fl, mpc, pid" in text
