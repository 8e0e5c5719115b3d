"""A scenario's kinematic tree from a URDF file.

The tree (links, revolute and fixed joints, their placements, axes and limits) is read with
Pinocchio's URDF parser; link inertias are read from the URDF's ``<inertial>`` elements, because
Pinocchio merges the inertias of fixed-jointed links into their parent joint. The result is the
same plain data a TOML tree gives (:class:`~modal_db.scenario.JointSpec`, body specs), so
everything downstream treats both alike.

In the scenario, ``[bodies.<link>]`` tables declare which links are flexible beams (with their
section; the URDF inertia of such a link is replaced by the beam's own distributed mass), and
``[joints.<joint>]`` tables may set ``angle_deg`` and ``stiffness``. Every other link is a rigid
body with its URDF inertia.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from .fields import Reader
from .frames import BASE, rpy_matrix
from .specs import JointSpec, RigidSpec

#: The URDF joint types the tree can hold (a scenario's joints are revolute or fixed).
SUPPORTED_JOINTS = ("revolute", "fixed")


def _floats(text: str | None, default: str, n: int = 3) -> tuple[float, ...] | None:
    """n finite numbers from a URDF attribute (None if it is not that)."""
    try:
        v = tuple(float(x) for x in (default if text is None else text).split())
    except ValueError:
        return None
    return v if len(v) == n and all(np.isfinite(v)) else None


def _check_joints(root, rd: Reader) -> None:
    """What Pinocchio's URDF parser would reject with C++ messages on stderr, or accept into
    something we cannot hold, refused first in one line naming the joint and attribute."""
    links = {link.get("name") for link in root.iter("link")}
    for joint in root.iter("joint"):
        name = joint.get("name")
        where = f"tree.urdf (joint {name!r})"
        kind = joint.get("type")
        if kind not in SUPPORTED_JOINTS:
            raise rd.fail(f"{where} type", "a revolute or fixed joint (continuous, prismatic, "
                          "planar and floating joints are not supported)", kind)
        for tag in ("parent", "child"):
            el = joint.find(tag)
            if el is None or el.get("link") not in links:
                raise rd.fail(f"{where} {tag}", "the name of a link of the URDF",
                              None if el is None else el.get("link"))
        org = joint.find("origin")
        for attr in ("xyz", "rpy"):
            if _floats(None if org is None else org.get(attr), "0 0 0") is None:
                raise rd.fail(f"{where} origin {attr}", "three finite numbers",
                              org.get(attr))
        if kind != "revolute":
            continue
        ax = joint.find("axis")
        a = _floats(None if ax is None else ax.get("xyz"), "1 0 0")
        if a is None or not any(a):
            raise rd.fail(f"{where} axis xyz", "three finite numbers, not all zero",
                          None if ax is None else ax.get("xyz"))
        lim = joint.find("limit")
        lo = _floats(None if lim is None else lim.get("lower"), "0", 1)
        hi = _floats(None if lim is None else lim.get("upper"), "0", 1)
        if lim is None or lo is None or hi is None or lo[0] > hi[0]:
            raise rd.fail(f"{where} limit", "lower <= upper, finite (rad)",
                          None if lim is None else [lim.get("lower"), lim.get("upper")])


def _check_inertia(name: str, m: float, Ic: np.ndarray, rd: Reader) -> None:
    """A link's mass finite and >= 0, its inertia finite and positive semi-definite."""
    where = f"tree.urdf (link {name!r})"
    if not (np.isfinite(m) and m >= 0.0):
        raise rd.fail(f"{where} inertial mass", "a finite mass >= 0 (kg)", m)
    if not np.all(np.isfinite(Ic)):
        raise rd.fail(f"{where} inertial inertia", "finite ixx..izz (kg m^2)",
                      [float(x) for x in np.diag(Ic)])
    ev = np.linalg.eigvalsh(Ic)
    if ev[0] < -1e-12 * max(abs(ev[-1]), 1e-300):
        raise rd.fail(f"{where} inertial inertia", "a positive semi-definite inertia "
                      "(principal moments >= 0)", [float(x) for x in ev])


def _quiet_parse(build, path: Path):
    """Run Pinocchio's URDF parser with the process's stderr (file descriptor 2) captured:
    its C++ side (urdfdom) prints errors there that no Python handler sees. Returns the
    result and the captured text (for a failure's message; dropped otherwise)."""
    import os
    import tempfile

    with tempfile.TemporaryFile() as tmp:
        saved = os.dup(2)
        os.dup2(tmp.fileno(), 2)
        try:
            result, error = build(str(path)), None
        except (RuntimeError, ValueError) as exc:
            result, error = None, exc
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        captured = tmp.read().decode(errors="replace")
    return result, error, captured


