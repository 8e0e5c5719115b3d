"""Files that are HDF5 but not ours, or ours but damaged (issue 13), through every command
that reads a database: one line naming the file, exit status 2, no traceback, nothing
written, and the file itself left as it was."""

from __future__ import annotations

import hashlib
import shutil

import h5py
import numpy as np
import pytest

from maneuver.cli import main as maneuver
from modal_db.cli import main as modal_db
from modal_db.store import MODEL_VERSION


@pytest.fixture
def good(two_link_arm):
    return two_link_arm, two_link_arm.with_name("two_link_arm.db.h5")


def _del_attr(name):
    return lambda f: f.attrs.__delitem__(name)


def _set_attr(name, value):
    return lambda f: f.attrs.__setitem__(name, value)


def _del(name):
    return lambda f: f.__delitem__(name)


def _reshape(name, cut):
    def edit(f):
        d = f[name][()]
        del f[name]
        f[name] = cut(d)
    return edit


DAMAGE = {
    "no spec": _del_attr("spec"),
    "spec not JSON": _set_attr("spec", "{not json"),
    "spec JSON of the wrong kind": _set_attr("spec", "[1, 2, 3]"),
    "schema version a string": _set_attr("schema_version", "one"),
    "schema version 99": _set_attr("schema_version", 99),
    "no q_columns": _del_attr("q_columns"),
    "q_columns not a list": _set_attr("q_columns", '"elbow"'),
    "no grid": _del("grid"),
    "no points/omega": _del("points/omega"),
    "omega with too few modes": _reshape("points/omega", lambda d: d[:, :2]),
    "point maps of one point less": _reshape("points/point_maps", lambda d: d[:-1]),
    "no tracking": _del("tracking"),
    "no overlaps": _del("edges/overlap"),
    "no gyroscopic maps": _del("points/gyro"),
    "no second-order maps": _del("points/second_order"),
    "second-order maps with too few modes": _reshape("points/second_order",
                                                     lambda d: d[..., :2, :2]),
}


def _commands(scen, db, out):
    return [
        (modal_db, ["info", str(db)]),
        (modal_db, ["verify", str(db)]),
        (modal_db, ["plot", str(db), "-o", str(out / "p.png")]),
        (maneuver, ["run", str(scen), "--db", str(db), "--fps", "0", "-o", str(out / "r.h5")]),
    ]


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_damaged_database_is_one_line_for_every_reader(damage, good, tmp_path, capsys):
    scen, src = good
    db = tmp_path / "db.h5"
    shutil.copy(src, db)
    with h5py.File(db, "r+") as f:
        DAMAGE[damage](f)
    digest = hashlib.sha256(db.read_bytes()).hexdigest()
    out = tmp_path / "out"
    out.mkdir()
    for fn, argv in _commands(scen, db, out):
        status = fn(argv)
        err = capsys.readouterr().err.strip()
        assert status in (1, 2) if argv[0] == "verify" else status == 2, (argv[0], err)
        assert len(err.splitlines()) == 1 and len(err) <= 300, (argv[0], err)
        assert str(db) in err and "Traceback" not in err, (argv[0], err)
        assert list(out.iterdir()) == [], argv[0]
    assert hashlib.sha256(db.read_bytes()).hexdigest() == digest


def test_hdf5_of_another_kind_is_refused(tmp_path, capsys, good):
    scen, _ = good
    db = tmp_path / "foreign.h5"
    with h5py.File(db, "w") as f:
        f["x"] = np.arange(3)
    out = tmp_path / "out"
    out.mkdir()
    for fn, argv in _commands(scen, db, out):
        assert fn(argv) == 2
        assert "another kind" in capsys.readouterr().err


def test_a_database_of_an_older_model_is_refused_or_rebuilt(good, tmp_path, capfd):
    # model_version 2: pairs accepted by the normwise backward error (version 1, no
    # attribute: also velocity maps without the offset-inertia load). Given with --db:
    # refused in one line, nothing written, the file untouched. As the cached database
    # beside the scenario: rebuilt, then used.
    scen, db = good
    old = tmp_path / "old.db.h5"
    shutil.copy(db, old)
    with h5py.File(old, "a") as f:
        f.attrs["model_version"] = 2
        del f["points/residual_floor"]
    before = old.read_bytes()
    out = tmp_path / "r.h5"
    assert maneuver(["run", str(scen), "--db", str(old), "-o", str(out), "--fps", "0"]) == 2
    err = capfd.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "old.db.h5" in err
    assert f"model version {MODEL_VERSION}" in err and "got version 2" in err
    assert not out.exists() and old.read_bytes() == before
    cached = tmp_path / "two_link_arm.toml"
    shutil.copy(scen, cached)
    shutil.copy(old, tmp_path / "two_link_arm.db.h5")
    assert maneuver(["run", str(cached), "-o", str(out), "--fps", "0"]) == 0
    assert "rebuilding the cached database" in capfd.readouterr().err
    with h5py.File(tmp_path / "two_link_arm.db.h5") as f:
        assert int(f.attrs["model_version"]) == MODEL_VERSION
