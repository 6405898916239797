"""No silent waits, no silent fallbacks: the notices of a first compile and of the MPC running interpreted.

Each is one line ``quadctl: note: ...`` on stderr from the command, none with ``--quiet``, and none from
the library used from Python (it logs on the ``quadctl`` logger, which prints nothing unless asked).
The MPC's fallbacks are made real: no compiler (``QUADCTL_CC=none``), a compiler that fails
(``QUADCTL_CC=false``), a cache folder that cannot be used (under a file); the numba notice by a
controller plugin whose step no cache has seen (slow: the loop compiles for real) and, in the default
selection, by a kernel of quadctl's compiled in this process with the notice's delay set to zero.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import pytest

from quadctl.cli import main

pytestmark = pytest.mark.integration

MPC = ["attitude", "--controller", "mpc", "--duration", "0.02"]


def _notes(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("quadctl: note: ")]


def _fly(argv: list[str], capsys: pytest.CaptureFixture[str]) -> list[str]:
    capsys.readouterr()
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert not [ln for ln in captured.err.splitlines() if not ln.startswith("quadctl: note: ")], captured.err
    return _notes(captured.err)


@pytest.mark.parametrize(("cc", "cache", "needles"), [
    ("none", None, ["run interpreted, the same results 5-7 times slower: no C compiler",
                    "install a C compiler, or name one with QUADCTL_CC"]),
    ("false", "empty", ["compiling quadctl_mpc_", "failed (false exited 1", "check the compiler false"]),
    (None, "under-a-file", ["the cache folder {cache} cannot be used (Not a directory)",
                            "set QUADCTL_CACHE_DIR to a writable folder"]),
])
def test_the_mpc_says_once_that_it_runs_interpreted_why_and_the_fix(
        cc: str | None, cache: str | None, needles: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """One note per command (the functions are obtained once per controller built), none with --quiet."""
    if cc is not None:
        monkeypatch.setenv("QUADCTL_CC", cc)
    folder = {None: None, "empty": tmp_path / "cache", "under-a-file": tmp_path / "afile" / "cache"}[cache]
    if folder is not None:
        (tmp_path / "afile").write_text("x", encoding="utf-8")
        monkeypatch.setenv("QUADCTL_CACHE_DIR", str(folder))
    notes = [n for n in _fly(MPC, capsys) if "run interpreted" in n]
    assert len(notes) == 1, notes
    for needle in needles:
        assert needle.replace("{cache}", str(folder)) in notes[0], (needle, notes[0])
    assert _fly([*MPC, "--quiet"], capsys) == []


def test_a_c_compile_is_said_before_it_starts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """An empty cache folder: the compile is said with where it is cached (here with a compiler that fails at
    once; the real compile is the slow test below)."""
    monkeypatch.setenv("QUADCTL_CC", "false")
    monkeypatch.setenv("QUADCTL_CACHE_DIR", str(tmp_path / "cache"))
    notes = _fly(MPC, capsys)
    assert notes[0].startswith("quadctl: note: compiling the CasADi functions quadctl_mpc to C with false")
    assert f"cached in {tmp_path / 'cache'}" in notes[0] and "3-13 s" in notes[0]


@pytest.mark.slow
def test_a_real_c_compile_is_said_and_then_cached(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """The system's compiler into an empty cache: said once; the next command loads it and says nothing."""
    monkeypatch.setenv("QUADCTL_CACHE_DIR", str(tmp_path / "cache"))
    first = _fly(MPC, capsys)
    assert [n for n in first if "CasADi" in n] == [
        n for n in first if n.startswith("quadctl: note: compiling the CasADi functions quadctl_mpc to C")]
    assert len([n for n in first if "CasADi" in n]) == 1
    assert [n for n in _fly(MPC, capsys) if "CasADi" in n] == []


