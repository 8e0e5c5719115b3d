"""A partial database is told apart by its type (DatabaseIncomplete), not by its message:
opening it says how many points are done, and a cached one is completed by `maneuver run`."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from maneuver.run import run_slew
from maneuver.scenario import load_scenario
from modal_db.build import build_database, default_output
from modal_db.database import open_database
from modal_db.errors import DatabaseError, DatabaseIncomplete

ROOT = Path(__file__).resolve().parents[1]


def test_partial_cache_is_typed_and_completed(tmp_path):
    p = Path(shutil.copy(ROOT / "scenarios" / "l_beam_unfold.toml", tmp_path / "u.toml"))
    db = default_output(p)
    build_database(p, db, workers=1, progress=False)
    whole = open_database(db)
    with h5py.File(db, "r+") as f:  # point 3 not done: as a build stopped before it
        done = f["points/complete"]
        done[3] = False
    with pytest.raises(DatabaseIncomplete) as exc:
        open_database(db)
    assert (exc.value.done, exc.value.total) == (18, 19)
    assert isinstance(exc.value, DatabaseError)  # callers of the family still catch it
    lines = []
    r = run_slew(load_scenario(p), "system-modes", None, log=lines.append, fps=0)
    assert any("completing the cached database" in x for x in lines)
    again = open_database(db)
    for name in ("omega", "point_maps", "rigid_influence"):  # recomputed bitwise
        assert np.array_equal(again.data[name], whole.data[name])
    assert len(r.t) > 1
