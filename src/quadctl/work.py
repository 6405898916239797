"""How much work and memory a command asks for, estimated and refused before anything starts.

A single flight (``attitude``, ``track``, ``sweep-show``) keeps its whole time
series; with ``--out`` matplotlib draws every sample of it. A sweep streams its
runs (:mod:`quadctl.campaign.plan`): its own memory is a byte a run (which runs
are done) and, while it resumes, its parts' index; its end-of-sweep summary reads
the summary columns of every row of a small campaign, and streams a large one's
over its parts (a byte a run: :mod:`quadctl.campaign.streamed_summary`); the
result parts take the disk. Past the limits below the command is refused at once with
the numbers (exit 2), instead of running for hours, growing until the machine
swaps or filling its disk; ``--allow-large`` lifts the limits for a user who
means it.

The per-step, per-run and per-part figures are measured (peak resident memory of
``quadctl track`` at 20 s and 200 s, of a sweep and of its summary of 1e6 rows,
the parts of a sweep's folder; docs/campaigns.md), rounded up.
"""

from __future__ import annotations

from quadctl.errors import QuadctlError

#: Memory of a logged flight per simulation step (bytes): its time series and references, with copies.
LOG_BYTES_PER_STEP = 300
#: Memory per simulation step of a logged flight's figures (bytes): matplotlib's copies of every sample.
FIGURE_BYTES_PER_STEP = 1800
#: Memory of a sweep per run (bytes): its flag of the runs done, and while it resumes its share of the parts' index
#: (about 300 bytes a part of 32 runs).
RUN_BYTES = 16
#: Peak memory of the end-of-sweep summary per row (bytes): its columns read from the parts and reduced (283 bytes
#: measured at 1e6 rows).
SUMMARY_BYTES_PER_ROW = 300
#: Memory of a summary streamed over the parts per row (bytes): its flag of the runs met (the rest is per pair).
STREAMED_SUMMARY_BYTES_PER_ROW = 1
#: Disk of a result part (bytes): its Parquet footer and column headers (16.5 kB measured for the 47 columns of a
#: track campaign sampling one parameter), and then per row (150 bytes compressed measured).
PART_BYTES = 17_000
PART_ROW_BYTES = 160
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


def check_campaign(runs: int, steps: int, allow_large: bool = False, parts: int = 0,
                   free_disk: int | None = None, summary_row_bytes: int = SUMMARY_BYTES_PER_ROW) -> None:
    """Refuse a campaign of ``runs`` runs and ``steps`` simulation steps in all past the limits: its memory
    (:data:`RUN_BYTES` and its summary's ``summary_row_bytes`` a run: :data:`SUMMARY_BYTES_PER_ROW` read in
    memory, :data:`STREAMED_SUMMARY_BYTES_PER_ROW` streamed) past :data:`MAX_MEMORY`, its steps past
    :data:`MAX_CAMPAIGN_STEPS`, and, given the ``free_disk`` bytes the output folder may use, its ``parts`` result
    parts (:data:`PART_BYTES` and :data:`PART_ROW_BYTES` a row) past that space."""
    if allow_large:
        return
    need = runs * (RUN_BYTES + summary_row_bytes)
    if need > MAX_MEMORY:
        raise TooMuchWork(
            f"a campaign of {runs:.3g} runs needs about {_gib(need)} of memory ({RUN_BYTES} bytes a run, and "
            f"{summary_row_bytes} a row for its summary), more than the {_gib(MAX_MEMORY)} limit; split it into "
            f"several campaigns ({ALLOW})"
        )
    disk = parts * PART_BYTES + runs * PART_ROW_BYTES
    if free_disk is not None and disk > free_disk:
        raise TooMuchWork(
            f"a campaign of {runs:.3g} runs in {parts:.3g} result parts needs about {_gib(disk)} of disk, more than "
            f"the {_gib(free_disk)} free for its output folder; free some space, choose another --out, or use a "
            f"larger --chunk-size (fewer parts; {ALLOW})"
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
    "PART_BYTES",
    "PART_ROW_BYTES",
    "RUN_BYTES",
    "STREAMED_SUMMARY_BYTES_PER_ROW",
    "SUMMARY_BYTES_PER_ROW",
    "TooMuchWork",
    "check_campaign",
    "check_flight",
]
