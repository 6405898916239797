"""``quadctl sweep-show``: a run named in any form the outputs print is the same run, compared with its own row.

The sweep's folder is made in this process (three samples of two scenarios, one controller); every
run id of its rows (the ``run_id`` column the report's tables and the printouts show), written
unpadded (``lqr/gust/2``) or as the folder name sweep-show writes (``lqr_gust_00002``), must replay
that run and compare it with that run's stored row: equal, since a run depends on its spec only.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sweeps import finished_sweep

from quadctl.cli import main

pytestmark = pytest.mark.integration

CAMPAIGN = """[campaign]
name = "ids"
controllers = ["lqr"]
samples = 3
seed = 2
duration = 0.6
dt = 0.002
transient_s = 0.2
[[scenario]]
name = "nominal"
samples = 1
[[scenario]]
name = "gust"
wind = { type = "gust", amplitude = [2.0, 0.0, 0.0], start_time = 0.1, duration = 0.3 }
[scenario.uncertainty]
mass = { dist = "uniform", low = 0.9, high = 1.2, relative = true }
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished sweep of CAMPAIGN, made in this process."""
    return finished_sweep(tmp_path_factory.mktemp("ids"), CAMPAIGN)


def _show(out: Path, run: str, capsys: pytest.CaptureFixture[str], *extra: str) -> dict[str, object]:
    capsys.readouterr()
    assert main(["sweep-show", str(out), run, "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def _stored_ids(out: Path) -> list[str]:
    from quadctl.campaign.storage import read_results

    return sorted(read_results(out).column("run_id").to_pylist())


@pytest.mark.parametrize(("form", "canonical"), [
    ("lqr/gust/2", "lqr/gust/00002"), ("lqr/gust/002", "lqr/gust/00002"), ("lqr/gust/00002", "lqr/gust/00002"),
    ("lqr_gust_00002", "lqr/gust/00002"), (" lqr/gust/1 ", "lqr/gust/00001"), ("lqr/nominal/0", "lqr/nominal/00000"),
    ("lqr_nominal_0", "lqr/nominal/00000"),
])
def test_a_run_id_in_any_printed_form_names_its_run_and_its_row(form: str, canonical: str, swept: Path) -> None:
    """Padded or not, or as its show/ folder's name: the canonical id, and a replay equal to that run's row."""
    from quadctl.campaign.replay import fly, row_differences, stored_row, stored_run

    campaign, spec = stored_run(swept, form)
    assert spec.run_id == canonical and canonical in _stored_ids(swept)
    row = stored_row(swept, spec)
    assert row is not None and row["run_id"] == spec.run_id and row["sample"] == spec.sample
    assert row_differences(fly(campaign, spec), row) == []


def test_sweep_show_compares_the_run_it_flies_with_its_own_row(swept: Path, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    """The command, with an unpadded id: it flew run 00002 and said "stored row: not run yet"; one folder per run,
    named by its canonical id."""
    import shutil

    out = Path(shutil.copytree(swept, tmp_path / "out"))
    shown = _show(out, "lqr/gust/2", capsys)
    assert shown["run_id"] == "lqr/gust/00002" and shown["sample"] == 2
    assert shown["stored_row"] == "equal", shown
    assert [p.name for p in (out / "show").iterdir()] == ["lqr_gust_00002"]
    capsys.readouterr()
    assert main(["sweep-show", str(out), "lqr_gust_00002"]) == 0
    assert "  stored row: equal" in capsys.readouterr().out.splitlines()
    assert [p.name for p in (out / "show").iterdir()] == ["lqr_gust_00002"]


@pytest.mark.parametrize(("form", "needle"), [
    ("lqr/gust/3", "sample 3 of scenario 'gust': allowed 0 to 2"),
    ("lqr/windy/1", "scenario 'windy' is not in the campaign"),
    ("lqr_windy_00001", "expected CONTROLLER/SCENARIO/SAMPLE, e.g. lqr/nominal/00000"),
    ("lqr/gust/-1", "expected CONTROLLER/SCENARIO/SAMPLE"),
    ("lqr/gust/٢", "expected CONTROLLER/SCENARIO/SAMPLE"),  # a digit, but not an ASCII one
])
def test_a_run_id_of_no_run_is_refused(form: str, needle: str, swept: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A sample, scenario or form the campaign does not have: one line naming what is allowed, exit 2."""
    capsys.readouterr()
    assert main(["sweep-show", str(swept), form]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_a_folder_name_two_runs_could_spell_is_not_guessed(tmp_path: Path) -> None:
    """Names may hold underscores: a folder name is matched against the campaign's names, never guessed."""
    from quadctl.campaign.config import campaign_from_dict
    from quadctl.campaign.replay import named_run
    from quadctl.controllers import CONTROLLERS, register
    from quadctl.controllers.pid import PID
    from quadctl.errors import ConfigError

    register("lqr_a")(type("UnderscoredPID", (PID,), {"__module__": __name__}))  # a name with an underscore
    try:
        raw = {"campaign": {"name": "amb", "controllers": ["lqr", "lqr_a"], "samples": 1, "duration": 2.0},
               "scenario": [{"name": "a_b"}, {"name": "b"}]}
        campaign = campaign_from_dict(raw, tmp_path, {})
        with pytest.raises(ConfigError, match="expected CONTROLLER/SCENARIO/SAMPLE"):
            named_run(campaign, "lqr_a_b_00000")  # lqr/a_b or lqr_a/b
        assert named_run(campaign, "lqr/a_b/0").run_id == "lqr/a_b/00000"
        assert named_run(campaign, "lqr_b_0").run_id == "lqr/b/00000"
        assert named_run(campaign, "lqr_a_a_b_0").run_id == "lqr_a/a_b/00000"
    finally:
        CONTROLLERS.pop("lqr_a", None)  # no test controller in the lists of later tests
