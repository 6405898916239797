"""The attitude study of Section 3.1 and Table 3: five controllers on one plant.

Each controller starts from the same state (angles 20 deg, rates 10 rad/s),
regulates to zero attitude through the input saturation, on the nonlinear
attitude model with the gyroscopic term at U1 = m g. Metrics are those of
:data:`quadctl.metrics.attitude.ATTITUDE_METRICS`, accumulated by the
simulator's loop; a run that fails (:mod:`quadctl.outcome`) is reported as
failed, with its cause, wherever it appears.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.config import to_dict
from quadctl.controllers import make_controller
from quadctl.figure_style import DEFAULT_FILES, FigureFiles
from quadctl.figures import Figure, flights
from quadctl.files import atomic_write, atomic_write_json, atomic_write_text, make_folder
from quadctl.metrics.attitude import ATTITUDE_METRICS
from quadctl.presets import PRESETS
from quadctl.references import tracking_metrics
from quadctl.sim.attitude import AttitudeRun, simulate_attitude
from quadctl.study import Study, StudyRun, load_study

#: Table 3 of the paper: (L2_u, L2_x) per attitude controller.
PAPER_TABLE3: dict[str, tuple[float, float]] = {
    "pid": (1.60, 1.40),
    "lqr": (4.53, 0.41),
    "fl": (5.6, 0.64),
    "smc": (4.35, 0.36),
    "mpc": (3.70, 0.65),
}
#: The controllers in the order of the paper's Figures 4-8.
PAPER_ORDER: tuple[str, ...] = ("pid", "lqr", "fl", "smc", "mpc")
FIGURE_NUMBER: dict[str, int] = {name: 4 + i for i, name in enumerate(PAPER_ORDER)}
#: Span (s) of the second panel of the attitude figures: the transients of the fast controllers end by 0.3 s.
ZOOM_S = 1.0


@dataclass
class AttitudeResult(StudyRun):
    """One controller's run under one study (:data:`~quadctl.metrics.attitude.ATTITUDE_METRICS`)."""

    run: AttitudeRun
    controller_config: dict[str, Any]

    def summary(self, study: Study) -> dict[str, Any]:
        """The JSON object of ``quadctl attitude --json`` (metric names and units from the table)."""
        return {
            "controller": self.controller,
            "preset": self.preset,
            "vehicle": study.vehicle.name,
            "duration": study.config.duration,
            "dt": study.config.dt,
            **self.run.summary(ATTITUDE_METRICS),
            "controller_config": self.controller_config,
            "study": to_dict(study.config),
            "vehicle_parameters": study.vehicle.to_dict(),
            **self.tracking(study),
        }

    def tracking(self, study: Study) -> dict[str, Any]:
        """With a moving reference (the study's ``[reference]``), ``{"reference": its table, "tracking": the
        metrics of :func:`quadctl.references.tracking_metrics`}``; with a constant one, nothing."""
        ref = study.reference
        if not ref.active:
            return {}
        return {"reference": to_dict(ref), "tracking": tracking_metrics(ref, self.run.t, self.run.x[:, :3])}


def run_attitude(study: Study, controller: str, engine: str | None = None) -> AttitudeResult:
    """Run one controller through the Section 3.1 experiment of ``study``."""
    cfg = study.config
    prm = study.vehicle.model_params(cfg.gyro)
    ctrl = make_controller(controller, prm, study.controller_config(controller), study.vehicle.saturation)
    run = simulate_attitude(
        ctrl, prm, study.vehicle.saturation, cfg.initial_state(), cfg.duration, cfg.dt, engine=engine or cfg.engine,
        envelope=study.envelope, torque=study.torque, reference=study.reference, plant_model=study.plant_model(),
    )
    return AttitudeResult(controller=controller, preset=study.preset, run=run, controller_config=to_dict(ctrl.config))


def rankings(values: dict[str, float]) -> list[str]:
    """Controller names from best (smallest) to worst."""
    return sorted(values, key=lambda k: values[k])


#: Columns of a run's time series (:func:`write_run_csv`): s, rad, rad/s, N, N, N m.
RUN_COLUMNS: tuple[str, ...] = ("t", "phi", "theta", "psi", "p", "q", "r", "U2_cmd", "U3_cmd", "U4_cmd", "U2",
                                "U3", "U4")  # fmt: skip


