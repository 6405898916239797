"""The vehicle library (``quadctl/data/vehicles``): every file cited, its derived bounds consistent with its rotors,
the ``layout`` key and the ``[source]`` table validated, and ``quadctl vehicle`` showing them."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from quadctl.cli import main
from quadctl.errors import ConfigError
from quadctl.params import builtin_vehicle, builtin_vehicles, load_vehicle, vehicle_from_dict

#: The library's vehicles beyond the paper's, with the rotor speed limit (rad/s) their bounds come from, None
#: where the source gives a thrust-to-weight ratio instead.
LIBRARY = {"crazyflie": 2500.0, "racer250": None, "iris": 1100.0}


def test_the_library_holds_the_paper_s_vehicles_and_three_classes() -> None:
    assert set(builtin_vehicles()) == {"rinaldi2023", "rinaldi2023-table1", *LIBRARY}
    for name in builtin_vehicles():
        v = builtin_vehicle(name)
        assert v.source.citation, name
    assert builtin_vehicle("rinaldi2023").layout == "plus"
    assert all(builtin_vehicle(n).layout == "x" for n in LIBRARY)


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_bounds_are_the_rotors_extremes(name: str) -> None:
    """U1 in [0, 4 F_max], |U2|, |U3| <= sqrt 2 F_max (two rotors at F_max, two at rest on X), |U4| <= 2 d w_max^2,
    with F_max = b w_max^2 (or the source's thrust-to-weight ratio / 4 times m g)."""
    v = builtin_vehicle(name)
    lo, hi = v.saturation.arrays()
    w_max = LIBRARY[name]
    f_max = v.thrust_coeff * w_max**2 if w_max is not None else hi[0] / 4.0
    assert lo[0] == 0.0
    assert hi[0] == pytest.approx(4.0 * f_max, rel=1e-4)
    assert hi[1] == hi[2] == -lo[1] == -lo[2] == pytest.approx(math.sqrt(2.0) * f_max, rel=1e-4)
    assert hi[3] == -lo[3] == pytest.approx(2.0 * v.drag_coeff / v.thrust_coeff * f_max, rel=1e-4)
    assert hi[0] > 1.5 * v.hover_thrust, "thrust to weight above 1.5"


def test_every_note_names_a_key_of_the_file(tmp_path: Path) -> None:
    raw = builtin_vehicle("crazyflie").to_dict()
    assert vehicle_from_dict(raw) == builtin_vehicle("crazyflie")
    assert vehicle_from_dict(raw).source == builtin_vehicle("crazyflie").source
    bad = {**raw, "source": {"citation": "x", "notes": ["massa: typo"]}}
    with pytest.raises(ConfigError, match=r"source\.notes\[0\].*KEY"):
        vehicle_from_dict(bad, source="q.toml")
    with pytest.raises(ConfigError, match=r"unknown key source\.url"):
        vehicle_from_dict({**raw, "source": {"url": "x"}})
    with pytest.raises(ConfigError, match=r"vehicle\.layout.*'plus', 'x'"):
        vehicle_from_dict({**raw, "vehicle": {**raw["vehicle"], "layout": "h"}})
    path = tmp_path / "mine.toml"
    path.write_text('[vehicle]\nbase = "crazyflie"\nmass = 0.035\n[source]\ncitation = "my scale"\n')
    mine = load_vehicle(path)
    assert mine.layout == "x" and mine.aero == builtin_vehicle("crazyflie").aero and mine.source.citation == "my scale"
    assert builtin_vehicle("rinaldi2023-table1").source.citation.endswith("its saturation included")


def test_with_values_changes_the_layout() -> None:
    v = builtin_vehicle().with_values(layout="x")
    assert v.layout == "x" and v.model_params().layout == 1.0 and v != builtin_vehicle()


def test_the_cli_lists_the_vehicles_and_shows_a_source(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["vehicle", "--list"]) == 0
    listing = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in listing] == builtin_vehicles()
    assert main(["vehicle", "crazyflie"]) == 0
    out = capsys.readouterr().out
    assert "rotor layout 'x'" in out and "crazyflie_params.py" in out and "note U1: derived" in out
