"""The command line's output, the URDF route and the shipped scenarios."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import SCENARIOS

from modal_db.assembly import assemble
from modal_db.cli import main
from modal_db.kinematics import frame_position, place
from modal_db.modes import system_modes
from modal_db.scenario import load_scenario, scenario_notes
from modal_db.specs import BeamSpec
from modal_db.structure import build_structure

CASE2 = SCENARIOS / "paper" / "l_beam_case2.toml"
ARM = SCENARIOS / "urdf_flexible_arm.toml"


def test_modes_json_equals_the_api(capsys):
    assert main(["modes", str(CASE2), "--json", "--count", "8", "--at", "elbow=45"]) == 0
    out = json.loads(capsys.readouterr().out)
    s = load_scenario(CASE2)
    st = build_structure(s)
    ms = system_modes(assemble(st, np.radians([45.0])), 8)
    # Plumbing (the CLI prints what the API computes); the values are verified elsewhere.
    assert np.allclose(out["frequencies_hz"], ms.frequencies_hz, rtol=1e-12)
    assert out["at_deg"] == {"elbow": 45.0}
    assert all(m["reference_hz"] is None for m in out["modes"])  # reference is for 90 deg
    assert len(out["effective_mass"]["per_mode"]) == 8


def test_modes_table_shows_reference_and_deviation(capsys):
    assert main(["modes", str(CASE2)]) == 0
    text = capsys.readouterr().out
    assert "ref [Hz]" in text and "paper, Table 2, case 2" in text
    first = text.splitlines()[2].split()
    # Plumbing of the table; the number itself against the paper's two digits.
    assert first[0] == "1" and first[2] == "B2" and first[-2] == "0.67"
    assert abs(float(first[1]) - 0.67) <= 0.005
    assert main(["modes", str(CASE2), "--component", "B1"]) == 0
    text = capsys.readouterr().out
    assert "clamped-outboard-inertia" in text and "B1         axial" in text


def test_reference_command_side_by_side(capsys):
    cases = [str(SCENARIOS / "paper" / f"l_beam_case{c}.toml") for c in (1, 2, 3)]
    assert main(["reference", *cases]) == 0
    text = capsys.readouterr().out
    assert "== system modes" in text and "== component modes of B2 (clamped)" in text
    assert "42 distinct reference entries" in text


def test_urdf_tree_geometry_matches_pinocchio_urdf_model():
    s = load_scenario(ARM)
    st = build_structure(s)
    assert [j.name for j in s.movable] == ["shoulder", "elbow"]
    q = np.radians([30.0, 60.0])
    assert np.allclose(s.q0, q)
    # Independent: Pinocchio's own model of the URDF places the payload frame.
    model = pin.buildModelFromUrdf(str(SCENARIOS / "urdf" / "flexible_arm.urdf"))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    payload = data.oMf[model.getFrameId("payload")].translation
    pl = place(st.tree, q)
    assert np.allclose(pl.origin["payload"], payload, atol=1e-12)
    # By hand: link1 from (0, 0, 0.1) at 30 deg, link2 at 90 deg.
    c, sn = np.cos(np.radians(30)), np.sin(np.radians(30))
    assert np.allclose(pl.nodes["link1"][-1], [c, sn, 0.1], atol=1e-12)
    assert np.allclose(frame_position(st.tree, q, st.tree.point_frames["tip"]),
                       [c, sn + 0.8, 0.1], atol=1e-12)


def test_urdf_masses_come_from_the_urdf_and_the_beams():
    s = load_scenario(ARM)
    st = build_structure(s)
    masses = {b: m.mass() for b, m in st.meshes.items()}
    assert masses["base_link"] == pytest.approx(20.0) and masses["payload"] == pytest.approx(2.0)
    assert masses["link1"] == pytest.approx(2700.0 * 5.372e-4 * 1.0, rel=1e-12)
    # The Pinocchio model carries the same total mass (its inertias are what rnea will use).
    assert sum(i.mass for i in st.tree.model.inertias) == pytest.approx(sum(masses.values()))


def test_urdf_errors_are_one_line(write_toml, tmp_path, capsys):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    p = write_toml(f'[tree]\nurdf = "{bad.name}"\n')
    assert main(["modes", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "tree.urdf" in err and str(p) in err
    flo = tmp_path / "flo.urdf"
    flo.write_text("<robot name='x'><link name='a'/><link name='b'/>"
                   "<joint name='j' type='floating'><parent link='a'/><child link='b'/>"
                   "</joint></robot>")
    p = write_toml(f'[tree]\nurdf = "{flo.name}"\n', name="c.toml")
    assert main(["modes", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "prismatic or fixed joint" in err and "not supported" in err


def test_lattice_boom_default_size_is_large():
    s = load_scenario(SCENARIOS / "lattice_boom.toml")
    asm = assemble(build_structure(s), s.q0)
    assert asm.n >= 20_000


@pytest.mark.parametrize("path", sorted(SCENARIOS.rglob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_scenario_runs(path, capsys):
    if path.name == "lattice_boom.toml":
        args = ["--count", "4"]
    else:
        args = []
    assert main(["modes", str(path), *args]) == 0
    assert "system modes" in capsys.readouterr().out


# The URDF as robotics packages ship it: the shipped arm edited the way real descriptions
# differ from it, every figure checked against Pinocchio's own model of the edited file or
# against the URDF's own numbers.

ARM_URDF = (SCENARIOS / "urdf" / "flexible_arm.urdf").read_text()
PRISMATIC_MOUNT = ('<joint name="wrist_mount" type="prismatic"><axis xyz="0.6 0.8 0"/>'
                   '<limit lower="0" upper="0.3" effort="1" velocity="1"/>')


def _arm(tmp_path, urdf_edits=(), toml_extra="", toml_edits=()):
    """The shipped URDF arm in tmp_path with its URDF and scenario edited; the scenario's
    path and the edited URDF's."""
    text = ARM_URDF
    for old, new in urdf_edits:
        assert old in text
        text = text.replace(old, new, 1)
    (tmp_path / "urdf").mkdir(exist_ok=True)
    (tmp_path / "urdf" / "flexible_arm.urdf").write_text(text)
    toml = ARM.read_text()
    for old, new in toml_edits:
        assert old in toml
        toml = toml.replace(old, new, 1)
    p = tmp_path / "arm.toml"
    p.write_text(toml + "\n" + toml_extra)
    return p, tmp_path / "urdf" / "flexible_arm.urdf"


