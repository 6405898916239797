"""Every configuration section validates on construction, whether built from TOML or in Python.

Walks the registry of sections (:data:`quadctl.config.SECTIONS`, filled by the
``@section`` decorator as each module is imported: every module of the package is
imported here first), so a new section is exercised without being listed: each
field refuses a value of the wrong type, a wrong length, a non-finite number and
(where it declares limits) an out-of-range value, with the project's ConfigError
naming the field; the defaults (with example values for required fields)
construct. (As python-control tests every keyword of its API, here every
declared field is exercised.)
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import pkgutil
import re
from typing import Any

import pytest

import quadctl
from quadctl.config import SECTIONS, describe, from_dict, section
from quadctl.errors import ConfigError

for _module in pkgutil.walk_packages(quadctl.__path__, "quadctl."):
    if not _module.name.endswith(".__main__"):
        importlib.import_module(_module.name)

CONFIGS: dict[str, type] = {
    f"{c.__module__}.{c.__qualname__}": c for c in SECTIONS if c.__module__.startswith("quadctl.")}

#: Values for the fields a table must give (``required=True``), by section: their defaults are placeholders.
REQUIRED_EXAMPLES: dict[str, dict[str, Any]] = {
    "quadctl.campaign.config.CampaignSettings": {"name": "c", "controllers": ["lqr"], "samples": 2},
    "quadctl.campaign.config.ScenarioSettings": {"name": "s"},
    "quadctl.campaign.sampling.Normal": {"sigma": 0.1},
    "quadctl.campaign.sampling.LogNormal": {"sigma": 0.1},
    "quadctl.campaign.sampling.Uniform": {"low": 0.9, "high": 1.1},
    "quadctl.campaign.sampling.TruncNormal": {"sigma": 0.1, "low": 0.5, "high": 1.5},
    "quadctl.campaign.sampling.InitialState": {"low": [-0.1] * 6, "high": [0.1] * 6},
}


def _example(name: str) -> dict[str, Any]:
    return dict(REQUIRED_EXAMPLES.get(name, {}))


def _bad_values(f: dataclasses.Field, kind: str) -> list[object]:
    """Values the field must refuse."""
    m = f.metadata
    if kind == "names":
        return ["x", [1.0], ["a", "a"]] + ([["no-such-choice"]] if "choices" in m else [])
    if kind == "str":
        return [3.0] + (["no-such-choice"] if "choices" in m else [])
    if kind == "bool":
        return ["yes", 1]
    if kind == "tuple":
        lengths = m.get("length")
        counts = lengths if isinstance(lengths, tuple) else (lengths,) if lengths is not None else ()
        n = max(counts, default=1) or 1
        bad: list[object] = ["x", [math.nan] * n]
        if counts:
            bad += [[1.0] * k for k in range(0, max(counts) + 2) if k not in counts]
        for limit, off in (("min", -1.0), ("gt", -1.0), ("max", +1.0)):
            if limit in m:
                bad.append([float(m[limit]) + off] * n)
        return bad
    bad = [math.nan, math.inf, "1.0", True]
    for limit, off in (("min", -1.0), ("gt", 0.0), ("max", +1.0)):
        if limit in m:
            bad.append(float(m[limit]) + off if limit != "gt" else float(m[limit]))
    return bad


def _kind(f: dataclasses.Field) -> str:
    text = str(f.type).replace(" ", "")
    if text == "tuple[str,...]":
        return "names"
    base = text.split("[")[0]
    return {"float": "float", "int": "int", "bool": "bool", "str": "str", "tuple": "tuple"}.get(base, "other")


def test_the_registry_holds_every_section_of_the_package() -> None:
    """Some 25 sections exist; the walk must find them (a broken import would silently test nothing)."""
    assert len(CONFIGS) >= 25, sorted(CONFIGS)
    for needed in ("quadctl.outer_loop.OuterLoopConfig", "quadctl.campaign.config.CampaignSettings",
                   "quadctl.campaign.sampling.TruncNormal", "quadctl.tuning.config.TuneSettings",
                   "quadctl.controllers.pid.PIDConfig", "quadctl.wind.DrydenTurbulence"):
        assert needed in CONFIGS


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_defaults_construct_and_every_field_is_declared(name: str) -> None:
    cls = CONFIGS[name]
    required = {f.name for f in dataclasses.fields(cls) if f.metadata.get("required")}
    assert required == set(_example(name)), f"{name}: give REQUIRED_EXAMPLES the required fields {sorted(required)}"
    from_dict(cls, _example(name))
    for field, _default, unit, doc in describe(cls):
        assert doc and unit, f"{name}.{field}"


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_every_field_refuses_bad_values_naming_itself(name: str) -> None:
    cls = CONFIGS[name]
    checked = 0
    for f in dataclasses.fields(cls):
        kind = _kind(f)
        if kind == "other":
            continue
        for value in _bad_values(f, kind):
            if kind == "int" and value is True:
                continue
            with pytest.raises(ConfigError, match=re.escape(f".{f.name}")):
                cls(**{**_example(name), f.name: value})
            checked += 1
    assert checked > 0 or not dataclasses.fields(cls), name


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_a_missing_required_field_is_named(name: str) -> None:
    cls = CONFIGS[name]
    for field in _example(name):
        raw = {k: v for k, v in _example(name).items() if k != field}
        with pytest.raises(ConfigError, match=re.escape(f"t.{field}: missing; required")):
            from_dict(cls, raw, where="t")


def test_messages_name_the_table_the_values_came_from() -> None:
    """from_dict names its table, Python construction the section's own name; a nested build keeps its own."""
    from quadctl.outer_loop import OuterLoopConfig

    with pytest.raises(ConfigError, match=re.escape("scenario 'gust'.outer.kp: expected")):
        from_dict(OuterLoopConfig, {"kp": [1.0]}, where="scenario 'gust'.outer")
    with pytest.raises(ConfigError, match=re.escape("outer_loop.kp: expected")):
        OuterLoopConfig(kp=(1.0,))


def test_only_sections_are_built_from_tables() -> None:
    @dataclasses.dataclass(frozen=True)
    class Plain:
        x: float = 1.0

    with pytest.raises(TypeError, match="not a config section"):
        from_dict(Plain, {})


def test_a_cross_field_check_gets_the_table_name() -> None:
    @section("demo")
    class Demo:
        low: float = quadctl.config.param(default=0.0, unit="m", doc="low end")
        high: float = quadctl.config.param(default=1.0, unit="m", doc="high end")

        def check(self, where: str) -> None:
            if not self.low < self.high:
                raise ConfigError(f"{where}.low must be below {where}.high")

    with pytest.raises(ConfigError, match=re.escape("file.demo.low must be below file.demo.high")):
        from_dict(Demo, {"low": 2.0}, where="file.demo")
    with pytest.raises(ConfigError, match=re.escape("demo.low must be below demo.high")):
        Demo(low=2.0)


def test_the_issue_example_pid_gains_of_the_wrong_length() -> None:
    from quadctl.controllers.pid import PIDConfig

    with pytest.raises(ConfigError, match=r"pid\.kp: expected a list of 3 finite numbers"):
        PIDConfig(kp=(1.0,))
