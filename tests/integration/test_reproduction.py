"""The reproduction as docs/reproduction.md states it: Table 3 and the closed-loop findings, pinned to the doc.

The numbers are read from the document's own Table 3, so a change of the engine
that moves the reproduction fails here until docs/reproduction.md says so (with
the reason), and the printed-preset helix with SMC is reported failed with the
same reason by ``quadctl track``, ``quadctl paper`` and a campaign row.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from quadctl.cli import main
from quadctl.experiments.attitude_study import PAPER_ORDER, PAPER_TABLE3, run_attitude
from quadctl.experiments.closed_loop_study import run_paper_tracks
from quadctl.sim.batch import simulate_batch
from quadctl.sim.spec import RunSpec
from quadctl.study import load_study

pytestmark = pytest.mark.integration

DOC = Path(__file__).resolve().parents[2] / "docs" / "reproduction.md"


def documented_table3() -> dict[str, dict[str, tuple[float, float]]]:
    """{controller: {"paper"|"printed"|"corrected": (L2_u, L2_x)}} from the doc's Table 3."""
    text = DOC.read_text(encoding="utf-8")
    section = text[text.index("## Table 3"):]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\|\s*(PID|LQR|FL|SMC|MPC)\s*\|(.*)\|\s*$", line)
        if m:
            cells = [float(c) for c in m.group(2).split("|")]
            rows[m.group(1).lower()] = {"paper": (cells[0], cells[1]), "printed": (cells[2], cells[3]),
                                        "corrected": (cells[4], cells[5])}
        if rows and not line.startswith("|"):
            break
    return rows


def test_the_doc_quotes_the_papers_table3() -> None:
    doc = documented_table3()
    assert set(doc) == set(PAPER_ORDER)
    for name, (l2u, l2x) in PAPER_TABLE3.items():
        assert doc[name]["paper"] == (l2u, l2x), name


@pytest.mark.parametrize("preset", ["printed", "corrected"])
@pytest.mark.parametrize("controller", ["pid", "lqr", "fl", "smc", "mpc"])
def test_table3_is_what_the_doc_says(preset: str, controller: str) -> None:
    res = run_attitude(load_study(preset), controller)
    l2u, l2x = documented_table3()[controller][preset]
    assert (round(res.metrics["L2_u"], 2), round(res.metrics["L2_x"], 2)) == (l2u, l2x)
    assert res.run.status == "ok"


@pytest.mark.slow
def test_the_printed_smc_helix_fails_with_the_same_reason_everywhere(tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """The printed SMC leaves the envelope on the ascent helix: track exits 3, paper lists it as a finding,
    a campaign row is failed, all with the same reason."""
    code = main(["track", "--trajectory", "helix", "--controller", "smc", "--preset", "printed"])
    err = capsys.readouterr().err
    assert code == 3
    study = load_study("printed")
    paper = next(r for r in run_paper_tracks([study], tmp_path) if r.trajectory.name == "helix")
    reason = paper.run.reason
    assert paper.run.outcome.cause == "distance_envelope" and reason in err
    assert f"finding: smc on helix (printed) failed: {reason}" in (tmp_path / "closed_loop.txt").read_text()
    prm = study.vehicle.model_params(study.config.gyro)
    spec = RunSpec(run_id="smc-printed", campaign="c", controller="smc", scenario="nominal", sample=0, seed=0,
                   controller_config=study.controller_config("smc"), design=prm, plant=prm,
                   saturation=study.vehicle.saturation, outer_loop=study.outer_loop, trajectory="helix",
                   duration=study.track.duration, dt=study.track.dt, envelope=study.envelope)
    row = simulate_batch([spec])[0]
    assert (row["status"], row["cause"], row["reason"]) == ("failed", "distance_envelope", reason)