def _pin_payload(urdf, q):
    """The payload frame's position in Pinocchio's own model of ``urdf`` at q (Pinocchio's
    configuration vector)."""
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, float))
    return data.oMf[model.getFrameId("payload")].translation.copy()


def test_prismatic_and_mimic_joints_are_locked_at_their_scenario_value(tmp_path):
    p, urdf = _arm(tmp_path, [('<joint name="wrist_mount" type="fixed">', PRISMATIC_MOUNT)],
                   "[joints.wrist_mount]\nposition = 0.25\n")
    s = load_scenario(p)
    assert [j.name for j in s.movable] == ["shoulder", "elbow"]
    q = np.radians([30.0, 60.0])
    # Independent: Pinocchio's model of the same file, the prismatic joint at 0.25 m.
    ref = _pin_payload(urdf, [*q, 0.25])
    # Round-off of two placements composed (lever ~2 m).
    assert np.allclose(place(build_structure(s).tree, q).origin["payload"], ref, atol=1e-14)
    assert any("wrist_mount (prismatic) at 0.25 m" in n for n in scenario_notes(s))
    # A mimic of the elbow (0.1 m per rad, offset 0.05 m) follows the elbow's scenario value.
    p, urdf = _arm(tmp_path, [('<joint name="wrist_mount" type="fixed">', PRISMATIC_MOUNT
                               + '<mimic joint="elbow" multiplier="0.1" offset="0.05"/>')])
    s = load_scenario(p)
    ref = _pin_payload(urdf, [*q, 0.1 * q[1] + 0.05])
    assert np.allclose(place(build_structure(s).tree, q).origin["payload"], ref, atol=1e-14)
    assert any("wrist_mount (prismatic, mimics elbow)" in n for n in scenario_notes(s))


