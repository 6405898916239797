"""The output folder of ``quadctl paper``: its parts and the summary that gathers them."""

from __future__ import annotations

from pathlib import Path

#: The parts of ``quadctl paper``: name -> (sub-folder, its text file, the heading of its summary section).
PAPER_PARTS: dict[str, tuple[str, str, str]] = {
    "table3": ("table3", "table3.txt",
               "Table 3: sum of L2 norms of the commands (L2_u) and of the Euler-angle errors (L2_x)"),
    "closed-loop": ("closed_loop", "closed_loop.txt",
                    "Closed loop (Section 3.2): the paper's architecture on both helices"),
}


def paper_summary(out: Path) -> str:
    """Write and return ``out/summary.txt``: a section per part whose table is in the folder, so that a run of
    one part keeps the other's section."""
    from quadctl.files import atomic_write_text

    sections = []
    for folder, name, heading in PAPER_PARTS.values():
        table = out / folder / name
        if table.is_file():
            body = table.read_text(encoding="utf-8").rstrip("\n")
            sections.append(f"{heading}\n{body}\n(figures, CSV and JSON in {out / folder}/)\n")
    text = "\n".join(sections)
    atomic_write_text(out / "summary.txt", text)
    return text


__all__ = ["PAPER_PARTS", "paper_summary"]