def _link_inertias(path: Path, rd: Reader) -> dict[str, tuple[float, tuple, tuple]]:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise rd.fail("tree.urdf", f"a well-formed URDF file ({path}: {exc})") from None
    _check_joints(root, rd)
    out = {}
    for link in root.iter("link"):
        name = link.get("name")
        inertial = link.find("inertial")
        if inertial is None:
            out[name] = (0.0, (0.0, 0.0, 0.0), ((0.0,) * 3,) * 3)
            continue
        try:
            m = float(inertial.find("mass").get("value"))
            org = inertial.find("origin")
            xyz = tuple(float(v) for v in (org.get("xyz", "0 0 0") if org is not None
                                           else "0 0 0").split())
            rpy = tuple(float(v) for v in (org.get("rpy", "0 0 0") if org is not None
                                           else "0 0 0").split())
            it = inertial.find("inertia")
            g = {k: float(it.get(k, 0.0)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
        except (AttributeError, TypeError, ValueError):
            raise rd.fail("tree.urdf", f"link {name!r} of {path} with a valid <inertial> "
                          "(mass value, origin xyz, inertia ixx..izz)") from None
        Ic = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                       [g["ixz"], g["iyz"], g["izz"]]])
        if len(xyz) != 3 or len(rpy) != 3 or not np.all(np.isfinite(xyz + rpy)):
            raise rd.fail(f"tree.urdf (link {name!r}) inertial origin", "three finite "
                          "numbers each in xyz and rpy", [list(xyz), list(rpy)])
        _check_inertia(name, m, Ic, rd)
        R = rpy_matrix(rpy)
        Ic = R @ Ic @ R.T
        out[name] = (m, xyz, tuple(tuple(r) for r in Ic))
    return out


def _axis(jm, name: str, rd: Reader) -> tuple[float, float, float]:
    short = jm.shortname()
    fixed_axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
                  "JointModelRZ": (0.0, 0.0, 1.0)}
    if short in fixed_axes:
        return fixed_axes[short]
    if short == "JointModelRevoluteUnaligned":
        a = np.array(jm.extract().axis, dtype=float)
        return tuple(a / np.linalg.norm(a))
    raise rd.fail(f"tree.urdf (joint {name!r})", "revolute or fixed joints only (continuous, "
                  "prismatic and floating joints are not supported)", short)


def _check_link_names(path: Path, links: Mapping, bodies_t: Mapping, rd: Reader) -> None:
    """No URDF link takes the base's name, and every ``[bodies.<name>]`` names a link."""
    if BASE in links:
        raise rd.fail("tree.urdf", f"no link named {BASE!r} (the name is reserved for the "
                      "scenario's base)", str(path))
    for name in bodies_t:
        if name not in links:
            raise rd.fail(f"bodies.{name}", "the name of a link of the URDF: "
                          + ", ".join(links), name)


def _check_joint_tables(frames: list, joints_t: Mapping, rd: Reader) -> None:
    """Every ``[joints.<name>]`` is a table naming a joint of the URDF (``frames``: the
    Pinocchio model's frames)."""
    import pinocchio as pin

    joint_names = [f.name for f in frames if f.type in (pin.FrameType.JOINT,
                                                        pin.FrameType.FIXED_JOINT)][1:]
    for name, t in joints_t.items():
        if not isinstance(t, Mapping):
            raise rd.fail(f"joints.{name}", "a table (angle_deg, stiffness)", t)
        if name not in joint_names:
            raise rd.fail(f"joints.{name}", "the name of a joint of the URDF: "
                          + ", ".join(joint_names), name)


def _relative(frames: list, parent_link: int, placement) -> tuple[tuple, tuple]:
    """``placement`` (a Pinocchio SE3 in the model's frame) in frame ``parent_link``: its
    translation (3,) m and roll-pitch-yaw (3,) rad."""
    import pinocchio as pin

    X = frames[parent_link].placement.inverse() * placement
    return (tuple(X.translation), tuple(pin.rpy.matrixToRpy(X.rotation)))


def _revolute_joint(model, frames: list, i: int, child_of: dict, t: Mapping,
                    rd: Reader) -> JointSpec:
    """The spec of the revolute joint of frame i of the Pinocchio model, with its scenario
    table t (angle, checked against the URDF limits, and stiffness)."""
    f = frames[i]
    parent_link = f.parentFrame
    p = f"joints.{f.name}"
    jid = f.parentJoint
    at, rpy = _relative(frames, parent_link, model.jointPlacements[jid])
    rd.known(t, p, ("angle_deg", "stiffness"))
    jm = model.joints[jid]
    lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
    angle = np.radians(rd.number(t, "angle_deg", p, default=0.0, unit="deg"))
    if not lo - 1e-12 <= angle <= hi + 1e-12:
        raise rd.fail(f"{p}.angle_deg", f"an angle within the URDF limits "
                      f"[{np.degrees(lo):g}, {np.degrees(hi):g}] deg",
                      float(np.degrees(angle)))
    return JointSpec(
        f.name, "revolute", frames[parent_link].name, child_of[i], at, rpy,
        _axis(jm, f.name, rd), float(angle),
        rd.number(t, "stiffness", p, positive=True, unit="N m/rad")
        if "stiffness" in t else None, (float(lo), float(hi)))


