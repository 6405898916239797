"""The catalogue of bad inputs: every one a clear error, nothing written, nothing outside the folder touched.

Each case is a command line with the files it needs (broken on purpose: not
UTF-8, nested too deeply, a folder where a file should be, a path under a
file, absurd work, an edited result folder, a bad scheduler address, a plugin
that exits or registers what is not a controller, a subfolder planted as a
link out of its folder, a named pipe where a file should be, ...).
Every case must end with its exit code (2 unless stated), exactly one line
on stderr that names the problem (a needle of the case), no traceback, and
the case's folder exactly as it was (names, sizes, modification times):
nothing created, nothing overwritten. Notes (``quadctl: note: ...``, a first
compile after an edit) are not errors and are not counted.

The default selection runs the catalogue in this process through
``quadctl.cli.main`` (a few seconds); ``test_catalogue_as_processes``
(``slow``) runs every case as its own ``python -m quadctl`` process, as a
user does. The public low-level functions get the same treatment in
``test_low_level_api_refuses_bad_arguments``: a ConfigError, never a crash;
the Gymnasium environments' actions in ``test_gymnasium_actions_are_refused_in_one_line``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from quadctl.cli import main

pytestmark = pytest.mark.integration

# --------------------------------------------------------------------------- the files of the cases
VEHICLE = b'[vehicle]\nname = "v"\nbase = "rinaldi2023"\nmass = 0.65\n'
CONFIG = b"[study]\nduration = 1.0\n[track]\nduration = 2.0\n"
TRAJECTORY = b"t,vx,vy,vz\n0,0,0,0\n30,1,0,0\n"
CAMPAIGN = b"""[campaign]
name = "c"
controllers = ["lqr"]
samples = 1
duration = 1.0
dt = 0.002
transient_s = 0.5
[[scenario]]
name = "nominal"
"""
PLUGIN = b"""from quadctl.config import section
from quadctl.controllers import AttitudeController, register

@section("controllers.zero-ctl")
class Gains:
    pass

@register("zero-ctl")
class Zero(AttitudeController):
    Config = Gains
    def reset(self, dt):
        pass
    def command(self, t, x, ref):
        return 0.0 * x[:3]