def test_a_mimic_stays_locked_when_its_leader_is_swept_and_says_so(tmp_path):
    """A mimic is locked, not tied (docs/scenario-format.md, section 5): with the elbow
    mimicking the shoulder (twice its angle + 0.5 rad) and [database.joints.shoulder] sweeping
    the shoulder, every grid configuration has the elbow where the shoulder's scenario value
    put it, and a note names the mimic, its leader, the table that moves it and the
    locked value. Independent: Pinocchio's model of the file at the shoulder's grid angle and
    the elbow at its locked angle. No database table, no note."""
    edits = [('name="elbow" type="revolute"', 'name="elbow" type="continuous"'),
             ('<axis xyz="0 0 1"/>\n    <limit lower="-2.5" upper="2.5" effort="50"',
              '<axis xyz="0 0 1"/><mimic joint="shoulder" multiplier="2" offset="0.5"/>\n'
              '    <limit lower="-2.5" upper="2.5" effort="50"')]
    toml = [("[joints.elbow]\nangle_deg = 60.0\n", "")]
    p, urdf = _arm(tmp_path, edits, toml_edits=toml)
    assert not any("mimics 'shoulder', which" in n for n in scenario_notes(load_scenario(p)))
    p, urdf = _arm(tmp_path, edits, "[database.joints.shoulder]\nfrom_deg = 0.0\n"
                   "to_deg = 60.0\nstep_deg = 30.0\n", toml_edits=toml)
    s = load_scenario(p)
    note = [n for n in scenario_notes(s) if "mimics 'shoulder', which" in n]
    assert note and "[database.joints] moves; 'elbow' stays locked at" in note[0], note
    locked = 2.0 * s.q0[0] + 0.5
    assert f"{np.degrees(locked):g} deg" in note[0]
    tree = build_structure(s).tree
    for deg in (0.0, 30.0, 60.0):
        q = np.radians([deg])
        ref = _pin_payload(urdf, [q[0], np.cos(locked), np.sin(locked)])
        # Round-off of two placements composed (lever ~2 m).
        assert np.allclose(place(tree, q).origin["payload"], ref, atol=1e-14)


def test_a_continuous_joint_moves_like_a_revolute_one_without_limits(tmp_path):
    p, urdf = _arm(tmp_path, [('name="elbow" type="revolute"', 'name="elbow" type="continuous"')],
                   toml_edits=[("angle_deg = 60.0", "angle_deg = 200.0")])
    s = load_scenario(p)
    assert [j.name for j in s.movable] == ["shoulder", "elbow"]
    q = s.q_from_degrees({"elbow": 400.0})  # past the URDF's revolute limits, +-143 deg
    # Independent: Pinocchio's continuous joint takes (cos, sin) of the angle.
    ref = _pin_payload(urdf, [q[0], np.cos(q[1]), np.sin(q[1])])
    assert np.allclose(place(build_structure(s).tree, q).origin["payload"], ref, atol=1e-14)
    assert np.isclose(s.q0[1], np.radians(200.0), rtol=1e-15)
    # The same continuous elbow mimicking the shoulder (twice its angle, offset 0.5 rad): it is
    # locked there, and the shoulder is the only coordinate.
    p, urdf = _arm(tmp_path, [('name="elbow" type="revolute"', 'name="elbow" type="continuous"'),
                              ('<axis xyz="0 0 1"/>\n    <limit lower="-2.5" upper="2.5" '
                               'effort="50"', '<axis xyz="0 0 1"/><mimic joint="shoulder" '
                               'multiplier="2" offset="0.5"/>\n    <limit lower="-2.5" '
                               'upper="2.5" effort="50"')],
                   toml_edits=[("[joints.elbow]\nangle_deg = 60.0\n", "")])
    s = load_scenario(p)
    assert [j.name for j in s.movable] == ["shoulder"]
    q = np.radians([30.0])
    e = 2.0 * q[0] + 0.5
    ref = _pin_payload(urdf, [q[0], np.cos(e), np.sin(e)])
    assert np.allclose(place(build_structure(s).tree, q).origin["payload"], ref, atol=1e-14)


def test_non_kinematic_elements_are_noted_once_per_kind(tmp_path, capsys):
    # A ROS description's extras: <transmission> blocks hold <joint> elements without a type.
    extras = ("".join(f'<transmission name="t{k}"><type>SimpleTransmission</type>'
                      f'<joint name="{j}"><hardwareInterface>x</hardwareInterface></joint>'
                      "</transmission>" for k, j in enumerate(("shoulder", "elbow")))
              + '<gazebo reference="link1"><selfCollide>true</selfCollide></gazebo>'
              + '<material name="grey"><color rgba="0.5 0.5 0.5 1"/></material></robot>')
    p, _ = _arm(tmp_path, [("</robot>", extras)])
    assert main(["modes", str(p)]) == 0
    notes = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("note:")]
    assert notes == ["note: tree.urdf: 2 <transmission> elements ignored (actuators and gear "
                     "ratios, not kinematics)",
                     "note: tree.urdf: 1 <gazebo> element ignored (simulator settings)",
                     "note: tree.urdf: 1 <material> element ignored (colours of the visual "
                     "geometry)"]


