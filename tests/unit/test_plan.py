"""A sweep's plan and its resume state on their own: chunk descriptors against the runs they name, the
interleaving of controllers, the runs on disk read from the parts with and without their index.

No flight is flown: rows are made here from the specs (as in test_storage), so the plan and the resume
state are tested apart from the engine.
"""

from __future__ import annotations

import json
import pickle
import random
from pathlib import Path

import pytest
from test_storage import TOML, _campaign, _row

from quadctl.campaign.config import Campaign
from quadctl.campaign.plan import Chunk, Plan, chunk_specs
from quadctl.campaign.resume import INDEX, DoneRuns, PartIndex, read_done, table_ranges
from quadctl.campaign.runs import build_run_specs, check_draws, draws_bounded
from quadctl.campaign.storage import ResultStore, StorageError, make_manifest, rows_to_table
from quadctl.errors import ConfigError

MANY = TOML.replace("samples = 2", "samples = 7").replace("samples = 3", "samples = 23")


def _old_chunks(ids: list[tuple[str, str, int]], size: int) -> list[list[tuple[str, str, int]]]:
    """The chunks of the sweep before streaming (its make_chunks, transcribed): the runs grouped by controller in
    their order, cut in ``size``, chunk i of n at (i + 1/2) / n, ties in controller order."""
    groups: dict[str, list[tuple[str, str, int]]] = {}
    for r in ids:
        groups.setdefault(r[0], []).append(r)
    keyed = []
    for order, runs in enumerate(groups.values()):
        chunks = [runs[i:i + size] for i in range(0, len(runs), size)]
        keyed += [((i + 0.5) / len(chunks), order, c) for i, c in enumerate(chunks)]
    return [c for _, _, c in sorted(keyed, key=lambda k: k[:2])]


def _runs(chunk: Chunk) -> list[tuple[str, str, int]]:
    return [(chunk.controller, s, k) for s, a, b in chunk.ranges for k in range(a, b)]


@pytest.mark.parametrize("size", [1, 4, 5, 32])
def test_chunks_are_the_old_ones_streamed(tmp_path: Path, size: int) -> None:
    """With runs done at random, the streamed chunks name the same runs in the same order as the list of the
    missing specs cut and interleaved did; their specs are those of build_run_specs."""
    campaign = _campaign(tmp_path, MANY)
    specs = build_run_specs(campaign)
    rng = random.Random(size)
    done = DoneRuns(campaign)
    on_disk = {s.run_id for s in specs if rng.random() < 0.3}
    for s in specs:
        if s.run_id in on_disk:
            done.add([(s.controller, s.scenario, s.sample, s.sample + 1)], tmp_path)
    plan = Plan(campaign, done, size)
    chunks = plan.chunks()
    assert iter(chunks) is chunks  # a generator: nothing planned ahead
    chunks_list = list(chunks)
    todo = [(s.controller, s.scenario, s.sample) for s in specs if s.run_id not in on_disk]
    assert [_runs(c) for c in chunks_list] == _old_chunks(todo, size)
    assert plan.runs == len(todo) and plan.chunk_count == len(chunks_list)
    assert plan.todo == {c: sum(r[0] == c for r in todo) for c in ("lqr", "pid")}
    by_id = {s.run_id: s for s in specs}
    for chunk in chunks_list[:5]:
        assert chunk_specs(campaign, chunk) == [by_id[f"{c}/{s}/{k:05d}"] for c, s, k in _runs(chunk)]
        assert len(pickle.dumps(chunk)) < 300


def test_probes_name_a_missing_run_of_each_controller_and_scenario(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, MANY)
    done = DoneRuns(campaign)
    done.add([("pid", "nominal", 0, 7), ("lqr", "heavy", 0, 5)], tmp_path)
    probes = Plan(campaign, done).probes()
    assert [(p.controller, p.scenario, p.sample) for p in probes] == [
        ("lqr", "heavy", 5), ("lqr", "nominal", 0), ("pid", "heavy", 0)]


def _write_parts(out: Path, campaign: Campaign, cut: int, index: bool) -> ResultStore:
    specs = build_run_specs(campaign)
    store = ResultStore(out, make_manifest(campaign))
    with store, PartIndex(out) as idx:
        for i in range(0, len(specs), cut):
            chunk = specs[i:i + cut]
            path = store.write_part([_row(s) for s in chunk], chunk)
            if index:
                idx.add(path, [(s.controller, s.scenario, s.sample, s.sample + 1) for s in chunk])
    return store


