"""A URDF robot drawn with its own visual meshes, in headless Chromium.

Specification: on the page of a slew of the unmodified example-robot-data UR5 and Panda
(every link rigid), each link's visual mesh (DAE, read by MeshCat's ColladaLoader in the
browser) lies, at a frame of the slew, where Pinocchio puts it for the same configuration:
the bounding box of its vertices in the scene, in the base frame, equals that of the same
file's vertices as coal reads them (assimp) placed by ``pinocchio.updateGeometryPlacements``
- an independent reading of the file and of the kinematics. The screenshot shows the robot
connected: its drawn pixels form one region (a control page with one link's mesh moved
away shows two). Without Chromium the browser checks are skipped, with the reason.
"""

from __future__ import annotations

import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from maneuver.scenario import load_scenario
from maneuver.viewer.browser import READY_JS, Browser, find_chromium, show_time
from maneuver.viewer.frames import frames_from_motion
from maneuver.viewer.scene import ROOT, static_commands, write_html
from modal_db import build_structure
from modal_db.urdf import package_file

DATA = Path(__file__).parent / "data" / "robots"
CHROMIUM = find_chromium()
#: robot -> (URDF under example-robot-data's robots folder, joints the scenario locks (m))
ROBOTS = {"ur5": ("ur_description/urdf/ur5_robot.urdf", {}),
          "panda": ("panda_description/urdf/panda.urdf",
                    {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02})}
#: The slew's three samples: the scenario's configuration plus 0, 0.5 and 1 times this (rad).
SWING = 0.4
FRAME = 1  # the frame compared (t = 1 s, the middle sample: not the first, which is static)

#: JavaScript: per URDF visual under a pose (``<body>/v<k>``), the bounding box of its mesh's
#: vertices in the frame of the structure's group (the base frame: the page's centring and
#: MeshCat's y-up turn are above it) and its vertex count.
BOXES_JS = """JSON.stringify((() => { const out = {}; let st = null;
viewer.scene.traverse(o => { if (o.name === 'structure' && o.parent
                                && o.parent.name === 'flexslew') st = o; });
st.updateMatrixWorld(true);
const inv = st.matrixWorld.clone().invert();
st.traverse(o => { const v = o.parent, pose = v && v.parent, body = pose && pose.parent;
  if (o.isMesh && /^v[0-9]+$/.test(v.name) && pose.name === 'pose') {
    const M = inv.clone().multiply(o.matrixWorld), p = o.geometry.attributes.position;
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const x = new o.position.constructor();
    for (let i = 0; i < p.count; i++) { x.fromBufferAttribute(p, i).applyMatrix4(M);
      const c = [x.x, x.y, x.z];
      for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], c[k]);
                                    hi[k] = Math.max(hi[k], c[k]); } }
    out[body.name + '/' + v.name] = [lo, hi, p.count];
  }}); return out; })())"""


def _urdf(robot: str) -> Path:
    path = package_file("package://example-robot-data/robots/" + ROBOTS[robot][0])
    if path is None:
        pytest.skip("example-robot-data not installed")
    return path


def _slew(robot: str):
    """The rigid scenario's structure and its three-sample slew's joint angles (3, nq)."""
    _urdf(robot)
    scen = load_scenario(DATA / f"{robot}_rigid.toml")
    st = build_structure(scen)
    q = scen.q0[None] + SWING * np.array([0.0, 0.5, 1.0])[:, None]
    return st, q


def _frames(robot: str):
    st, q = _slew(robot)
    return st, q, frames_from_motion(st, np.arange(3.0), q, np.zeros((3, 6 * st.n_nodes)),
                                     fps=None)


def pinocchio_boxes(robot: str, names, q) -> dict[str, np.ndarray]:
    """Body -> (2, 3) bounding box (m, base frame) of its visual's vertices as coal reads
    the mesh, placed by Pinocchio at the configuration q of the joints ``names`` (the
    locked ones at the scenario's values)."""
    import pinocchio as pin

    urdf = _urdf(robot)
    model = pin.buildModelFromUrdf(str(urdf))
    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL,
                                 package_dirs=[str(urdf.parents[4])])
    qr = pin.neutral(model)
    for n, value in [*zip(names, q), *ROBOTS[robot][1].items()]:
        qr[model.joints[model.getJointId(n)].idx_q] = value
    data, gdata = model.createData(), geom.createData()
    pin.updateGeometryPlacements(model, data, geom, gdata, qr)
    out = {}
    for g, X in zip(geom.geometryObjects, gdata.oMg):
        x = np.asarray(g.geometry.vertices()) * np.asarray(g.meshScale)
        x = x @ X.rotation.T + X.translation
        out[model.frames[g.parentFrame].name] = np.array([x.min(axis=0), x.max(axis=0)])
    return out


