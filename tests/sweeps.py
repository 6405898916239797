"""A finished sweep's folder, made in this process (no workers): what the tests of a sweep's folder start from."""

from __future__ import annotations

from pathlib import Path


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