def test_a_link_named_base_is_renamed_and_answers_to_both_names(tmp_path, capsys):
    p, urdf = _arm(tmp_path, [('"payload"', '"base"'), ('"payload"', '"base"')],
                   '[points.mass]\nbody = "base"\nat = [0.0, 0.0, 0.0]\n'
                   '[point_masses.extra]\nbody = "base"\nmass = 1.5\n')
    s = load_scenario(p)
    assert "urdf_base" in s.body_names and "base" not in s.body_names
    assert [pt.body for pt in s.points if pt.name == "mass"] == ["urdf_base"]
    assert [pm.body for pm in s.point_masses] == ["urdf_base"]
    st = build_structure(s)
    q = s.q0
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    ref = data.oMf[model.getFrameId("base")].translation
    assert np.allclose(frame_position(st.tree, q, st.tree.point_frames["mass"]), ref,
                       atol=1e-14)
    # The URDF's 2 kg and the point mass's 1.5 kg, on the renamed body.
    assert st.meshes["urdf_base"].mass() == pytest.approx(3.5, rel=1e-14)
    assert main(["modes", str(p)]) == 0
    assert ("note: tree.urdf: link 'base' is body 'urdf_base' here ('base' names the "
            "ground); the scenario may call it either") in capsys.readouterr().out
    # Made flexible by either name.
    for key in ("base", "urdf_base"):
        p, _ = _arm(tmp_path, [('"payload"', '"base"'), ('"payload"', '"base"')],
                    f"[bodies.{key}]\nlength = 0.1\narea = 5e-4\niy = 2e-7\niz = 2e-7\n"
                    "youngs_modulus = 70e9\ndensity = 2700.0\n")
        b = load_scenario(p).body("urdf_base")
        assert isinstance(b, BeamSpec) and b.length == 0.1, key


def test_to_child_runs_the_beam_to_its_child_joint(tmp_path):
    # The elbow moved to (0.6, 0.8, 0) of link1: a beam of 1 m along (0.6, 0.8, 0).
    p, urdf = _arm(tmp_path, [('xyz="1.0 0 0"', 'xyz="0.6 0.8 0"')],
                   toml_edits=[("length = 1.0\n", 'direction = "to-child"\n')])
    s = load_scenario(p)
    b = s.body("link1")
    assert np.allclose(b.direction, [0.6, 0.8, 0.0], atol=1e-15)
    assert b.length == pytest.approx(1.0, rel=1e-15)
    assert not any("link1" in n for n in scenario_notes(s))
    st = build_structure(s)
    q = s.q0
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    elbow = data.oMf[model.getFrameId("elbow")].translation
    # The beam's last node is the elbow, as Pinocchio's model places it.
    assert np.allclose(place(st.tree, q).nodes["link1"][-1], elbow, atol=1e-14)


def test_a_child_joint_off_the_beam_is_noted_with_its_distance(tmp_path):
    # The same elbow at (0.6, 0.8, 0) with link1's beam left on +x: 0.8 m from the nearest
    # beam point (0.6, 0, 0), 80 % of the 1 m length.
    p, _ = _arm(tmp_path, [('xyz="1.0 0 0"', 'xyz="0.6 0.8 0"')])
    notes = scenario_notes(load_scenario(p))
    assert [n for n in notes if n.startswith("bodies.link1")] == [
        "bodies.link1: child joint 'elbow' is 0.8 m from the beam (80% of its 1 m length "
        "along [1.0, 0.0, 0.0]); it hangs on a rigid arm from the nearest node "
        '(direction = "to-child" runs the beam to it)']
    # 4 cm off a 1 m beam (4 %) is below the 5 % the note waits for.
    p, _ = _arm(tmp_path, [('xyz="1.0 0 0"', 'xyz="1.0 0.04 0"')])
    assert not any(n.startswith("bodies.link1") for n in scenario_notes(load_scenario(p)))