def test_rigid_links_carry_their_urdf_meshes_in_place_of_the_marker():
    """Every UR5 link with a visual has it (the DAE files, resolved); the page's objects: a
    mesh under the link's pose for each, neither marker nor segments there, both kept in
    the faint rigid configuration; links without visuals keep their marker."""
    _, _, fr = _frames("ur5")
    with_mesh = [n for n, b in fr.bodies.items() if b.shape.get("visuals")]
    assert with_mesh == ["base_link", "shoulder_link", "upper_arm_link", "forearm_link",
                         "wrist_1_link", "wrist_2_link", "wrist_3_link"]
    assert fr.notes == ()
    paths = {c["path"]: c for c in static_commands(fr) if c["type"] == "set_object"}
    for n in with_mesh:
        geo = paths[f"{ROOT}/structure/{n}/pose/v0"]["object"]["geometries"][0]
        assert geo["type"] == "_meshfile_geometry" and geo["format"] == "dae"
        assert f"{ROOT}/structure/{n}/pose/shape" not in paths
        assert f"{ROOT}/ghost/{n}/shape" in paths
    assert f"{ROOT}/structure/tool0/pose/shape" in paths  # no visual: the marker


def test_a_mesh_not_found_is_noted_and_the_link_drawn_as_before(tmp_path):
    """The UR5's URDF copied where its package:// meshes do not resolve (an unknown package
    name): one note per mesh, and every link drawn with the marker and segments."""
    urdf = _urdf("ur5")
    text = urdf.read_text().replace("package://example-robot-data/", "package://nowhere/")
    (tmp_path / "ur5.urdf").write_text(text)
    toml = (DATA / "ur5_rigid.toml").read_text().replace(
        "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf", "ur5.urdf")
    (tmp_path / "ur5.toml").write_text(toml)
    st = build_structure(load_scenario(tmp_path / "ur5.toml"))
    fr = frames_from_motion(st, np.zeros(1), st.scenario.q0[None],
                            np.zeros((1, 6 * st.n_nodes)), fps=None)
    assert len(fr.notes) == 7 and all("not found or not STL, DAE or OBJ" in n
                                      for n in fr.notes)
    paths = {c["path"] for c in static_commands(fr) if c["type"] == "set_object"}
    assert not any("/pose/v" in p for p in paths)
    assert f"{ROOT}/structure/shoulder_link/pose/shape" in paths


def test_visuals_survive_the_results_file_and_a_moved_mesh_falls_back(tmp_path):
    """The visuals are stored with the frames (their shape's JSON); replayed where a mesh
    file has gone, that link is drawn with its marker, the others with their meshes."""
    import h5py

    from maneuver.viewer.frames import read_frames, write_frames

    _, _, fr = _frames("ur5")
    with h5py.File(tmp_path / "r.h5", "w") as f:
        write_frames(f.create_group("viewer"), fr)
    with h5py.File(tmp_path / "r.h5", "r") as f:
        back = read_frames(f["viewer"])
    assert back.bodies["forearm_link"].shape == fr.bodies["forearm_link"].shape
    gone = dict(back.bodies["forearm_link"].shape)
    gone["visuals"] = [{**gone["visuals"][0], "file": str(tmp_path / "gone.dae")}]
    bodies = {**back.bodies, "forearm_link": replace(back.bodies["forearm_link"], shape=gone)}
    paths = {c["path"] for c in static_commands(replace(back, bodies=bodies))
             if c["type"] == "set_object"}
    assert f"{ROOT}/structure/forearm_link/pose/shape" in paths
    assert f"{ROOT}/structure/forearm_link/pose/v0" not in paths
    assert f"{ROOT}/structure/wrist_1_link/pose/v0" in paths


# ---------------------------------------------------------------------------------------------
# In the browser.

needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium on this machine "
                                    "(apt-get install chromium)")


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium)")
    with Browser(CHROMIUM) as b:
        yield b