def test_a_kernel_compile_that_lasts_is_said_and_a_short_one_is_not(monkeypatch: pytest.MonkeyPatch,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A quadctl kernel compiled in this process (a new function each run, so never in a cache): said once
    (its nested compiles not) when it lasts longer than the notice's delay; not said when it is shorter;
    never said for a kernel outside quadctl."""
    import time

    from numba import njit

    import quadctl._compile as compile_
    from quadctl.notices import shown_on_stderr

    def compiled(module: str) -> None:
        source = "def inner(x):\n    return x + 1.0\ndef outer(x):\n    return inner(x) * 2.0\n"
        namespace: dict[str, object] = {"__name__": module}  # the functions' module
        exec(compile(source, f"<{uuid.uuid4().hex}>", "exec"), namespace)  # noqa: S102 (a kernel made here)
        namespace["inner"] = njit(namespace["inner"])
        assert njit(namespace["outer"])(1.0) == 4.0

    monkeypatch.setattr(compile_, "NOTICE_AFTER_S", 0.0)
    with shown_on_stderr():
        compiled("quadctl.fake_module")
        time.sleep(0.2)  # the timer's thread
    notes = _notes(capsys.readouterr().err)
    assert len(notes) == 1 and "compiling the kernel quadctl.fake_module.outer (seconds) with numba" in notes[0]
    monkeypatch.setattr(compile_, "NOTICE_AFTER_S", 30.0)
    with shown_on_stderr():
        compiled("quadctl.fake_module")
    monkeypatch.setattr(compile_, "NOTICE_AFTER_S", 0.0)
    with shown_on_stderr():
        compiled("someone_else")
        time.sleep(0.2)
    assert _notes(capsys.readouterr().err) == []


PLUGIN = '''
# {token}
from typing import NamedTuple

from numba import njit

from quadctl.config import param, section
from quadctl.controllers import KernelController, register


@section("controllers.fresh-pd")
class Gains:
    kp: float = param(default=2.0, unit="N/rad", doc="angle gain")


class Params(NamedTuple):
    kp: float


@njit(cache=True)
def fresh_step(t, x, ref, params, state, u_out):
    for i in range(3):
        u_out[i] = params.kp * (ref[i] - x[i]) - 0.2 * x[3 + i]


@register("fresh-pd")
class FreshPD(KernelController):
    Config = Gains
    _step = fresh_step

    def _kernel_params(self, dt):
        return Params(self.config.kp)
'''


@pytest.mark.slow
def test_the_first_flight_of_a_new_controller_step_says_it_compiles(tmp_path: Path) -> None:
    """A plugin whose step no cache has seen (a new token in its text, in a new folder): the first flight says
    the loop it compiles, for that step; the second (the loop cached) and a --quiet one say nothing."""
    (tmp_path / "fresh.py").write_text(textwrap.dedent(PLUGIN.format(token=uuid.uuid4().hex)), encoding="utf-8")
    argv = [sys.executable, "-m", "quadctl", "attitude", "--controller", "fresh-pd", "--plugin",
            str(tmp_path / "fresh.py"), "--duration", "0.05"]

    def notes(*extra: str) -> list[str]:
        res = subprocess.run([*argv, *extra], cwd=tmp_path, capture_output=True, text=True, timeout=600, check=False)
        assert res.returncode == 0, res.stderr
        return _notes(res.stderr)

    # The kernels every attitude flight shares, compiled first if this clone's cache has not seen them (a fresh
    # CI clone under load compiled one of them beside the new step's loop): the notes below are the new step's.
    warm = [sys.executable, "-m", "quadctl", "attitude", "--controller", "pid", "--duration", "0.05", "--quiet"]
    subprocess.run(warm, cwd=tmp_path, capture_output=True, text=True, timeout=600, check=True)
    first = notes()
    assert len(first) == 1, first
    assert first[0].startswith("quadctl: note: compiling the loop quadctl.sim.pipeline.fly_steps for "
                               "quadctl_plugin_fresh_") and "fresh_step (about 5-40 s) with numba" in first[0]
    assert notes() == []
    (tmp_path / "fresh.py").write_text(textwrap.dedent(PLUGIN.format(token=uuid.uuid4().hex)), encoding="utf-8")
    assert notes("--quiet") == []


def test_the_library_prints_nothing_of_its_own(tmp_path: Path) -> None:
    """The MPC interpreted, flown from Python: no line on stderr (the notice is a log record nobody asked for)."""
    script = textwrap.dedent("""
        import os
        os.environ["QUADCTL_CC"] = "none"
        from quadctl.experiments.attitude_study import run_attitude
        from quadctl.study import load_study
        study = load_study("corrected", overrides={"duration": 0.02})
        print(run_attitude(study, "mpc").run.status)
    """)
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         check=False)
    assert res.returncode == 0 and res.stdout.strip() == "ok" and res.stderr == "", res.stderr


@pytest.mark.parametrize("command", ["attitude", "track", "paper", "sweep", "sweep-show", "tune", "rare"])
def test_every_command_that_flies_takes_quiet(command: str) -> None:
    """--quiet is an option of each command that flies."""
    from quadctl.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")  # noqa: SLF001 (argparse's own)
    assert "--quiet" in sub.choices[command]._option_string_actions  # type: ignore[attr-defined]  # noqa: SLF001
