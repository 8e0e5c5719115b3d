"""``modal-db build --for SLEW.toml``: a database refined for a slew ahead of time.

It must be the file ``maneuver run --tolerance`` makes on its first run (one refinement,
two callers: maneuver.run.refine_for_slew and run_slew both go through its rounds), dataset
for dataset and bit for bit, whichever runs first, with or without workers, in one go or
resumed; and it must say how many points it added and where, which the file's own grid is
held against. Bad input: one line naming the file and the option, exit 2, nothing written.

The structure is the two-link arm with its payload's centre at the tip (the variant whose
shipped elbow grid is too coarse), on an elbow grid of 30 deg, the shoulder without a grid
axis (it only turns the structure): five points to start from, a build of a second or two.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

import maneuver.method_system_modes as modes_module
from maneuver.cli import main as maneuver_main
from modal_db.cli import main
from modal_db.database import open_database

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
# Timings differ from run to run; everything else must not.
TIMINGS = {"provenance/solve_time"}


def _arm_text() -> str:
    text = (SCENARIOS / "two_link_arm.toml").read_text()
    for a, b in ((r"center_of_mass = \[0.05", "center_of_mass = [0.0"),
                 (r"\[database.joints.shoulder\]\nfrom_deg = 0.0\nto_deg = 90.0\n"
                  r"step_deg = 30.0\n", ""),
                 (r"step_deg = 10.0", "step_deg = 30.0")):
        assert re.search(a, text), a
        text = re.sub(a, b, text)
    return text


def _datasets(path: Path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
    return out


def _same_file(a: Path, b: Path) -> None:
    x, y = _datasets(a), _datasets(b)
    assert set(x) == set(y)
    for name in sorted(set(x) - TIMINGS):
        u, v = np.asarray(x[name]), np.asarray(y[name])
        assert u.shape == v.shape and u.dtype == v.dtype, name
        same = u.tobytes() == v.tobytes() if u.dtype != object else \
            all(p == q for p, q in zip(u.reshape(-1), v.reshape(-1)))
        assert same, name


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """(the folder, the scenario's text): its ``for`` and ``run`` subfolders each hold a copy
    of the scenario, for modal-db build --for and maneuver run --tolerance."""
    base = tmp_path_factory.mktemp("build_for")
    text = _arm_text()
    for tag in ("for", "run"):
        (base / tag).mkdir()
        (base / tag / "arm.toml").write_text(text)
    return base, text


def test_build_for_makes_the_file_maneuver_run_makes(runs, capsys):
    base, _ = runs
    assert main(["build", "--for", str(base / "for" / "arm.toml"), "--tolerance", "0.001",
                 "--workers", "2", "-q"]) == 0
    out = capsys.readouterr().out
    assert maneuver_main(["run", str(base / "run" / "arm.toml"), "--tolerance", "0.001",
                          "-o", str(base / "run" / "r.h5"), "--fps", "0"]) == 0
    capsys.readouterr()
    _same_file(base / "for" / "arm.db.h5", base / "run" / "arm.db.h5")
    # The summary against the file: the points before (the 30 deg grid, 0..120: 5) and
    # after, and the span of the values inserted.
    axis = np.degrees(open_database(base / "for" / "arm.db.h5").axes[0])
    added = sorted(set(np.round(axis, 9)) - {0.0, 30.0, 60.0, 90.0, 120.0})
    m = re.search(r"(\d+) points added \((\d+) -> (\d+)\): elbow ([0-9.]+)\.\.([0-9.]+) deg "
                  r"\((\d+) intervals\)", out)
    assert m, out
    assert (int(m[1]), int(m[2]), int(m[3])) == (len(added), 5, len(axis))
    assert int(m[6]) == len(added)  # one midpoint per bisected interval
    assert float(m[4]) <= added[0] and added[-1] <= float(m[5])
    est = float(re.search(r"grid estimate ([0-9.e-]+) %", out)[1]) / 100
    assert est <= 0.001 and "meets the tolerance 0.1 %" in out
    # The printed estimate is the run's on the file as left.
    with h5py.File(base / "run" / "r.h5", "r") as f:
        assert math.isclose(float(f["monitor/estimate_grid"][()].max()), est, rel_tol=2e-3)


def test_build_for_resumed_after_one_round_is_the_same_file(runs, monkeypatch, capsys):
    # Stopped after its first round (as a kill between rounds leaves it), then rerun with
    # another worker count: the same file as in one go. A kill inside a round is the
    # builder's own resumption (tests/test_refine.py).
    base, text = runs
    folder = base / "resumed"
    folder.mkdir()
    (folder / "arm.toml").write_text(text)
    args = ["build", "--for", str(folder / "arm.toml"), "--tolerance", "0.001", "-q"]
    monkeypatch.setattr(modes_module, "REFINE_ROUNDS", 1)
    assert main(args + ["--workers", "1"]) == 0
    first = len(open_database(folder / "arm.db.h5").axes[0])
    monkeypatch.undo()
    assert main(args + ["--workers", "2"]) == 0
    capsys.readouterr()
    assert 5 < first < len(open_database(folder / "arm.db.h5").axes[0])
    _same_file(folder / "arm.db.h5", base / "run" / "arm.db.h5")
    # A database that meets the tolerance is left alone.
    data = (folder / "arm.db.h5").read_bytes()
    assert main(args) == 0
    assert "none needed" in capsys.readouterr().out
    assert (folder / "arm.db.h5").read_bytes() == data


OUTSIDE = ("to_deg = 120.0\nstep_deg = 30.0", "to_deg = 90.0\nstep_deg = 30.0")


@pytest.mark.parametrize("case", ["missing", "no-tolerance", "tolerance-zero",
                                  "tolerance-large", "tolerance-nan", "outside-grid",
                                  "both", "neither", "tolerance-without-for", "scheduler",
                                  "output-folder", "no-database", "workers"])
def test_build_for_refuses_bad_input_in_one_line(runs, tmp_path, capsys, case):
    _, text = runs
    p = tmp_path / "arm.toml"
    p.write_text(OUTSIDE[1].join(text.split(OUTSIDE[0])) if case == "outside-grid" else
                 re.sub(r"\n\[database\]\n.*?(?=\n# The slew)", "", text, flags=re.S)
                 if case == "no-database" else text)
    (tmp_path / "out").mkdir()
    args, where = {
        "missing": (["--for", str(tmp_path / "nope.toml"), "--tolerance", "0.001"],
                    "nope.toml"),
        "no-tolerance": (["--for", str(p)], "--tolerance"),
        "tolerance-zero": (["--for", str(p), "--tolerance", "0"], "--tolerance"),
        "tolerance-large": (["--for", str(p), "--tolerance", "1.5"], "--tolerance"),
        "tolerance-nan": (["--for", str(p), "--tolerance", "nan"], "--tolerance"),
        "outside-grid": (["--for", str(p), "--tolerance", "0.001"], "slew.joints.elbow"),
        "both": ([str(p), "--for", str(p), "--tolerance", "0.001"], "--for"),
        "neither": (["--tolerance", "0.001"], "--for"),
        "tolerance-without-for": ([str(p), "--tolerance", "0.001"], "--tolerance"),
        "scheduler": (["--for", str(p), "--tolerance", "0.001", "--scheduler",
                       "tcp://localhost:1"], "--scheduler"),
        "output-folder": (["--for", str(p), "--tolerance", "0.001", "-o",
                           str(tmp_path / "out")], "-o"),
        "no-database": (["--for", str(p), "--tolerance", "0.001"], "database"),
        "workers": (["--for", str(p), "--tolerance", "0.001", "--workers", "0"], "--workers"),
    }[case]
    before = sorted(tmp_path.rglob("*"))
    assert main(["build", *args, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and where in err, err
    assert "Traceback" not in err
    if case not in ("missing", "neither"):
        assert "arm.toml" in err, err
    assert sorted(tmp_path.rglob("*")) == before  # nothing written


def test_outside_grid_refused_before_maneuver_run_builds(runs, tmp_path, capsys):
    # The same check guards maneuver run's cache: a slew leaving the [database] grid costs
    # no build and leaves no file.
    _, text = runs
    p = tmp_path / "arm.toml"
    p.write_text(OUTSIDE[1].join(text.split(OUTSIDE[0])))
    assert maneuver_main(["run", str(p), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 2
    assert "slew.joints.elbow" in capsys.readouterr().err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["arm.toml"]


def test_build_without_for_is_unchanged(runs, tmp_path, capsys):
    # Plain modal-db build SCENARIO still builds the [database] grid alone.
    _, text = runs
    p = tmp_path / "arm.toml"
    p.write_text(text)
    assert main(["build", str(p), "-q", "--workers", "1"]) == 0
    assert "5 points computed" in capsys.readouterr().out
    assert len(open_database(tmp_path / "arm.db.h5").axes[0]) == 5
