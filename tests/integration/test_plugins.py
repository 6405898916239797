"""A user's controller in every command: the README's PD as a plugin file, a module, an entry point.

The plugin files are the README's code blocks written outside the package;
the commands run as processes, as a user runs them; their results are
checked against the same controller registered in this process (the
batched engine and the studies called directly), and a sweep's rows on
local workers and on a real Dask cluster against the rows computed here.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from quadctl.campaign.config import load_campaign
from quadctl.campaign.runs import build_run_specs
from quadctl.campaign.storage import read_results
from quadctl.cli import main
from quadctl.errors import ConfigError
from quadctl.plugins import load_file
from quadctl.sim.batch import simulate_batch

pytestmark = pytest.mark.integration

README = Path(__file__).resolve().parents[2] / "README.md"
#: The README's user controllers: name -> the code block that registers it.
BLOCKS = {
    re.search(r'@register\("([\w-]+)"\)', code).group(1): code  # type: ignore[union-attr]
    for lang, code in re.findall(r"```(\w+)\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    if lang == "python" and "@register(" in code
}
#: Columns that measure the computer, not the flight.
TIMES = ("sim_wall_time_s", "setup_time_s")

CAMPAIGN = """
[campaign]
name = "plugins"
controllers = ["pd", "pd-compiled"]
plugins = ["pd.py"]                 # pd-compiled comes from --plugin on the command line
samples = 2
seed = 5
duration = 4.0
dt = 0.002
metrics = ["velocity_rms", "velocity_error_max_event"]

[controllers.pd]
kp = 2.5

[[scenario]]
name = "nominal"
samples = 1

[[scenario]]
name = "gust"
wind = { type = "gust", amplitude = [0.0, 6.0, 0.0], start_time = 1.5, duration = 0.5, ramp_down = true }
event = [1.5, 3.5]
sensor_noise = { angles = 0.002 }
"""


@pytest.fixture(scope="module")
def plugin_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder outside the package with the README's controllers as files, and a campaign naming them."""
    assert {"pd", "pd-compiled"} <= set(BLOCKS), "the README shows both user controllers"
    folder = tmp_path_factory.mktemp("plugins")
    (folder / "pd.py").write_text(BLOCKS["pd"], encoding="utf-8")
    (folder / "pd_compiled.py").write_text(BLOCKS["pd-compiled"], encoding="utf-8")
    (folder / "campaign.toml").write_text(CAMPAIGN, encoding="utf-8")
    return folder


@pytest.fixture(scope="module")
def registered(plugin_dir: Path) -> None:
    """The README's controllers registered in this process (imported from the same files)."""
    load_file(plugin_dir / "pd.py")
    load_file(plugin_dir / "pd_compiled.py")


