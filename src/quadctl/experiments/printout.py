"""The terminal printouts of one flight: what ``quadctl attitude``, ``track`` and ``sweep-show`` print.

Each function returns text (no printing): the metrics come from the flight's own metric
table (:mod:`quadctl.metrics`), by name, so the printout says what the JSON and CSV say.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def fmt(v: Any, spec: str = ".4g") -> str:
    """A number for a table cell: '-' for None or NaN."""
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def inputs_table(m: dict[str, float], inputs: Sequence[str], l2_prefix: str) -> str:
    """The inputs' rows: L2 norm, peak applied and commanded, share of steps saturated."""
    lines = [f"  {'input':<6}{'L2':>16}{'peak applied':>16}{'peak commanded':>16}{'saturated %':>16}"]
    lines += [f"  {u:<6}{fmt(m[f'{l2_prefix}{u}']):>16}{fmt(m[f'peak_{u}']):>16}{fmt(m[f'peak_cmd_{u}']):>16}"
              f"{100 * m[f'saturated_fraction_{u}']:>16.2f}" for u in inputs]
    return "\n".join(lines)


def compute_line(stats: dict[str, Any]) -> str:
    """The controller's compute time per call (:func:`quadctl.metrics.compute_time_stats`), in one line."""
    run, tr = stats["run"], stats["transient"]
    if not run["calls"] and "replayed_ms_per_call" in stats:
        return (f"  controller compute time per call: {1e3 * stats['replayed_ms_per_call']:.3g} us, "
                f"{100 * stats['share_of_period']:.2g} % of its period (its compiled step replayed on the "
                f"flight's {stats['replayed_calls']} calls, CPU time)")
    if not run["calls"]:
        return "  controller compute time: not measured (a compiled controller runs inside the loop)"
    period = f" against its period of {stats['period_ms']:g} ms" if "period_ms" in stats else ""
    return (f"  controller compute time per call [ms]{period}: run median {fmt(run['median'])}, p99 "
            f"{fmt(run['p99'])}, max {fmt(run['max'])}; first {stats['transient_s']:g} s median {fmt(tr['median'])}, "
            f"p99 {fmt(tr['p99'])}")


def footer(run: Any, out: str | Path | None, files: Sequence[Path]) -> str:
    """The solver's counts (if it has a solver), the run's wall and setup times, the files written."""
    m = run.metrics
    lines = [f"  solver: {run.solver['solves']} solves, {run.solver['unconverged']} unconverged"] if run.solver else []
    lines.append(f"  simulation wall time {m['sim_wall_time_s']:.4f} s (setup {m['setup_time_s']:.3f} s)"
                 + (f"; files in {out}/ ({len(files)} written)" if files else ""))
    return "\n".join(lines)


def _plant(study: Any) -> str:
    """The header's plant, named where it is not the paper's Euler model (``study.plant``)."""
    return "" if study.config.plant == "euler" else f"  plant {study.config.plant}"


def attitude_text(res: Any, study: Any, summary: dict[str, Any]) -> str:
    """One attitude flight (Section 3.1): Table 3's L2 norms, each axis's step metrics, the inputs."""
    m = res.metrics
    cfg = study.config
    lines = [
        f"controller {res.controller}  preset {study.preset}  vehicle {study.vehicle.name}{_plant(study)}  "
        f"duration {cfg.duration:g} s  dt {cfg.dt:g} s  status {res.run.status} {res.run.reason}",
        f"  L2_x = {m['L2_x']:.4f} rad s^0.5   L2_u = {m['L2_u']:.4f} N s^0.5 (Table 3)",
        f"  {'axis':<6}{'L2 error':>16}{'rise time s':>16}{'settling s':>16}{'overshoot %':>16}",
    ]
    lines += [f"  {ang:<6}" + "".join(f"{fmt(m[f'{name}_{ang}']):>16}"
                                      for name in ("L2_x", "rise_time_s", "settling_time_s", "overshoot_pct"))
              for ang in ("phi", "theta", "psi")]
    if "tracking" in summary:
        from quadctl.config import from_dict
        from quadctl.references import AttitudeReference, describe

        ref = from_dict(AttitudeReference, summary["reference"], where="reference")
        tr = summary["tracking"]
        parts = [f"RMS error {fmt(tr['rms_error'])} rad"] + [f"{k} {fmt(v)}" for k, v in tr.items() if k != "rms_error"]
        lines.append(f"  tracking a {describe(ref)}: " + ", ".join(parts))
    lines.append(inputs_table(m, ("U2", "U3", "U4"), "L2_u_"))
    lines.append(compute_line(summary["compute_time_ms"]))
    return "\n".join(lines)


def track_text(res: Any, study: Any, summary: dict[str, Any]) -> str:
    """One closed-loop flight (Section 3.2): velocity and position errors, tilt, attitude error (and, with an IMU,
    the estimate's), inputs."""
    m = res.metrics
    run = f"  campaign {summary['campaign']} run {summary['run_id']}" if "run_id" in summary else ""
    lines = [
        f"trajectory {res.trajectory.name}  controller {res.controller}  preset {study.preset}  "
        f"vehicle {study.vehicle.name}{_plant(study)}  duration {study.track.duration:g} s  "
        f"dt {study.track.dt:g} s{run}  "
        f"status {res.run.status} {res.run.reason}"
    ]
    if summary.get("sampled"):
        lines.append("  sampled plant: " + ", ".join(f"{k} {v:.6g}" for k, v in summary["sampled"].items()))
    lines.append(f"  velocity RMS error after {study.track.transient_s:g} s: x {m['velocity_rms_x']:.4f}  "
                 f"y {m['velocity_rms_y']:.4f}  z {m['velocity_rms_z']:.4f} m/s (norm {m['velocity_rms']:.4f}); "
                 f"whole flight {m['velocity_rms_flight']:.4f} m/s")
    lines.append(f"  position error RMS {m['position_error_rms']:.4f} m, max {m['position_error_max']:.4f} m, "
                 f"final {m['position_error_final']:.4f} m; max tilt {m['max_tilt_deg']:.2f} deg; "
                 f"attitude error RMS {m['attitude_error_rms_deg']:.3f} deg")
    if "estimate_error_rms_deg" in m:
        lines.append("  attitude estimate error RMS / max: " + ", ".join(
            f"{a} {m[f'estimate_error_rms_{a}_deg']:.3f} / {m[f'estimate_error_max_{a}_deg']:.3f}"
            for a in ("roll", "pitch", "yaw")) + " deg (an IMU in the loop)")
    if summary.get("event"):
        start, end = summary["event"]
        lines.append(f"  event window [{start:g}, {end:g}) s: largest velocity error "
                     f"{m['velocity_error_max_event']:.4f} m/s")
    lines.append(inputs_table(m, ("U1", "U2", "U3", "U4"), "L2_"))
    if "compute_time_ms" in summary:
        lines.append(compute_line(summary["compute_time_ms"]))
    return "\n".join(lines)


__all__ = ["attitude_text", "compute_line", "fmt", "footer", "inputs_table", "track_text"]