def write_run_csv(run: AttitudeRun, path: Path) -> None:
    """The time series of a run (:data:`RUN_COLUMNS`): t, the 6 states, commanded and saturated inputs."""
    data = np.column_stack([run.t, run.x, run.u_cmd, run.u])
    atomic_write(path, lambda tmp: np.savetxt(tmp, data, delimiter=",", header=",".join(RUN_COLUMNS), comments="",
                                             fmt="%.9g"))


def attitude_figure(res: AttitudeResult, figure: int = 0, zoom_s: float = ZOOM_S) -> Figure:
    """The Euler angles of a run against their reference (Figures 4-8), the first ``zoom_s`` s beside."""
    return flights.attitude(res.run.t, res.run.x[:, :3], res.run.ref[:3], res.controller, res.preset,
                            res.run.outcome, figure, zoom_s)


def overlay_figures(
    results: dict[str, AttitudeResult], study: Study, zoom_s: float = ZOOM_S
) -> tuple[Figure, Figure]:
    """Figures 4-8 overlaid, one colour per controller: the Euler angles, then the applied (U2, U3, U4) with
    the saturation bounds of the study's vehicle; the first ``zoom_s`` s beside the whole run."""
    outcomes = {n: r.run.outcome for n, r in results.items()}
    angles = {n: (r.run.t, r.run.x[:, :3]) for n, r in results.items()}
    inputs = {n: (r.run.t, r.run.u) for n, r in results.items()}
    return (
        flights.overlay_angles(angles, outcomes, study.preset, zoom_s),
        flights.overlay_inputs(inputs, outcomes, study.vehicle.saturation, study.preset, zoom_s),
    )


def write_attitude_outputs(
    res: AttitudeResult, study: Study, out: Path, files: FigureFiles = DEFAULT_FILES
) -> list[Path]:
    """The figure (Euler angles), CSV time series and JSON summary of one attitude run, in ``out``."""
    from quadctl.figures.render_matplotlib import save  # matplotlib only where figures are drawn

    make_folder(out)
    stem = f"attitude_{res.controller}_{res.preset}"
    csv_path, json_path = out / f"{stem}.csv", out / f"{stem}.json"
    write_run_csv(res.run, csv_path)
    atomic_write_json(json_path, res.summary(study))
    return [save(attitude_figure(res), out / stem, files), csv_path, json_path]


def format_table3(results: dict[str, dict[str, AttitudeResult]]) -> str:
    """Table 3 beside the paper's values, both presets, with both rankings."""
    presets = list(results)
    head = f"{'controller':<11}{'paper L2_u':>11}{'paper L2_x':>11}"
    for p in presets:
        head += f"{p + ' L2_u':>17}{p + ' L2_x':>17}"
    lines = [head, "-" * len(head)]
    for name in PAPER_ORDER:
        pu, px = PAPER_TABLE3[name]
        row = f"{name:<11}{pu:>11.2f}{px:>11.2f}"
        for p in presets:
            r = results[p].get(name)
            if r is None:
                row += f"{'-':>17}{'-':>17}"
            else:
                flag = "" if r.run.outcome.ok else "!"
                row += f"{r.metrics['L2_u']:>16.2f}{flag:1}{r.metrics['L2_x']:>16.2f}{flag:1}"
        lines.append(row)
    lines.append("")
    paper_x = {k: v[1] for k, v in PAPER_TABLE3.items()}
    paper_u = {k: v[0] for k, v in PAPER_TABLE3.items()}
    lines.append(f"ranking by L2_x, paper    : {', '.join(rankings(paper_x))}")
    for p in presets:
        ranked = rankings({k: r.metrics["L2_x"] for k, r in results[p].items()})
        lines.append(f"ranking by L2_x, {p:<9}: {', '.join(ranked)}")
    lines.append(f"ranking by L2_u, paper    : {', '.join(rankings(paper_u))}")
    for p in presets:
        ranked = rankings({k: r.metrics["L2_u"] for k, r in results[p].items()})
        lines.append(f"ranking by L2_u, {p:<9}: {', '.join(ranked)}")
    for preset, res in results.items():
        for name, r in res.items():
            if not r.run.outcome.ok:
                lines.append(f"finding: {name} ({preset}) failed: {r.run.reason}; its norms cover the run up to it")
    return "\n".join(lines)


