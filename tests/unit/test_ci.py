"""CI runs the README's test command, exactly: what a contributor runs is what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_ci_runs_the_readme_test_command() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Test\n\n```sh\n(.+?)\n```", readme, re.S)
    assert block is not None, "README.md: no test command under ## Test"
    install, _, command = block.group(1).strip().partition(" && ")
    assert install == "pip install -e '.[test]'"
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    assert "python -m pip install --quiet -e '.[test]'" in ci
    assert ci[-1] == command
    assert command.startswith("ruff check && mypy && ")  # lint and types fail CI on any finding