def _quadctl(args: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadctl", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300, check=False)


def _nan(v: Any) -> bool:
    """NaN, or None (JSON's NaN)."""
    return v is None or (isinstance(v, float) and math.isnan(v))


def _equal(a: dict[str, Any], b: dict[str, Any], keys: Any) -> None:
    """Equal values of ``keys`` (bit for bit; NaN equal to NaN), the times left out."""
    for k in keys:
        if k in TIMES:
            continue
        x, y = a[k], b[k]
        assert x == y or (_nan(x) and _nan(y)), (k, x, y)


def _rows(out: Path) -> dict[str, dict[str, Any]]:
    return {r["run_id"]: r for r in read_results(out).to_pylist()}


def test_attitude_and_track_take_a_plugin_file(plugin_dir: Path, registered: None, tmp_path: Path) -> None:
    from quadctl.experiments.attitude_study import run_attitude
    from quadctl.experiments.closed_loop_study import run_track
    from quadctl.study import load_study

    pd = str(plugin_dir / "pd.py")
    att = _quadctl(["attitude", "--plugin", pd, "--controller", "pd", "--duration", "3", "--json"], tmp_path)
    assert att.returncode == 0, att.stderr
    here = run_attitude(load_study(overrides={"duration": 3.0}), "pd")
    got = json.loads(att.stdout)
    assert got["controller"] == "pd" and got["status"] == "ok"
    _equal(got["metrics"], here.metrics, here.metrics)

    trk = _quadctl(["track", "--plugin", pd, "--controller", "pd", "--trajectory", "helix", "--duration", "4",
                    "--json"], tmp_path)
    assert trk.returncode == 0, trk.stderr
    here_t = run_track(load_study(track_overrides={"duration": 4.0}), "helix", "pd")
    got_t = json.loads(trk.stdout)
    assert got_t["controller"] == "pd" and got_t["track"]["controller"] == "pd"
    _equal(got_t["metrics"], here_t.metrics, here_t.metrics)


@pytest.mark.slow
def test_a_sweep_over_plugins_on_local_workers_and_on_dask(
    plugin_dir: Path, registered: None, dask_cluster: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sweeps run as processes (their workers import the plugins); the checks after them run here,
    where the plugins are registered already."""
    campaign = plugin_dir / "campaign.toml"
    reference = {r["run_id"]: r for r in simulate_batch(build_run_specs(load_campaign(campaign)))}
    assert len(reference) == 6 and all(r["status"] == "ok" for r in reference.values())
    for where, extra in (("local", ["--workers", "2"]), ("dask", ["--scheduler", dask_cluster])):
        out = tmp_path / where
        res = _quadctl(["sweep", str(campaign), "--out", str(out), "--plugin", str(plugin_dir / "pd_compiled.py"),
                        "--chunk-size", "2", *extra], tmp_path)
        assert res.returncode == 0, res.stderr
        rows = _rows(out)
        assert rows.keys() == reference.keys(), where
        for rid, row in rows.items():
            _equal(row, reference[rid], reference[rid].keys())
    # An edited plugin is another controller: resuming into the same folder is refused, nothing written.
    edited = tmp_path / "edited"
    edited.mkdir()
    (edited / "campaign.toml").write_text(CAMPAIGN, encoding="utf-8")
    (edited / "pd.py").write_text(BLOCKS["pd"].replace("param(default=2.0,", "param(default=2.1,"), encoding="utf-8")
    before = sorted(p.name for p in (tmp_path / "local" / "runs").iterdir())
    res = _quadctl(["sweep", str(edited / "campaign.toml"), "--out", str(tmp_path / "local"), "--plugin",
                    str(plugin_dir / "pd_compiled.py")], tmp_path)  # a process: here pd is registered already
    assert res.returncode == 2 and "plugin pd.py file" in res.stderr, res.stderr
    assert sorted(p.name for p in (tmp_path / "local" / "runs").iterdir()) == before
    gust = reference["pd/gust/00001"]
    assert gust["velocity_error_max_event"] > 0 and math.isnan(reference["pd/nominal/00000"]["velocity_error_max_event"])

    # One stored run flown again from the folder's manifest, and the same run from the campaign file.
    assert main(["sweep-show", str(tmp_path / "local"), "pd/gust/00001", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["stored_row"] == "equal" and shown["run_id"] == "pd/gust/00001"
    assert sorted(p.suffix for p in (tmp_path / "local" / "show" / "pd_gust_00001").iterdir()) == [
        ".csv", ".json", ".png", ".png", ".png", ".png"]
    assert main(["track", "--campaign", str(campaign), "--scenario", "gust", "--sample", "1",
                 "--controller", "pd-compiled", "--json"]) == 0
    flown = json.loads(capsys.readouterr().out)
    _equal(flown["metrics"], reference["pd-compiled/gust/00001"], flown["metrics"])


def test_a_worker_without_the_file_loads_the_shipped_text(plugin_dir: Path, tmp_path: Path) -> None:
    """A record's text is enough: a worker that cannot see the file imports a copy and finds the controller."""
    script = textwrap.dedent("""
        import pickle, sys
        from quadctl.controllers import controller_names
        from quadctl.plugins import ensure_loaded
        plugin = pickle.loads(sys.stdin.buffer.read())
        assert "pd" not in controller_names()
        ensure_loaded([plugin])
        from quadctl.controllers import controller_class
        print(controller_class("pd").__module__, sys.modules[plugin.module].__file__)
    """)
    import dataclasses
    import pickle

    from quadctl.plugins import Plugin

    record = load_file(plugin_dir / "pd.py")
    moved = dataclasses.replace(record, path=str(tmp_path / "gone" / "pd.py"))  # a path this worker lacks
    assert isinstance(moved, Plugin)
    res = subprocess.run([sys.executable, "-c", script], input=pickle.dumps(moved), capture_output=True,
                         timeout=120, check=False, cwd=tmp_path)
    assert res.returncode == 0, res.stderr.decode()
    module, file = res.stdout.decode().split()
    assert module == record.module and Path(file).read_text(encoding="utf-8") == record.source


def test_an_installed_package_s_entry_point_is_a_controller(plugin_dir: Path, tmp_path: Path) -> None:
    """A distribution declaring ``quadctl.controllers`` entry points: listed, and flown by name."""
    site = tmp_path / "site"
    pkg = site / "labctl"
    pkg.mkdir(parents=True)
    code = BLOCKS["pd"].replace('@register("pd")\n', "")  # the entry point names the class
    (pkg / "__init__.py").write_text(code, encoding="utf-8")
    info = site / "labctl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: labctl\nVersion: 0.1\n", encoding="utf-8")
    (info / "entry_points.txt").write_text("[quadctl.controllers]\nlab-pd = labctl:PD\n", encoding="utf-8")
    env = {**__import__("os").environ, "PYTHONPATH": str(site)}
    listed = _quadctl(["controllers", "--json"], tmp_path, env)
    assert listed.returncode == 0, listed.stderr
    card = next(c for c in json.loads(listed.stdout) if c["name"] == "lab-pd")
    assert card["origin"] == "entry point" and "labctl:PD" in card["source"] and not card["compiled"]
    assert [f["name"] for f in card["config"]] == ["kp", "kd"]
    flown = _quadctl(["attitude", "--controller", "lab-pd", "--duration", "2", "--json"], tmp_path, env)
    assert flown.returncode == 0, flown.stderr
    assert json.loads(flown.stdout)["status"] == "ok"


def test_the_listing_shows_each_controller_s_fields(plugin_dir: Path, tmp_path: Path) -> None:
    res = _quadctl(["controllers", "--plugin", str(plugin_dir / "pd_compiled.py"), "--json"], tmp_path)
    assert res.returncode == 0, res.stderr
    cards = {c["name"]: c for c in json.loads(res.stdout)}
    assert {"pid", "lqr", "fl", "smc", "mpc", "pd-compiled"} <= set(cards)
    assert cards["pd-compiled"]["origin"] == "plugin" and cards["pd-compiled"]["compiled"]
    assert cards["mpc"]["compiled"] is False and cards["lqr"]["compiled"] is True
    kp = next(f for f in cards["pid"]["config"] if f["name"] == "kp")
    assert kp["unit"].startswith("N/rad") and len(kp["default"]) == 3 and "list of 3" in kp["allowed"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["attitude", "--plugin", "missing.py", "--controller", "pd"], "plugin missing.py: no such file"),
        (["attitude", "--plugin", "no_such_module_xyz", "--controller", "pd"], "no module of that name"),
        (["attitude", "--plugin", "raises.py", "--controller", "pd"], "raised ZeroDivisionError"),
        (["attitude", "--controller", "pd"], "unknown controller 'pd'"),
        (["track", "--trajectory", "helix", "--controller", "pdx"], "unknown controller 'pdx'"),
        (["track", "--scenario", "gust"], "give --campaign FILE too"),
        (["track", "--campaign", "campaign.toml", "--scenario", "gust", "--controller", "pd"],
         "campaign.controllers[1]: unknown controller 'pd-compiled'"),  # its plugin is not given
    ],
)
def test_plugin_and_controller_errors_are_one_line(
    args: list[str], message: str, plugin_dir: Path, tmp_path: Path
) -> None:
    (plugin_dir / "raises.py").write_text("x = 1 / 0\n", encoding="utf-8")
    res = _quadctl(args, plugin_dir)
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and message in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_a_controller_defined_in_the_running_script_is_refused_for_workers() -> None:
    from quadctl.controllers import CONTROLLERS, AttitudeController, register
    from quadctl.controllers.registry import plugins_for

    cls = type("ScriptPD", (AttitudeController,), {"__module__": "__main__", "reset": lambda s, dt: None,
                                                   "command": lambda s, t, x, r: x[:3]})
    register("script-pd")(cls)
    try:
        with pytest.raises(ConfigError, match="defined in the script being run"):
            plugins_for(["script-pd"])
        assert plugins_for(["pid", "lqr"]) == ()
    finally:
        CONTROLLERS.pop("script-pd")


def test_a_config_file_names_its_plugin_and_sets_its_fields(
    plugin_dir: Path, registered: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """plugins = [...] at the top of a --config file (relative to it), and [controllers.pd] fields from TOML."""
    folder = tmp_path / "cfg"
    folder.mkdir()
    (folder / "pd.py").write_text(BLOCKS["pd"], encoding="utf-8")  # the same contents: the same module
    (folder / "study.toml").write_text('plugins = ["pd.py"]\n[study]\nduration = 2.0\n[controllers.pd]\nkp = 3.5\n',
                                       encoding="utf-8")
    assert main(["attitude", "--config", str(folder / "study.toml"), "--controller", "pd", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["controller_config"] == {"kp": 3.5, "kd": 0.2} and got["duration"] == 2.0
    (folder / "bad.toml").write_text('plugins = ["pd.py"]\n[controllers.pd]\nkp = "high"\n', encoding="utf-8")
    assert main(["attitude", "--config", str(folder / "bad.toml"), "--controller", "pd"]) == 2
    assert "controllers.pd.kp: expected a finite number (N/rad), got 'high'" in capsys.readouterr().err
