"""Malformed URDF trees (issue 13): one line naming the scenario, the URDF item (joint or
link) and the attribute, exit status 2, no traceback, and nothing from the URDF parser's C++
side on stderr (captured at the file-descriptor level, ``capfd``: urdfdom writes there).

Each case edits the shipped ``scenarios/urdf/flexible_arm.urdf`` once.
"""

from __future__ import annotations

import shutil

import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver
from modal_db.cli import main as modal_db

# (id, old text, new text, what the message must contain)
CASES = [
    ("negative mass", '<mass value="2.0"/>', '<mass value="-2.0"/>', "link 'payload'"),
    ("nan mass", '<mass value="2.0"/>', '<mass value="nan"/>', "inertial mass"),
    ("inf mass", '<mass value="1.2"/>', '<mass value="inf"/>', "link 'link1'"),
    ("text mass", '<mass value="2.0"/>', '<mass value="two"/>', "link 'payload'"),
    ("negative inertia", 'ixx="0.002"', 'ixx="-0.002"', "positive semi-definite"),
    ("nan inertia", 'izz="0.002"', 'izz="nan"', "inertial inertia"),
    ("indefinite products", 'ixy="0" ixz="0" iyy="0.002"', 'ixy="0.05" ixz="0" iyy="0.002"',
     "positive semi-definite"),
    ("inertial origin", '<origin xyz="0.4 0 0" rpy="0 0 0"/>',
     '<origin xyz="0.4 0" rpy="0 0 0"/>', "inertial origin"),
    ("prismatic", 'type="fixed"', 'type="prismatic"', "not supported"),
    ("continuous", 'name="elbow" type="revolute"', 'name="elbow" type="continuous"',
     "'continuous'"),
    ("floating", 'name="elbow" type="revolute"', 'name="elbow" type="floating"', "'floating'"),
    ("planar", 'name="shoulder" type="revolute"', 'name="shoulder" type="planar"',
     "'planar'"),
    ("short origin", 'xyz="1.0 0 0"', 'xyz="1.0 0"', "joint 'elbow') origin xyz"),
    ("text origin", 'xyz="1.0 0 0"', 'xyz="a b c"', "origin xyz"),
    ("nan rpy", '<origin xyz="0 0 0.1" rpy="0 0 0"/>', '<origin xyz="0 0 0.1" rpy="0 nan 0"/>',
     "origin rpy"),
    ("zero axis", '<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "axis xyz"),
    ("unknown parent", '<parent link="link1"/>', '<parent link="nolink"/>', "parent"),
    ("unknown child", '<child link="payload"/>', '<child link="nolink"/>', "child"),
    ("reversed limits", 'lower="-2.5" upper="2.5" effort="50"',
     'lower="2.5" upper="-2.5" effort="50"', "limit"),
    ("no limit", '<limit lower="-2.5" upper="2.5" effort="50" velocity="1"/>', "", "limit"),
    ("two roots", "</robot>", '<link name="extra"/></robot>', "Two root links"),
    ("not xml", "</robot>", "", "well-formed"),
]


@pytest.fixture
def arm(tmp_path):
    scen = tmp_path / "arm.toml"
    shutil.copy(SCENARIOS / "urdf_flexible_arm.toml", scen)
    (tmp_path / "urdf").mkdir()
    return scen, (SCENARIOS / "urdf" / "flexible_arm.urdf").read_text()


@pytest.mark.parametrize("old,new,want", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
@pytest.mark.parametrize("command", ["modes", "run"])
def test_bad_urdf_is_one_line(arm, capfd, command, old, new, want):
    scen, text = arm
    assert old in text
    (scen.parent / "urdf" / "flexible_arm.urdf").write_text(text.replace(old, new, 1))
    before = sorted(p.name for p in scen.parent.iterdir())
    if command == "modes":
        status = modal_db(["modes", str(scen)])
    else:
        status = maneuver(["run", str(scen), "-o", str(scen.parent / "r.h5")])
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and len(lines[0]) <= 300, err  # no C++ lines, no traceback
    assert "arm.toml" in err and "tree.urdf" in err and want in err, err
    assert sorted(p.name for p in scen.parent.iterdir()) == before


def test_the_shipped_urdf_still_loads(arm, capfd):
    scen, text = arm
    (scen.parent / "urdf" / "flexible_arm.urdf").write_text(text)
    assert modal_db(["modes", str(scen)]) == 0
    assert capfd.readouterr().err == ""
