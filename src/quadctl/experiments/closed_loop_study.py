"""The closed-loop study of Section 3.2: the whole vehicle flies the two helices.

The paper's architecture is the outer velocity loop around the sliding-mode
attitude controller (``track.controller``); any registered controller can be
put inside. Figures 9-12 (trajectory 1, the ascent helix) and 13-16
(trajectory 2, the complex ascent helix): velocities against references, the
3D path, the commands, the Euler angles against their references.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.config import to_dict
from quadctl.controllers import make_controller
from quadctl.figure_style import DEFAULT_FILES, FigureFiles
from quadctl.figures import Figure, flights
from quadctl.figures.flights import FlightSeries
from quadctl.files import atomic_write, atomic_write_json, atomic_write_text, make_folder
from quadctl.metrics.estimation import ESTIMATOR_METRICS
from quadctl.metrics.flight import FLIGHT_METRICS
from quadctl.outer_loop import outer_loop_for
from quadctl.sim.closed_loop import TrackRun, simulate_track
from quadctl.study import Study, StudyRun
from quadctl.trajectories import Trajectory, resolve_trajectory

#: First figure number of each paper trajectory (velocities, 3D, commands, angles follow).
PAPER_FIGURES: dict[str, int] = {"helix": 9, "complex-helix": 13}


@dataclass
class TrackResult(StudyRun):
    """One flight under one study (:data:`~quadctl.metrics.flight.FLIGHT_METRICS`) and its trajectory."""

    run: TrackRun
    trajectory: Trajectory

    def summary(self, study: Study) -> dict[str, Any]:
        """The JSON object of ``quadctl track --json`` (metric names and units from the table; a flight with an
        IMU's from the estimator's too)."""
        run = self.run.summary(FLIGHT_METRICS)
        if self.run.estimate is not None:
            run["units"] = {**run["units"], **ESTIMATOR_METRICS.units}
        return {
            "controller": self.controller,
            "trajectory": self.trajectory.name,
            "preset": self.preset,
            "vehicle": study.vehicle.name,
            "plant": study.config.plant,
            "duration": study.track.duration,
            "dt": study.track.dt,
            **run,
            "track": {**to_dict(study.track), "controller": self.controller},
            "outer_loop": to_dict(study.outer_loop),
            "envelope": to_dict(study.envelope),
            "vehicle_parameters": study.vehicle.to_dict(),
        }


def run_track(
    study: Study,
    trajectory: str | Path | Trajectory,
    controller: str | None = None,
    engine: str = "auto",
) -> TrackResult:
    """Fly one trajectory with one attitude controller under ``study``."""
    study.track.check("track")
    traj = resolve_trajectory(trajectory)
    traj.check_covers(study.track.duration, "track.duration")
    name = controller or study.track.controller
    prm = study.vehicle.model_params(study.config.gyro)
    ctrl = make_controller(name, prm, study.controller_config(name), study.vehicle.saturation)
    run = simulate_track(
        ctrl,
        outer_loop_for(ctrl, prm, study.outer_loop),
        prm,
        study.vehicle.saturation,
        traj,
        study.track.duration,
        study.track.dt,
        rate_reference=study.track.rate_reference,
        engine=engine,
        envelope=study.envelope,
        transient_s=study.track.transient_s,
        plant_model=study.plant_model(),
    )
    return TrackResult(controller=name, preset=study.preset, run=run, trajectory=traj)


#: Columns of a flight's time series (:func:`write_track_csv`), SI units (angles in rad).
TRACK_COLUMNS: tuple[str, ...] = (
    "t", "X", "Y", "Z", "Xd", "Yd", "Zd", "phi", "theta", "psi", "p", "q", "r", "Xd_ref", "Yd_ref", "Zd_ref",
    "X_ref", "Y_ref", "Z_ref", "phi_ref", "theta_ref", "psi_ref", "U1_cmd", "U2_cmd", "U3_cmd", "U4_cmd",
    "U1", "U2", "U3", "U4",
)  # fmt: skip


#: Columns a flight with an IMU adds (:data:`quadctl.sensors.stage.ESTIMATE_COLUMNS`): the estimated angles
#: and the rates the controller saw (rad, rad/s), the gyro-bias estimate and the true gyro bias (rad/s).
ESTIMATE_CSV_COLUMNS: tuple[str, ...] = (
    "phi_hat", "theta_hat", "psi_hat", "p_hat", "q_hat", "r_hat", "bias_p_hat", "bias_q_hat", "bias_r_hat",
    "bias_p", "bias_q", "bias_r",
)  # fmt: skip


def track_columns(res: TrackResult) -> dict[str, np.ndarray]:
    """The time series of a flight by column (:data:`TRACK_COLUMNS`): t, the 12 states, velocity, position and
    attitude references, inputs, then for a flight with an IMU its estimate (:data:`ESTIMATE_CSV_COLUMNS`);
    what its CSV holds and its figures draw."""
    r = res.run
    parts = [r.t, r.x, r.vref, r.pref, r.att_ref, r.u_cmd, r.u]
    names = TRACK_COLUMNS
    if r.estimate is not None:
        parts += [r.estimate["x_hat"], r.estimate["gyro_bias_hat"], r.estimate["gyro_bias"]]
        names += ESTIMATE_CSV_COLUMNS
    data = np.column_stack(parts)
    return {name: data[:, i] for i, name in enumerate(names)}


def write_track_csv(res: TrackResult, path: Path) -> None:
    """The time series of a flight (:func:`track_columns`) as CSV."""
    columns = track_columns(res)
    data = np.column_stack(list(columns.values()))
    atomic_write(path, lambda tmp: np.savetxt(tmp, data, delimiter=",", header=",".join(columns), comments="",
                                             fmt="%.9g"))


def flight_series(columns: Mapping[str, np.ndarray]) -> FlightSeries:
    """The signals a flight's figures draw, from its columns (:func:`track_columns`, or its CSV read back)."""
    def cols(*names: str) -> np.ndarray:
        return np.column_stack([columns[n] for n in names])

    return FlightSeries(columns["t"], cols("X", "Y", "Z"), cols("X_ref", "Y_ref", "Z_ref"), cols("Xd", "Yd", "Zd"),
                        cols("Xd_ref", "Yd_ref", "Zd_ref"), cols("phi", "theta", "psi"),
                        cols("phi_ref", "theta_ref", "psi_ref"), cols("U1", "U2", "U3", "U4"))


