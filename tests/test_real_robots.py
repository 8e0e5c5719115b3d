"""Real robot descriptions as the ``example-robot-data`` package ships them (6.0.0: the UR5,
the Panda and the SO-100 arm), loaded unmodified.

* Their rigid mass properties equal Pinocchio's own model of the same URDF
  (``pinocchio.buildModelFromUrdf``): total mass, centre of mass and joint-space inertia
  (CRBA) at three configurations, with every link rigid. The Panda's prismatic fingers are
  locked, so its joint-space inertia is the arm's block of Pinocchio's, the fingers at the
  locked opening.
* A short slew of the UR5 and of the Panda with two links made flexible agrees with the
  floating-frame full-order reference and with Exudyn within 1 % at the tool point.

The scenarios are ``tests/data/robots/*.toml``, naming their URDF by its ``package://`` path;
Pinocchio's reference models read the same files from the installed package's folder, found
here independently (``importlib.metadata``).
"""

from __future__ import annotations

import importlib.metadata
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from maneuver.scenario import load_scenario
from modal_db import build_structure
from modal_db.kinematics import frame_position, pin_configuration
from modal_db.scenario import scenario_notes

DATA = Path(__file__).parent / "data" / "robots"

#: robot -> (URDF under the package's robots folder, the locked joints' values (m) that the
#: rigid scenario sets: the Panda's second finger mimics the first, multiplier 1)
ROBOTS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", {}),
    "panda": ("panda_description/urdf/panda.urdf",
              {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}),
    "so100": ("so_arm_description/urdf/so100.urdf", {}),
}


def _robots_folder() -> Path:
    dist = importlib.metadata.distribution("example-robot-data")  # in the dev extra
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))


@pytest.fixture
def scenario(tmp_path):
    """A scenario of tests/data/robots copied to tmp_path (its URDF a ``package://`` path,
    found in the installed package); returns its path."""
    def _copy(name: str) -> Path:
        return Path(shutil.copy(DATA / name, tmp_path / name))
    return _copy


def _configurations(scen, count: int = 3) -> list[np.ndarray]:
    """The scenario's own configuration and two drawn within the joint limits."""
    rng = np.random.default_rng(28)
    lo = np.array([j.limits[0] for j in scen.movable])
    hi = np.array([j.limits[1] for j in scen.movable])
    return [scen.q0] + [lo + (hi - lo) * rng.uniform(0.05, 0.95, len(lo))
                        for _ in range(count - 1)]


@pytest.mark.parametrize("robot", ROBOTS)
def test_rigid_mass_properties_equal_pinocchios_own_model(robot, scenario):
    urdf, locked = ROBOTS[robot]
    scen = load_scenario(scenario(f"{robot}_rigid.toml"))
    model = build_structure(scen).tree.model
    data = model.createData()
    ref = pin.buildModelFromUrdf(str(_robots_folder() / urdf))
    rdata = ref.createData()
    # The URDF's own masses, summed from the XML: the total is every <mass> of every link.
    root = ET.parse(_robots_folder() / urdf).getroot()
    total = sum(float(link.find("inertial/mass").get("value")) for link in root.findall("link")
                if link.find("inertial") is not None)
    # Round-off of summing a dozen masses of a few kg. (Pinocchio's computeTotalMass leaves
    # out the universe's inertia, the clamped base link's: the XML's total counts it.)
    assert sum(i.mass for i in model.inertias) == pytest.approx(total, rel=1e-14)
    assert pin.computeTotalMass(model) == pytest.approx(pin.computeTotalMass(ref), rel=1e-14)
    names = [j.name for j in scen.movable]
    tree = build_structure(scen).tree
    ours_v = tree.v_index
    ref_v = [ref.joints[ref.getJointId(n)].idx_v for n in names]
    worst_com = worst_crba = 0.0
    for q in _configurations(scen):
        qp = pin_configuration(tree, q)
        qr = pin.neutral(ref)
        for n, value in [*zip(names, q), *locked.items()]:
            qr[ref.joints[ref.getJointId(n)].idx_q] = value
        com = pin.centerOfMass(model, data, qp)
        com_ref = pin.centerOfMass(ref, rdata, qr)
        M = pin.crba(model, data, qp)[np.ix_(ours_v, ours_v)]
        M_ref = pin.crba(ref, rdata, qr)[np.ix_(ref_v, ref_v)]
        worst_com = max(worst_com, float(np.abs(com - com_ref).max()))
        worst_crba = max(worst_crba, float(np.abs(M - M_ref).max() / np.abs(M_ref).max()))
    # Achieved: a few 1e-16 (the same sums in another order: our tree composes each joint's
    # placement from the URDF's origin through roll-pitch-yaw once more); 1e-12 is the
    # acceptance bound, m for the centre of mass, relative to the largest entry for CRBA.
    assert worst_com <= 1e-12, worst_com
    assert worst_crba <= 1e-12, worst_crba


