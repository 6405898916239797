"""Every configuration dataclass validates on construction, whether built from TOML or in Python.

Walks every registered controller's Config and the other option groups: each
field refuses a value of the wrong type, a wrong length, a non-finite number and
(where it declares limits) an out-of-range value, with the project's ConfigError
naming the field; the defaults construct. (As python-control tests every
keyword of its API, here every declared field is exercised.)
"""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

from quadctl.config import describe
from quadctl.controllers import controller_class, controller_names
from quadctl.disturbances import Envelope, Motors, Payload, SensorNoise
from quadctl.errors import ConfigError
from quadctl.outer_loop import OuterLoopConfig
from quadctl.study import StudyConfig, TrackConfig
from quadctl.wind import ConstantWind, DiscreteGust, DrydenTurbulence

OTHER_CONFIGS = (OuterLoopConfig, Envelope, Payload, SensorNoise, Motors, StudyConfig, TrackConfig, ConstantWind,
                 DiscreteGust, DrydenTurbulence)
CONFIGS = {**{f"controller {n}": controller_class(n).Config for n in controller_names()},
           **{c.__name__: c for c in OTHER_CONFIGS}}


def _bad_values(f: dataclasses.Field, kind: str) -> list[object]:
    """Values the field must refuse."""
    m = f.metadata
    if kind == "str":
        return [3.0] + (["no-such-choice"] if "choices" in m else [])
    if kind == "bool":
        return ["yes", 1]
    if kind == "tuple":
        n = m.get("length")
        bad: list[object] = ["x", [math.nan] * (n or 1)]
        if n is not None:
            bad += [[1.0] * (n - 1), [1.0] * (n + 1)]
        for limit, off in (("min", -1.0), ("gt", -1.0), ("max", +1.0)):
            if limit in m:
                bad.append([float(m[limit]) + off] * (n or 1))
        return bad
    bad = [math.nan, math.inf, "1.0", True]
    for limit, off in (("min", -1.0), ("gt", 0.0), ("max", +1.0)):
        if limit in m:
            bad.append(float(m[limit]) + off if limit != "gt" else float(m[limit]))
    return bad


def _kind(f: dataclasses.Field) -> str:
    tp = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    base = str(tp).split("[")[0].strip()
    return {"float": "float", "int": "int", "bool": "bool", "str": "str", "tuple": "tuple"}.get(base, "other")


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_defaults_construct_and_every_field_is_declared(name: str) -> None:
    cls = CONFIGS[name]
    cls()
    for field, _default, unit, doc in describe(cls):
        assert doc and unit, f"{name}.{field}"


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_every_field_refuses_bad_values_naming_itself(name: str) -> None:
    cls = CONFIGS[name]
    checked = 0
    for f in dataclasses.fields(cls):
        kind = _kind(f)
        if kind == "other" or f.metadata.get("required"):
            continue
        for value in _bad_values(f, kind):
            if kind == "int" and value is True:
                continue
            with pytest.raises(ConfigError, match=re.escape(f".{f.name}")):
                cls(**{f.name: value})
            checked += 1
    assert checked > 0, name


def test_the_issue_example_pid_gains_of_the_wrong_length() -> None:
    from quadctl.controllers.pid import PIDConfig

    with pytest.raises(ConfigError, match=r"pid\.kp: expected a list of 3 finite numbers"):
        PIDConfig(kp=(1.0,))
