"""`--version` of both commands: the version the package was installed as
(pyproject.toml's, read here independently of the package)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("module,prog", [("modal_db.cli", "modal-db"),
                                         ("maneuver.cli", "maneuver")])
def test_version_is_the_projects(module, prog):
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    out = subprocess.run([sys.executable, "-c", f"from {module} import main; main()",
                          "--version"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"{prog} {version}"
