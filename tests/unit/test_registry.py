"""The controller registry: what it refuses to register, and the cards of ``quadctl controllers``.

A card's values are checked against what ``quadctl attitude`` actually flies (its JSON's
``controller_config``, the configuration of the controller it built), for both presets, and against
the preset files themselves; registration is refused, with one line naming the controller, for
whatever is not an attitude controller or declares tune bounds an optimizer cannot use.
"""

from __future__ import annotations

import ast
import json
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import quadctl
from quadctl.cli import main
from quadctl.config import Tune, param, section
from quadctl.controllers import AttitudeController, register
from quadctl.controllers.registry import card_text, describe_controller
from quadctl.errors import ConfigError

SRC = Path(quadctl.__file__).resolve().parent  # the package imported, wherever it is installed


def _flown(name: str, preset: str, capsys: pytest.CaptureFixture[str]) -> dict[str, object]:
    """The controller config ``quadctl attitude --preset PRESET`` flew (a 10 ms flight)."""
    capsys.readouterr()
    assert main(["attitude", "--controller", name, "--preset", preset, "--duration", "0.01", "--json"]) == 0
    return json.loads(capsys.readouterr().out)["controller_config"]


@pytest.mark.parametrize("preset", ["corrected", "printed"])
@pytest.mark.parametrize("name", ["pid", "lqr", "fl", "smc"])
def test_a_card_shows_what_attitude_flies(name: str, preset: str, capsys: pytest.CaptureFixture[str]) -> None:
    """The card's values under a preset are the config the attitude command builds under it."""
    card = describe_controller(name, preset)
    assert card["preset"] == preset
    assert {f["name"]: f["default"] for f in card["config"]} == _flown(name, preset, capsys)
    assert {f["name"]: f["printed"] for f in card["config"]} == _flown(name, "printed", capsys)


def test_the_default_card_is_the_default_preset_with_the_printed_values_beside() -> None:
    """Every value the corrected preset file changes shows, with the printed value beside it (and no other)."""
    corrected = tomllib.loads((resources.files("quadctl") / "data" / "presets" / "corrected.toml")
                              .read_text(encoding="utf-8"))["controllers"]
    for name in ("lqr", "fl", "smc"):
        card = describe_controller(name)
        assert card["preset"] == "corrected"
        fields = {f["name"]: f for f in card["config"]}
        lines = {ln.split()[0]: ln for ln in card_text(card).splitlines() if ln.startswith("    ")}
        for key, value in corrected[name].items():  # every value the corrected preset changes
            assert fields[key]["default"] == value and fields[key]["printed"] != value, (name, key)
            assert "(printed: " in lines[key], lines[key]
        assert sum("(printed: " in ln for ln in lines.values()) == len(corrected[name])
    fl = {f["name"]: f for f in describe_controller("fl")["config"]}
    assert (fl["gain_reading"]["default"], fl["gain_reading"]["printed"]) == ("cascade", "printed")
    assert "printed:" not in card_text(describe_controller("fl", "printed"))


def test_the_command_names_its_preset(capsys: pytest.CaptureFixture[str]) -> None:
    """``quadctl controllers`` says which preset its values are of; --preset and --json follow it."""
    capsys.readouterr()
    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("values: what quadctl attitude flies with --preset corrected (the default)")
    assert "gain_reading         = 'cascade' (printed: 'printed')" in out
    assert main(["controllers", "--preset", "printed", "--json"]) == 0
    cards = {c["name"]: c for c in json.loads(capsys.readouterr().out)}
    assert cards["fl"]["preset"] == "printed"
    assert {f["name"]: f["default"] for f in cards["fl"]["config"]}["gain_reading"] == "printed"


# --------------------------------------------------------------------------- what register refuses
@section("controllers.reg-test")
class _Gains:
    k: float = param(default=1.0, unit="-", doc="a gain")


