"""Malformed URDF trees: one line naming the scenario, the URDF item (joint or link) and the
attribute, exit status 2, no traceback, and nothing from the URDF parser's C++ side on stderr
(captured at the file-descriptor level, ``capfd``: urdfdom writes there).

Each case of ``CASES`` edits the shipped ``scenarios/urdf/flexible_arm.urdf`` once (or at
each of a tuple of places); each of
``FIELD_CASES`` the scenario's URDF fields (locked joints' values, a beam's direction), with
the URDF edited to hold the joint kind the field belongs to.
"""

from __future__ import annotations

import shutil

import pytest
from conftest import SCENARIOS

from maneuver.cli import main as maneuver
from modal_db.cli import main as modal_db

LIMIT1 = '<limit lower="-2.5" upper="2.5" effort="100" velocity="1"/>'  # the shoulder's
LIMIT2 = '<limit lower="-2.5" upper="2.5" effort="50" velocity="1"/>'  # the elbow's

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
    ("prismatic without limit", 'type="fixed"', 'type="prismatic"',
     "joint 'wrist_mount') limit"),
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
    ("mimic of no joint", LIMIT2, LIMIT2 + '<mimic joint="nojoint"/>', "mimic joint"),
    ("mimic of itself", LIMIT2, LIMIT2 + '<mimic joint="elbow"/>', "mimic joint"),
    ("mimic of a fixed joint", LIMIT2, LIMIT2 + '<mimic joint="wrist_mount"/>',
     "mimic joint"),
    ("mimic cycle", (LIMIT2, LIMIT1), (LIMIT2 + '<mimic joint="shoulder"/>',
                                       LIMIT1 + '<mimic joint="elbow"/>'), "mimic joint"),
    ("mimic text multiplier", LIMIT2, LIMIT2 + '<mimic joint="shoulder" multiplier="two"/>',
     "joint 'elbow') mimic"),
    ("mimic nan offset", LIMIT2, LIMIT2 + '<mimic joint="shoulder" offset="nan"/>',
     "multiplier and offset"),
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
    for o, n in zip(*((old, new) if isinstance(old, tuple) else ((old,), (new,)))):
        assert o in text
        text = text.replace(o, n, 1)
    (scen.parent / "urdf" / "flexible_arm.urdf").write_text(text)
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


# A prismatic wrist mount (0 to 0.1 m along x), its value set by the scenario.
PRISMATIC = ('<joint name="wrist_mount" type="fixed">',
             '<joint name="wrist_mount" type="prismatic"><axis xyz="1 0 0"/>'
             '<limit lower="0" upper="0.1" effort="1" velocity="1"/>')
MIMIC = (PRISMATIC[0], PRISMATIC[1] + '<mimic joint="shoulder"/>')
ELBOW_MIMIC = (LIMIT2, LIMIT2 + '<mimic joint="shoulder"/>')
PAYLOAD_BEAM = ('[bodies.payload]\nlength = 0.1\narea = 5e-4\niy = 2e-7\niz = 2e-7\n'
                'youngs_modulus = 70e9\ndensity = 2700.0\ndirection = "to-child"\n')
LINK1 = "[bodies.link1]\n"

# (id, URDF edit (old, new) or None, scenario edit (old, new), what the message must contain)
FIELD_CASES = [
    ("position beyond limits", PRISMATIC, ("", "[joints.wrist_mount]\nposition = 0.5\n"),
     "joints.wrist_mount.position: expected a value within the URDF limits [0, 0.1] m"),
    ("position below limits", PRISMATIC, ("", "[joints.wrist_mount]\nposition = -0.01\n"),
     "joints.wrist_mount.position"),
    ("position text", PRISMATIC, ("", '[joints.wrist_mount]\nposition = "far"\n'),
     "joints.wrist_mount.position"),
    ("position inf", PRISMATIC, ("", "[joints.wrist_mount]\nposition = inf\n"),
     "joints.wrist_mount.position"),
    ("stiffness on prismatic", PRISMATIC,
     ("", "[joints.wrist_mount]\nstiffness = 10.0\n"), "joints.wrist_mount.stiffness"),
    ("angle on prismatic", PRISMATIC, ("", "[joints.wrist_mount]\nangle_deg = 3.0\n"),
     "joints.wrist_mount.angle_deg"),
    ("position on revolute", None, ("angle_deg = 60.0", "angle_deg = 60.0\nposition = 0.1"),
     "joints.elbow.position"),
    ("mimic beyond limits", MIMIC, ("", ""),
     "joints.shoulder: expected a value that puts its mimic 'wrist_mount' within"),
    ("stiffness on mimic", ELBOW_MIMIC, ("angle_deg = 60.0", "angle_deg = 60.0\nstiffness = 9.0"),
     "joints.elbow.stiffness"),
    ("mimic angle beyond limits", ELBOW_MIMIC, ("angle_deg = 60.0", "angle_deg = 600.0"),
     "joints.elbow.angle_deg"),
    ("unknown package", None, ('urdf = "urdf/flexible_arm.urdf"',
                                'urdf = "package://nopackage/flexible_arm.urdf"'),
     "tree.urdf: expected a file of package 'nopackage' under ROS_PACKAGE_PATH"),
    ("empty package path", None, ('urdf = "urdf/flexible_arm.urdf"', 'urdf = "package://"'),
     "tree.urdf: expected a file of package ''"),
    ("missing file of a package", None, ('urdf = "urdf/flexible_arm.urdf"',
                                         'urdf = "package://example-robot-data/robots/no.urdf"'),
     "tree.urdf: expected a file of package 'example-robot-data'"),
    ("direction word", None, (LINK1, LINK1 + 'direction = "sideways"\n'),
     "bodies.link1.direction: expected [x, y, z] (link axes) or 'to-child'"),
    ("direction number", None, (LINK1, LINK1 + "direction = 5\n"), "bodies.link1.direction"),
    ("direction zero", None, (LINK1, LINK1 + "direction = [0, 0, 0]\n"),
     "bodies.link1.direction"),
    ("to-child on a leaf", None, ("", PAYLOAD_BEAM), "bodies.payload.direction"),
    ("to-child at the origin", ('xyz="1.0 0 0"', 'xyz="0 0 0"'),
     (LINK1, LINK1 + 'direction = "to-child"\n'), "away from the link's origin"),
]


@pytest.mark.parametrize("urdf_edit,toml_edit,want", [c[1:] for c in FIELD_CASES],
                         ids=[c[0] for c in FIELD_CASES])
@pytest.mark.parametrize("command", ["modes", "run"])
def test_bad_urdf_field_is_one_line(arm, capfd, command, urdf_edit, toml_edit, want):
    scen, text = arm
    if urdf_edit is not None:
        assert urdf_edit[0] in text
        text = text.replace(*urdf_edit, 1)
    (scen.parent / "urdf" / "flexible_arm.urdf").write_text(text)
    toml = scen.read_text()
    old, new = toml_edit
    assert old in toml
    scen.write_text(toml.replace(old, new, 1) if old else toml + "\n" + new)
    before = sorted(p.name for p in scen.parent.iterdir())
    if command == "modes":
        status = modal_db(["modes", str(scen)])
    else:
        status = maneuver(["run", str(scen), "-o", str(scen.parent / "r.h5")])
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and len(lines[0]) <= 300, err
    assert "arm.toml" in err and want in err, err
    assert sorted(p.name for p in scen.parent.iterdir()) == before
