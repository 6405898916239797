"""The compiled kernels' disk cache: stamps that follow every source they inline, and specialised loops."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadctl import _compile
from quadctl._compile import package_stamp, source_stamp, specialise
from quadctl.controllers.pid import pid_step
from quadctl.disturbances import Envelope
from quadctl.params import builtin_vehicle
from quadctl.sim.closed_loop import flight_loop
from quadctl.sim.flight_params import attitude_flight_params


def test_source_stamp_follows_contents_not_times(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    first = source_stamp(tmp_path)
    (tmp_path / "a.py").write_text("x = 1\n")  # rewritten, same content: same stamp
    assert source_stamp(tmp_path) == first
    (tmp_path / "sub" / "b.py").write_text("y = 3\n")
    assert source_stamp(tmp_path) != first
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    assert source_stamp(tmp_path) == first
    (tmp_path / "c.py").write_text("")
    assert source_stamp(tmp_path) != first


def test_package_kernels_are_stamped_with_the_whole_package() -> None:
    # The private numba attribute the stamp lives in: if a numba release renames it, this fails.
    vehicle = builtin_vehicle()
    fp = attitude_flight_params(vehicle.model_params(), vehicle.saturation, 1e-3, 10, 1, Envelope())
    for dispatcher in (pid_step, flight_loop(pid_step, fp).kernel):
        stamp = dispatcher._cache._cache_file._source_stamp  # noqa: SLF001
        assert stamp[1] == package_stamp() == source_stamp(Path(_compile.__file__).parent)


_TEMPLATE = """
from typing import Any
STEP: Any = None

def twice(x):
    return STEP(x) + STEP(x)
"""

_STEPS = """
from quadctl._compile import kernel

@kernel
def step(x):
    return x + {increment}

@kernel
def other(x):
    return 10.0 * x
"""

_RUN = """
import json, sys
sys.path.insert(0, sys.argv[1])
import loops, steps
from quadctl._compile import specialise
f = specialise(loops.twice, STEP=steps.step)
print(json.dumps([f(1.0), sum(f.stats.cache_hits.values())]))
"""


def _run(folder: Path) -> tuple[float, int]:
    out = subprocess.run(
        [sys.executable, "-c", _RUN, str(folder)], capture_output=True, text=True, check=True, timeout=300
    )
    value, hits = json.loads(out.stdout.strip().splitlines()[-1])
    return value, hits


@pytest.mark.slow  # a study of seconds (start methods, a timeout, a new compile): run with -m slow
def test_specialised_loop_is_cached_and_goes_stale_with_the_bound_function(tmp_path: Path) -> None:
    (tmp_path / "loops.py").write_text(_TEMPLATE)
    (tmp_path / "steps.py").write_text(_STEPS.format(increment=1.0))
    assert _run(tmp_path) == (4.0, 0)  # compiled
    assert _run(tmp_path) == (4.0, 1)  # loaded from the disk cache
    # An edit of the bound function's file (not the template's) must not reuse the old inlined code.
    (tmp_path / "steps.py").write_text(_STEPS.format(increment=2.0))
    assert _run(tmp_path) == (6.0, 0)
    assert _run(tmp_path) == (6.0, 1)


def test_specialise_binds_each_function_once(tmp_path: Path) -> None:
    (tmp_path / "loops_inproc.py").write_text(_TEMPLATE)
    (tmp_path / "steps_inproc.py").write_text(_STEPS.format(increment=1.0))
    sys.path.insert(0, str(tmp_path))
    try:
        import loops_inproc  # noqa: PLC0415
        import steps_inproc  # noqa: PLC0415
    finally:
        sys.path.remove(str(tmp_path))
    a = specialise(loops_inproc.twice, STEP=steps_inproc.step)
    b = specialise(loops_inproc.twice, STEP=steps_inproc.other)
    assert a is specialise(loops_inproc.twice, STEP=steps_inproc.step)
    assert a is not b
    assert (a(1.5), b(1.5)) == (5.0, 30.0)
    # the template itself stays a plain function with its placeholder unbound
    assert loops_inproc.STEP is None and not hasattr(loops_inproc.twice, "py_func")
    assert np.isfinite(a(np.float64(2.0)))
