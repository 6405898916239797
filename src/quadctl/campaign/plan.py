"""The plan of a sweep: the runs not on disk, as a stream of compact chunk descriptors.

A :class:`Chunk` names its runs, it does not hold them: one controller and ranges of samples of its
scenarios, ``Chunk("lqr", (("nominal", 0, 1), ("mass", 0, 31)))``, about 150 bytes pickled whatever
the campaign. The worker that flies it builds its specs (:func:`chunk_specs`) from the campaign, which
it receives once (:meth:`quadctl.parallel.Backend.share`): a run's spec is a pure function of the
campaign and its (controller, scenario, sample) (:mod:`quadctl.campaign.runs`). Building the specs in
the parent instead costs it about 0.1 ms of CPU and 0.5 KB of pickle per run (measured on the 5-step
LQR runs of ``benchmarks/bench_campaign.py --scale``), which is the whole of its work per run at 1e6
runs; so the parent sends descriptors.

:class:`Plan` holds the campaign and the runs on disk (:class:`~quadctl.campaign.resume.DoneRuns`, a
byte a run) and yields the chunks one at a time, lazily: nothing per run is kept. The chunks are the
ones of a list of the missing runs (controller by controller, then scenario by scenario in file order,
then by sample) cut into ``chunk_size`` runs per controller (default :func:`default_chunk_size`), and
spread across controllers (chunk i of n of a controller at position (i + 1/2) / n of the sweep), so
slow and fast controllers alternate throughout the sweep instead of the slow ones making a long tail.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from dataclasses import dataclass

from quadctl.campaign.attitude import CampaignSpec, attitude_specs
from quadctl.campaign.config import Campaign
from quadctl.campaign.resume import DoneRuns
from quadctl.campaign.runs import run_id, track_specs
from quadctl.errors import QuadctlError

#: Default chunk size of controllers with a compiled kernel (fast, batched by the engine), for flights of
#: :data:`CHUNK_STEPS` / 32 steps or more (the paper's 20 s at 1 ms).
COMPILED_CHUNK = 32
#: Simulation steps a compiled chunk holds at least: shorter flights get more runs per chunk (up to
#: :data:`MAX_COMPILED_CHUNK`), so that the sweep's cost per chunk (receiving, checking and writing its part,
#: about 10 ms) stays small beside its flights. Measured (issue 25, 5-step flights, load 11): 0.48 ms of CPU per
#: run outside the physics at 32 runs a chunk, 0.077 ms at 1024.
CHUNK_STEPS = 32 * 20_000
#: Most runs of a compiled chunk (a part of 4096 5-step runs is about 0.6 MB, flown in about 0.2 s).
MAX_COMPILED_CHUNK = 4096
#: Default chunk size of controllers that run in Python (the MPC: about 0.6 s per 20 s flight).
PYTHON_CHUNK = 2


def default_chunk_size(controller: str, steps: int | None = None) -> int:
    """Runs per chunk: for a compiled controller :data:`COMPILED_CHUNK`, or, for flights of ``steps`` steps
    shorter than the paper's, enough runs to hold :data:`CHUNK_STEPS` steps (at most :data:`MAX_COMPILED_CHUNK`);
    else :data:`PYTHON_CHUNK`."""
    from quadctl.controllers import KernelController, controller_class

    if not issubclass(controller_class(controller), KernelController):
        return PYTHON_CHUNK
    return COMPILED_CHUNK if not steps else min(MAX_COMPILED_CHUNK, max(COMPILED_CHUNK, CHUNK_STEPS // steps))


def campaign_steps(campaign: Campaign) -> int:
    """The steps of one run of ``campaign`` (its duration over its step)."""
    return max(1, int(round(campaign.settings.duration / campaign.settings.dt)))


@dataclass(frozen=True)
class Chunk:
    """The runs of one task: ``controller`` flies samples [start, end) of each (scenario, start, end) range."""

    controller: str
    ranges: tuple[tuple[str, int, int], ...]

    @property
    def runs(self) -> int:
        """How many runs."""
        return sum(b - a for _, a, b in self.ranges)

    def span(self) -> str:
        """Its first and last run ids and its size, for messages: ``lqr/mass/00000 .. lqr/mass/00031 (32 runs)``."""
        (s0, a0, _), (s1, _, b1) = self.ranges[0], self.ranges[-1]
        return f"{run_id(self.controller, s0, a0)} .. {run_id(self.controller, s1, b1 - 1)} ({self.runs} runs)"

    def index_ranges(self) -> list[tuple[str, str, int, int]]:
        """Its runs as the part index records them (:data:`quadctl.campaign.resume.Ranges`)."""
        return [(self.controller, s, a, b) for s, a, b in self.ranges]


def chunk_specs(campaign: Campaign, chunk: Chunk) -> list[CampaignSpec]:
    """The specs of the runs of ``chunk``, in its order (:func:`~quadctl.campaign.runs.track_specs`, or
    :func:`~quadctl.campaign.attitude.attitude_specs` for an attitude campaign)."""
    build = attitude_specs if campaign.kind == "attitude" else track_specs
    scenarios = {s.name: s for s in campaign.scenarios}
    return [spec for name, a, b in chunk.ranges
            for spec in build(campaign, chunk.controller, scenarios[name], range(a, b))]


class Plan:
    """The runs of ``campaign`` not in ``done``, cut into chunks of ``chunk_size`` runs (None: the default of
    each controller) and streamed by :meth:`chunks`."""

    def __init__(self, campaign: Campaign, done: DoneRuns, chunk_size: int | None = None) -> None:
        if chunk_size is not None and chunk_size < 1:
            raise QuadctlError(f"chunk size must be >= 1, got {chunk_size}")
        self.campaign, self.done = campaign, done
        names = campaign.settings.controllers
        self.sizes = {c: chunk_size or default_chunk_size(c, campaign_steps(campaign)) for c in names}
        #: Runs to fly per controller (those with none left omitted).
        self.todo = {c: n for c in names
                     if (n := sum(b - a for s in campaign.scenarios for a, b in done.missing(c, s.name)))}

    @property
    def runs(self) -> int:
        """Runs to fly."""
        return sum(self.todo.values())

    @property
    def chunk_count(self) -> int:
        """Chunks to fly."""
        return sum(-(-n // self.sizes[c]) for c, n in self.todo.items())

    def _controller_chunks(self, controller: str) -> Iterator[Chunk]:
        size = self.sizes[controller]
        ranges: list[tuple[str, int, int]] = []
        room = size
        for scen in self.campaign.scenarios:
            for a, b in self.done.missing(controller, scen.name):
                while a < b:
                    take = min(room, b - a)
                    ranges.append((scen.name, a, a + take))
                    a, room = a + take, room - take
                    if not room:
                        yield Chunk(controller, tuple(ranges))
                        ranges, room = [], size
        if ranges:
            yield Chunk(controller, tuple(ranges))

    def chunks(self) -> Iterator[Chunk]:
        """The chunks, controllers interleaved (see the module docstring), generated as they are asked for."""

        def keyed(order: int, controller: str) -> Iterator[tuple[float, int, Chunk]]:
            n = -(-self.todo[controller] // self.sizes[controller])
            for i, chunk in enumerate(self._controller_chunks(controller)):
                yield (i + 0.5) / n, order, chunk

        streams = [keyed(order, c) for order, c in enumerate(self.todo)]
        return (chunk for _, _, chunk in heapq.merge(*streams, key=lambda k: k[:2]))

    def probes(self) -> list[CampaignSpec]:
        """A spec of a missing run of each (controller, scenario) that has one: what
        :func:`quadctl.campaign.runner.compile_phase` flies to compile or load the loops the sweep needs."""
        specs: list[CampaignSpec] = []
        for c in self.todo:
            for scen in self.campaign.scenarios:
                first = next(iter(self.done.missing(c, scen.name)), None)
                if first is not None:
                    specs += chunk_specs(self.campaign, Chunk(c, ((scen.name, first[0], first[0] + 1),)))
        return specs


__all__ = ["CHUNK_STEPS", "COMPILED_CHUNK", "MAX_COMPILED_CHUNK", "PYTHON_CHUNK", "Chunk", "Plan", "campaign_steps",
           "chunk_specs", "default_chunk_size"]
