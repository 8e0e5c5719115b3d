"""Parse once, build once: what one command costs in file reads, section parses and
structure builds, counted.

A scenario file is read and every section validated once, when the command loads it
(:func:`maneuver.scenario.load_scenario`); the structure is built once per process
(:attr:`maneuver.scenario.SlewScenario.structure`, and the database builder's own process
reuses the structure it was given); no section parser runs per grid point. Counted on a
copy of the shipped unfold (19 grid points: a per-point parse would count 19) with a
smaller sweep, in-process (its build is small enough to run without workers).
"""

from __future__ import annotations

import collections
import importlib
import pkgutil
import tomllib

import pytest
from conftest import SCENARIOS

import maneuver
import modal_db
from maneuver.cli import main as maneuver_main
from modal_db.cli import main as modal_db_main

#: The section parsers: (module, function).
PARSERS = [("maneuver.slew", "parse_slew"), ("maneuver.control", "parse_control"),
           ("maneuver.stresses", "parse_stresses"), ("maneuver.sweep", "parse_sweep"),
           ("maneuver.gain_sweep", "parse_gains"), ("maneuver.study", "parse_study"),
           ("maneuver.profiles", "parse_profile"), ("modal_db.load_tables", "read_loads"),
           ("modal_db.grid", "parse_database"),
           ("modal_db.structure", "build_structure")]


@pytest.fixture
def counts(monkeypatch):
    """Every module's binding of each counted function replaced by a counting wrapper
    (a function imported by name is bound in the importing module too), and the TOML
    reader counted."""
    mods = [importlib.import_module(m.name) for pkg in (modal_db, maneuver)
            for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
            if ".viewer" not in m.name]
    n = collections.Counter()
    build = importlib.import_module("modal_db.structure").build_structure
    for modname, name in PARSERS:
        orig = getattr(importlib.import_module(modname), name)

        def counted(*a, _orig=orig, _name=name, **k):
            n[_name] += 1
            return _orig(*a, **k)
        for m in mods:
            if getattr(m, name, None) is orig:
                monkeypatch.setattr(m, name, counted)
    # The error estimate's mesh part builds a finer mesh of the structure: another
    # structure, counted apart.
    def finer(*a, **k):
        n["finer mesh"] += 1
        return build(*a, **k)
    monkeypatch.setattr(importlib.import_module("maneuver.mesh_error"), "build_structure",
                        finer)
    loads = tomllib.loads

    def toml(*a, **k):
        n["toml"] += 1
        return loads(*a, **k)
    monkeypatch.setattr(tomllib, "loads", toml)
    return n


@pytest.fixture
def unfold(tmp_path):
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    text = text.replace("durations = { from = 2.5, to = 60.0, count = 50 }",
                        "durations = [10.0, 20.0, 30.0]")
    assert "durations = [10.0, 20.0, 30.0]" in text
    path = tmp_path / "unfold.toml"
    path.write_text(text)
    return path


def _once(n: collections.Counter, *also: str) -> None:
    """One read of the file, one build, and each parser of the file's sections once."""
    expect = {"toml": 1, "build_structure": 1, "parse_slew": 1, "parse_control": 1,
              "parse_stresses": 1, "parse_sweep": 1, "read_loads": 1, "parse_database": 1,
              "parse_profile": 2}  # the unfold's two loads, a profile each
    for name in also:
        expect[name] = expect.get(name, 0) + 1
    finer = n.pop("finer mesh", 0)
    assert dict(n) == expect
    assert finer <= 1  # once, where the database does not hold the mesh part yet


def test_a_cold_run_reads_once_and_builds_once_with_its_database(counts, unfold, tmp_path):
    assert maneuver_main(["run", str(unfold), "-o", str(tmp_path / "r.h5"), "--fps", "0"]) == 0
    _once(counts)


def test_a_warm_run_reads_once_and_builds_once(counts, unfold, tmp_path):
    assert maneuver_main(["run", str(unfold), "-o", str(tmp_path / "a.h5"), "--fps", "0"]) == 0
    counts.clear()
    assert maneuver_main(["run", str(unfold), "-o", str(tmp_path / "b.h5"), "--fps", "0"]) == 0
    _once(counts)


def test_a_warm_sweep_with_its_shortest_slew_builds_once(counts, unfold, tmp_path):
    assert modal_db_main(["build", str(unfold)]) == 0
    counts.clear()
    assert maneuver_main(["sweep", str(unfold), "-o", str(tmp_path / "sw"), "--find-shortest",
                          "--max-residual", "0.001"]) == 0
    _once(counts)


def test_a_build_parses_no_section_per_grid_point(counts, unfold):
    assert modal_db_main(["build", str(unfold)]) == 0
    # modal-db reads the structure's sections only: no slew, control, sweep or profiles.
    assert dict(counts) == {"toml": 1, "build_structure": 1, "read_loads": 1,
                            "parse_database": 1}


def test_runs_on_an_open_database_read_it_once_and_are_the_same(unfold, monkeypatch):
    # A study's many runs open the database once: run_slew given the opened Database is
    # bitwise the run given its file, and opens nothing after its first run (which reads
    # the guard modes' view once); one of another structure (a stiffer beam, whose hash
    # differs) is refused naming the database's file.
    import numpy as np

    import modal_db.database as dbm
    from maneuver import load_scenario, run_slew
    from modal_db.errors import DatabaseError

    assert modal_db_main(["build", str(unfold)]) == 0
    path = unfold.with_name("unfold.db.h5")
    scen = load_scenario(unfold)
    by_file = run_slew(scen, db_path=str(path), fps=None)
    db = dbm.open_database(path, scen)
    opened = []
    real = dbm.open_database
    monkeypatch.setattr(dbm, "open_database", lambda *a, **k: opened.append(a) or real(*a, **k))
    run_slew(scen, db_path=db, fps=None)
    assert len(opened) == 1  # its guard modes' view (the estimate's next-modes part), kept
    by_db = run_slew(scen, db_path=db, fps=None)
    assert len(opened) == 1
    assert np.array_equal(by_file.t, by_db.t) and np.array_equal(by_file.q, by_db.q)
    for name in by_file.elastic:
        assert np.array_equal(by_file.elastic[name], by_db.elastic[name]), name
    stiffer = unfold.with_name("stiffer.toml")
    stiffer.write_text(unfold.read_text().replace("youngs_modulus = 2.0e7",
                                                  "youngs_modulus = 4.0e7"))
    other = load_scenario(stiffer)
    with pytest.raises(DatabaseError, match="unfold.db.h5.*another structure"):
        run_slew(other, db_path=db, fps=None)