def test_massless_moving_links_are_noted_by_name(tmp_path):
    p, _ = _arm(tmp_path, [('<mass value="2.0"/>', '<mass value="0"/>')])
    assert "tree.urdf: moving links of zero mass, massless rigid bodies: payload" in \
        scenario_notes(load_scenario(p))
    start = ARM_URDF.index('<link name="payload">')
    block = ARM_URDF[start:ARM_URDF.index("</link>", start) + len("</link>")]
    p, _ = _arm(tmp_path, [(block, '<link name="payload"/>')])
    s = load_scenario(p)
    assert "tree.urdf: moving links without <inertial>, massless rigid bodies: payload" in \
        scenario_notes(s)
    # The base link does not move: no note for it, massless or not.
    p, _ = _arm(tmp_path, [('<mass value="20.0"/>', '<mass value="0"/>')])
    assert not any("base_link" in n for n in scenario_notes(load_scenario(p)))


def test_a_mimic_on_a_fixed_joint_is_noted_and_ignored(tmp_path):
    # As the Talos arm of example-robot-data has them (xacro leftovers on its gripper).
    mount = '<origin xyz="0.8 0 0" rpy="0 0 0"/>'
    p, urdf = _arm(tmp_path, [(mount, mount + '<mimic joint="shoulder" multiplier="3"/>')])
    s = load_scenario(p)
    assert "tree.urdf: <mimic> of fixed joints ignored (nothing to follow with): wrist_mount" \
        in scenario_notes(s)
    q = s.q0
    # Where Pinocchio's own parser (which ignores it too) puts the payload.
    assert np.allclose(place(build_structure(s).tree, q).origin["payload"],
                       _pin_payload(urdf, q), atol=1e-14)


def test_a_joint_whose_limits_exclude_zero_starts_at_their_middle(tmp_path):
    # The elbow limited to [0.5, 2.5] rad and not set by the scenario: 1.5 rad, noted.
    p, _ = _arm(tmp_path, [('lower="-2.5" upper="2.5" effort="50"',
                            'lower="0.5" upper="2.5" effort="50"')],
                toml_edits=[("[joints.elbow]\nangle_deg = 60.0\n", "")])
    s = load_scenario(p)
    assert s.q0[1] == pytest.approx(1.5, rel=1e-15)
    assert ("tree.urdf: joints whose URDF limits exclude 0 start at their middle (set in "
            f"[joints.<name>]): elbow {np.degrees(1.5):g} deg") in scenario_notes(s)


def test_a_chain_of_mimics_follows_its_first_joint(tmp_path):
    # The wrist mount (prismatic, 0.1 m per rad + 0.02 m) mimics the elbow, which mimics the
    # shoulder (2x): both locked from the shoulder's 30 deg.
    p, urdf = _arm(tmp_path, [('<joint name="wrist_mount" type="fixed">', PRISMATIC_MOUNT
                               + '<mimic joint="elbow" multiplier="0.1" offset="0.02"/>'),
                              ('effort="50" velocity="1"/>',
                               'effort="50" velocity="1"/><mimic joint="shoulder" '
                               'multiplier="2"/>')],
                   toml_edits=[("[joints.elbow]\nangle_deg = 60.0\n", "")])
    s = load_scenario(p)
    assert [j.name for j in s.movable] == ["shoulder"]
    q = np.radians([30.0])
    ref = _pin_payload(urdf, [q[0], 2.0 * q[0], 0.1 * 2.0 * q[0] + 0.02])
    assert np.allclose(place(build_structure(s).tree, q).origin["payload"], ref, atol=1e-14)


def test_a_package_path_is_found_under_ros_package_path(tmp_path, monkeypatch):
    # package://<package>/<path> as ROS resolves it: <folder of ROS_PACKAGE_PATH>/<package>.
    (tmp_path / "share" / "arm_description" / "urdf").mkdir(parents=True)
    (tmp_path / "share" / "arm_description" / "urdf" / "arm.urdf").write_text(ARM_URDF)
    p, _ = _arm(tmp_path, toml_edits=[('urdf = "urdf/flexible_arm.urdf"',
                                       'urdf = "package://arm_description/urdf/arm.urdf"')])
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "nothing") + ":"
                       + str(tmp_path / "share"))
    s = load_scenario(p)
    assert s.urdf == tmp_path / "share" / "arm_description" / "urdf" / "arm.urdf"
    assert [j.name for j in s.movable] == ["shoulder", "elbow"]