def test_renamed_links_answer_to_their_urdf_names(scenario):
    # The UR5's 'base' and the SO-100's 'gripper' (also a joint's name), by their URDF
    # names in the scenarios; placed where Pinocchio's own model puts the same frames.
    for robot, point, frame, offset in (("ur5", "ur_base", "base", [0.0, 0.0, 0.0]),
                                        ("so100", "jaw_tip", "gripper", [0.0, -0.1, 0.0])):
        scen = load_scenario(scenario(f"{robot}_rigid.toml"))
        tree = build_structure(scen).tree
        ref = pin.buildModelFromUrdf(str(_robots_folder() / ROBOTS[robot][0]))
        rdata = ref.createData()
        q = _configurations(scen)[1]
        qr = pin.neutral(ref)
        for j, value in zip(scen.movable, q):
            qr[ref.joints[ref.getJointId(j.name)].idx_q] = value
        pin.framesForwardKinematics(ref, rdata, qr)
        X = rdata.oMf[ref.getFrameId(frame, pin.FrameType.BODY)]
        want = X.rotation @ np.array(offset) + X.translation
        # Round-off of a chain of six placements (lever < 1 m).
        assert np.allclose(frame_position(tree, q, tree.point_frames[point]), want,
                           atol=1e-14)
        assert f"urdf_{frame}" in scen.body_names
        assert any(f"link {frame!r} is body 'urdf_{frame}'" in n for n in scenario_notes(scen))


def test_the_shipped_descriptions_load_with_one_note_per_kind(scenario):
    notes = scenario_notes(load_scenario(scenario("ur5_rigid.toml")))
    # The UR5's 8 <gazebo> and 6 <transmission> blocks (the XML's own count).
    assert notes[:2] == ("tree.urdf: 8 <gazebo> elements ignored (simulator settings)",
                         "tree.urdf: 6 <transmission> elements ignored (actuators and gear "
                         "ratios, not kinematics)")
    assert "tree.urdf: moving links of zero mass, massless rigid bodies: ee_link, tool0" in notes
    notes = scenario_notes(load_scenario(scenario("panda_rigid.toml")))
    assert notes[0] == ("tree.urdf: joints locked at their scenario value (set in "
                        "[joints.<name>]; a mimic follows its joint's value there, not during "
                        "a slew): panda_finger_joint1 (prismatic) at 0.02 m, "
                        "panda_finger_joint2 (prismatic, mimics panda_finger_joint1) at 0.02 m")


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_a_short_slew_agrees_with_the_references_and_exudyn(robot, scenario, tmp_path):
    from maneuver.results import elastic_difference
    from maneuver.run import run_slew
    from modal_db.build import build_database

    p = scenario(f"{robot}_flexible.toml")
    build_database(p, tmp_path / "db.h5", progress=False)
    scen = load_scenario(p)
    r = {m: run_slew(scen, m, str(tmp_path / "db.h5"), fps=None)
         for m in ("system-modes", "floating-frame", "exudyn")}
    sm_ff = elastic_difference(r["system-modes"], r["floating-frame"], "tool")
    sm_ex = elastic_difference(r["system-modes"], r["exudyn"], "tool")
    ff_ex = elastic_difference(r["floating-frame"], r["exudyn"], "tool")
    # Of the peak tool deflection (0.5 mm UR5, 0.16 mm Panda), achieved: system modes
    # against floating-frame 0.72 % / 0.87 %, against Exudyn (geometrically exact beams, its
    # default 16 elements per beam; the UR5's elbow on a rigid arm 0.12 m beside its upper
    # arm's beam in both models) 0.67 % / 0.88 %; floating-frame against Exudyn 0.20 % /
    # 0.08 %. What separates the system modes from both is their 6 modes and the references'
    # Newmark step (20 steps in the period of the 4th mode, [analysis]); all deterministic,
    # so each bound sits about 1.15x above the larger figure (1 %: the acceptance bound).
    assert sm_ff <= 0.01, sm_ff
    assert sm_ex <= 0.01, sm_ex
    assert ff_ex <= 0.0023, ff_ex
    if robot == "ur5":
        assert any(n.startswith("bodies.upper_arm_link: child joint 'elbow_joint' is 0.12 m")
                   for n in scenario_notes(scen))
    assert np.linalg.norm(r["exudyn"].elastic["tool"], axis=1).max() > 1e-4  # it did deflect


