"""The documentation site (mkdocs.yml: the repository's pages and the packages' docstrings)
builds with warnings as errors: a broken link between pages, a page missing from the
navigation's files or a docstring the numpy-style parser cannot read fails the build."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def build(config: Path, site: Path) -> subprocess.CompletedProcess:
    # Not -q: mkdocs counts warnings for --strict only at the levels it logs.
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                           "-f", str(config), "-d", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    out = build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert out.returncode == 0, out.stderr[-3000:]
    site = tmp_path / "site"
    assert 'href="docs/tutorial.html"' in (site / "index.html").read_text()  # the README
    api = (site / "docs" / "api.html").read_text()
    assert 'id="modal_db.modes.system_modes"' in api and 'id="maneuver.run.run_slew"' in api
    assert (site / "benchmarks" / "index.html").is_file()  # benchmarks/README.md
    assert (site / "docs" / "img" / "unfold.png").is_file()


def test_a_warning_fails_the_build(tmp_path):
    # The same configuration with one page in the navigation that does not exist.
    config = ROOT / "mkdocs.test-broken.yml"
    text = (ROOT / "mkdocs.yml").read_text().replace(
        "  - Changelog: CHANGELOG.md\n", "  - Changelog: CHANGELOG.md\n  - Gone: docs/gone.md\n")
    try:
        config.write_text(text)
        out = build(config, tmp_path / "site")
    finally:
        config.unlink()
        shutil.rmtree(tmp_path / "site", ignore_errors=True)
    assert out.returncode != 0
    assert "gone.md" in out.stderr
