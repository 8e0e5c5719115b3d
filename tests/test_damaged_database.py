"""Damaged values in a modal database are refused by ``modal-db verify`` and by the reader.

The shipped L-beam unfold is built once; each case damages a copy of it one way with h5py,
leaving the layout (dataset names and leading shapes) as it was, so that only a check of the
values themselves can see it: the wrong dtype (complex, integers, text), a misshapen array,
a NaN or infinity, a non-positive frequency, an edge or tracking index out of range, a
tracking order that is not a permutation. ``modal-db verify`` must print one line naming the
file and the damaged dataset, not "ok", exit 2; :func:`modal_db.database.open_database`
must raise a one-line :class:`~modal_db.errors.DatabaseError` saying the same (instead of a
traceback, or a database whose NaNs would make a slew of "nan m").
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from conftest import SCENARIOS

from modal_db.cli import main as modal_db
from modal_db.database import open_database
from modal_db.errors import DatabaseError


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("l_beam_unfold")
    scen = shutil.copy(SCENARIOS / "l_beam_unfold.toml", d / "l_beam_unfold.toml")
    assert modal_db(["build", str(scen), "-q"]) == 0
    return d / "l_beam_unfold.db.h5"


def _set(name, index, value):
    def edit(f):
        f[name][index] = value
    return edit


def _replace(name, make):
    """Dataset ``name`` rewritten as ``make(its values)`` (a new dtype or shape)."""
    def edit(f):
        data = make(f[name][()])
        del f[name]
        f.create_dataset(name, data=data)
    return edit


DAMAGE = {  # id: damage of the open copy, the dataset the message must name
    "omega NaN": (_set("points/omega", (3, 2), np.nan), "/points/omega"),
    "omega infinite": (_set("points/omega", (0, 0), np.inf), "/points/omega"),
    "omega zero": (_set("points/omega", (5, 0), 0.0), "/points/omega"),
    "omega negative": (_set("points/omega", (18, 7), -1.0), "/points/omega"),
    "omega complex": (_replace("points/omega", lambda x: x.astype(complex)), "/points/omega"),
    "omega integers": (_replace("points/omega", lambda x: x.astype(np.int64)),
                       "/points/omega"),
    "omega text": (_replace("points/omega", lambda x: x.astype("S8")), "/points/omega"),
    "omega of three axes": (_replace("points/omega", lambda x: x[..., None]),
                            "/points/omega"),
    "frequency NaN": (_set("points/frequency_hz", (1, 1), np.nan), "/points/frequency_hz"),
    "point maps NaN": (_set("points/point_maps", (7, 0, 1, 0), np.nan), "/points/point_maps"),
    "point maps complex": (_replace("points/point_maps", lambda x: x + 0j),
                           "/points/point_maps"),
    "load maps infinite": (_set("points/load_maps", (2, 0, 0), -np.inf), "/points/load_maps"),
    "gyroscopic maps NaN": (_set("points/gyro", (4, 0, 1, 1), np.nan), "/points/gyro"),
    "second-order maps NaN": (_set("points/second_order", (0, 0, 2, 3, 3), np.nan),
                              "/points/second_order"),
    "complete flag 2": (_set("points/complete", 4, 2), "/points/complete"),
    "grid q NaN": (_set("grid/q", (6, 0), np.nan), "/grid/q"),
    "grid q flattened": (_replace("grid/q", lambda x: x[:, 0]), "/grid/q"),
    "edge past the points": (_set("grid/edges", (5, 1), 99), "/grid/edges"),
    "edge negative": (_set("grid/edges", (0, 0), -1), "/grid/edges"),
    "edge to itself": (_set("grid/edges", (3, 1), 3), "/grid/edges"),
    "edges of floats": (_replace("grid/edges", lambda x: x.astype(float)), "/grid/edges"),
    "edges of three columns": (_replace("grid/edges", lambda x: np.c_[x, x[:, :1]]),
                               "/grid/edges"),
    "edge axis past the grid": (_set("grid/edge_axis", 2, 1), "/grid/edge_axis"),
    "overlap NaN": (_set("edges/overlap", (9, 0, 0), np.nan), "/edges/overlap"),
    "overlap complex": (_replace("edges/overlap", lambda x: x * 1j), "/edges/overlap"),
    "order repeats a mode": (_set("tracking/order", (2, 1), 0), "/tracking/order"),
    "order past the modes": (_set("tracking/order", (2, 7), 8), "/tracking/order"),
    "order negative": (_set("tracking/order", (0, 0), -1), "/tracking/order"),
    "order of floats": (_replace("tracking/order", lambda x: x.astype(float)),
                        "/tracking/order"),
    "order of too few points": (_replace("tracking/order", lambda x: x[:-1]),
                                "/tracking/order"),
    "sign zero": (_set("tracking/sign", (1, 1), 0), "/tracking/sign"),
    "sign two": (_set("tracking/sign", (10, 3), 2), "/tracking/sign"),
    "edge MAC infinite": (_set("tracking/edge_mac", (4, 4), np.inf), "/tracking/edge_mac"),
    "edge MAC of one mode": (_replace("tracking/edge_mac", lambda x: x[:, :1]),
                             "/tracking/edge_mac"),
}


def _damaged(built, tmp_path, name):
    db = tmp_path / "db.h5"
    shutil.copy(built, db)
    with h5py.File(db, "r+") as f:
        DAMAGE[name][0](f)
    return db


@pytest.mark.parametrize("name", list(DAMAGE))
def test_verify_names_the_damage_in_one_line(built, tmp_path, capsys, name):
    db = _damaged(built, tmp_path, name)
    status = modal_db(["verify", str(db)])
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert status == 2, (status, cap.out, err)
    assert "ok" not in cap.out, cap.out
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(db) in err and DAMAGE[name][1] in err, err


@pytest.mark.parametrize("name", list(DAMAGE))
def test_the_reader_refuses_the_damage_in_one_line(built, tmp_path, name):
    db = _damaged(built, tmp_path, name)
    with pytest.raises(DatabaseError) as info:
        open_database(db)
    text = str(info.value)
    assert len(text.splitlines()) == 1 and str(db) in text and DAMAGE[name][1] in text, text


def test_the_undamaged_copy_is_ok(built, tmp_path, capsys):
    # The checks must not refuse a sound file: the family above fails for the damage only.
    db = tmp_path / "db.h5"
    shutil.copy(built, db)
    assert modal_db(["verify", str(db)]) == 0
    assert ": ok (" in capsys.readouterr().out
    d = open_database(db)
    assert np.all(np.isfinite(d.data["point_maps"])) and np.all(d.data["omega"] > 0)


def test_an_unfinished_point_is_not_judged_by_its_values(built, tmp_path):
    # A point not yet complete holds whatever the file was created with; only the complete
    # points' values must be sound (a resumed build fills the rest): verify reports it as
    # incomplete, not as damaged.
    from modal_db.database import verify_database
    db = tmp_path / "db.h5"
    shutil.copy(built, db)
    with h5py.File(db, "r+") as f:
        f["points/complete"][4] = 0
        f["points/omega"][4] = np.nan
        f["points/point_maps"][4] = np.nan
    r = verify_database(db)
    assert r.problems == ("incomplete: 1 of 19 points missing",), r.problems
