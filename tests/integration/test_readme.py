"""Every code block of the README works as written, each on its own.

Python blocks run as scripts in fresh processes; TOML blocks are loaded as
what they show (a study config file, a vehicle file).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from quadctl.params import load_vehicle
from quadctl.study import load_study

pytestmark = pytest.mark.integration

README = Path(__file__).resolve().parents[2] / "README.md"
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
PYTHON = [code for lang, code in BLOCKS if lang == "python"]
TOML = [code for lang, code in BLOCKS if lang == "toml"]


def test_the_readme_has_code_blocks() -> None:
    assert len(PYTHON) >= 3 and len(TOML) >= 2


@pytest.mark.parametrize("index", range(len(PYTHON)))
def test_python_block_runs_on_its_own(index: int, tmp_path: Path) -> None:
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(PYTHON[index], encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("index", range(len(TOML)))
def test_toml_block_loads(index: int, tmp_path: Path) -> None:
    path = tmp_path / "block.toml"
    path.write_text(TOML[index], encoding="utf-8")
    if "[vehicle]" in TOML[index]:
        assert load_vehicle(path).mass > 0
    else:
        load_study("corrected", path)
