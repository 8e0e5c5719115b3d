"""Command-line options (issue 13): numbers out of range, non-finite or of the wrong kind,
angles beyond the joint limits, a malformed scheduler address. One line naming the option,
exit status 2, no traceback, nothing written."""

from __future__ import annotations

import pytest

from maneuver.cli import main as maneuver
from modal_db.cli import main as modal_db


@pytest.fixture
def shipped(two_link_arm):
    return two_link_arm


CASES = [  # (program, arguments after the scenario, option named in the message)
    ("maneuver run", ["--fps", "-1"], "--fps"),
    ("maneuver run", ["--fps", "inf"], "--fps"),
    ("maneuver run", ["--fps", "nan"], "--fps"),
    ("maneuver run", ["--scale", "-2"], "--scale"),
    ("maneuver run", ["--scale", "inf"], "--scale"),
    ("maneuver run", ["--scale", "nan"], "--scale"),
    ("maneuver run", ["--exudyn-split", "0", "--method", "exudyn"], "--exudyn-split"),
    ("maneuver run", ["--exudyn-step", "inf", "--method", "exudyn"], "--exudyn-step"),
    ("maneuver run", ["--exudyn-step", "0.01"], "--exudyn-step"),
    ("maneuver modeshape", ["--at", "shoulder=720"], "--at shoulder"),
    ("maneuver modeshape", ["--at", "shoulder=inf"], "--at shoulder"),
    ("maneuver modeshape", ["--at", "shoulder=nan"], "--at shoulder"),
    ("maneuver modeshape", ["--at", "wrist=10"], "--at wrist"),
    ("maneuver modeshape", ["--mode", "0"], "--mode"),
    ("maneuver modeshape", ["--mode", "99"], "--mode"),
    ("maneuver modeshape", ["--fps", "-3"], "--fps"),
    ("modal-db modes", ["--at", "shoulder=720"], "--at shoulder"),
    ("modal-db modes", ["--at", "elbow=-inf"], "--at elbow"),
    ("modal-db modes", ["--at", "elbow"], "--at"),
    ("modal-db modes", ["--count", "0"], "--count"),
    ("modal-db modes", ["--count", "100000"], "100000"),
    ("modal-db build", ["--workers", "0"], "--workers"),
]


@pytest.mark.parametrize("prog,args,option", CASES, ids=[" ".join([c[0]] + c[1]) for c in CASES])
def test_bad_option_is_one_line(prog, args, option, shipped, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    tool, command = prog.split()
    argv = [command, str(shipped)] + args
    if command == "run":
        argv += ["-o", str(out / "r.h5")]
    elif command == "modeshape":
        argv += ["--html", str(out / "m.html")]
    elif command == "build":
        argv += ["-o", str(out / "db.h5"), "-q"]
    fn = maneuver if tool == "maneuver" else modal_db
    try:
        status = fn(argv)
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    err = capsys.readouterr().err.strip()
    assert status == 2, err
    assert len(err.splitlines()) == 1 and len(err) <= 300, err
    assert option in err and "Traceback" not in err, err
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:1", "not a url"])
def test_bad_scheduler_is_one_line_and_leaves_no_file(address, shipped, tmp_path):
    # In a subprocess: a Dask client started in pytest's own process keeps an event loop
    # that a refused connection can leave waiting, and its signal set-up reached later
    # tests' children (a SIGINT test timed out after it). 60 s guards against a hang only.
    import subprocess
    import sys

    out = tmp_path / "db.h5"
    p = subprocess.run([sys.executable, "-m", "modal_db.cli", "build", str(shipped), "-o",
                        str(out), "-q", "--scheduler", address],
                       capture_output=True, text=True, timeout=60)
    err = p.stderr.strip()
    assert p.returncode == 2, err
    assert len(err.splitlines()) == 1 and "--scheduler" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
