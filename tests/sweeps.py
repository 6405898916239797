"""Sweeps for the tests: a finished sweep's folder made in this process (no workers), what the tests of a
sweep's folder start from; a sweep process stopped by a signal once it has written parts (the resume tests)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

from processes import group_gone, start, stop_group


def finished_sweep(folder: Path, campaign_text: str) -> Path:
    """``folder/out``, the finished sweep of the campaign ``campaign_text`` (written to ``folder/c.toml``)."""
    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.runs import build_run_specs
    from quadctl.campaign.storage import ResultStore, make_manifest
    from quadctl.sim.batch import simulate_batch

    (folder / "c.toml").write_text(campaign_text, encoding="utf-8")
    campaign = load_campaign(folder / "c.toml")
    specs = build_run_specs(campaign)
    with ResultStore(folder / "out", make_manifest(campaign)) as store:
        store.write_part(simulate_batch(specs), specs)
    return folder / "out"


def parts(out: Path) -> int:
    """The number of finished result parts in the sweep folder ``out``."""
    return len(list((out / "runs").glob("part-*.parquet"))) if (out / "runs").is_dir() else 0


def wait_parts(p: subprocess.Popen[str], out: Path, n: int, timeout: float = 180.0) -> None:
    """Wait until ``out`` holds ``n`` parts, while the sweep ``p`` runs."""
    deadline = time.monotonic() + timeout
    while parts(out) < n:
        assert p.poll() is None, f"the sweep ended before writing {n} parts: {p.communicate()[1]}"
        assert time.monotonic() < deadline, "no parts in time"
        time.sleep(0.01)


def interrupt(cmd: list[str], env: dict[str, str], out: Path, n: int, sig: int, delay: float = 0.0) -> str:
    """Start ``cmd``, wait until ``out`` holds ``n`` parts (and ``delay`` s more), send ``sig``; its stderr.

    Every process of the sweep (parent and workers) must be gone shortly after: an orphaned worker
    notices its parent's death and exits by itself.
    """
    p = start(cmd, env)
    try:
        wait_parts(p, out, n)
        time.sleep(delay)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
        assert group_gone(p.pid), "the sweep's workers must exit with it"
    finally:
        stop_group(p)
    if sig == signal.SIGTERM:
        assert p.returncode == 130 and "interrupted" in err, err
    return err
