"""quadctl.codegen: CasADi functions compiled once, cached on disk, interpreted when there is no compiler."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from quadctl.codegen import cache_dir, compiled, compiler


def _functions() -> list[ca.Function]:
    """Two small functions with transcendental operations, sharing inputs (x, p)."""
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 2)
    y = ca.sin(x[0] * p[0]) + ca.sqrt(ca.fabs(x[1])) / (1.0 + x[2] ** 2) * p[1]
    f = ca.Function("cg_test_f", [x, p], [y, ca.gradient(y, x)], ["x", "p"], ["y", "g"])
    g = ca.Function("cg_test_g", [x, p], [ca.hessian(y, x)[0]], ["x", "p"], ["h"])
    return [f, g]


def _values(functions: list[ca.Function], x: np.ndarray, p: np.ndarray) -> list[np.ndarray]:
    outs = [f.call([x, p]) for f in functions]
    return [np.asarray(v).ravel() for out in outs for v in out]


needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")


@needs_cc
def test_compiled_once_then_loaded_from_the_cache_with_the_same_bits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("QUADCTL_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    reference = _functions()
    first, status = compiled("cg_test", reference)
    assert status == "compiled"
    libs = list(tmp_path.glob("cg_test_*.so"))
    assert len(libs) == 1
    again, status = compiled("cg_test", _functions())
    assert status == "cached"
    assert list(tmp_path.glob("cg_test_*.so")) == libs
    assert [f.name() for f in again] == [f.name() for f in reference]
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, p = rng.normal(size=3), rng.normal(size=2)
        want = _values(reference, x, p)
        for loaded in (first, again):
            for a, b in zip(_values(loaded, x, p), want, strict=True):
                np.testing.assert_array_equal(a, b)


@needs_cc
def test_the_key_follows_the_functions(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QUADCTL_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x")
    compiled("cg_key", [ca.Function("cg_key_f", [x], [2.0 * x])])
    _, status = compiled("cg_key", [ca.Function("cg_key_f", [x], [3.0 * x])])
    assert status == "compiled"
    assert len(list(tmp_path.glob("cg_key_*.so"))) == 2


@pytest.mark.parametrize(
    ("cc", "reason"),
    [("none", "interpreted: no C compiler"), ("", "interpreted: no C compiler"),
     ("false", "interpreted: compiling cg_test_"), ("quadctl-no-such-compiler", "interpreted: compiling cg_test_")],
)
def test_without_a_working_compiler_the_functions_are_interpreted(
    cc: str, reason: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("QUADCTL_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("QUADCTL_CC", cc)
    reference = _functions()
    functions, status = compiled("cg_test", reference)
    assert status.startswith(reason)
    assert all(a is b for a, b in zip(functions, reference, strict=True))
    assert not list(tmp_path.glob("*.so"))


@needs_cc
def test_a_fingerprint_keys_the_library_instead_of_the_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The caller's fingerprint stands for the functions: the same one loads the library built
    for it (the caller vouches that it determines them), another one builds a new library."""
    monkeypatch.setenv("QUADCTL_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x")
    twice = [ca.Function("cg_fp_f", [x], [2.0 * x])]
    assert compiled("cg_fp", twice, "a")[1] == "compiled"
    loaded, status = compiled("cg_fp", twice, "a")
    assert status == "cached" and float(loaded[0](1.5)) == 3.0
    assert compiled("cg_fp", twice, "b")[1] == "compiled"
    assert len(list(tmp_path.glob("cg_fp_*.so"))) == 2
