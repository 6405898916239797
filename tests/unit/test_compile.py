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


_GONE = """
class Record:
    pass
"""

_KERNEL = """
from quadctl._compile import kernel

@kernel
def double(x):
    return 2.0 * x
"""


def test_an_index_that_cannot_be_unpickled_is_stale_not_a_crash(tmp_path: Path) -> None:
    """numba unpickles a cache index before comparing its stamp: an index naming a record type that has since
    moved (here: a class gone from its module) raised AttributeError out of the first call. It now reads as
    stale: the kernel compiles and the index is rewritten, and the next process loads it."""
    import importlib.util
    import pickle

    (tmp_path / "doubles.py").write_text(_KERNEL)
    assert _call(tmp_path) == (4.0, 0)  # compiled, and its index written
    (tmp_path / "gone_records.py").write_text(_GONE)
    spec = importlib.util.spec_from_file_location("gone_records", tmp_path / "gone_records.py")
    assert spec is not None and spec.loader is not None
    gone = importlib.util.module_from_spec(spec)
    sys.modules["gone_records"] = gone
    try:
        spec.loader.exec_module(gone)
        record = pickle.dumps(("old stamp", {"key": gone.Record()}), protocol=-1)  # the class by reference
    finally:
        del sys.modules["gone_records"]
    (tmp_path / "gone_records.py").write_text("")  # the record type has moved away from its module
    index = next((tmp_path / "__pycache__").glob("doubles.double-*.nbi"))
    with index.open("rb") as f:
        version = pickle.load(f)  # noqa: S301  (numba's own file, written above)
    with index.open("wb") as f:
        pickle.dump(version, f, protocol=-1)
        f.write(record)
    assert _call(tmp_path) == (4.0, 0)  # the unreadable index: compiled again, no AttributeError
    assert _call(tmp_path) == (4.0, 1)  # the rewritten index loads


_CALL = """
import json, sys
sys.path.insert(0, sys.argv[1])
import doubles
print(json.dumps([doubles.double(2.0), sum(doubles.double.stats.cache_hits.values())]))
"""


def _call(folder: Path) -> tuple[float, int]:
    out = subprocess.run([sys.executable, "-c", _CALL, str(folder)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    value, hits = json.loads(out.stdout.strip().splitlines()[-1])
    return value, hits
