"""The README's figures have one source each (issue 11): every table the benchmark scripts
write between ``<!-- NAME:start -->`` / ``<!-- NAME:end -->`` markers is the one in that
script's results file, row for row, and the test count it states is the suite's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
#: Each README block and the results file its script writes beside it.
RESULTS = {
    "bench_reference": "results_reference.md",
    "bench:modes": "results_modes.md",
    "bench_peers": "results_peers.md",
    "bench_peers_3d": "results_peers_3d.md",
    "bench_assembly": "results_assembly.md",
    "bench:maneuver": "results_maneuver.md",
    "bench_sweep": "results_sweep.md",
    "bench_shapers": "results_sweep.md",
    "bench_database": "database-results.md",
}


def blocks(text: str) -> dict[str, str]:
    """NAME -> the text between a README's ``NAME:start`` and ``NAME:end`` markers."""
    return {m.group(1): m.group(2)
            for m in re.finditer(r"<!-- (\S+):start -->(.*?)<!-- \1:end -->", text, re.S)}


def table_rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|")]


def test_every_benchmark_block_is_its_results_file():
    found = blocks(README.read_text())
    assert set(found) == set(RESULTS)
    for name, text in found.items():
        results = (ROOT / "benchmarks" / RESULTS[name]).read_text()
        rows = table_rows(text)
        assert rows, name
        missing = [r for r in rows if r not in results]
        assert missing == [], f"{name}: README rows not in {RESULTS[name]}: {missing[:2]}"


def test_the_block_check_sees_an_edited_figure():
    text = README.read_text()
    name = "bench_database"
    edited = blocks(text)[name].replace("| pass |", "| passes |", 1)
    results = (ROOT / "benchmarks" / RESULTS[name]).read_text()
    assert any(r not in results for r in table_rows(edited))


def test_the_stated_test_count_is_the_suites(request):
    # Only a run of the whole suite knows its count (``pytest -k`` or one file collects less).
    items = request.session.items
    files = {Path(str(i.fspath)).name for i in items}
    if files != {p.name for p in (ROOT / "tests").glob("test_*.py")}:
        pytest.skip("not the whole suite")
    stated = re.search(r"runs the suite in `tests/`: ([\d,]+) tests", README.read_text())
    assert stated, "the README's Tests section states no count"
    assert int(stated.group(1).replace(",", "")) == len(items)
