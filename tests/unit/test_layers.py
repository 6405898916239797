"""quadctl's imports go one way: no cycle between modules or between packages, no import upwards.

The imports are read from the source of the package imported (``quadctl.__file__``), every import
statement anywhere in a module: at its top, inside a function (a lazy import is still a dependency,
and still a cycle) or under ``TYPE_CHECKING``. A unit is a top-level module or subpackage of quadctl
(``quadctl.sim``, ``quadctl.model``); :data:`LAYERS` orders them from the foundation up, and a unit may
import units of its own layer or below only.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator
from pathlib import Path

import pytest

import quadctl

ROOT = Path(quadctl.__file__).resolve().parent

#: The layers, lowest first: what every layer above may rely on.
LAYERS: tuple[tuple[str, frozenset[str]], ...] = (
    ("foundation: errors, configuration, files, compilation", frozenset({
        "errors", "notices", "outcome", "saturation", "_compile", "codegen", "config", "extras", "files",
        "folder_lock", "replay_log", "presets", "records", "work", "figure_style",
    })),
    ("plant: the vehicle, its model and what acts on it (eqs. 1-26)", frozenset({
        "params", "mixer", "model", "integrate", "symbolic", "linearisation", "actuators", "disturbances",
        "wind", "trajectories", "references", "metrics", "plants", "sensors", "vehicle_scaling",
    })),
    ("control: the attitude controllers, the outer loop and the stacks that replace it, plugins", frozenset({
        "plugins", "controllers", "outer_loop", "stacks",
    })),
    ("simulation: the flight loop, the study, workers", frozenset({
        "sim", "study", "analysis", "workers", "cluster", "parallel",
    })),
    ("studies: experiments, figures, campaigns, tuning, environments", frozenset({
        "experiments", "figures", "campaign", "tuning", "margins", "envs",
    })),
    ("outputs: reports", frozenset({"report"})),
    ("interface: the command line", frozenset({"cli", "__main__"})),
)


def _modules() -> dict[str, Path]:
    mods = {}
    for path in ROOT.rglob("*.py"):
        parts = ("quadctl", *path.relative_to(ROOT).with_suffix("").parts)
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = path
    return mods


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The quadctl module ``name`` names (an imported attribute resolves to its module)."""
    while name not in MODULES:
        if "." not in name:
            return None
        name = name.rsplit(".", 1)[0]
    return name


def _imported(path: Path) -> Iterator[str]:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            yield from (f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            raise AssertionError(f"{path}: a relative import; quadctl imports absolutely")


@functools.cache
def _graph() -> dict[str, set[str]]:
    """Module -> the quadctl modules it imports (a package's module importing its own package excepted); read
    once per test process."""
    edges: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        targets = {_resolve(n) for n in _imported(path) if n.split(".")[0] == "quadctl"}
        edges[module] = {t for t in targets if t and t != module and not module.startswith(t + ".")}
    return edges


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "quadctl"


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def _units_graph(edges: dict[str, set[str]]) -> dict[str, set[str]]:
    units: dict[str, set[str]] = {}
    for a, targets in edges.items():
        for b in targets:
            if _unit(a) != _unit(b) and _unit(b) != "quadctl":
                units.setdefault(_unit(a), set()).add(_unit(b))
    return units


def _layer_of() -> dict[str, int]:
    return {unit: i for i, (_, units) in enumerate(LAYERS) for unit in units}


def test_the_reader_finds_lazy_imports_and_a_cycle() -> None:
    """The checks can fail: a function-level import is read, and a planted cycle is found."""
    assert "quadctl.parallel" in _graph()["quadctl.tuning.runner"]  # imported inside functions only
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_module_imports_itself_back() -> None:
    edges = _graph()
    assert _cycles(edges) == [], [[f"{a} -> {b}" for a in c for b in edges[a] if b in c] for c in _cycles(edges)]


def test_no_package_imports_itself_back() -> None:
    units = _units_graph(_graph())
    assert _cycles(units) == []


def test_every_unit_has_a_layer() -> None:
    layer = _layer_of()
    units = {_unit(m) for m in MODULES} - {"quadctl"}
    assert sorted(units - set(layer)) == [], "a new module or subpackage: give it its layer in LAYERS"
    assert sorted(set(layer) - units) == [], "LAYERS names a unit that is gone"


@pytest.mark.parametrize("name", [name for name, _ in LAYERS])
def test_no_layer_imports_from_a_layer_above(name: str) -> None:
    layer = _layer_of()
    here = next(i for i, (n, _) in enumerate(LAYERS) if n == name)
    upward = [
        f"{a} -> {b} ({LAYERS[layer[_unit(b)]][0].split(':')[0]})"
        for a, targets in sorted(_graph().items()) if _unit(a) in LAYERS[here][1]
        for b in sorted(targets) if _unit(b) in layer and layer[_unit(b)] > here
    ]
    assert upward == []