def _controller(config: type = _Gains) -> type[AttitudeController]:
    class C(AttitudeController):
        Config = config

        def reset(self, dt: float) -> None:
            pass

        def command(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:  # noqa: ARG002
            return np.zeros(3)

    return C


def _tuned(tune: Tune, default: object = 1.0) -> type:
    @section()
    class Tuned:
        k: float = param(default=default, unit="-", doc="a gain", tune=tune)  # type: ignore[assignment]

    return Tuned


@pytest.mark.parametrize(("name", "obj", "needle"), [
    ("reg-fn", lambda: None, "register() takes an attitude controller class"),
    ("reg-plain", type("Plain", (), {"Config": _Gains}), "the class Plain, which is not a subclass"),
    ("reg-int", 3, "got int 3"),
    ("reg-reversed", _controller(_tuned(Tune(10.0, 1.0))), "bounds [10, 1] are reversed"),
    ("reg-empty", _controller(_tuned(Tune(1.0, 1.0))), "bounds [1, 1] are reversed or empty"),
    ("reg-log-zero", _controller(_tuned(Tune(0.0, 1.0))), "a log-scale bound must be > 0"),
    ("reg-log-negative", _controller(_tuned(Tune(-2.0, 1.0))), "a log-scale bound must be > 0"),
    ("reg-inf", _controller(_tuned(Tune(1.0, float("inf")))), "bounds must be finite"),
    ("reg-scale", _controller(_tuned(Tune(1.0, 2.0, scale="cubic"))), "scale must be one of"),
    ("reg-sign", _controller(_tuned(Tune(1.0, 2.0, sign=2.0))), "sign must be 1 or -1"),
    ("reg-groups", _controller(_tuned(Tune(1.0, 2.0), default=(1.0, 1.0))), "group indices [2] are outside"),
    ("reg/slash", _controller(), "controller name 'reg/slash'"),
    ("", _controller(), "controller name ''"),
])
def test_what_is_not_a_usable_controller_is_refused_at_registration(name: str, obj: object, needle: str) -> None:
    """One line naming the controller, and nothing registered."""
    from quadctl.controllers import CONTROLLERS

    with pytest.raises(ConfigError) as info:
        register(name)(obj)  # type: ignore[arg-type]
    assert needle in str(info.value) and "\n" not in str(info.value), str(info.value)
    assert name not in CONTROLLERS


def test_a_usable_controller_is_registered() -> None:
    """The same checks pass a controller with usable tune bounds."""
    from quadctl.controllers import CONTROLLERS, controller_class

    cls = _controller(_tuned(Tune(0.1, 10.0)))
    try:
        register("reg-ok")(cls)
        assert controller_class("reg-ok").name == "reg-ok"
        assert [t["name"] for t in describe_controller("reg-ok")["tunable"]] == ["k"]
    finally:
        CONTROLLERS.pop("reg-ok", None)  # no test controller in the lists of later tests


# --------------------------------------------------------------------------- one-way imports
def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at its top or inside functions."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return found


def test_plugins_do_not_import_the_registry_back() -> None:
    """quadctl.controllers.registry stands above quadctl.plugins: the registry reads the loaded plugins,
    the plugins module imports the user's code and nothing of the controllers."""
    assert "quadctl.plugins" in _imports(SRC / "controllers" / "registry.py")
    assert not [m for m in _imports(SRC / "plugins.py") if m.startswith("quadctl.controllers")]


# --------------------------------------------------------------------------- plugins that fail while imported
_REGISTERS = """from quadctl.config import Tune, param, section
from quadctl.controllers import AttitudeController, register

@section("controllers.{name}")
class Gains:
    k: float = param(default=1.0, tune=Tune({low}, {high}))

@register("{name}")
class C(AttitudeController):
    Config = Gains
    def reset(self, dt):
        pass
    def command(self, t, x, ref):
        return 0.0 * x[:3]
"""


@pytest.mark.parametrize(("code", "needle"), [
    ("import sys\nsys.exit(0)\n", "importing it called sys.exit(0) (p.py, line 2)"),
    ("import sys\n\nsys.exit('bye')\n", "importing it called sys.exit('bye') (p.py, line 3)"),
    ("raise SystemExit\n", "importing it called sys.exit(None) (p.py, line 1)"),
    ("from quadctl.controllers import register\n@register('imp-fn')\ndef f():\n    pass\n",
     "controller 'imp-fn': register() takes an attitude controller class"),
    (_REGISTERS.format(name="imp-reversed", low=10.0, high=1.0),
     "controller 'imp-reversed': Gains.k tune: bounds [10, 1] are reversed or empty; need low < high (p.py, line 8)"),
    (_REGISTERS.format(name="imp-log", low=0.0, high=1.0), "a log-scale bound must be > 0"),
    ("x = {}['missing']\n", "importing it raised KeyError: 'missing' (p.py, line 1)"),
])
def test_a_plugin_that_fails_while_imported_is_one_error_naming_it(code: str, needle: str, tmp_path: Path) -> None:
    """SystemExit or any exception while a plugin is imported or registers: one ConfigError naming the plugin
    (the command line makes it exit 2); nothing of it stays registered or imported."""
    import sys

    from quadctl.controllers import CONTROLLERS
    from quadctl.plugins import load_file

    path = tmp_path / "p.py"
    path.write_text(code, encoding="utf-8")
    before, modules = set(CONTROLLERS), set(sys.modules)
    with pytest.raises(ConfigError) as info:
        load_file(path)
    message = str(info.value)
    assert message.startswith(f"plugin {path}: ") and needle in message and "\n" not in message, message
    assert set(CONTROLLERS) == before and not {m for m in set(sys.modules) - modules if "quadctl_plugin_p_" in m}


def test_a_plugin_is_imported_from_a_private_copy_per_contents(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Each version of a file from its own copy (numba's cache of its functions then one per version: an
    edited compiled plugin failed with exit 70, its cache index naming the earlier version's module), with
    ``__file__`` the user's file; a folder of copies that others could write in is refused."""
    import hashlib
    import os
    import sys
    import tempfile

    from quadctl.plugins import load_file

    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    path = tmp_path / "mine" / "p.py"
    path.parent.mkdir()
    for version in (1, 2):
        path.write_text(f"VERSION = {version}\ndef where():\n    pass\n", encoding="utf-8")
        module = sys.modules[load_file(path).module]
        assert module.VERSION == version and module.__file__ == str(path)
        assert Path(module.where.__code__.co_filename).parent.name == hashlib.sha256(path.read_bytes()).hexdigest()
    copies = sorted((tmp_path / "tmp").glob("quadctl-plugins-*/*/p.py"))
    texts = {c.read_text(encoding="utf-8") for c in copies}
    assert len(copies) == 2 and texts == {f"VERSION = {v}\ndef where():\n    pass\n" for v in (1, 2)}
    root = copies[0].parents[1]
    assert root.stat().st_mode & 0o077 == 0
    os.chmod(root, 0o777)
    path.write_text("VERSION = 3\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="writable by others; remove it"):
        load_file(path)