def _drawn(png: bytes) -> np.ndarray:
    """Pixels of the drawn robot: saturated (max - min channel > 60 of 255); the background,
    the title bar and MeshCat's control bar are grey, white or black."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    return (img.max(axis=2) - img.min(axis=2)) > 60


def _regions(mask: np.ndarray) -> np.ndarray:
    """Sizes (pixels) of the mask's 8-connected regions, largest first."""
    from scipy import ndimage

    labels, n = ndimage.label(mask, structure=np.ones((3, 3)))
    return np.sort(np.bincount(labels.ravel())[1:])[::-1] if n else np.zeros(0, int)


@pytest.fixture(scope="module")
def shown(browser, tmp_path_factory):
    """robot -> (the page's boxes at the middle frame, its screenshot, its folder); the
    UR5's page stays open (the last shown) for the control of the connectivity check."""
    out = {}
    for robot in ("panda", "ur5"):
        st, q, fr = _frames(robot)
        page = tmp_path_factory.mktemp("meshes") / f"{robot}.html"
        write_html(page, fr)
        browser.open(page.resolve().as_uri())
        browser.wait_for(READY_JS)
        show_time(browser, float(fr.t[FRAME] - fr.t[0]))
        out[robot] = (json.loads(browser.evaluate(BOXES_JS)), browser.screenshot(), page.parent)
    return out


@needs_chromium
@pytest.mark.parametrize("robot", list(ROBOTS))
def test_meshes_lie_where_pinocchio_places_them(robot, shown):
    """At the slew's middle frame, each link mesh's box in the scene equals Pinocchio's
    (every link of the URDF with a visual: 7 UR5, 11 Panda). Achieved 2.7e-8 / 3.4e-8 m;
    bound 1e-7 m: float32 vertex data, poses (the frames' storage) and animation keys, 6e-8
    of a robot within 0.8 m of its base."""
    st, q, _ = _frames(robot)
    boxes = shown[robot][0]
    names = [j.name for j in st.scenario.movable]
    want = pinocchio_boxes(robot, names, q[FRAME])
    assert sorted(k.split("/")[0] for k in boxes) == sorted(want)
    worst = max(float(np.abs(np.array(boxes[f"{n}/v0"][:2]) - box).max())
                for n, box in want.items())
    size = max(float(np.abs(box).max()) for box in want.values())
    print(f"\n[meshes] {robot}: {len(want)} link meshes, boxes within {worst:.1e} m of "
          f"Pinocchio's (the robot within {size:.2f} m of its base)")
    assert worst <= 1e-7, worst
    # control: at the slew's start every mesh but the base's is elsewhere, by centimetres
    other = pinocchio_boxes(robot, names, q[0])
    assert max(float(np.abs(other[n] - want[n]).max()) for n in want) > 0.05


#: JavaScript: the UR5's wrist 3 mesh moved 0.3 m along its link's y, the scene redrawn.
MOVE_JS = """(() => { viewer.scene.traverse(o => { if (o.name === 'v0' && o.parent.name === 'pose'
  && o.parent.parent.name === 'wrist_3_link') o.position.y += 0.3; }); viewer.render();
  return true; })()"""


@needs_chromium
def test_the_robot_is_drawn_connected(browser, shown):
    """The UR5's screenshot at the middle frame: its drawn pixels are one region (at least
    99.5 % of them in the largest; measured 100 %: the meshes overlap at every joint); the
    control, the same scene with the wrist 3 mesh moved 0.3 m off its link, shows a second
    region of hundreds of pixels (measured 710)."""
    _, png, folder = shown["ur5"]
    (folder / "ur5.png").write_bytes(png)
    sizes = _regions(_drawn(png))
    share = sizes[0] / sizes.sum()
    print(f"\n[meshes] UR5 drawn: {sizes.sum()} pixels, {share:.4f} of them in one region "
          f"(next {sizes[1] if len(sizes) > 1 else 0}); screenshot {folder / 'ur5.png'}")
    assert sizes.sum() > 20_000  # a ~1 m robot across much of a 1000 x 700 view
    assert share >= 0.995
    browser.evaluate(MOVE_JS)  # the UR5's page is the one still open
    browser.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame("
                     "() => r(true))))")
    apart = _regions(_drawn(browser.screenshot()))
    print(f"[meshes] control, wrist 3 moved off: regions {apart[:3].tolist()}")
    assert len(apart) > 1 and apart[1] > 300


