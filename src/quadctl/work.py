"""How much work and memory a command asks for, estimated and refused before anything starts.

A single flight (``attitude``, ``track``, ``sweep-show``) keeps its whole time
series; with ``--out`` matplotlib draws every sample of it. A sweep keeps the
spec of every run in memory while its workers fly them. Past the limits below
the command is refused at once with the numbers (exit 2), instead of running
for hours or growing until the machine swaps; ``--allow-large`` lifts the
limits for a user who means it.

The per-step and per-run figures are measured (peak resident memory of
``quadctl track`` at 20 s and 200 s, and of building a campaign's run specs;
docs/campaigns.md), rounded up.
"""

from __future__ import annotations

from quadctl.errors import QuadctlError

#: Memory of a logged flight per simulation step (bytes): its time series and references, with copies.
LOG_BYTES_PER_STEP = 300
#: Memory per simulation step of a logged flight's figures (bytes): matplotlib's copies of every sample.
FIGURE_BYTES_PER_STEP = 1800
#: Memory of a campaign per run (bytes): its spec in the sweep's process.
RUN_BYTES = 1500
#: Largest memory a command may plan to use without ``--allow-large`` (bytes).
MAX_MEMORY = 4 * 2**30
#: Largest number of simulation steps a sweep may ask for without ``--allow-large`` (about 14 hours of
#: two cores at the measured 2e7 steps per second).
MAX_CAMPAIGN_STEPS = 10**12

ALLOW = "--allow-large lifts the limit"


class TooMuchWork(QuadctlError):
    """A command would need more memory or time than the limits allow (without ``--allow-large``)."""


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_flight(n_steps: int, figures: bool, allow_large: bool = False) -> None:
    """Refuse a logged flight of ``n_steps`` steps (with its figures if ``figures``) past :data:`MAX_MEMORY`."""
    need = (n_steps + 1) * (LOG_BYTES_PER_STEP + (FIGURE_BYTES_PER_STEP if figures else 0))
    if need > MAX_MEMORY and not allow_large:
        drawn = " and its figures" if figures else ""
        raise TooMuchWork(
            f"a flight of {n_steps:.3g} steps keeps its time series{drawn} in memory: about {_gib(need)}, "
            f"more than the {_gib(MAX_MEMORY)} limit; use a shorter --duration or a larger --dt "
            f"({ALLOW})"
        )


def check_campaign(runs: int, steps: int, allow_large: bool = False) -> None:
    """Refuse a campaign of ``runs`` runs and ``steps`` simulation steps in all past the limits."""
    if allow_large:
        return
    need = runs * RUN_BYTES
    if need > MAX_MEMORY:
        raise TooMuchWork(
            f"a campaign of {runs:.3g} runs keeps their specs in memory: about {_gib(need)}, more than the "
            f"{_gib(MAX_MEMORY)} limit; split it into several campaigns ({ALLOW})"
        )
    if steps > MAX_CAMPAIGN_STEPS:
        raise TooMuchWork(
            f"a campaign of {runs:.3g} runs of {steps / max(runs, 1):.3g} steps is {steps:.3g} simulation steps, "
            f"more than the {MAX_CAMPAIGN_STEPS:.3g} limit (about {MAX_CAMPAIGN_STEPS / 2e7 / 3600:.0f} hours on two "
            f"cores); fewer samples, shorter flights or a larger dt ({ALLOW})"
        )


__all__ = [
    "FIGURE_BYTES_PER_STEP",
    "LOG_BYTES_PER_STEP",
    "MAX_CAMPAIGN_STEPS",
    "MAX_MEMORY",
    "RUN_BYTES",
    "TooMuchWork",
    "check_campaign",
    "check_flight",
]
