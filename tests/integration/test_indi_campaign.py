"""INDI's documented property in a campaign: examples/indi_vs_fl.toml, cut down, flown through the Python API.

The example's own campaign (its gains, trajectory and scenarios) with fewer samples and a shorter flight:
under an unmodelled body moment on plants whose inertia is off (its 'torque-inertia' scenario), INDI's
attitude error stays at its own nominal value and FL's does not. Both laws fly the same sampled plants
(common random numbers, quadctl.campaign.sampling), so the comparison is paired; the claims are that the
distribution-free 95 % interval of the median paired difference lies above zero.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from quadctl.campaign.config import campaign_from_dict
from quadctl.campaign.runs import build_run_specs
from quadctl.sim.batch import simulate_batch

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "indi_vs_fl.toml"
METRIC = "attitude_error_rms_deg"
SAMPLES = 24
DURATION = 6.0  # s


def median_interval(x: np.ndarray) -> tuple[float, float]:
    """The distribution-free 95 % interval of the median of ``x`` (order statistics, binomial ranks)."""
    x = np.sort(np.asarray(x, dtype=float))
    n = len(x)
    k = 0  # the largest k with P(Binomial(n, 1/2) < k) <= 0.025: the interval is x_(k) .. x_(n - k + 1)
    while sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n <= 0.025:
        k += 1
    return float(x[k - 1]), float(x[n - k])


@pytest.mark.slow  # about 2 x 25 flights of 6 s, plus the engines' compile on a first use
def test_indi_rejects_an_unmodelled_moment_on_wrong_inertia_plants_where_fl_does_not() -> None:
    raw = tomllib.loads(EXAMPLE.read_text(encoding="utf-8"))
    raw["campaign"].update(samples=SAMPLES, duration=DURATION)
    raw["scenario"] = [s for s in raw["scenario"] if s["name"] in ("nominal", "torque-inertia")]
    assert [s["name"] for s in raw["scenario"]] == ["nominal", "torque-inertia"]
    assert raw["scenario"][1]["torque"]["amplitude"] != [0.0, 0.0, 0.0]
    campaign = campaign_from_dict(raw, EXAMPLE.parent, {"campaign": "test"})
    rows = simulate_batch(build_run_specs(campaign), threads=1)
    assert all(r["status"] == "ok" for r in rows), [r["reason"] for r in rows if r["status"] != "ok"]

    def runs(controller: str, scenario: str) -> np.ndarray:
        got = sorted(
            (r["sample"], r[METRIC]) for r in rows if (r["controller"], r["scenario"]) == (controller, scenario)
        )
        return np.array([v for _, v in got])

    fl, indi = runs("fl", "torque-inertia"), runs("indi", "torque-inertia")
    assert len(fl) == len(indi) == SAMPLES  # sample i: the same plant for both laws
    # INDI follows the outer loop better on the same plants ...
    low, _ = median_interval(fl - indi)
    assert low > 0.0, f"FL - INDI attitude error: median {np.median(fl - indi):.4f} deg, interval from {low:.4f}"
    # ... because its error moves less from its own nominal flight than FL's (FL is the better one nominally).
    fl_moved = np.abs(fl - runs("fl", "nominal")[0])
    indi_moved = np.abs(indi - runs("indi", "nominal")[0])
    low, _ = median_interval(fl_moved - indi_moved)
    assert low > 0.0, (
        f"change from nominal: FL median {np.median(fl_moved):.4f} deg, INDI {np.median(indi_moved):.4f} deg; "
        f"the interval of the paired difference starts at {low:.4f}"
    )


ATTITUDE_EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "indi_vs_fl_attitude.toml"


@pytest.mark.slow  # 2 x 50 attitude flights of 2 s, plus the engines' compile on a first use
def test_indis_closed_loop_moves_less_than_fls_with_the_inertia_on_the_attitude_loop() -> None:
    """examples/indi_vs_fl_attitude.toml, cut to 48 plants: on a 0.5 rad roll step and on the paper's fast
    regulation, with every inertia up to 50 % off, the change of each law's tracking from its own nominal
    flight is smaller for INDI, paired, with the 95 % interval of the median difference above zero (FL is the
    better one nominally: the claim is insensitivity, not a smaller error)."""
    from quadctl.campaign.attitude import attitude_rows, build_attitude_specs

    raw = tomllib.loads(ATTITUDE_EXAMPLE.read_text(encoding="utf-8"))
    raw["campaign"].update(samples=48)
    campaign = campaign_from_dict(raw, ATTITUDE_EXAMPLE.parent, {"campaign": "test"})
    rows = attitude_rows(build_attitude_specs(campaign))
    assert all(r["status"] == "ok" for r in rows), [r["reason"] for r in rows if r["status"] != "ok"]

    def runs(controller: str, scenario: str, metric: str) -> np.ndarray:
        got = sorted((r["sample"], r[metric]) for r in rows if (r["controller"], r["scenario"]) == (controller,
                                                                                                  scenario))
        return np.array([v for _, v in got])

    for scenario, metric in (("step", "rms_error"), ("regulation", "L2_x")):
        moved = {}
        for law in ("fl", "indi"):
            nominal = runs(law, f"{scenario}-nominal", metric)[0]
            moved[law] = np.abs(runs(law, f"{scenario}-inertia", metric) - nominal) / nominal
        assert runs("fl", f"{scenario}-nominal", metric)[0] < runs("indi", f"{scenario}-nominal", metric)[0]
        low, _ = median_interval(moved["fl"] - moved["indi"])
        assert low > 0.0, (scenario, np.median(moved["fl"]), np.median(moved["indi"]), low)
        assert np.median(moved["indi"]) < 0.5 * np.median(moved["fl"]), (scenario, moved)
