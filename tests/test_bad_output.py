"""Output paths (issue 13): every option that writes is checked before anything is computed.

A missing folder is made (like ``mkdir -p``); a path under a file, a folder where a file is
expected or a file where a folder is, is refused in one line that names the option, exit
status 2, and nothing is written.
"""

from __future__ import annotations

import time

import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver
from modal_db.cli import main as modal_db


@pytest.fixture
def shipped(two_link_arm):
    return two_link_arm


def _places(tmp):
    """(label, path factory) of bad places: under a file, or of the wrong kind."""
    afile = tmp / "afile"
    afile.write_text("x")
    folder = tmp / "folder"
    folder.mkdir()
    return afile, folder


def _check(status, err, option, before, tmp):
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and len(lines[0]) <= 300, err
    assert option in err and "Traceback" not in err
    assert sorted(p.name for p in tmp.iterdir()) == before  # nothing written


CASES = [  # (command, option, kind expected: file or folder)
    ("run", "-o", "file"), ("run", "--html", "file"), ("run", "--csv", "folder"),
    ("run", "--plot", "folder"), ("study", "-o", "folder"), ("study", "--json", "file"),
    ("build", "-o", "file"), ("plot", "-o", "file"), ("modeshape", "--html", "file"),
    ("modeshape", "--png", "file"),
]


def _argv(command, option, value, shipped):
    if command == "run":
        return maneuver, ["run", str(shipped), option, str(value), "--fps", "0"]
    if command == "study":
        return maneuver, ["study", str(SCENARIOS / "paper" / "l_beam_case2.toml"), option,
                          str(value)]
    if command == "modeshape":
        return maneuver, ["modeshape", str(shipped), option, str(value)]
    if command == "build":
        return modal_db, ["build", str(shipped), option, str(value), "-q"]
    return modal_db, ["plot", str(shipped.with_name(shipped.stem + ".db.h5")), option,
                      str(value)]


@pytest.mark.parametrize("command,option,kind", CASES)
@pytest.mark.parametrize("where", ["under a file", "wrong kind"])
def test_bad_output_path_is_refused_before_computing(command, option, kind, where, shipped,
                                                      tmp_path, capsys):
    afile, folder = _places(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    if where == "under a file":
        value = afile / "out" / "x.h5"
    else:
        value = folder if kind == "file" else afile
    fn, argv = _argv(command, option, value, shipped)
    t0 = time.perf_counter()
    status = fn(argv)
    _check(status, capsys.readouterr().err, option, before, tmp_path)
    # A guard against hangs only, not a benchmark: refused before any computation.
    assert time.perf_counter() - t0 < 60


# (--html of run needs node shapes in the database, which this one does not keep)
@pytest.mark.parametrize("command,option,kind",
                         [c for c in CASES if c[0] in ("build", "run") and c[1] != "--html"])
def test_missing_folders_are_made(command, option, kind, shipped, tmp_path, capsys):
    value = tmp_path / "new" / "deeper" / ("x.h5" if kind == "file" else "dir")
    fn, argv = _argv(command, option, value, shipped)
    assert fn(argv) == 0, capsys.readouterr().err
    assert value.exists()
