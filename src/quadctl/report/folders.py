"""Reading a study's output folder for its report: which kind of folder it is, and what it holds.

Kinds, each detected by the files its command writes:

* ``paper`` (``quadctl paper --out DIR``): ``DIR/table3/table3.json`` (the
  paper's Table 3 and one summary per preset and controller), the time series
  ``DIR/table3/figNN_<controller>_<preset>.csv``, the flights of
  ``DIR/closed_loop/`` and ``DIR/summary.txt``; either part may be missing
  (``quadctl paper table3``, ``quadctl paper closed-loop``);
* ``track`` (``quadctl track ... --out DIR``): one or more flights,
  ``DIR/<trajectory>_<controller>_<preset>.json`` with the ``.csv`` beside it;
* ``sweep`` (``quadctl sweep CAMPAIGN --out DIR``): ``DIR/manifest.json`` and
  the rows of ``DIR/runs/*.parquet``;
* ``tune`` (``quadctl tune TUNE --out DIR``): ``DIR/tuning.json`` and, once the
  tuning has finished, ``DIR/results.json`` and ``DIR/summary.txt``;
* ``margins`` (``quadctl margins MARGINS --out DIR``): ``DIR/margins.json`` and, once the
  searches have finished, ``DIR/results.json`` and ``DIR/summary.txt``;
* ``attitude`` (``quadctl attitude ... --out DIR``): one or more runs,
  ``DIR/attitude_<controller>_<preset>.json`` with the ``.csv`` beside it;
* ``analysis`` (``quadctl analyze ... --out DIR``): one or more analyses,
  ``DIR/analysis_<controller>_<preset>.json`` (with each loop's Bode data).

:func:`folder_kind` names the kind, :data:`READERS` reads each. A missing,
unreadable or malformed file is a :class:`~quadctl.errors.ConfigError` naming it.
A run's numbers are read back into the objects the run used (:meth:`Run.vehicle`:
its saturation bounds in N and N m, whatever scale its vehicle file stated them in;
:meth:`Run.outcome`), never drawn from the raw tables.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from quadctl.analysis import LoopAnalysis
from quadctl.errors import ConfigError
from quadctl.experiments.attitude_study import RUN_COLUMNS
from quadctl.experiments.closed_loop_study import TRACK_COLUMNS
from quadctl.metrics.table import Metric
from quadctl.outcome import Outcome
from quadctl.params import Vehicle, vehicle_from_dict

#: Keys of a run summary the report reads, in the attitude study and in a flight.
SUMMARY_KEYS: tuple[str, ...] = (
    "preset",
    "vehicle",
    "duration",
    "dt",
    "status",
    "cause",
    "reason",
    "metrics",
    "units",
    "vehicle_parameters",
)
ATTITUDE_KEYS: tuple[str, ...] = (*SUMMARY_KEYS, "controller_config", "study")
FLIGHT_KEYS: tuple[str, ...] = (*SUMMARY_KEYS, "trajectory", "controller", "track")


def checked(summary: Any, keys: tuple[str, ...], where: str) -> dict[str, Any]:
    """A run summary holding ``keys``; ConfigError naming the missing ones (an older quadctl's file)."""
    missing = [k for k in keys if not isinstance(summary, dict) or k not in summary]
    if missing:
        raise ConfigError(
            f"{where}: the run summary lacks {', '.join(missing)}; run the study again with this quadctl"
        )
    return summary


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from a study's folder; ConfigError naming the file if it is missing or malformed."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: missing") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: unreadable ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a JSON object")
    return data


def read_series(path: Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """A CSV time series by column name; its header must start with ``columns`` (the columns after them, an IMU
    flight's estimate, are read too)."""
    try:
        with path.open(encoding="utf-8") as fh:
            header = tuple(fh.readline().strip().split(","))
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except FileNotFoundError:
        raise ConfigError(f"{path}: missing") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: unreadable time series ({exc})") from None
    if header[:len(columns)] != columns or data.shape[1] != len(header):
        raise ConfigError(f"{path}: expected the columns {','.join(columns)}, found {','.join(header)}")
    return {name: data[:, i] for i, name in enumerate(header)}


@dataclass(frozen=True)
class Run:
    """One run of a study: its JSON summary and its time series by column (SI units, angles in rad)."""

    name: str
    summary: dict[str, Any]
    series: dict[str, np.ndarray]

    def vehicle(self) -> Vehicle:
        """The vehicle the run flew, rebuilt and validated from its recorded parameters."""
        return vehicle_from_dict(self.summary["vehicle_parameters"], source=f"{self.name}.json: vehicle_parameters")

    def outcome(self) -> Outcome:
        """How the run ended: status, cause, the time reached (s) and the reason."""
        s = self.summary
        return Outcome(s["status"], s["cause"], float(s["metrics"]["t_end"]), s["reason"])


@dataclass(frozen=True)
class PaperFolder:
    """``quadctl paper``'s output: Table 3 (``paper`` values, ``attitude`` runs by preset and controller),
    the closed-loop ``flights`` and the text of ``summary.txt`` ("" if absent)."""

    path: Path
    paper: dict[str, dict[str, float]]
    attitude: dict[str, dict[str, Run]]
    flights: list[Run]
    summary_text: str


@dataclass(frozen=True)
class RunsFolder:
    """The output of ``quadctl track --out`` (flights) or ``quadctl attitude --out`` (runs of the attitude
    study): one or more runs."""

    path: Path
    runs: list[Run]


@dataclass(frozen=True)
class SweepFolder:
    """``quadctl sweep``'s output: the manifest, the result rows as read (``table``) and by column (``rows``,
    numpy arrays: text as objects, identifiers as integers, metrics and parameters as floats, NaN where a
    parameter is not sampled)."""

    path: Path
    manifest: dict[str, Any]
    table: pa.Table
    rows: dict[str, np.ndarray]

    @property
    def controllers(self) -> list[str]:
        """The compared controllers, in the campaign's order."""
        return list(self.manifest["resolved"]["campaign"]["controllers"])

    @property
    def scenarios(self) -> list[str]:
        """The scenarios, in the campaign's order."""
        return [s["name"] for s in self.manifest["resolved"]["scenarios"]]

    @property
    def metrics(self) -> list[str]:
        """The metrics the campaign summarises."""
        return list(self.manifest["resolved"]["campaign"]["metrics"])

    @property
    def parameters(self) -> list[str]:
        """The sampled parameters, as their row columns (``param_mass``, ...)."""
        return [f"param_{p}" for p in self.manifest["param_columns"]]

    @property
    def kind(self) -> str:
        """The campaign's kind (:mod:`quadctl.campaign.kinds`): ``track`` or ``attitude``."""
        from quadctl.campaign.storage import manifest_kind

        return manifest_kind(self.manifest)

    def metric(self, name: str) -> Metric:
        """The declared metric ``name`` of the rows (its unit and meaning), of the campaign's kind."""
        from quadctl.campaign.kinds import metric_of

        return metric_of(self.kind, name)


@dataclass(frozen=True)
class TuneFolder:
    """``quadctl tune``'s output: ``results`` (results.json: fronts, presets, held-out numbers, checked by
    :func:`check_results`), ``settings`` (the [tune] table of tuning.json) and the text of summary.txt."""

    path: Path
    results: dict[str, Any]
    settings: dict[str, Any]
    summary_text: str


@dataclass(frozen=True)
class MarginsFolder:
    """``quadctl margins``'s output: ``results`` (results.json: per controller and axis the margin, its
    interval and every level flown, checked by :func:`check_margin_results`), ``settings`` (the [margins]
    table of margins.json) and the text of summary.txt."""

    path: Path
    results: dict[str, Any]
    settings: dict[str, Any]
    summary_text: str


@dataclass(frozen=True)
class AnalysisFolder:
    """``quadctl analyze --out``'s output: one or more analyses at hover, by file stem."""

    path: Path
    analyses: dict[str, LoopAnalysis]


def _json_object(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def _is_flight_summary(path: Path) -> bool:
    data = _json_object(path)
    return data is not None and {"trajectory", "controller", "metrics", "units"} <= set(data)


def _is_attitude_summary(path: Path) -> bool:
    data = _json_object(path)
    return data is not None and {"controller", "controller_config", "study", "metrics"} <= set(data)


def _is_analysis(path: Path) -> bool:
    data = _json_object(path)
    return data is not None and {"controller", "poles", "axes", "plant", "loop"} <= set(data)


def _flights(folder: Path) -> list[Run]:
    runs = []
    for path in sorted(folder.glob("*.json")):
        if _is_flight_summary(path):
            summary = checked(read_json(path), FLIGHT_KEYS, str(path))
            runs.append(Run(path.stem, summary, read_series(path.with_suffix(".csv"), TRACK_COLUMNS)))
    return runs


#: What each kind of folder holds, as :func:`folder_kind` tells them apart (in this order).
KINDS: dict[str, str] = {
    "sweep": "manifest.json of quadctl sweep",
    "tune": "tuning.json of quadctl tune",
    "margins": "margins.json of quadctl margins",
    "paper": "table3/table3.json or closed_loop/ of quadctl paper",
    "track": "<trajectory>_<controller>_<preset>.json of quadctl track --out",
    "attitude": "attitude_<controller>_<preset>.json of quadctl attitude --out",
    "analysis": "analysis_<controller>_<preset>.json of quadctl analyze --out",
}


def folder_kind(path: Path) -> str:
    """The kind of study folder (a key of :data:`KINDS`); ConfigError for a folder that is no study's output."""
    if not path.is_dir():
        raise ConfigError(f"{path}: no such folder")
    if (path / "manifest.json").exists():
        return "sweep"
    if (path / "tuning.json").exists():
        return "tune"
    if (path / "margins.json").exists():
        return "margins"
    if (path / "table3" / "table3.json").exists() or (path / "closed_loop").is_dir():
        return "paper"
    if any(_is_flight_summary(p) for p in path.glob("*.json")):
        return "track"
    if any(_is_attitude_summary(p) for p in path.glob("attitude_*.json")):
        return "attitude"
    if any(_is_analysis(p) for p in path.glob("analysis_*.json")):
        return "analysis"
    raise ConfigError(f"{path}: not a study's output folder (found none of {'; '.join(KINDS.values())})")


def read_paper(path: Path) -> PaperFolder:
    """The output of ``quadctl paper`` in ``path``."""
    table3 = path / "table3" / "table3.json"
    paper: dict[str, dict[str, float]] = {}
    attitude: dict[str, dict[str, Run]] = {}
    if table3.exists():
        data = read_json(table3)
        if not isinstance(data.get("paper"), dict) or not isinstance(data.get("results"), dict):
            raise ConfigError(f"{table3}: expected the keys 'paper' and 'results'")
        paper = data["paper"]
        for preset, by_ctrl in data["results"].items():
            attitude[preset] = {}
            for ctrl, summary in by_ctrl.items():
                csvs = sorted(table3.parent.glob(f"fig*_{ctrl}_{preset}.csv"))
                if not csvs:
                    raise ConfigError(f"{table3.parent}: missing the time series fig*_{ctrl}_{preset}.csv")
                checked(summary, ATTITUDE_KEYS, f"{table3}: results.{preset}.{ctrl}")
                attitude[preset][ctrl] = Run(csvs[0].stem, summary, read_series(csvs[0], RUN_COLUMNS))
    flights = _flights(path / "closed_loop") if (path / "closed_loop").is_dir() else []
    if not attitude and not flights:
        raise ConfigError(
            f"{path}: a paper study's folder without results (table3/table3.json, closed_loop/*.json)"
        )
    summary = path / "summary.txt"
    return PaperFolder(
        path, paper, attitude, flights, summary.read_text(encoding="utf-8") if summary.exists() else ""
    )


def read_track(path: Path) -> RunsFolder:
    """The flights of ``quadctl track --out`` in ``path``."""
    return RunsFolder(path, _flights(path))


def read_sweep(path: Path) -> SweepFolder:
    """The manifest and the result rows of ``quadctl sweep`` in ``path``."""
    from quadctl.campaign.storage import read_results, require_manifest
    from quadctl.campaign.streamed_summary import IN_MEMORY_ROWS, streamed

    manifest = require_manifest(path)  # a StorageError names what is wrong with the folder
    if streamed(manifest):
        raise ConfigError(f"{path}: a campaign of {manifest['runs']} runs is too large for a report page, which "
                          f"holds every run (at most {IN_MEMORY_ROWS}); its summary is in summary.txt|csv|json, "
                          f"and `quadctl sweep-summary {path}` draws summary.png")
    table = read_results(path)
    if table.num_rows == 0:
        raise ConfigError(f"{path}: the sweep has no finished runs yet (runs/*.parquet)")
    rows = {}
    for name in table.column_names:
        column = table.column(name)
        text = pa.types.is_string(column.type)
        rows[name] = (
            np.asarray(column.to_pylist(), dtype=object) if text else column.to_numpy(zero_copy_only=False)
        )
    return SweepFolder(path, manifest, table, rows)


def _number(value: object, where: str, null: bool = True) -> None:
    if value is None and null or isinstance(value, (int, float)) and not isinstance(value, bool):
        return
    raise ConfigError(f"{where}: expected a number{' or null' if null else ''}, got {value!r}")


def _mapping(value: object, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected an object, got {value!r}")
    return value


def _score(value: object, where: str) -> None:
    """A score of results.json: null, or an object with the numbers L2_x, L2_u and the count failed."""
    if value is None:
        return
    score = _mapping(value, where)
    for key, null in (("L2_x", True), ("L2_u", True), ("failed", False)):
        if key not in score:
            raise ConfigError(f"{where}: missing {key}")
        _number(score[key], f"{where}.{key}", null)


def _helices(value: object, where: str) -> None:
    for helix, flight in _mapping(value, where).items():
        if flight is not None:
            _number(_mapping(flight, f"{where}.{helix}").get("velocity_rms"), f"{where}.{helix}.velocity_rms")


def check_results(data: dict[str, Any], where: str) -> dict[str, Any]:
    """results.json as the report reads it (its keys in :func:`quadctl.report.pages.tune_tables`); ConfigError
    naming the first value of the wrong type, e.g. ``fronts.pid[0].score.L2_x``."""
    for c, points in _mapping(data["fronts"], f"{where}: fronts").items():
        if not isinstance(points, list):
            raise ConfigError(f"{where}: fronts.{c}: expected a list of front points, got {points!r}")
        for i, p in enumerate(points):
            at = f"{where}: fronts.{c}[{i}]"
            _number(_mapping(p, at).get("budget"), f"{at}.budget", null=False)
            _score(p.get("score"), f"{at}.score")
            _score(p.get("held_out"), f"{at}.held_out")
            _helices(p.get("helices") or {}, f"{at}.helices")
    for key in ("presets", "held_out_presets"):
        for c, by in _mapping(data[key], f"{where}: {key}").items():
            for preset, score in _mapping(by, f"{where}: {key}.{c}").items():
                _score(score, f"{where}: {key}.{c}.{preset}")
    for c, flights in _mapping(data.get("preset_helices") or {}, f"{where}: preset_helices").items():
        _helices(flights, f"{where}: preset_helices.{c}")
    return data


def read_tune(path: Path) -> TuneFolder:
    """The results of ``quadctl tune`` in ``path`` (ConfigError while the tuning has not finished)."""
    results = path / "results.json"
    if not results.exists():
        raise ConfigError(f"{path}: the tuning has not finished (no results.json); rerun quadctl tune to finish it")
    data = check_results(checked(read_json(results), ("fronts", "presets", "held_out_presets"), str(results)),
                         str(results))
    manifest = path / "tuning.json"
    settings = _mapping(read_json(manifest).get("tune"), f"{manifest}: tune")
    if not isinstance(settings.get("preset"), str) or not isinstance(settings.get("budgets"), list):
        raise ConfigError(f"{manifest}: tune: expected the tuning's preset and budgets")
    for i, b in enumerate(settings["budgets"]):
        _number(b, f"{manifest}: tune.budgets[{i}]", null=False)
    summary = path / "summary.txt"
    return TuneFolder(path, data, settings, summary.read_text(encoding="utf-8") if summary.exists() else "")


def _list(value: object, where: str, length: int | None = None) -> list[Any]:
    if not isinstance(value, list) or length is not None and len(value) != length:
        what = "a list" if length is None else f"a list of {length}"
        raise ConfigError(f"{where}: expected {what}, got {value!r}")
    return value


def _text(value: object, where: str) -> None:
    if not isinstance(value, str):
        raise ConfigError(f"{where}: expected a text, got {value!r}")


def check_margin_results(data: dict[str, Any], where: str) -> dict[str, Any]:
    """results.json of a margins study as the report reads it (:func:`quadctl.report.pages.margins_page`):
    ``controllers``; ``axes[i]``: ``name``, ``unit``, ``range``, ``p``; ``results[i]``: ``controller``,
    ``axis``, ``unit``, ``status`` (texts), ``p``, ``flights``, ``level_confidence`` (numbers), ``margin``
    (a number or null), ``interval`` (two of them), ``levels[j]``: ``level``, ``successes``, ``trials``,
    ``rate``, ``wilson`` (two numbers), ``verdict``, ``causes`` (text -> count); ConfigError naming the first
    value of the wrong type, e.g. ``results[0].levels[2].rate``."""
    for i, c in enumerate(_list(data["controllers"], f"{where}: controllers")):
        _text(c, f"{where}: controllers[{i}]")
    for i, a in enumerate(_list(data["axes"], f"{where}: axes")):
        at = f"{where}: axes[{i}]"
        _mapping(a, at)
        for key in ("name", "unit"):
            _text(a.get(key), f"{at}.{key}")
        for k, v in enumerate(_list(a.get("range"), f"{at}.range", 2)):
            _number(v, f"{at}.range[{k}]", null=False)
        _number(a.get("p"), f"{at}.p", null=False)
    for i, r in enumerate(_list(data["results"], f"{where}: results")):
        at = f"{where}: results[{i}]"
        _mapping(r, at)
        for key in ("controller", "axis", "unit", "status"):
            _text(r.get(key), f"{at}.{key}")
        for key in ("p", "flights", "level_confidence"):
            _number(r.get(key), f"{at}.{key}", null=False)
        _number(r.get("margin"), f"{at}.margin")
        for k, v in enumerate(_list(r.get("interval"), f"{at}.interval", 2)):
            _number(v, f"{at}.interval[{k}]")
        for j, lv in enumerate(_list(r.get("levels"), f"{at}.levels")):
            lat = f"{at}.levels[{j}]"
            _mapping(lv, lat)
            for key in ("level", "successes", "trials", "rate"):
                _number(lv.get(key), f"{lat}.{key}", null=False)
            for k, v in enumerate(_list(lv.get("wilson"), f"{lat}.wilson", 2)):
                _number(v, f"{lat}.wilson[{k}]", null=False)
            _text(lv.get("verdict"), f"{lat}.verdict")
            for cause, n in _mapping(lv.get("causes"), f"{lat}.causes").items():
                _number(n, f"{lat}.causes.{cause}", null=False)
    for controller, margin in _mapping(data.get("linear_delay_margins") or {},
                                       f"{where}: linear_delay_margins").items():
        at = f"{where}: linear_delay_margins.{controller}"
        for key, value in _mapping(margin, at).items():
            if not isinstance(value, (str, bool)):
                _number(value, f"{at}.{key}")
    for k, note in enumerate(_list(data.get("linear_notes") or [], f"{where}: linear_notes")):
        _text(note, f"{where}: linear_notes[{k}]")
    return data


def read_margins(path: Path) -> MarginsFolder:
    """The results of ``quadctl margins`` in ``path`` (ConfigError while the searches have not finished)."""
    results = path / "results.json"
    if not results.exists():
        raise ConfigError(f"{path}: the margins study has not finished (no results.json); rerun quadctl margins "
                          "to finish it")
    data = check_margin_results(checked(read_json(results), ("controllers", "axes", "results"), str(results)),
                                str(results))
    manifest = path / "margins.json"
    settings = _mapping(read_json(manifest).get("margins"), f"{manifest}: margins")
    summary = path / "summary.txt"
    return MarginsFolder(path, data, settings, summary.read_text(encoding="utf-8") if summary.exists() else "")


def read_attitude(path: Path) -> RunsFolder:
    """The runs of ``quadctl attitude --out`` in ``path``."""
    runs = []
    for p in sorted(path.glob("attitude_*.json")):
        if _is_attitude_summary(p):
            summary = checked(read_json(p), (*ATTITUDE_KEYS, "controller"), str(p))
            runs.append(Run(p.stem, summary, read_series(p.with_suffix(".csv"), RUN_COLUMNS)))
    return RunsFolder(path, runs)


def read_analysis(path: Path) -> AnalysisFolder:
    """The analyses of ``quadctl analyze --out`` in ``path``, rebuilt with their loops' curves."""
    analyses = {}
    for p in sorted(path.glob("analysis_*.json")):
        if not _is_analysis(p):
            continue
        try:
            analyses[p.stem] = LoopAnalysis.from_json(read_json(p))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(f"{p}: not an analysis with its loops' curves ({type(exc).__name__}: {exc}); "
                              "run quadctl analyze --out again with this quadctl") from None
    return AnalysisFolder(path, analyses)


#: How each kind of folder is read (:func:`folder_kind`).
READERS: dict[str, Callable[[Path], Any]] = {"paper": read_paper, "track": read_track, "sweep": read_sweep,
                                             "tune": read_tune, "margins": read_margins,
                                             "attitude": read_attitude, "analysis": read_analysis}


__all__ = [
    "ATTITUDE_KEYS",
    "FLIGHT_KEYS",
    "KINDS",
    "READERS",
    "SUMMARY_KEYS",
    "AnalysisFolder",
    "MarginsFolder",
    "PaperFolder",
    "RunsFolder",
    "Run",
    "SweepFolder",
    "TuneFolder",
    "check_margin_results",
    "check_results",
    "checked",
    "folder_kind",
    "read_analysis",
    "read_attitude",
    "read_json",
    "read_margins",
    "read_paper",
    "read_series",
    "read_sweep",
    "read_track",
    "read_tune",
]