def track_figures(res: TrackResult, study: Study, first_figure: int | None = None) -> dict[str, Figure]:
    """The four figures of a flight by name (velocity, path3d, commands, angles), as Figures 9-12 or 13-16.

    The time series show the first ``study.track.transient_s`` s beside the whole flight; the inputs the
    saturation bounds of the study's vehicle.
    """
    label = flights.flight_label(res.trajectory.name, res.controller, res.preset, res.run.outcome)
    return flights.flight_figures(flight_series(track_columns(res)), study.vehicle.saturation, label, first_figure,
                                  study.track.transient_s or None)


def write_track_outputs(
    res: TrackResult, study: Study, out: Path, first_figure: int | None = None, files: FigureFiles = DEFAULT_FILES
) -> list[Path]:
    """Figures (velocities, 3D path, commands, Euler angles), CSV and JSON of one flight."""
    from quadctl.figures.render_matplotlib import save  # matplotlib only where figures are drawn

    make_folder(out)
    stem = f"{res.trajectory.name}_{res.controller}_{res.preset}"
    paths = []
    for i, (suffix, fig) in enumerate(track_figures(res, study, first_figure).items()):
        prefix = "" if first_figure is None else f"fig{first_figure + i:02d}_"
        paths.append(save(fig, out / f"{prefix}{stem}_{suffix}", files))
    csv_path = out / f"{stem}.csv"
    write_track_csv(res, csv_path)
    json_path = out / f"{stem}.json"
    atomic_write_json(json_path, res.summary(study))
    return [*paths, csv_path, json_path]


def format_track_table(results: list[TrackResult]) -> str:
    """Velocity RMS (after the transient), position error, peak tilt and saturation of each flight."""
    columns = ("velocity_rms_x", "velocity_rms_y", "velocity_rms_z", "position_error_rms", "max_tilt_deg",
               "saturated_fraction")
    head = f"{'trajectory':<14}{'inner':<6}{'preset':<10}{'status':<9}" + "".join(f"{c:>20}" for c in columns)
    lines = [head, "-" * len(head)]
    for res in results:
        m = res.metrics
        lines.append(f"{res.trajectory.name:<14}{res.controller:<6}{res.preset:<10}{res.run.status:<9}"
                     + "".join(f"{m[c]:>20.4g}" for c in columns))
    units = FLIGHT_METRICS.units
    lines.append("(" + ", ".join(f"{c} in {units[c]}" for c in columns)
                 + "; velocities after the transient; docs/metrics.md)")
    for res in results:
        if not res.run.outcome.ok:
            lines.append(f"finding: {res.controller} on {res.trajectory.name} ({res.preset}) failed: {res.run.reason}")
    return "\n".join(lines)


def run_paper_tracks(
    studies: list[Study],
    out: str | Path,
    progress: Callable[[str], None] | None = None,
    files: FigureFiles = DEFAULT_FILES,
) -> list[TrackResult]:
    """Both helices with the paper's architecture under each study (preset): Figures 9-16, CSV, JSON,
    and one table of every flight (closed_loop.txt)."""
    out = Path(out)
    results = []
    for study in studies:
        for traj, first in PAPER_FIGURES.items():
            if progress:
                progress(f"closed loop: {traj} with {study.track.controller} ({study.preset})")
            res = run_track(study, traj)
            write_track_outputs(res, study, out, first, files)
            results.append(res)
    atomic_write_text(out / "closed_loop.txt", format_track_table(results) + "\n")
    return results


__all__ = [
    "PAPER_FIGURES",
    "ESTIMATE_CSV_COLUMNS",
    "TRACK_COLUMNS",
    "TrackResult",
    "flight_series",
    "format_track_table",
    "run_paper_tracks",
    "run_track",
    "track_columns",
    "track_figures",
    "write_track_csv",
    "write_track_outputs",
]
