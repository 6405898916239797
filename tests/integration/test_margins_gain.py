"""A gain axis flown end to end: its margin beside the linear gain margins of quadctl.analysis in the summary and
results.json (what each level puts into the flight: tests/unit/test_margins_axes.py)."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import pytest

from quadctl.margins.config import load_margins
from quadctl.margins.runner import run_margins

pytestmark = pytest.mark.integration

STUDY = """
[margins]
name = "gain"
controllers = ["lqr"]
duration = 1.0
dt = 0.005
samples = 12
max_samples = 96
budget = 300

[envelope]
max_tilt_deg = 60.0

[base]
uncertainty.Ix = { dist = "uniform", low = 0.9, high = 1.1, relative = true }

[[axis]]
kind = "gain"
range = [1.0, 5.0]
tolerance = 0.5
"""


@pytest.fixture(autouse=True)
def _one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QUADCTL_THREADS", "1")  # the machine is shared: one engine thread


def test_a_gain_axis_prints_the_linear_gain_margins_beside_it(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    path.write_text(STUDY, encoding="utf-8")
    report = run_margins(load_margins(path), tmp_path / "out", workers=1)
    r = report.result("lqr", "gain")
    assert r.outcome.flights > 0 and r.axis.unit == "-"
    lin = report.linear["lqr"]
    summary = (tmp_path / "out" / "summary.txt").read_text(encoding="utf-8")
    assert "linear gain margins at hover" in summary and "linear GM [-]" in summary
    data = json.loads((tmp_path / "out" / "results.json").read_text(encoding="utf-8"))
    got = data["linear_delay_margins"]["lqr"]["smallest_gain_margin"]
    assert (got is None and math.isinf(lin.smallest_gain_margin)) or got == pytest.approx(lin.smallest_gain_margin)
    assert data["axes"][0]["unit"] == "-" and data["results"][0]["kind"] == "gain"


GAIN_EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "margins_gain.toml"


@pytest.mark.slow
def test_the_hover_gain_margins_are_the_whole_stacks_at_its_own_equilibrium(tmp_path: Path) -> None:
    """examples/margins_gain.toml: PID, LQR and FL at hover, kicked by 1 mN m, every input x times as effective.
    The simulated margin lies within 2 % of the whole stack's linear gain margin at its own equilibrium
    (stack_margins: LQR 6.86, FL 10.99, PID 10.39; a growing oscillation needs time to pass the bound, so the
    simulated one is the larger), and for the PID far from the attitude loop's (47.7, broken at one input at the
    design's hover): at the gained plant's trim U1 = m g / x the outer loop's inversion, which divides by the
    commanded thrust, has x times its gain, which the single loop cannot see."""
    margins = load_margins(GAIN_EXAMPLE)
    report = run_margins(margins, tmp_path / "out", workers=1, stream=io.StringIO())
    for controller in ("pid", "lqr", "fl"):
        lin = report.linear[controller]
        r = report.result(controller, "gain")
        assert r.outcome.status == "bracketed" and r.margin is not None, (controller, r.outcome.status)
        assert lin.stack_stable and lin.stack_gain_margin is not None
        assert abs(r.margin - lin.stack_gain_margin) <= 0.02 * lin.stack_gain_margin, (controller, r.margin, lin)
    pid = report.linear["pid"]
    assert pid.sampled_gain_margin is not None and pid.stack_gain_margin is not None
    assert pid.sampled_gain_margin > 4.0 * pid.stack_gain_margin, pid