"""
UTF16 = "[vehicle]\nmass = 1.0\n".encode("utf-16")
BINARY = bytes(range(256)) * 4
DEEP_TOML = ("a = " + "[" * 3000 + "]" * 3000 + "\n").encode()
DEEP_TABLES = ("".join(f"[{'.'.join(['t'] * k)}]\n" for k in range(1, 120))).encode()
SECRET = b"root:x:0:0:root:/root:/bin/bash-the-content-of-an-arbitrary-file\n"


TUNING = b"""[tune]
controllers = ["pid"]
budgets = [2.0]
evaluations = 6
[evaluation]
states = 2
duration = 0.5
[controllers.pid]
parameters = ["kp"]
"""


def _tuning(**changes: str) -> bytes:
    text = TUNING.decode()
    for old, new in changes.items():
        assert old in text
        text = text.replace(old, new)
    return text.encode()


def _campaign(**changes: str) -> bytes:
    text = CAMPAIGN.decode()
    for old, new in changes.items():
        assert old in text
        text = text.replace(old, new)
    return text.encode()


@dataclass(frozen=True)
class Case:
    """One bad input: ``args`` (``{d}`` is the case's folder), the files it needs, what stderr must name."""

    group: str
    id: str
    args: tuple[str, ...]
    needle: str
    files: dict[str, bytes | None] = field(default_factory=dict)  # None: a folder
    code: int = 2
    sweep: bool = False  # needs a finished sweep's folder at {d}/out
    links: dict[str, str] = field(default_factory=dict)  # symbolic links to make: path -> target ({d} the folder)
    fifos: tuple[str, ...] = ()  # named pipes to make (no writer: a read would block)

    def argv(self, folder: Path) -> list[str]:
        """The command line in ``folder``."""
        return [a.replace("{d}", str(folder)) for a in self.args]


def _c(group: str, id_: str, args: str, needle: str, **kw: Any) -> Case:
    return Case(group, id_, tuple(args.split()), needle, **kw)


def _encoding_cases() -> list[Case]:
    """Files that are not UTF-8 text (UTF-16, binary) wherever a file is read."""
    where = [
        ("vehicle", "vehicle --vehicle {d}/f.toml", "vehicle file"),
        ("attitude-vehicle", "attitude --controller lqr --vehicle {d}/f.toml", "vehicle file"),
        ("track-vehicle", "track --trajectory helix --vehicle {d}/f.toml", "vehicle file"),
        ("attitude-config", "attitude --controller lqr --config {d}/f.toml", "config file"),
        ("track-config", "track --trajectory helix --config {d}/f.toml", "config file"),
        ("paper-config", "paper table3 --config {d}/f.toml --out {d}/new", "config file"),
        ("analyze-config", "analyze --controller lqr --config {d}/f.toml", "config file"),
        ("sweep-campaign", "sweep {d}/f.toml --out {d}/new", "campaign file"),
        ("track-campaign", "track --campaign {d}/f.toml --scenario nominal", "campaign file"),
        ("trajectory", "track --trajectory {d}/f.toml", "trajectory file"),
        ("plugin", "attitude --controller lqr --plugin {d}/f.py", "plugin"),
    ]
    cases = []
    for kind, data, needle in (("utf16", UTF16, "UTF-16"), ("binary", BINARY, "not a UTF-8 text file")):
        for name, args, what in where:
            file = "f.py" if name == "plugin" else "f.toml"
            cases.append(_c("encoding", f"{kind}-{name}", args, f"{what} {{d}}/{file}: {needle}",
                            files={file: data}))
    return cases


def _nesting_cases() -> list[Case]:
    """Files nested thousands of levels deep (RecursionError in a parser)."""
    cases = []
    for kind, data in (("arrays", DEEP_TOML), ("tables", DEEP_TABLES)):
        for name, args, what in [
            ("vehicle", "vehicle --vehicle {d}/f.toml", "vehicle file"),
            ("config", "attitude --controller lqr --config {d}/f.toml", "config file"),
            ("campaign", "sweep {d}/f.toml --out {d}/new", "campaign file"),
        ]:
            cases.append(_c("nesting", f"{kind}-{name}", args, f"{what} {{d}}/f.toml: nested more than",
                            files={"f.toml": data}))
    return cases


def _missing_cases() -> list[Case]:
    """Files that are not there, or are folders."""
    cases = []
    for name, args, what in [
        ("vehicle", "vehicle --vehicle {d}/f.toml", "vehicle file"),
        ("config", "attitude --controller lqr --config {d}/f.toml", "config file"),
        ("track-config", "track --trajectory helix --config {d}/f.toml", "config file"),
        ("campaign", "sweep {d}/f.toml --out {d}/new", "campaign file"),
        ("trajectory", "track --trajectory {d}/f.toml", "trajectory file"),
        ("plugin", "track --trajectory helix --plugin {d}/f.toml.py", "plugin"),
    ]:
        f = "f.toml.py" if name == "plugin" else "f.toml"
        cases.append(_c("missing", f"absent-{name}", args, f"{what} {{d}}/{f}: no such file"))
        cases.append(_c("missing", f"folder-{name}", args, f"{what} {{d}}/{f}: is a folder", files={f: None}))
    return cases


OUTPUT_COMMANDS = [
    ("attitude", "attitude --controller lqr --duration 0.5 --out {o}"),
    ("track", "track --trajectory helix --duration 0.5 --out {o}"),
    ("paper", "paper table3 --out {o}"),
    ("sweep", "sweep {d}/c.toml --out {o}"),
    ("sweep-show", "sweep-show {d}/out lqr/nominal/00000 --dest {o}"),
    ("analyze", "analyze --controller lqr --out {o}"),
]


def _output_cases() -> list[Case]:
    """Output locations that cannot be used: a file, a path under a file, a name too long, an empty path."""
    cases = []
    long_name = "n" * 300
    for name, args in OUTPUT_COMMANDS:
        files: dict[str, bytes | None] = {"c.toml": CAMPAIGN, "afile": b"keep me\n"}
        sweep = name == "sweep-show"
        for kind, out, needle in [
            ("a-file", "{d}/afile", "afile is a file, not a folder"),
            ("under-a-file", "{d}/afile/sub", "afile is a file, not a folder"),
            ("name-too-long", "{d}/" + long_name, "the file system allows"),
            ("deep-under-a-file", "{d}/afile/a/b/c", "afile is a file, not a folder"),
        ]:
            cases.append(_c("output", f"{name}-{kind}", args.replace("{o}", out), needle, files=files, sweep=sweep))
    return cases


def _work_cases() -> list[Case]:
    """Absurd work, refused before anything starts, with the numbers."""
    return [
        _c("work", "attitude-duration", "attitude --controller lqr --duration 1e9", "at most 5e+07 per run"),
        _c("work", "attitude-dt", "attitude --controller lqr --dt 1e-12", "at most 5e+07 per run"),
        _c("work", "track-duration", "track --trajectory helix --duration 1e9", "at most 5e+07 per run"),
        _c("work", "track-dt", "track --trajectory helix --dt 1e-12", "at most 5e+07 per run"),
        _c("work", "track-memory", "track --trajectory helix --duration 2e4", "more than the 4 GiB limit"),
        _c("work", "track-memory-figures", "track --trajectory helix --duration 4e3 --out {d}/new",
           "its figures in memory"),
        _c("work", "attitude-memory", "attitude --controller lqr --duration 2e4", "more than the 4 GiB limit"),
        _c("work", "campaign-steps-per-run", "sweep {d}/c.toml --out {d}/new", "at most 5e+07 per run",
           files={"c.toml": _campaign(**{"duration = 1.0": "duration = 1e6"})}),
        # past the memory limit only beyond 2.5e8 runs now that a large campaign's summary is streamed (17 B a run)
        _c("work", "campaign-runs", "sweep {d}/c.toml --out {d}/new", "of memory (16 bytes a run, and 1 a row",
           files={"c.toml": _campaign(**{"samples = 1": "samples = 300000000"})}),
        _c("work", "campaign-steps", "sweep {d}/c.toml --out {d}/new", "simulation steps, more than",
           files={"c.toml": _campaign(**{"samples = 1": "samples = 1000000", "duration = 1.0": "duration = 2000.0",
                                         "dt = 0.002": "dt = 0.001"})}),
        _c("work", "campaign-trajectory-short", "sweep {d}/c.toml --out {d}/new", "ends at 1 s",
           files={"c.toml": _campaign(**{'name = "c"': 'name = "c"\ntrajectory = "t.csv"',
                                         "duration = 1.0": "duration = 5.0"}),
                  "t.csv": b"t,vx,vy,vz\n0,0,0,0\n1,1,0,0\n"}),
        _c("work", "track-trajectory-short", "track --trajectory {d}/t.csv", "ends at 1 s",
           files={"t.csv": b"t,vx,vy,vz\n0,0,0,0\n1,1,0,0\n"}),
    ]


def _before_writing_cases() -> list[Case]:
    """Config errors found before the output folder is created (it must not appear)."""
    return [
        _c("before-writing", "paper-missing-config", "paper table3 --config {d}/missing.toml --out {d}/new",
           "missing.toml: no such file"),
        _c("before-writing", "paper-bad-config", "paper --config {d}/f.toml --out {d}/new", "controllers.lqr.q",
           files={"f.toml": b"[controllers.lqr]\nq = [1, 2]\n"}),
        _c("before-writing", "track-bad-out-before-flight", "track --trajectory helix --out {d}/afile/x",
           "afile is a file", files={"afile": b"x"}),
        _c("before-writing", "sweep-bad-scenario", "sweep {d}/c.toml --out {d}/new", "scenario 'nominal'.delay",
           files={"c.toml": _campaign(**{'name = "nominal"': 'name = "nominal"\ndelay = 0.0011'})}),
    ]


def _no_echo_cases() -> list[Case]:
    """An arbitrary file given as a vehicle, trajectory or campaign: the message does not quote its content."""
    with_vehicle = _campaign(**{'name = "c"': 'name = "c"\nvehicle = "secret"'})
    with_trajectory = _campaign(**{'name = "c"': 'name = "c"\ntrajectory = "secret"'})
    return [
        _c("no-echo", name, args, what, files={"secret": SECRET, "c.toml": with_vehicle, "t.toml": with_trajectory})
        for name, args, what in [
            ("vehicle", "vehicle --vehicle {d}/secret", "vehicle file {d}/secret: not valid TOML"),
            ("trajectory", "track --trajectory {d}/secret", "unknown column (a value of"),
            ("config", "attitude --controller lqr --config {d}/secret", "config file {d}/secret: not valid TOML"),
            ("campaign", "sweep {d}/secret --out {d}/new", "campaign file {d}/secret: not valid TOML"),
            ("campaign-vehicle", "sweep {d}/c.toml --out {d}/new", "vehicle file"),
            ("campaign-trajectory", "sweep {d}/t.toml --out {d}/new", "unknown column (a value of"),
        ]
    ]


def _value_cases() -> list[Case]:
    """Bad values in config, vehicle and campaign files and on the command line."""
    cfg = [
        ("nan-gain", b"[controllers.pid]\nkp = [nan, 1.0, 1.0]\n", "controllers.pid.kp[0]"),
        ("inf-duration", b"[study]\nduration = inf\n", "study.duration"),
        ("negative-dt", b"[study]\ndt = -0.001\n", "study.dt"),
        ("dt-over-duration", b"[study]\nduration = 0.01\ndt = 0.1\n", "must not exceed"),
        ("string-gain", b'[controllers.lqr]\nr = "small"\n', "controllers.lqr.r"),
        ("short-tuple", b"[controllers.pid]\nkp = [1.0]\n", "controllers.pid.kp"),
        ("unknown-key", b"[controllers.smc]\nspeed = 1\n", "unknown key controllers.smc.speed"),
        ("unknown-controller", b"[controllers.nope]\nkp = 1\n", "unknown controller [controllers.nope]"),
        ("unknown-table", b"[studdy]\nduration = 1\n", "unknown table [studdy]"),
        ("bad-choice", b'[study]\ngyro = "sideways"\n', "study.gyro"),
        ("bool-number", b"[study]\nduration = true\n", "study.duration"),
        ("bad-envelope", b"[envelope]\nmax_tilt_deg = -5\n", "envelope.max_tilt_deg"),
        ("bad-outer-loop", b"[outer_loop]\nkp = [1, 2]\n", "outer_loop.kp"),
        ("plugins-not-list", b'plugins = "x.py"\n', "plugins: expected a list"),
        ("track-controller", b'[track]\ncontroller = "nope"\n', "track.controller 'nope' is unknown"),
        ("vehicle-missing", b'[study]\nvehicle = "nowhere.toml"\n', "nowhere.toml"),
    ]
    veh = [
        ("negative-mass", b'[vehicle]\nbase = "rinaldi2023"\nmass = -1\n', "vehicle.mass"),
        ("nan-inertia", b'[vehicle]\nbase = "rinaldi2023"\nIx = nan\n', "vehicle.Ix"),
        ("unknown-base", b'[vehicle]\nbase = "nope"\n', "nope"),
        ("unknown-field", b'[vehicle]\nbase = "rinaldi2023"\nwings = 2\n', "wings"),
    ]
    camp = [
        ("unknown-controller", {'controllers = ["lqr"]': 'controllers = ["foo"]'}, "unknown controller 'foo'"),
        ("zero-samples", {"samples = 1": "samples = 0"}, "campaign.samples"),
        ("bad-name", {'name = "c"': 'name = "a b"'}, "campaign.name"),
        ("negative-seed", {"samples = 1": "samples = 1\nseed = -4"}, "campaign.seed"),
        ("bad-metric", {"samples = 1": 'samples = 1\nmetrics = ["speed"]'}, "campaign.metrics[0]"),
        ("bad-plugin", {"samples = 1": 'samples = 1\nplugins = ["nope.py"]'}, "campaign.plugins[0]"),
        ("no-scenario", {'[[scenario]]\nname = "nominal"\n': ""}, "[[scenario]]: missing"),
        ("bad-wind", {'name = "nominal"': 'name = "nominal"\nwind = { type = "storm" }'}, "wind"),
        ("bad-event", {'name = "nominal"': 'name = "nominal"\nevent = [0.5, 0.2]'}, "event"),
        ("event-after-end", {'name = "nominal"': 'name = "nominal"\nevent = [0.5, 3.0]'}, "after campaign.duration"),
        ("bad-uncertainty", {'name = "nominal"': 'name = "nominal"\n[scenario.uncertainty]\n'
                             'mass = { dist = "normal", sigma = -0.1, relative = true }'}, "sigma"),
        ("payload-late", {'name = "nominal"': 'name = "nominal"\npayload = { time = 9.0, mass = 0.1 }'},
         "payload.time"),
    ]
    cases = [_c("values", f"config-{n}", "attitude --controller lqr --config {d}/f.toml", needle,
                files={"f.toml": data}) for n, data, needle in cfg]
    cases += [_c("values", f"vehicle-{n}", "vehicle --vehicle {d}/v.toml", needle, files={"v.toml": data})
              for n, data, needle in veh]
    cases += [_c("values", f"campaign-{n}", "sweep {d}/c.toml --out {d}/new", needle,
                 files={"c.toml": _campaign(**changes)}) for n, changes, needle in camp]
    return cases


def _attitude_campaign(**changes: str) -> bytes:
    """CAMPAIGN as an attitude campaign (``kind = "attitude"``, no ``transient_s``), then ``changes``."""
    return _campaign(**{'name = "c"': 'name = "c"\nkind = "attitude"', "transient_s = 0.5\n": "", **changes})


def _kind_cases() -> list[Case]:
    """A campaign's kind (``campaign.kind``) and the keys of the other kind: each refused naming the field and
    what is allowed; an attitude campaign's runs where only track runs are flown."""
    scenario = 'name = "nominal"'
    rows = [
        ("unknown-kind", _campaign(**{'name = "c"': 'name = "c"\nkind = "hover"'}),
         "campaign.kind: expected one of 'track', 'attitude', got 'hover'"),
        ("reference-on-track", _campaign(**{"[[scenario]]": '[reference]\nkind = "step"\n[[scenario]]'}),
         "[reference]: a reference to track is for attitude campaigns (campaign.kind = 'attitude')"),
        ("scenario-reference-on-track", _campaign(**{scenario: scenario + '\nreference = { kind = "step" }'}),
         "scenario 'nominal'.reference: for attitude campaigns only (campaign.kind = 'attitude')"),
        ("initial-state-on-track", _campaign(**{"samples = 1": "samples = 1\ninitial_state = [0, 0, 0, 0, 0, 0]"}),
         "campaign.initial_state: for campaign.kind = 'attitude'"),
        ("attitude-wind", _attitude_campaign(**{scenario: scenario + '\nwind = { type = "constant", velocity = [2.0, '
                                                                     '0.0, 0.0] }'}),
         "scenario 'nominal'.wind: an attitude campaign (campaign.kind = 'attitude') cannot fly it; the attitude loop "
         "of Section 3.1 takes reference, initial_state, torque, uncertainty"),
        ("attitude-payload", _attitude_campaign(**{scenario: scenario + "\npayload = { time = 0.5, mass = 0.1 }"}),
         "scenario 'nominal'.payload: an attitude campaign (campaign.kind = 'attitude') cannot fly it"),
        ("attitude-reference-kind", _attitude_campaign(**{scenario: scenario + '\nreference = { kind = "ramp" }'}),
         "scenario 'nominal'.reference.kind: expected one of 'constant', 'step', 'doublet', 'sine', got 'ramp'"),
        ("attitude-reference-axis", _attitude_campaign(**{"[[scenario]]": '[reference]\nkind = "step"\n'
                                                                          'axis = "heave"\n[[scenario]]'}),
         "reference.axis: expected one of 'roll', 'pitch', 'yaw', got 'heave'"),
        ("attitude-trajectory", _attitude_campaign(**{"samples = 1": 'samples = 1\ntrajectory = "complex-helix"'}),
         "campaign.trajectory: for campaign.kind = 'track'; this campaign's kind is 'attitude': remove it"),
        ("attitude-track-metric", _attitude_campaign(**{"samples = 1": 'samples = 1\nmetrics = ["velocity_rms"]'}),
         "campaign.metrics[0]: 'velocity_rms' is not a numeric column of a campaign of kind 'attitude'; allowed: L2_x"),
        ("attitude-short-state", _attitude_campaign(**{scenario: scenario + "\ninitial_state = [0.1, 0.0, 0.0]"}),
         "scenario 'nominal'.initial_state: expected a list of 6 finite numbers (rad, rad/s)"),
        ("attitude-outer-loop", _attitude_campaign(**{"[[scenario]]": "[outer_loop]\nkp = [1, 1, 1]\n[[scenario]]"}),
         "[outer_loop]: an attitude campaign (campaign.kind = 'attitude') flies no outer loop"),
        ("attitude-run-memory", _attitude_campaign(**{"duration = 1.0": "duration = 50000.0"}),
         "campaign.duration / campaign.dt: each run of an attitude campaign is logged: a flight of 2.5e+07 steps"),
    ]
    cases = [_c("kinds", n, "sweep {d}/c.toml --out {d}/new", needle, files={"c.toml": data})
             for n, data, needle in rows]
    return cases + [
        _c("kinds", "attitude-run-as-a-track", "track --campaign {d}/c.toml --scenario nominal",
           "campaign 'c' is of kind 'attitude': its runs are attitude flights", files={"c.toml": _attitude_campaign()}),
    ]


def _argument_cases() -> list[Case]:
    """Bad command lines."""
    rows = [
        ("unknown-command", "atitude", "invalid choice: 'atitude'"),
        ("no-controller", "attitude", "the following arguments are required: --controller"),
        ("unknown-controller", "attitude --controller foo", "unknown controller 'foo'"),
        ("unknown-preset", "attitude --controller lqr --preset best", "argument --preset: invalid choice"),
        ("nan-dt", "attitude --controller lqr --dt nan", "expected a finite number of seconds"),
        ("inf-duration", "track --trajectory helix --duration inf", "expected a finite number of seconds"),
        ("zero-dt", "track --trajectory helix --dt 0", "expected a finite number of seconds > 0"),
        ("word-duration", "track --trajectory helix --duration long", "expected a number of seconds"),
        ("unknown-trajectory", "track --trajectory spiral", "'spiral'"),
        ("no-trajectory", "track", "--trajectory: required"),
        ("scenario-without-campaign", "track --trajectory helix --scenario x", "give --campaign FILE too"),
        ("negative-sample", "track --campaign {d}/c.toml --scenario nominal --sample -1",
         "expected a sample index >= 0"),
        ("unknown-scenario", "track --campaign {d}/c.toml --scenario windy", "scenario 'windy' is not in the campaign"),
        ("sample-too-large", "track --campaign {d}/c.toml --scenario nominal --sample 3", "allowed 0 to 0"),
        ("campaign-and-preset", "track --campaign {d}/c.toml --scenario nominal --preset printed",
         "--preset: with --campaign"),
        ("zero-workers", "sweep {d}/c.toml --workers 0", "expected a whole number >= 1"),
        ("negative-chunk", "sweep {d}/c.toml --chunk-size -1", "expected a whole number >= 1"),
        ("workers-and-scheduler", "sweep {d}/c.toml --workers 2 --scheduler tcp://127.0.0.1:9",
         "--workers is for local runs"),
        ("zero-dpi", "attitude --controller lqr --dpi 0", "expected a whole number >= 1"),
        ("huge-dpi", "attitude --controller lqr --dpi 100000 --out {d}/new", "--dpi 100000"),
        ("bad-format", "attitude --controller lqr --format gif", "argument --format: invalid choice"),
        ("report-without-out", "track --trajectory helix --report", "--report needs --out"),
        ("analyze-nonlinear", "analyze --controller mpc", "mpc"),
        ("sweep-show-bad-id", "sweep-show {d}/out nonsense", "expected CONTROLLER/SCENARIO/SAMPLE"),
        ("sweep-show-unknown-run", "sweep-show {d}/out lqr/windy/00000", "scenario 'windy' is not in the campaign"),
        ("sweep-summary-not-a-sweep", "sweep-summary {d}", "no campaign manifest"),
        ("report-not-a-study", "report {d}", "{d}"),
        ("unknown-plugin-module", "attitude --controller lqr --plugin no_such_module_q", "no module of that name"),
        ("plugin-not-py", "attitude --controller lqr --plugin {d}/c.toml", "expected a Python file ending in .py"),
    ]
    return [_c("arguments", n, args, needle, files={"c.toml": CAMPAIGN}, sweep="{d}/out" in args)
            for n, args, needle in rows]


def _plugin_cases() -> list[Case]:
    """Plugins that break."""
    return [
        _c("plugins", "raises", "attitude --controller zero-ctl --plugin {d}/p.py", "raised ZeroDivisionError",
           files={"p.py": b"x = 1 / 0\n"}),
        _c("plugins", "syntax", "attitude --controller zero-ctl --plugin {d}/p.py", "raised SyntaxError",
           files={"p.py": b"def broken(:\n"}),
        _c("plugins", "registers-nothing", "attitude --controller zero-ctl --plugin {d}/p.py",
           "unknown controller 'zero-ctl'", files={"p.py": b"X = 1\n"}),
        _c("plugins", "name-taken", "attitude --controller lqr --plugin {d}/p.py", "already registered",
           files={"p.py": PLUGIN.replace(b'"zero-ctl"', b'"lqr"')}),
        _c("plugins", "bad-gain-type", "attitude --controller zero-ctl --plugin {d}/p.py --config {d}/f.toml",
           "unknown key controllers.zero-ctl.kp",
           files={"p.py": PLUGIN, "f.toml": b"[controllers.zero-ctl]\nkp = 1\n"}),
        _c("plugins", "config-not-a-section", "attitude --controller plain-ctl --plugin {d}/p.py",
           "is not a config section", files={"p.py": PLUGIN.replace(b'from quadctl.config import section',
                                                                    b'from dataclasses import dataclass as _dc')
                                             .replace(b'@section("controllers.zero-ctl")', b"@_dc(frozen=True)")
                                             .replace(b'"zero-ctl"', b'"plain-ctl"')}),
        _c("plugins", "config-plugin-missing", "attitude --controller lqr --config {d}/f.toml", "plugins[0]",
           files={"f.toml": b'plugins = ["gone.py"]\n'}),
    ]


def _trajectory_cases() -> list[Case]:
    """Trajectory CSV files that are not usable."""
    rows = [
        ("empty", b"", "empty file"),
        ("header-only", b"t,vx,vy,vz\n", "0 data row(s)"),
        ("one-row", b"t,vx,vy,vz\n0,0,0,0\n", "1 data row(s)"),
        ("no-time", b"vx,vy,vz\n0,0,0\n1,1,1\n", "missing column 't'"),
        ("mixed-forms", b"t,vx,vy,x\n0,0,0,0\n1,1,1,1\n", "mix the two forms"),
        ("not-a-number", b"t,vx,vy,vz\n0,0,0,0\n1,one,0,0\n", "'one' is not a number"),
        ("not-finite", b"t,vx,vy,vz\n0,0,0,0\n1,inf,0,0\n", "is not finite"),
        ("not-increasing", b"t,vx,vy,vz\n0,0,0,0\n2,0,0,0\n1,0,0,0\n", "strictly increasing"),
        ("not-from-zero", b"t,vx,vy,vz\n1,0,0,0\n2,0,0,0\n", "it must be 0 s"),
        ("ragged", b"t,vx,vy,vz\n0,0,0,0\n1,0,0\n", "3 field(s), expected 4"),
        ("duplicate-column", b"t,vx,vy,vz,vx\n0,0,0,0,0\n1,0,0,0,0\n", "appears more than once"),
    ]
    return [_c("trajectory", n, "track --trajectory {d}/t.csv --duration 0.5", needle, files={"t.csv": data})
            for n, data, needle in rows]


def _parquet(columns: dict[str, list[Any]]) -> bytes:
    """A Parquet file of ``columns``, as another program writes one."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(columns), sink)
    return bytes(sink.getvalue().to_pybytes())


def _store_cases() -> list[Case]:
    """Result folders edited by hand or by another program (the folder {d}/out holds a finished sweep)."""
    edits = [
        ("manifest-list", "sweep-summary {d}/out", "manifest.json", {"out/manifest.json": b"[1, 2, 3]\n"}),
        ("manifest-not-json", "sweep-summary {d}/out", "manifest.json", {"out/manifest.json": b"{not json\n"}),
        ("manifest-binary", "sweep-summary {d}/out", "manifest.json", {"out/manifest.json": BINARY}),
        ("manifest-deep", "sweep-summary {d}/out", "manifest.json",
         {"out/manifest.json": b"[" * 100000 + b"]" * 100000}),
        ("manifest-no-keys", "sweep-summary {d}/out", "manifest.json", {"out/manifest.json": b"{}\n"}),
        ("part-garbage", "sweep-summary {d}/out", "part-zz.parquet", {"out/runs/part-zz.parquet": b"PAR1 junk"}),
        ("part-is-a-folder", "sweep-summary {d}/out", "part-zz.parquet", {"out/runs/part-zz.parquet": None}),
        ("resume-part-garbage", "sweep {d}/c.toml --out {d}/out", "part-zz.parquet",
         {"out/runs/part-zz.parquet": b"PAR1 junk"}),
        ("show-manifest-list", "sweep-show {d}/out lqr/nominal/00000", "manifest.json",
         {"out/manifest.json": b"[]\n"}),
        ("resume-other-campaign", "sweep {d}/c2.toml --out {d}/out", "holds the results of another campaign",
         {"c2.toml": _campaign(**{"samples = 1": "samples = 2"})}),
        ("part-other-schema", "sweep-summary {d}/out", "part-zz.parquet: not a part of this campaign",
         {"out/runs/part-zz.parquet": _parquet({"x": [1.0], "run_id": ["a"]})}),
        ("resume-part-other-schema", "sweep {d}/c.toml --out {d}/out", "part-zz.parquet: not a part of this campaign",
         {"out/runs/part-zz.parquet": _parquet({"x": [1.0]})}),
        ("part-empty", "sweep-summary {d}/out", "part-zz.parquet: not a readable Parquet file",
         {"out/runs/part-zz.parquet": b""}),
        ("show-part-other-schema", "sweep-show {d}/out lqr/nominal/00000", "part-zz.parquet: not a part",
         {"out/runs/part-zz.parquet": _parquet({"x": [1.0]})}),
    ]
    return [_c("store", n, args, needle, files={"c.toml": CAMPAIGN, **files}, sweep=True)
            for n, args, needle, files in edits]


def _scheduler_cases() -> list[Case]:
    """Scheduler addresses that are not addresses (refused at once, not after a time-out)."""
    rows = [("empty", "''"), ("word", "not-an-address"), ("http", "http://127.0.0.1:8786"),
            ("no-port", "tcp://127.0.0.1"), ("bad-port", "tcp://127.0.0.1:99999"), ("zero-port", "tcp://127.0.0.1:0"),
            ("udp", "udp://127.0.0.1:8786"), ("space-in-host", "tcp://a b:8786"), ("bare-port", ":8786")]
    cases = [Case("scheduler", n, ("sweep", "{d}/c.toml", "--out", "{d}/new", "--scheduler",
                                   "" if a == "''" else a), "expected tcp://HOST:PORT", files={"c.toml": CAMPAIGN})
             for n, a in rows]
    return cases + [
        _c("scheduler", "wait-without-scheduler", "sweep {d}/c.toml --out {d}/new --wait-workers 5",
           "give --scheduler ADDRESS too", files={"c.toml": CAMPAIGN}),
        _c("scheduler", "zero-wait", "sweep {d}/c.toml --out {d}/new --scheduler h:1 --wait-workers 0",
           "argument --wait-workers", files={"c.toml": CAMPAIGN}),
        _c("scheduler", "dask-config-binary", "sweep {d}/c.toml --out {d}/new --scheduler h:1 --dask-config {d}/d.yaml",
           "Dask config file {d}/d.yaml: not a UTF-8 text file", files={"c.toml": CAMPAIGN, "d.yaml": BINARY}),
        _c("scheduler", "dask-config-not-yaml", "sweep {d}/c.toml --out {d}/new --scheduler h:1 --dask-config "
           "{d}/d.yaml", "not valid YAML", files={"c.toml": CAMPAIGN, "d.yaml": b"a: [1, 2\n"}),
    ]


def _tune_cases() -> list[Case]:
    """Bad tuning files and folders of quadctl tune: one line naming the field, nothing written."""
    edits = [
        ("unknown-controller", {'controllers = ["pid"]': 'controllers = ["pdi"]'},
         "tune.controllers: unknown controller 'pdi'"),
        ("unknown-parameter", {'parameters = ["kp"]': 'parameters = ["kq"]'}, "unknown tunable parameter 'kq'"),
        ("bounds-reversed", {'parameters = ["kp"]': 'parameters = ["kp"]\nbounds = { kp = [2.0, 1.0] }'},
         "controllers.pid.bounds.kp: bounds [2, 1] are reversed"),
        ("log-bound-zero", {'parameters = ["kp"]': 'parameters = ["kp"]\nbounds = { "kp.yaw" = [0.0, 1.0] }'},
         "controllers.pid.bounds.kp.yaw: a log-scale bound must be > 0"),
        ("zero-budget", {"budgets = [2.0]": "budgets = [0.0]"}, "tune.budgets[0]"),
        ("negative-budget", {"budgets = [2.0]": "budgets = [2.0, -1.0]"}, "tune.budgets[1]"),
        ("zero-evaluations", {"evaluations = 6": "evaluations = 0"}, "tune.evaluations"),
        ("zero-controller-evaluations", {'parameters = ["kp"]': 'parameters = ["kp"]\nevaluations = 0'},
         "controllers.pid.evaluations"),
        ("no-states", {"states = 2": "states = 0"}, "evaluation.states"),
        ("unknown-key", {"evaluations = 6": "evaluations = 6\nspeed = 2"}, "unknown key tune.speed"),
        ("unknown-table", {"[evaluation]": "[evalution]"}, "unknown table [evalution]"),
        ("bad-start", {'parameters = ["kp"]': 'parameters = ["kp"]\nstart = { kp = [1.0] }'},
         "controllers.pid.start.kp"),
        ("same-held-out-seed", {"[evaluation]": "[held_out]\nseed = 1\n[evaluation]"}, "held_out.seed"),
        ("not-tuned", {"[controllers.pid]": "[controllers.lqr]\n[controllers.pid]"},
         "[controllers.lqr]: 'lqr' is not in tune.controllers"),
    ]
    cases = [_c("tune", n, "tune {d}/t.toml --out {d}/new", needle, files={"t.toml": _tuning(**changes)})
             for n, changes, needle in edits]
    cases.append(_c("tune", "another-tuning", "tune {d}/t.toml --out {d}/out", "holds the results of another tuning",
                    files={"t.toml": TUNING, "out/tuning.json": b"{}\n"}))
    cases.append(_c("tune", "workers-and-scheduler", "tune {d}/t.toml --workers 2 --scheduler tcp://127.0.0.1:1",
                    "--workers is for local runs", files={"t.toml": TUNING}))
    return cases + _tune_issue20_cases()


STALE_LOCK = b'{"command": "tune", "pid": 1, "host": "another-host", "started": "2026-01-01T00:00:00+0000"}\n'


def _tune_issue20_cases() -> list[Case]:
    """Tune folders protected as sweep folders are, and tune settings no flight can use (issue 20)."""
    settings = [
        ("population-one", {"evaluations = 6": "evaluations = 6\npopulation = 1"},
         "tune.population = 1: CMA-ES needs at least 2 candidates"),
        ("population-huge", {"evaluations = 6": "evaluations = 6\npopulation = 10000000"}, "tune.population"),
        ("nul-in-name", {"evaluations = 6": 'evaluations = 6\nname = "a\\u0000b"'}, "tune.name: expected a plain"),
        ("tiny-dt", {"duration = 0.5": "duration = 100.0\ndt = 1e-12"}, "evaluation: duration / dt = 100 s / 1e-12 s"),
        ("huge-duration", {"duration = 0.5": "duration = 1e300"}, "evaluation: duration / dt"),
        ("plugins-in-tune", {"evaluations = 6": 'evaluations = 6\nplugins = ["p.py"]'},
         "plugins = [...] belongs at the top of the tuning file"),
        ("huge-work-memory", {"evaluations = 6": "evaluations = 10000000"}, "which it keeps in memory"),
        ("huge-work-steps", {"evaluations = 6": "evaluations = 5000\nreplicates = 100",
                             "states = 2\nduration = 0.5": "states = 100000\nduration = 10.0\ndt = 0.001"},
         "simulation steps, more than the"),
        ("zero-replicates", {"evaluations = 6": "evaluations = 6\nreplicates = 0"}, "tune.replicates"),
    ]
    cases = [_c("tune", n, "tune {d}/t.toml --out {d}/new --workers 1", needle, files={"t.toml": _tuning(**changes)})
             for n, changes, needle in settings]
    return cases + [
        _c("tune", "into-a-sweep-folder", "tune {d}/t.toml --out {d}/out --workers 1",
           "holds the results of a sweep (manifest.json)", files={"t.toml": TUNING}, sweep=True),
        _c("tune", "into-a-folder-of-other-files", "tune {d}/t.toml --out {d}/out --workers 1",
           "the folder is not empty (notes.txt) and holds no tuning manifest",
           files={"t.toml": TUNING, "out/notes.txt": b"mine\n"}),
        _c("tune", "another-named-tuning", "tune {d}/t.toml --out {d}/out --workers 1",
           "holds the results of another tuning 'other'",
           files={"t.toml": TUNING, "out/tuning.json": b'{"tune": {"name": "other"}}\n'}),
        _c("tune", "a-log-without-manifest", "tune {d}/t.toml --out {d}/out --workers 1",
           "not empty (evaluations.jsonl) and holds no tuning manifest",
           files={"t.toml": TUNING, "out/evaluations.jsonl": b'{"key": "x"}\n'}),
        _c("tune", "locked-by-another-host", "tune {d}/t.toml --out {d}/out --workers 1",
           "was taken by process 1 on another-host", files={"t.toml": TUNING, "out/.lock": STALE_LOCK}),
    ]


#: A valid plugin's text under a name of its own (the catalogue registers zero-ctl in this process already).
FAULTY = PLUGIN.replace(b"zero-ctl", b"fault-ctl")

#: Plugins that fail while imported or while they register: each one line naming the plugin, exit 2.
PLUGIN_FAULTS: dict[str, tuple[bytes, str]] = {
    "exit-0": (b"import sys\nsys.exit(0)\n", "importing it called sys.exit(0) (p.py, line 2)"),
    "exit-3": (b"import sys\nsys.exit(3)\n", "importing it called sys.exit(3)"),
    "exit-message": (b"raise SystemExit('bye')\n", "importing it called sys.exit('bye') (p.py, line 1)"),
    "registers-a-function": (b"from quadctl.controllers import register\n@register('fn-ctl')\ndef f():\n    pass\n",
                             "controller 'fn-ctl': register() takes an attitude controller class"),
    "registers-a-plain-class": (FAULTY.replace(b"(AttitudeController)", b""),
                                "controller 'fault-ctl': register() takes an attitude controller class (a subclass of "
                                "quadctl.controllers.AttitudeController), got the class Zero, which is not a subclass"),
    "registers-a-number": (b"from quadctl.controllers import register\nregister('num-ctl')(3)\n",
                           "controller 'num-ctl': register() takes an attitude controller class"),
    "bad-name": (FAULTY.replace(b'@register("fault-ctl")', b'@register("zero/ctl")'), "controller name 'zero/ctl'"),
    "tune-reversed": (FAULTY.replace(b"class Gains:\n    pass",
                                     b"class Gains:\n    k: float = param(default=1.0, tune=Tune(10.0, 1.0))")
                      .replace(b"import section", b"import Tune, param, section"),
                      "controller 'fault-ctl': Gains.k tune: bounds [10, 1] are reversed or empty; need low < high "
                      "(p.py, line 8)"),
    "tune-log-zero": (FAULTY.replace(b"class Gains:\n    pass",
                                     b"class Gains:\n    k: float = param(default=1.0, tune=Tune(0.0, 1.0))")
                      .replace(b"import section", b"import Tune, param, section"),
                      "controller 'fault-ctl': Gains.k tune: a log-scale bound must be > 0"),
}

#: Every command that takes --plugin, with what else it needs.
PLUGIN_COMMANDS: dict[str, str] = {
    "attitude": "attitude --controller lqr --plugin {d}/p.py",
    "track": "track --trajectory helix --plugin {d}/p.py",
    "paper": "paper table3 --out {d}/new --plugin {d}/p.py",
    "sweep": "sweep {d}/c.toml --out {d}/new --plugin {d}/p.py",
    "tune": "tune {d}/t.toml --out {d}/new --plugin {d}/p.py",
    "controllers": "controllers --plugin {d}/p.py",
}


def _plugin_fault_cases() -> list[Case]:
    """Plugin faults at import and registration, in every command that takes --plugin or plugins = [...]."""
    files = {"c.toml": CAMPAIGN, "t.toml": TUNING}
    matrix = {"attitude": ["exit-0", "registers-a-function", "tune-reversed", "bad-name", "exit-message"],
              "track": ["exit-0", "registers-a-plain-class", "tune-log-zero"],
              "paper": ["exit-0", "registers-a-number", "tune-reversed"],
              "sweep": ["exit-0", "registers-a-function", "tune-reversed"],
              "tune": ["exit-0", "registers-a-plain-class", "tune-log-zero", "exit-3"],
              "controllers": ["exit-0", "registers-a-function", "tune-reversed", "bad-name"]}
    cases = [_c("plugin-faults", f"{command}-{fault}", PLUGIN_COMMANDS[command],
                f"plugin {{d}}/p.py: {PLUGIN_FAULTS[fault][1]}", files={**files, "p.py": PLUGIN_FAULTS[fault][0]})
             for command, faults in matrix.items() for fault in faults]
    in_files = [  # plugins = [...] in the files that take it: a config, a campaign, a tuning file
        ("config-attitude", "attitude --controller lqr --config {d}/f.toml", "f.toml", b'plugins = ["p.py"]\n'),
        ("config-track", "track --trajectory helix --config {d}/f.toml", "f.toml", b'plugins = ["p.py"]\n'),
        ("config-paper", "paper table3 --out {d}/new --config {d}/f.toml", "f.toml", b'plugins = ["p.py"]\n'),
        ("campaign-sweep", "sweep {d}/c.toml --out {d}/new", "c.toml",
         _campaign(**{"samples = 1": 'samples = 1\nplugins = ["p.py"]'})),
        ("campaign-track", "track --campaign {d}/c.toml --scenario nominal", "c.toml",
         _campaign(**{"samples = 1": 'samples = 1\nplugins = ["p.py"]'})),
        ("tuning-tune", "tune {d}/t.toml --out {d}/new", "t.toml", b'plugins = ["p.py"]\n' + TUNING),
    ]
    for name, args, file, data in in_files:
        for fault in ("exit-0", "registers-a-function", "tune-reversed"):
            cases.append(_c("plugin-faults", f"{name}-{fault}", args, PLUGIN_FAULTS[fault][1],
                            files={**files, file: data, "p.py": PLUGIN_FAULTS[fault][0]}))
    return cases


def _link_cases() -> list[Case]:
    """A subfolder quadctl writes in, planted as a link out of its folder: refused before anything is written."""
    outside = {"elsewhere/keep.txt": b"keep me\n"}
    rows = [
        ("sweep-show-show", "sweep-show {d}/out lqr/nominal/0", {"out/show": "{d}/elsewhere"},
         "out/show is a symbolic"),
        ("sweep-show-run-folder", "sweep-show {d}/out lqr/nominal/00000",
         {"out/show/lqr_nominal_00000": "{d}/elsewhere"}, "out/show/lqr_nominal_00000 is a symbolic"),
        ("sweep-show-dotdot", "sweep-show {d}/out lqr_nominal_00000", {"out/show": ".."}, "out/show is a symbolic"),
        ("paper-table3", "paper table3 --out {d}/new", {"new/table3": "{d}/elsewhere"}, "new/table3 is a symbolic"),
        ("paper-closed-loop", "paper closed-loop --out {d}/new", {"new/closed_loop": "{d}/elsewhere"},
         "new/closed_loop is a symbolic"),
        ("paper-both-parts", "paper --out {d}/new", {"new/closed_loop": "{d}/elsewhere"}, "out of the folder"),
        ("paper-sensitivity", "paper sensitivity --out {d}/new", {"new/sensitivity": "{d}/elsewhere"},
         "new/sensitivity is a symbolic"),
    ]
    return [_c("links", n, args, needle, files=outside, links=links, sweep="{d}/out" in args)
            for n, args, links, needle in rows]


def _fifo_cases() -> list[Case]:
    """Named pipes (no writer) wherever quadctl reads a user's file: refused at once, never waited on."""
    rows = [
        ("attitude-config", "attitude --controller lqr --config {d}/f", "config file"),
        ("track-config", "track --trajectory helix --config {d}/f", "config file"),
        ("paper-config", "paper table3 --out {d}/new --config {d}/f", "config file"),
        ("analyze-config", "analyze --controller lqr --config {d}/f", "config file"),
        ("sweep-campaign", "sweep {d}/f --out {d}/new", "campaign file"),
        ("track-campaign", "track --campaign {d}/f --scenario nominal", "campaign file"),
        ("tune-tuning", "tune {d}/f --out {d}/new", "tuning file"),
        ("vehicle", "vehicle --vehicle {d}/f", "vehicle file"),
        ("attitude-vehicle", "attitude --controller lqr --vehicle {d}/f", "vehicle file"),
        ("track-trajectory", "track --trajectory {d}/f", "trajectory file"),
        ("dask-config", "sweep {d}/c.toml --out {d}/new --scheduler h:1 --dask-config {d}/f", "Dask config file"),
    ]
    cases = [_c("fifos", n, args, f"{what} {{d}}/f: a named pipe (FIFO), not a regular file", fifos=("f",),
                files={"c.toml": CAMPAIGN}) for n, args, what in rows]
    cases.append(_c("fifos", "plugin", "controllers --plugin {d}/f.py", "plugin {d}/f.py: a named pipe (FIFO)",
                    fifos=("f.py",)))
    cases.append(_c("fifos", "device-config", "attitude --controller lqr --config /dev/null",
                    "config file /dev/null: a device, not a regular file"))
    return cases


def _smaller_cases() -> list[Case]:
    """analyze with gains beyond double precision; sweep-show ids of no run."""
    gains = [("pid-kd-1e300", "pid", "kd = [1e300, 1e300, 1e300]"), ("pid-kd-1e30", "pid", "kd = [1e30, 1e30, 1e30]"),
             ("smc-k_d-1e100", "smc", "k_d = [1e100, 1e100, 1e100]"), ("fl-p-1e300", "fl", "p = [1e300, 1e300, 1e300]")]
    cases = [_c("smaller", f"analyze-{n}", f"analyze --controller {c} --config {{d}}/g.toml",
                f"{c}: the linear analysis at hover overflows double precision",
                files={"g.toml": f"[controllers.{c}]\n{line}\n".encode()}) for n, c, line in gains]
    cases += [
        _c("smaller", "sweep-show-sample-beyond", "sweep-show {d}/out lqr/nominal/1", "allowed 0 to 0", sweep=True),
        _c("smaller", "sweep-show-folder-name-of-no-run", "sweep-show {d}/out lqr_windy_00000",
           "expected CONTROLLER/SCENARIO/SAMPLE", sweep=True),
        _c("smaller", "controllers-bad-preset", "controllers --preset best", "argument --preset: invalid choice"),
    ]
    return cases


CASES: list[Case] = [
    *_encoding_cases(), *_nesting_cases(), *_missing_cases(), *_output_cases(), *_work_cases(),
    *_before_writing_cases(), *_no_echo_cases(), *_value_cases(), *_kind_cases(), *_argument_cases(),
    *_plugin_cases(),
    *_trajectory_cases(), *_store_cases(), *_scheduler_cases(), *_tune_cases(),
    *_plugin_fault_cases(), *_link_cases(), *_fifo_cases(), *_smaller_cases(),
]


# --------------------------------------------------------------------------- running them
@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished sweep's folder of the campaign CAMPAIGN (one run), made in this process."""
    from quadctl.campaign.config import load_campaign
    from quadctl.campaign.runs import build_run_specs
    from quadctl.campaign.storage import ResultStore, make_manifest
    from quadctl.sim.batch import simulate_batch

    folder = tmp_path_factory.mktemp("sweep")
    (folder / "c.toml").write_bytes(CAMPAIGN)
    campaign = load_campaign(folder / "c.toml")
    specs = build_run_specs(campaign)
    with ResultStore(folder / "out", make_manifest(campaign)) as store:
        store.write_part(simulate_batch(specs), specs)
    return folder / "out"


def _prepare(case: Case, folder: Path, sweep: Path) -> None:
    if case.sweep:
        import shutil

        shutil.copytree(sweep, folder / "out")
    for name, data in case.files.items():
        path = folder / name
        if data is None:
            if path.is_file():
                path.unlink()
            path.mkdir(parents=True, exist_ok=True)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
    for name, target in case.links.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).symlink_to(target.replace("{d}", str(folder)))
    for name in case.fifos:
        os.mkfifo(folder / name)


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``folder`` with its size and modification time."""
    return {str(p.relative_to(folder)): (p.lstat().st_size, p.lstat().st_mtime_ns) for p in folder.rglob("*")}


def _check(case: Case, folder: Path, code: int, err: str, before: dict[str, tuple[int, int]]) -> None:
    needle = case.needle.replace("{d}", str(folder))
    # Notes (quadctl.notices: a first compile after an edit, the MPC interpreted) are not errors.
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("quadctl: note: ")]
    assert code == case.code, (case.id, code, err)
    assert len(lines) == 1, (case.id, err)
    assert lines[0].startswith("quadctl: error: ") and needle in lines[0], (case.id, needle, err)
    assert "Traceback" not in err and "internal error" not in err, (case.id, err)
    assert SECRET.decode().strip()[:20] not in err, (case.id, "the message quotes the file", err)
    assert _snapshot(folder) == before, (case.id, "the folder changed")


@pytest.mark.parametrize("case", CASES, ids=[f"{c.group}-{c.id}" for c in CASES])
def test_catalogue_in_process(case: Case, tmp_path: Path, finished_sweep: Path,
                              capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    _prepare(case, tmp_path, finished_sweep)
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    capsys.readouterr()
    previous = signal.signal(signal.SIGALRM, _over_time)
    signal.alarm(CASE_LIMIT_S)  # a refusal that stopped refusing would otherwise run the work it guards
    try:
        code = main(case.argv(tmp_path))
    except SystemExit as exc:  # only --help and --version exit this way
        code = int(exc.code or 0)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    _check(case, tmp_path, code, capsys.readouterr().err, before)


#: Seconds a case may take, in process or as a process (each is refused or done in seconds).
CASE_LIMIT_S = 300


def _over_time(signum: int, frame: object) -> None:
    raise TimeoutError(f"the case ran for over {CASE_LIMIT_S} s: a refusal did not come before the work")


def test_the_catalogue_covers_every_group() -> None:
    groups = Counter(c.group for c in CASES)
    print("cases per group:", dict(groups), "total", len(CASES))
    assert len(CASES) >= 150 and len({(c.group, c.id) for c in CASES}) == len(CASES)
    assert min(groups.values()) >= 4


@pytest.mark.slow
def test_catalogue_as_processes(tmp_path: Path, finished_sweep: Path) -> None:
    """Every case as its own ``python -m quadctl`` process (four at a time)."""

    def one(i: int) -> tuple[Case, Path, subprocess.CompletedProcess[str], dict[str, tuple[int, int]]]:
        case = CASES[i]
        folder = tmp_path / f"case{i:03d}"
        folder.mkdir()
        _prepare(case, folder, finished_sweep)
        before = _snapshot(folder)
        res = subprocess.run([sys.executable, "-m", "quadctl", *case.argv(folder)], cwd=folder, capture_output=True,
                             text=True, timeout=CASE_LIMIT_S, check=False, env={**os.environ, "QUADCTL_THREADS": "1"})
        return case, folder, res, before

    with ThreadPoolExecutor(max_workers=4) as pool:
        for case, folder, res, before in pool.map(one, range(len(CASES))):
            _check(case, folder, res.returncode, res.stderr, before)


# --------------------------------------------------------------------------- Gymnasium actions
#: Actions the environments refuse (docs/envs.md): (id, environment, make options, vector, action, needle).
GYM_CASES: list[tuple[str, str, dict[str, Any], bool, Any, str]] = [
    ("attitude-nan", "quadctl/Attitude-v0", {}, False, [np.nan, 0.0, 0.0], "action [nan, 0.0, 0.0] is not finite"),
    ("attitude-inf", "quadctl/Attitude-v0", {}, False, [0.0, np.inf, 0.0], "action [0.0, inf, 0.0] is not finite"),
    ("attitude-minus-inf", "quadctl/Attitude-v0", {}, False, [0.0, 0.0, -np.inf], "-inf] is not finite"),
    ("attitude-short", "quadctl/Attitude-v0", {}, False, [0.0, 0.0], "expected shape (3,), got shape (2,)"),
    ("attitude-words", "quadctl/Attitude-v0", {}, False, ["up", "down", "left"], "expected 3 numbers"),
    ("tracking-nan", "quadctl/Tracking-v0", {}, False, [0.0, np.nan, 0.0, 0.0], "0.0, nan, 0.0, 0.0] is not finite"),
    ("tracking-inputs-inf", "quadctl/Tracking-v0", {"action_mode": "inputs"}, False, [np.inf, 0.0, 0.0, 0.0],
     "[inf, 0.0, 0.0, 0.0] is not finite"),
    ("vector-one-nan", "quadctl/Attitude-v0", {"num_envs": 3}, True, [[0, 0, 0], [0, np.nan, 0], [0, 0, 0]],
     "actions of vehicle(s) [1] are not finite"),
    ("vector-two-inf", "quadctl/Attitude-v0", {"num_envs": 3}, True, [[np.inf, 0, 0], [0, 0, 0], [0, 0, -np.inf]],
     "actions of vehicle(s) [0, 2] are not finite"),
]


@pytest.mark.parametrize("index", range(len(GYM_CASES)), ids=[c[0] for c in GYM_CASES])
def test_gymnasium_actions_are_refused_in_one_line(index: int) -> None:
    """A non-finite or malformed action: one ConfigError (a ValueError) line, nothing flown (the next valid step
    is as a fresh environment's first: tests/integration/test_env_actions.py checks that to the bit)."""
    import gymnasium as gym

    import quadctl.envs  # noqa: F401  (registers the environments)
    from quadctl.errors import ConfigError

    _, env_id, options, vector, action, needle = GYM_CASES[index]
    env = gym.make_vec(env_id, **options) if vector else gym.make(env_id, **options)
    env.reset(seed=0)
    with pytest.raises(ConfigError) as info:
        env.step(np.asarray(action, dtype=object if isinstance(action[0], str) else float))
    message = str(info.value)
    assert needle in message and "\n" not in message and isinstance(info.value, ValueError), message
    env.close()


# --------------------------------------------------------------------------- the low-level API
def _api_cases() -> list[tuple[str, Callable[[], Any], str]]:
    from quadctl import builtin_vehicle
    from quadctl.integrate import rk4_final, rk4_open_loop, rk4_step, rk4_step_batch
    from quadctl.model import attitude_derivatives, derivatives, derivatives_batch, derivatives_into

    prm = builtin_vehicle().model_params()
    x, u = np.zeros(12), np.array([5.886, 0.0, 0.0, 0.0])
    return [
        ("negative-steps", lambda: rk4_open_loop(derivatives_into, x, u, prm, 1e-3, -1), "n_steps"),
        ("float-steps", lambda: rk4_open_loop(derivatives_into, x, u, prm, 1e-3, 2.5), "n_steps"),
        ("huge-steps", lambda: rk4_open_loop(derivatives_into, x, u, prm, 1e-3, 10**10), "too many"),
        ("zero-dt", lambda: rk4_final(derivatives_into, x, u, prm, 0.0, 10), "dt"),
        ("nan-dt", lambda: rk4_final(derivatives_into, x, u, prm, float("nan"), 10), "dt"),
        ("negative-dt", lambda: rk4_step(derivatives_into, x, u, prm, -1e-3), "dt"),
        ("short-state", lambda: rk4_step(derivatives_into, np.zeros(6), u, prm, 1e-3), "12 finite numbers"),
        ("nan-state", lambda: rk4_step(derivatives_into, np.full(12, np.nan), u, prm, 1e-3), "12 finite numbers"),
        ("short-input", lambda: rk4_step(derivatives_into, x, u[:2], prm, 1e-3), "4 finite numbers"),
        ("not-a-model", lambda: rk4_step(np.sin, x, u, prm, 1e-3), "f must be"),
        ("not-params", lambda: rk4_step(derivatives_into, x, u, (1.0, 2.0), 1e-3), "ModelParams"),
        ("batch-shape", lambda: rk4_step_batch(derivatives_into, np.zeros((3, 6)), np.zeros((3, 4)), prm, 1e-3),
         "shape (N, 12)"),
        ("short-out", lambda: derivatives_into(x, u, prm, np.empty(3)), "out must be"),
        ("int-out", lambda: derivatives_into(x, u, prm, np.empty(12, dtype=int)), "out must be"),
        ("wrong-state", lambda: derivatives(np.zeros(5), u, prm), "shape (12,)"),
        ("wrong-attitude", lambda: attitude_derivatives(np.zeros(12), np.zeros(3), prm), "shape (6,)"),
        ("batch-mismatch", lambda: derivatives_batch(np.zeros((4, 12)), np.zeros((3, 4)), prm), "shape (4, 4)"),
    ]


API_CASES = _api_cases()


@pytest.mark.parametrize("index", range(len(API_CASES)), ids=[c[0] for c in API_CASES])
def test_low_level_api_refuses_bad_arguments(index: int) -> None:
    from quadctl.errors import ConfigError

    _, call, needle = API_CASES[index]
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        call()


def test_low_level_api_never_crashes_the_interpreter() -> None:
    """Every bad call in a fresh process: it ends with a Python exception (exit 1), not a signal."""
    tests = str(Path(__file__).parent)
    script = (
        f"import sys\nsys.path.insert(0, {tests!r})\nfrom test_hostile_inputs import API_CASES\n"
        "from quadctl.errors import ConfigError\nfailed = 0\n"
        "for name, call, _ in API_CASES:\n    try:\n        call()\n    except ConfigError:\n        continue\n"
        "    print('accepted', name)\n    failed += 1\nsys.exit(3 if failed else 0)\n"
    )
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, (res.returncode, res.stdout, res.stderr[-2000:])