def run_table3(
    out_dir: str | Path,
    presets: Iterable[str] = PRESETS,
    controllers: Iterable[str] = PAPER_ORDER,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
    files: FigureFiles = DEFAULT_FILES,
) -> dict[str, dict[str, AttitudeResult]]:
    """All controllers under each preset: table, JSON metrics, CSV series, Figures 4-8 and their overlays.

    Files are written to ``out_dir`` as each run finishes, so an interruption
    keeps what was computed; the overlays (``overlay_angles_<preset>``,
    ``overlay_inputs_<preset>``) once a preset's controllers have all run.
    """
    from quadctl.figures.render_matplotlib import save  # matplotlib only where figures are drawn

    out = Path(out_dir)
    make_folder(out)
    results: dict[str, dict[str, AttitudeResult]] = {}
    summaries: dict[str, dict[str, Any]] = {}
    for preset in presets:
        study = load_study(preset, config_file, overrides)
        results[preset] = {}
        summaries[preset] = {}
        for name in controllers:
            if progress:
                progress(f"attitude study: {name} ({preset})")
            res = run_attitude(study, name)
            results[preset][name] = res
            summaries[preset][name] = res.summary(study)
            stem = f"fig{FIGURE_NUMBER.get(name, 0):02d}_{name}_{preset}"
            write_run_csv(res.run, out / f"{stem}.csv")
            save(attitude_figure(res, FIGURE_NUMBER.get(name, 0)), out / stem, files)
            paper = {c: {"L2_u": u, "L2_x": x} for c, (u, x) in PAPER_TABLE3.items()}
            atomic_write_json(out / "table3.json", {"paper": paper, "results": summaries})
        angles, inputs = overlay_figures(results[preset], study)
        save(angles, out / f"overlay_angles_{preset}", files)
        save(inputs, out / f"overlay_inputs_{preset}", files)
    table = format_table3(results)
    atomic_write_text(out / "table3.txt", table + "\n")
    return results


def sensitivity(
    out_dir: str | Path,
    durations: Iterable[float] = (5.0, 10.0, 20.0),
    dts: Iterable[float] = (5e-4, 1e-3, 2e-3, 5e-3),
    presets: Iterable[str] = PRESETS,
    controllers: Iterable[str] = PAPER_ORDER,
    config_file: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """How L2_x and L2_u move with the horizon and the step (neither is stated in the paper).

    Writes ``sensitivity.json`` and ``sensitivity.txt`` to ``out_dir``; returns
    {preset: {controller: {"duration,dt": (L2_u, L2_x)}}}.
    """
    out = Path(out_dir)
    make_folder(out)
    durations, dts = list(durations), list(dts)
    table: dict[str, Any] = {}
    lines = []
    for preset in presets:
        table[preset] = {}
        for name in controllers:
            if progress:
                progress(f"sensitivity: {name} ({preset})")
            row: dict[str, tuple[float, float]] = {}
            for duration in durations:
                for dt in dts:
                    study = load_study(preset, config_file, {"duration": duration, "dt": dt})
                    res = run_attitude(study, name)
                    row[f"{duration:g},{dt:g}"] = (res.metrics["L2_u"], res.metrics["L2_x"])
            table[preset][name] = row
    head = f"{'preset':<10}{'ctrl':<5}{'duration s':>11}" + "".join(f"{'dt=' + format(dt, 'g'):>17}" for dt in dts)
    lines += ["L2_u / L2_x by horizon (rows) and step (columns)", head, "-" * len(head)]
    for preset, rows in table.items():
        for name, row in rows.items():
            for duration in durations:
                pairs = [row[f"{duration:g},{dt:g}"] for dt in dts]
                cells = "".join(f"{l2_u:>9.3f}/{l2_x:<7.3f}" for l2_u, l2_x in pairs)
                lines.append(f"{preset:<10}{name:<5}{duration:>11g}{cells}")
    atomic_write_json(out / "sensitivity.json", table)
    atomic_write_text(out / "sensitivity.txt", "\n".join(lines) + "\n")
    return table


__all__ = [
    "PAPER_ORDER",
    "PAPER_TABLE3",
    "RUN_COLUMNS",
    "ZOOM_S",
    "AttitudeResult",
    "attitude_figure",
    "format_table3",
    "overlay_figures",
    "rankings",
    "run_attitude",
    "run_table3",
    "sensitivity",
    "write_attitude_outputs",
    "write_run_csv",
]
