"""MkDocs hook: build the site from the pages a user reads in the repository, laid out as they
are there (README.md as the home page, CHANGELOG.md, docs/, benchmarks/README.md), so that every
relative link resolves the same on the site as in the repository.

MkDocs reads one folder, and the repository's root cannot be it (the virtual environment and
the data under it would be walked); this hook gathers those pages into a temporary folder once
the configuration is read, points ``docs_dir`` there, and removes it after a build (a failed
build leaves it in the system's temporary folder).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The pages outside docs/ that the site carries, at their repository paths.
PAGES = ("README.md", "CHANGELOG.md", "benchmarks/README.md", "benchmarks/database-results.md")


def on_config(config):
    src = Path(tempfile.mkdtemp(prefix="flexslew-site-"))
    for rel in PAGES:
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, src / rel)
    shutil.copytree(ROOT / "docs", src / "docs",
                    ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    config["docs_dir"] = str(src)
    return config


def on_post_build(config):
    shutil.rmtree(config["docs_dir"], ignore_errors=True)
