"""Write a benchmark's figures into benchmarks/README.md between its markers, so that each
figure there has one source: the script that measured it."""

from __future__ import annotations

from pathlib import Path

README = Path(__file__).resolve().parent / "README.md"


def write_block(name: str, text: str) -> None:
    """Replace what stands between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->``."""
    s = README.read_text()
    a, b = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    i, j = s.index(a), s.index(b)
    README.write_text(s[:i + len(a)] + "\n" + text + s[j:])