PRIMITIVES = """<robot name="p">
  <link name="root"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0"
    ixz="0" iyz="0"/></inertial></link>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0"
    ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1 0.2 0.3" rpy="0.3 -0.5 1.1"/>
      <geometry><cylinder radius="0.02" length="0.5"/></geometry></visual>
    <visual><origin xyz="0 0 0.1"/><geometry><box size="0.1 0.2 0.3"/></geometry></visual>
    <visual><geometry><sphere radius="0.05"/></geometry></visual>
  </link>
  <joint name="j" type="revolute"><parent link="root"/><child link="arm"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_urdf_boxes_cylinders_and_spheres_are_placed_as_the_urdf_says(tmp_path):
    """A link's cylinder (URDF: along its origin's z; MeshCat's along y), box and sphere:
    their sizes as written, and the cylinder's end centres where the URDF puts them, the
    roll-pitch-yaw turned into a rotation by scipy (extrinsic x, y, z). Round-off, 1e-15 m."""
    from scipy.spatial.transform import Rotation

    (tmp_path / "p.urdf").write_text(PRIMITIVES)
    (tmp_path / "p.toml").write_text('[tree]\nurdf = "p.urdf"\n')
    st = build_structure(load_scenario(tmp_path / "p.toml"))
    fr = frames_from_motion(st, np.zeros(1), st.scenario.q0[None],
                            np.zeros((1, 6 * st.n_nodes)), fps=None)
    cmds = static_commands(fr)
    objects = {c["path"]: c["object"]["geometries"][0] for c in cmds
               if c["type"] == "set_object"}
    local = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in cmds
             if c["type"] == "set_transform"}
    base = f"{ROOT}/structure/arm/pose"
    cyl, box, ball = (objects[f"{base}/v{k}"] for k in range(3))
    assert (cyl["type"], cyl["radiusTop"], cyl["height"]) == ("CylinderGeometry", 0.02, 0.5)
    assert (box["width"], box["height"], box["depth"]) == (0.1, 0.2, 0.3)
    assert ball["radius"] == 0.05
    T = local[f"{base}/v0"]
    ends = T @ np.array([[0.0, -0.25, 0.0, 1.0], [0.0, 0.25, 0.0, 1.0]]).T
    R = Rotation.from_euler("xyz", [0.3, -0.5, 1.1]).as_matrix()
    want = np.array([0.1, 0.2, 0.3]) + np.array([[0.0, 0.0, -0.25], [0.0, 0.0, 0.25]]) @ R.T
    assert np.allclose(ends[:3].T, want, atol=1e-15)
    assert np.allclose(local[f"{base}/v1"][:3, 3], [0.0, 0.0, 0.1], atol=0)


def test_flexible_links_keep_their_tubes_and_a_page_prints_its_notes(tmp_path, capsys):
    """The UR5 with its upper arm and forearm flexible (tests/data/robots): those two are
    drawn as beams (tubes, no visuals), the rigid links with their meshes; ``maneuver
    modeshape`` of a copy whose meshes do not resolve prints one note per mesh (7) and
    writes its page."""
    from maneuver.cli import main as maneuver

    _urdf("ur5")
    scen = load_scenario(DATA / "ur5_flexible.toml")
    st = build_structure(scen)
    fr = frames_from_motion(st, np.zeros(1), scen.q0[None], np.zeros((1, 6 * st.n_nodes)),
                            fps=None)
    for n in ("upper_arm_link", "forearm_link"):
        assert fr.bodies[n].kind == "beam" and "visuals" not in fr.bodies[n].shape
    assert [n for n, b in fr.bodies.items() if b.shape.get("visuals")] == [
        "base_link", "shoulder_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"]
    text = _urdf("ur5").read_text().replace("package://example-robot-data/", "package://no/")
    (tmp_path / "ur5.urdf").write_text(text)
    (tmp_path / "ur5.toml").write_text((DATA / "ur5_flexible.toml").read_text().replace(
        "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf", "ur5.urdf"))
    page = tmp_path / "m.html"
    assert maneuver(["modeshape", str(tmp_path / "ur5.toml"), "--mode", "1", "--html",
                     str(page)]) == 0
    notes = [ln for ln in capsys.readouterr().out.splitlines()
             if ln.startswith("note: tree.urdf: mesh ")]
    assert len(notes) == 7 and page.stat().st_size > 800_000