def test_rigid_links_are_drawn_connected_to_their_child_joints(scenario):
    # Each rigid link without a scenario shape is drawn as tubes from its frame to its child
    # joints: the UR5's tube ends, as the viewer's commands place them, are where Pinocchio's
    # own model of the URDF puts the link frame and the child joint. (With its URDF meshes
    # drawn on the pose, the tubes are the faint rigid configuration's, posed by the ghost;
    # the meshes' own check is tests/test_viewer_meshes.py.)
    from maneuver.viewer.frames import frames_from_motion
    from maneuver.viewer.scene import ROOT, frame_transforms, static_commands

    scen = load_scenario(scenario("ur5_rigid.toml"))
    st = build_structure(scen)
    q = _configurations(scen)[1]
    frames = frames_from_motion(st, np.zeros(1), q[None], np.zeros((1, 6 * st.n_nodes)),
                                fps=None)
    ref = pin.buildModelFromUrdf(str(_robots_folder() / ROBOTS["ur5"][0]))
    rdata = ref.createData()
    qr = pin.neutral(ref)
    for j, value in zip(scen.movable, q):
        qr[ref.joints[ref.getJointId(j.name)].idx_q] = value
    pin.framesForwardKinematics(ref, rdata, qr)
    local = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T
             for c in static_commands(frames) if c["type"] == "set_transform"}
    pose = frame_transforms(frames, 0)
    drawn = 0
    for link, child in (("shoulder_link", "shoulder_lift_joint"),
                        ("wrist_3_link", "ee_fixed_joint"), ("base_link", "shoulder_pan_joint")):
        assert frames.bodies[link].shape["type"] == "links"
        k = frames.bodies[link].shape["to"].index(
            next(list(j.at) for j in scen.joints if j.name == child))
        T = pose[f"{ROOT}/ghost/{link}"] @ local[f"{ROOT}/ghost/{link}/l{k}"]
        ends = T @ np.array([[0.0, -0.5, 0.0, 1.0], [0.0, 0.5, 0.0, 1.0]]).T  # unit tube on y
        want = [rdata.oMf[ref.getFrameId(link, pin.FrameType.BODY)].translation,
                rdata.oMf[ref.getFrameId(child)].translation]
        # The frames are stored in float32 (7 digits of a ~1 m structure).
        assert np.allclose(ends[:3].T, want, atol=1e-6), link
        drawn += 1
    assert drawn == 3
    assert "type" not in frames.bodies["tool0"].shape  # no child: its marker only
