"""Degenerate mode pairs (a square section's two bending planes) across a database grid."""

from __future__ import annotations

import numpy as np

from modal_db.build import build_database
from modal_db.database import interpolate, open_database


def test_degenerate_pairs_are_aligned_between_grid_points(tmp_path):
    # A square-section cantilever on a joint about its own axis: each bending pair is exactly
    # degenerate, so the eigen-solver's basis inside a pair is arbitrary at every point. After
    # the Procrustes alignment the tracked overlaps between neighbours are the identity (the
    # modes are the same in body axes), and interpolation between points cannot cancel a mode.
    text = """
[base]
type = "clamped"
[bodies.arm]
type = "beam"
length = 2.0
area = 1e-3
iy = 1e-7
iz = 1e-7
youngs_modulus = 7e10
density = 2700.0
elements = 12
[joints.roll]
type = "revolute"
parent = "base"
child = "arm"
axis = [1.0, 0.0, 0.0]
[points.tip]
body = "arm"
at = [2.0, 0.0, 0.0]
[database]
modes = 4
guard = 2
[database.joints.roll]
from_deg = 0.0
to_deg = 40.0
count = 5
"""
    p = tmp_path / "roll.toml"
    p.write_text(text)
    build_database(p, tmp_path / "roll.h5", workers=1, progress=False)
    db = open_database(tmp_path / "roll.h5", p)
    w = db.data["omega"][0]
    assert abs(w[1] / w[0] - 1) < 1e-6 and abs(w[3] / w[2] - 1) < 1e-6  # two exact pairs
    for C in db.overlaps:
        assert np.abs(C - np.eye(db.modes)).max() < 1e-6
    # Half-way between two points the first mode's tip motion keeps its size: cos(5 deg).
    a = np.linalg.norm(interpolate(db, np.radians([0.0])).point_maps[0, :3, 0])
    m = np.linalg.norm(interpolate(db, np.radians([5.0])).point_maps[0, :3, 0])
    assert m / a > np.cos(np.radians(5.0)) - 1e-6