def _tree_joints(model, frames: list, links: Mapping, joints_t: Mapping,
                 rd: Reader) -> list[JointSpec]:
    """The specs of the URDF's joints in frame order, after a fixed mount to the base for
    each root link (``links``: link name -> frame index)."""
    import pinocchio as pin

    child_of: dict[int, str] = {}  # joint-ish frame id -> child link name
    for name, i in links.items():
        child_of[frames[i].parentFrame] = name
    joints = []
    for i, f in enumerate(frames):
        if i == 0 or f.type not in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT):
            continue
        parent_link = f.parentFrame
        if frames[parent_link].type != pin.FrameType.BODY:
            raise rd.fail("tree.urdf", f"joint {f.name!r} with a link as parent")
        t = joints_t.get(f.name, {})
        p = f"joints.{f.name}"
        if f.type == pin.FrameType.JOINT:
            joints.append(_revolute_joint(model, frames, i, child_of, t, rd))
        else:
            if t:
                raise rd.fail(f"{p}.{next(iter(t))}", "no field: a fixed URDF joint has no "
                              "angle or stiffness", next(iter(t)))
            at, rpy = _relative(frames, parent_link, f.placement)
            joints.append(JointSpec(f.name, "fixed", frames[parent_link].name, child_of[i], at,
                                    rpy, (0.0, 0.0, 1.0), 0.0, None, (-np.pi, np.pi)))
    root = [n for n, i in links.items() if frames[i].parentFrame == 0]
    for r in root:
        at, rpy = _relative(frames, 0, frames[links[r]].placement)
        joints.insert(0, JointSpec(f"{r}_mount", "fixed", BASE, r, at, rpy, (0.0, 0.0, 1.0),
                                   0.0, None, (-np.pi, np.pi)))
    return joints


def _tree_bodies(links: Mapping, bodies_t: Mapping, inertias: Mapping, rd: Reader,
                 read_beam: Callable) -> tuple:
    """The body specs, in link order: a beam for each link with a ``[bodies.<link>]`` table,
    else a rigid body with the link's URDF inertia (``inertias`` as :func:`_link_inertias`)."""
    bodies = []
    for name in links:
        if name in bodies_t:
            t = bodies_t[name]
            if not isinstance(t, Mapping):
                raise rd.fail(f"bodies.{name}", "a table", t)
            if t.get("type", "beam") != "beam":
                raise rd.fail(f"bodies.{name}.type", "'beam' (other links are rigid bodies "
                              "with their URDF inertia)", t.get("type"))
            bodies.append(read_beam(rd, name, t, f"bodies.{name}"))
        else:
            m, com, Ic = inertias.get(name, (0.0, (0.0, 0.0, 0.0), ((0.0,) * 3,) * 3))
            bodies.append(RigidSpec(name, m, com, Ic, {}))
    return tuple(bodies)


def tree_from_urdf(path: Path, bodies_t: Mapping, joints_t: Mapping, rd: Reader,
                   read_beam: Callable):
    """Body and joint specs of the tree in ``path``; see the module docstring.

    ``read_beam(rd, name, table, field_path)`` is the scenario reader's beam parser
    (:func:`modal_db.scenario.read_beam`), passed in so that a flexible link is read exactly
    as a TOML beam is, without this module importing the scenario reader.
    """
    import pinocchio as pin

    if not path.is_file():
        raise rd.fail("tree.urdf", "an existing URDF file", str(path))
    inertias = _link_inertias(path, rd)
    model, exc, said = _quiet_parse(pin.buildModelFromUrdf, path)
    if model is None:
        first = (said.strip().splitlines() or [str(exc)])[0].removeprefix("Error:").strip()
        raise rd.fail("tree.urdf", f"a URDF file Pinocchio can parse ({first})",
                      str(path)) from None
    frames = list(model.frames)
    links = {f.name: i for i, f in enumerate(frames) if f.type == pin.FrameType.BODY}
    _check_link_names(path, links, bodies_t, rd)
    _check_joint_tables(frames, joints_t, rd)
    joints = _tree_joints(model, frames, links, joints_t, rd)
    return _tree_bodies(links, bodies_t, inertias, rd, read_beam), tuple(joints)
