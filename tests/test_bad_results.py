"""Damaged results files and viewer frames (issue 13).

A results file of ``maneuver run`` (the shipped unfold, with viewer frames) is damaged one
way at a time: datasets deleted or misshapen, attributes of the wrong type, JSON that does
not parse, non-finite positions, times out of order. ``maneuver view`` (which reads
``/viewer``) and ``maneuver compare`` (which reads the rest, as the results or as the
reference) must each print one line naming the file and the damaged item, exit with status
2, write nothing, and leave the damaged file as it was.
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver


def _replace(group, name, data):
    del group[name]
    group.create_dataset(name, data=data)


VIEWER = {  # id: damage of an open file, text the message must contain
    "t deleted": (lambda f: f["viewer"].__delitem__("t"), "/viewer/t"),
    "t decreasing": (lambda f: f["viewer/t"].__setitem__(
        slice(None), np.linspace(10, 0, f["viewer/t"].shape[0])), "/viewer/t"),
    "no format": (lambda f: f["viewer"].attrs.__delitem__("format"), "format"),
    "version text": (lambda f: f["viewer"].attrs.__setitem__("version", "one"), "version"),
    "scale text": (lambda f: f["viewer"].attrs.__setitem__("scale", "big"), "scale"),
    "body_order not JSON": (lambda f: f["viewer"].attrs.__setitem__("body_order", "[B1"),
                            "body_order"),
    "body_order names a missing body": (lambda f: f["viewer"].attrs.__setitem__(
        "body_order", '["B1", "B9"]'), "body_order"),
    "bodies deleted": (lambda f: f["viewer"].__delitem__("bodies"), "body_order"),
    "nodes of too few frames": (lambda f: _replace(f["viewer/bodies/B1"], "nodes",
                                                   np.zeros((5, 9, 3))), "B1/nodes"),
    "nodes flattened": (lambda f: _replace(f["viewer/bodies/B1"], "nodes",
                                           f["viewer/bodies/B1/nodes"][()].reshape(
                                               f["viewer/t"].shape[0], -1)), "B1/nodes"),
    "nodes text": (lambda f: _replace(f["viewer/bodies/B1"], "nodes", np.array([b"x"])),
                   "B1/nodes"),
    "rigid nodes of other nodes": (lambda f: _replace(
        f["viewer/bodies/B2"], "rigid_nodes",
        np.zeros((f["viewer/t"].shape[0], 4, 3))), "B2/rigid_nodes"),
    "rotation deleted": (lambda f: f["viewer/bodies/B2"].__delitem__("rotation"),
                         "B2/rotation"),
    "origin misshapen": (lambda f: _replace(f["viewer/bodies/B2"], "origin", np.zeros(3)),
                         "B2/origin"),
    "elastic rotation NaN": (lambda f: f["viewer/bodies/B2/elastic_rotation"].__setitem__(
        (0, 0), np.nan), "elastic_rotation"),
    "element past the nodes": (lambda f: _replace(f["viewer/bodies/B1"], "elements",
                                                  np.array([[0, 99]])), "B1/elements"),
    "NaN node": (lambda f: f["viewer/bodies/B1/nodes"].__setitem__((0, 0, 0), np.nan),
                 "B1/nodes"),
    "unknown kind": (lambda f: f["viewer/bodies/B1"].attrs.__setitem__("kind", "blob"),
                     "kind"),
    "radius text": (lambda f: f["viewer/bodies/B1"].attrs.__setitem__("radius", "thick"),
                    "radius"),
    "negative radius": (lambda f: f["viewer/bodies/B1"].attrs.__setitem__("radius", -1.0),
                        "radius"),
    "shape not JSON": (lambda f: f["viewer/bodies/B1"].attrs.__setitem__("shape", "{x"),
                       "shape"),
    "color text": (lambda f: f["viewer/bodies/B1"].attrs.__setitem__("color", "red"),
                   "color"),
    "no viewer group": (lambda f: f.__delitem__("viewer"), "/viewer"),
}

RESULTS = {
    "t deleted": (lambda f: f.__delitem__("t"), "'t'"),
    "t 2-D": (lambda f: _replace(f, "t", np.zeros((3, 3))), "/t"),
    "t decreasing": (lambda f: f["t"].__setitem__(slice(None), f["t"][()][::-1]), "/t"),
    "outputs deleted": (lambda f: f.__delitem__("outputs"), "'outputs'"),
    "elastic misshapen": (lambda f: _replace(f["outputs/tip"], "elastic_displacement",
                                             np.zeros(4)), "elastic_displacement"),
    "total misshapen": (lambda f: _replace(f["outputs/tip"], "total_position",
                                           np.zeros((2, 3))), "total_position"),
    "torque deleted": (lambda f: f.__delitem__("joint_torque"), "joint_torque"),
    "torque misshapen": (lambda f: _replace(f, "joint_torque", np.zeros((7, 5))),
                         "/joint_torque"),
    "q misshapen": (lambda f: _replace(f, "q", np.zeros((7, 5))), "/q"),
    "torque text": (lambda f: _replace(f, "joint_torque", np.full(
        f["joint_torque"].shape, "x").astype("S1")), "/joint_torque"),
    "no schema version": (lambda f: f.attrs.__delitem__("schema_version"), "schema_version"),
    "schema version text": (lambda f: f.attrs.__setitem__("schema_version", "x"),
                            "schema_version"),
    "schema version 2": (lambda f: f.attrs.__setitem__("schema_version", 2),
                         "schema_version"),
}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    d = tmp_path_factory.mktemp("results")
    scen = shutil.copy(SCENARIOS / "l_beam_unfold.toml", d / "u.toml")
    # (builds its database beside the copy: the shipped .db.h5 files are local caches)
    assert maneuver(["run", str(scen), "-o", str(d / "good.h5"), "--fps", "5"]) == 0
    return d / "good.h5"


def _damaged(results, tmp_path, damage):
    path = tmp_path / "damaged.h5"
    shutil.copy(results, path)
    with h5py.File(path, "a") as f:
        damage(f)
    return path


def _one_line(status, err, path, want):
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and len(lines[0]) <= 300, err
    assert path.name in err and want in err and "Traceback" not in err, err


@pytest.mark.parametrize("name", list(VIEWER))
def test_damaged_viewer_frames(results, tmp_path, capfd, name):
    damage, want = VIEWER[name]
    path = _damaged(results, tmp_path, damage)
    before = path.read_bytes()
    html = tmp_path / "out" / "page.html"
    status = maneuver(["view", str(path), "--html", str(html)])
    _one_line(status, capfd.readouterr().err, path, want)
    assert not html.exists() and path.read_bytes() == before


@pytest.mark.parametrize("side", ["results", "reference"])
@pytest.mark.parametrize("name", list(RESULTS))
def test_damaged_results_in_compare(results, tmp_path, capfd, name, side):
    damage, want = RESULTS[name]
    path = _damaged(results, tmp_path, damage)
    before = path.read_bytes()
    args = [str(path), str(results)] if side == "results" else [str(results), str(path)]
    status = maneuver(["compare"] + args)
    _one_line(status, capfd.readouterr().err, path, want)
    assert path.read_bytes() == before


def test_the_undamaged_file_still_works(results, tmp_path, capfd):
    assert maneuver(["compare", str(results), str(results)]) == 0
    assert maneuver(["view", str(results), "--html", str(tmp_path / "p.html")]) == 0
    assert (tmp_path / "p.html").stat().st_size > 1000
