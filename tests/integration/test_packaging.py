"""What a user gets: the API reference builds, the package builds and installs on its own, and flies.

Slow (minutes: a fresh virtual environment takes the dependencies from the package index or the
local wheel cache), so in the suite's second step (``pytest -m slow``), which CI runs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


def _run(cmd: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=1800, **kwargs)  # type: ignore[call-overload]
    assert res.returncode == 0, (cmd, res.stdout[-3000:], res.stderr[-3000:])
    return res


def test_the_api_reference_builds_with_warnings_as_errors(tmp_path: Path) -> None:
    """mkdocs --strict: a broken link, or a docstring's reference to a quadctl name that does not exist,
    fails the build."""
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    _run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
         env=env)
    page = (tmp_path / "site" / "api" / "configuration" / "index.html").read_text(encoding="utf-8")
    assert 'id="quadctl.config.section"' in page and 'id="quadctl.config.param"' in page


def test_the_wheel_builds_passes_twine_and_flies_from_a_fresh_venv(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "build", "--wheel", "--sdist", "--outdir", str(dist), str(ROOT)])
    wheels = list(dist.glob("quadctl-*.whl"))
    assert len(wheels) == 1 and list(dist.glob("quadctl-*.tar.gz"))
    _run([sys.executable, "-m", "twine", "check", "--strict", *map(str, dist.iterdir())])
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    _run([str(py), "-m", "pip", "install", "--quiet", str(wheels[0])])
    cwd = tmp_path / "elsewhere"  # not the source tree: the installed package, its data files and py.typed
    cwd.mkdir()
    quadctl = env_dir / "bin" / "quadctl"
    assert "attitude" in _run([str(quadctl), "--help"], cwd=cwd).stdout
    flight = json.loads(_run([str(quadctl), "attitude", "--controller", "lqr", "--duration", "0.5", "--json"],
                             cwd=cwd).stdout)
    assert flight["status"] == "ok" and 0.0 < flight["metrics"]["L2_x"] < 1.0
    found = _run([str(py), "-c", "import importlib.resources as r; print(r.files('quadctl').joinpath('py.typed')"
                  ".is_file())"], cwd=cwd).stdout.strip()
    assert found == "True"
