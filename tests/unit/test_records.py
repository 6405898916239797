"""Named parameter records checked against their declarations (quadctl.records), the fast path and the messages."""

from __future__ import annotations

import math
from typing import NamedTuple

import pytest

from quadctl.errors import ConfigError
from quadctl.records import Vec3, check_record


class Inner(NamedTuple):
    gain: float
    axes: Vec3


class Outer(NamedTuple):
    inner: Inner
    steps: int
    active: bool
    rows: tuple[Vec3, Vec3]


GOOD = Outer(Inner(1.0, (0.0, 1.0, 2.0)), 3, True, ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0)))


def test_a_record_that_matches_its_declaration_passes() -> None:
    check_record(GOOD, "good")
    check_record(GOOD._replace(inner=Inner(math.inf, (0.0, 0.0, 0.0))), "good")  # +-inf allowed unless finite


@pytest.mark.parametrize("record, finite, message", [
    (GOOD._replace(steps=3.0), False, "r.steps: expected an integer, got 3.0"),
    (GOOD._replace(steps=True), False, "r.steps: expected an integer, got True"),
    (GOOD._replace(active=1), False, "r.active: expected True or False, got 1"),
    (GOOD._replace(inner=Inner(1, (0.0, 1.0, 2.0))), False, r"r.inner.gain: expected a Python float, got 1 \(int\)"),
    (GOOD._replace(inner=Inner(1.0, (0.0, 1.0))), False, r"r.inner.axes: expected a tuple of 3, got \(0.0, 1.0\)"),
    (GOOD._replace(rows=((1.0, 2.0, 3.0), (4.0, 5.0, "6"))), False, r"r.rows\[1\]\[2\]: expected a Python float"),
    (GOOD._replace(inner=(1.0, (0.0, 1.0, 2.0))), False, "r.inner: expected a Inner record, got tuple"),
    (GOOD._replace(inner=Inner(math.nan, (0.0, 1.0, 2.0))), True, "r.inner.gain: expected a finite number, got nan"),
])
def test_a_record_that_does_not_is_refused_naming_its_field(record: Outer, finite: bool, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        check_record(record, "r", finite)
