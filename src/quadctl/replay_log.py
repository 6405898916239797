"""An append-only log of keyed JSON records, replayed on a rerun: how tune and margins resume.

Each line is one JSON record with a ``key``; appending makes the lines durable (flush and fsync)
before returning, so a process killed at any moment loses at most the record being written. Read
back, a line that is not a replayable record (torn by a kill, or damaged) is skipped and counted in
:attr:`ReplayLog.skipped` (its line number and why); the work it recorded is done again and
appended (flown again), and the later record of a key wins. A subclass says what its records must hold
(:meth:`ReplayLog.damage`) and how its notes name the command and the work.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, Self, TextIO


class ReplayLog:
    """The records of the log at ``path`` (if it exists), and appending to it (as a context manager)."""

    #: The command named in :meth:`note` ("tune") and what a record's work is called ("evaluations").
    command: ClassVar[str] = ""
    work: ClassVar[str] = "records"

    def __init__(self, path: Path) -> None:
        """Read the log at ``path`` (if it exists)."""
        self.path = path
        self.records: dict[str, dict[str, Any]] = {}
        self.skipped: list[tuple[int, str]] = []
        if path.exists():
            lines = path.read_bytes().decode("utf-8", errors="replace").split("\n")
            for number, line in enumerate(lines, 1):
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                except (ValueError, RecursionError):
                    self.skipped.append((number, "a torn line" if number == len(lines) else "not a JSON record"))
                    continue
                why = self.damage(rec) if isinstance(rec, dict) and isinstance(rec.get("key"), str) else (
                    f"a JSON {type(rec).__name__}, not a record" if not isinstance(rec, dict) else "no key")
                if why:
                    self.skipped.append((number, why))
                else:
                    self.records[rec["key"]] = rec
        self._file: TextIO | None = None

    @staticmethod
    def damage(rec: dict[str, Any]) -> str:
        """Why a keyed record cannot be replayed ('' if it can); a subclass checks its fields."""
        del rec
        return ""

    def note(self) -> str:
        """One line saying what was skipped ('' if nothing)."""
        if not self.skipped:
            return ""
        number, why = self.skipped[0]
        where = f"line {number}: " if number else ""
        more = f" and {len(self.skipped) - 1} more" if len(self.skipped) > 1 else ""
        return (f"{self.command}: {self.path}: skipped {len(self.skipped)} record(s) that cannot be replayed "
                f"({where}{why}{more}); their {self.work} are flown again, the lines stay in the log")

    def drop(self, key: str, why: str) -> None:
        """Forget the record of ``key`` (it cannot be replayed: ``why``); its work will be flown again."""
        if self.records.pop(key, None) is not None:
            self.skipped.append((0, why))

    def __enter__(self) -> Self:
        """Open the log for appending (on a fresh line after a torn one)."""
        self._file = self.path.open("a", encoding="utf-8")
        if self._file.tell() > 0:
            with self.path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    self._file.write("\n")
        return self

    def append(self, records: Sequence[dict[str, Any]]) -> None:
        """Write ``records`` (one line each, non-finite numbers as null) and make them durable before
        returning (one fsync: about 4 ms here)."""
        from quadctl.files import _strict

        assert self._file is not None
        self._file.write("".join(json.dumps(_strict(r), separators=(",", ":")) + "\n" for r in records))
        self._file.flush()
        os.fsync(self._file.fileno())
        for r in records:
            self.records[r["key"]] = r

    def __exit__(self, *exc: object) -> None:
        """Close the log."""
        if self._file is not None:
            self._file.close()
            self._file = None


__all__ = ["ReplayLog"]