@pytest.mark.parametrize("index", [True, False])
def test_runs_on_disk_are_read_from_the_index_or_the_parts(tmp_path: Path, index: bool) -> None:
    """Each part's runs are taken from its index line or read from its columns; a part moved away is not done
    any more; a torn or foreign line is ignored; the parts the index lacked are added to it when locked."""
    campaign = _campaign(tmp_path, MANY)
    out = tmp_path / "out"
    store = _write_parts(out, campaign, 6, index)
    assert read_done(out, campaign, store.schema).count() == campaign.run_count
    parts = sorted((out / "runs").glob("part-*.parquet"))
    moved = parts[3]
    moved.rename(tmp_path / moved.name)
    with (out / "runs" / INDEX).open("a") as fh:
        fh.write('{"part": "part-x.parquet", "bytes"\nnot json\n')
    with store, PartIndex(out) as idx:
        done = read_done(out, campaign, store.schema, idx)
    assert done.count() == campaign.run_count - 6
    lines = [json.loads(x) for x in (out / "runs" / INDEX).read_text().splitlines() if x.startswith('{"part": "part-2')]
    assert {e["part"] for e in lines} >= {p.name for p in parts if p != moved}  # the moved part's line is ignored
    again = read_done(out, campaign, store.schema)
    assert again.flags.keys() == done.flags.keys()
    assert all((again.flags[k] == done.flags[k]).all() for k in done.flags)


def test_a_run_in_two_parts_or_of_another_campaign_is_refused(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, MANY)
    out = tmp_path / "out"
    store = _write_parts(out, campaign, 6, True)
    specs = build_run_specs(campaign)
    with store:
        store.write_part([_row(specs[2])], [specs[2]])  # not indexed: read from the part
    with pytest.raises(StorageError, match=r"run lqr/heavy/00002 is in two parts"):
        read_done(out, campaign, store.schema)
    done = DoneRuns(campaign)
    with pytest.raises(StorageError, match="not runs of this campaign"):
        done.add([("lqr", "heavy", 20, 24)], out)


def test_table_ranges_are_sorted_runs_of_consecutive_samples(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path, MANY)
    specs = build_run_specs(campaign)
    pick = [specs[i] for i in (30, 1, 2, 3, 7, 0, 24, 25)]
    store = ResultStore(tmp_path / "o", make_manifest(campaign))
    table = rows_to_table([_row(s) for s in pick], pick, store.schema)
    assert table_ranges(table) == [("lqr", "heavy", 0, 4), ("lqr", "heavy", 7, 8), ("lqr", "nominal", 1, 3),
                                   ("pid", "heavy", 0, 1)]


def test_draws_are_checked_up_front_only_where_one_can_leave_the_range(tmp_path: Path) -> None:
    """A uniform or a normal 14 sigma from the edge cannot draw an unphysical plant: not drawn before the sweep;
    a normal close to the edge is, and the draw that leaves the range is named."""
    bounded = _campaign(tmp_path, TOML.replace('dist = "uniform", low = 0.9, high = 1.1',
                                               'dist = "normal", sigma = 0.07'))
    assert all(draws_bounded(s, bounded.design) for s in bounded.scenarios)
    close = _campaign(tmp_path, TOML.replace('dist = "uniform", low = 0.9, high = 1.1',
                                             'dist = "normal", sigma = 0.08').replace("samples = 3", "samples = 4000"))
    assert not draws_bounded(close.scenarios[0], close.design)
    check_draws(close)  # 4000 draws of 1 + 0.08 Z stay positive
    far = _campaign(tmp_path, TOML.replace('dist = "uniform", low = 0.9, high = 1.1, relative = true',
                                           'dist = "normal", mean = -0.5, sigma = 0.1, relative = false'))
    with pytest.raises(ConfigError, match=r"scenario 'heavy'.uncertainty.mass: sample 0 draws mass"):
        check_draws(far)


def test_short_flights_get_larger_chunks_the_paper_s_keep_32() -> None:
    """A compiled chunk holds at least CHUNK_STEPS steps (bounded), the paper's 20 s flights at 1 ms stay at 32 a
    chunk, and the Python-stepped MPC at 2 whatever its flights."""
    from quadctl.campaign.plan import CHUNK_STEPS, COMPILED_CHUNK, MAX_COMPILED_CHUNK, PYTHON_CHUNK, default_chunk_size

    assert default_chunk_size("lqr", 20_000) == COMPILED_CHUNK == default_chunk_size("lqr")
    assert default_chunk_size("lqr", 200_000) == COMPILED_CHUNK  # long flights: never fewer than 32
    assert default_chunk_size("lqr", 1000) == CHUNK_STEPS // 1000 == 640
    assert default_chunk_size("smc", 5) == MAX_COMPILED_CHUNK
    assert default_chunk_size("mpc", 5) == PYTHON_CHUNK
