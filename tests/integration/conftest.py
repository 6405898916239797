"""Fixtures of the integration tests: the environment of the processes they start, a real Dask cluster."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from processes import dask_cluster as start_dask_cluster


@pytest.fixture(scope="session")
def engine_env() -> dict[str, str]:
    """The environment of the processes the tests start (sweeps, workers)."""
    return dict(os.environ)


@pytest.fixture(scope="session")
def dask_cluster(tmp_path_factory: pytest.TempPathFactory, engine_env: dict[str, str]) -> Iterator[str]:
    """A real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, for the whole session."""
    with start_dask_cluster(tmp_path_factory.mktemp("dask"), engine_env) as address:
        yield address
