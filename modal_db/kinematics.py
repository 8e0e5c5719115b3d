"""The kinematic tree as a ``pinocchio.Model``, and where it puts bodies and FE nodes.

Pinocchio's sharp edges are wrapped here and nowhere else (see LIBRARY-NOTES.md): frames are
added by hand for bodies and nodes, revolute axes are normalised, and every placement read back
is copied.

Mapping from the scenario:

* a ``revolute`` joint is one Pinocchio joint (``JointModelRevoluteUnaligned``, unit axis);
* a ``fixed`` joint is what Pinocchio's own URDF parser makes of one: its child body is merged
  into the parent's Pinocchio joint, with a ``FIXED_JOINT`` frame at the joint;
* a free base adds a ``JointModelFreeFlyer`` root; a clamped base attaches roots to the universe;
* every body has a ``BODY`` frame at its frame origin, every FE node an ``OP_FRAME`` named
  ``"<body>/node<i>"``, every named point an ``OP_FRAME`` named after the point.

The configuration vector of the scenario, q (rad), holds the revolute joints' angles in the
order of ``Scenario.movable`` (topological); :func:`pin_configuration` embeds it in
Pinocchio's configuration.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import ScenarioError
from .frames import BASE, rpy_matrix
from .scenario import Scenario


@dataclass(frozen=True)
class Tree:
    """A scenario's kinematic tree.

    Attributes
    ----------
    model : pinocchio.Model
    body_frame : mapping body -> frame id of its ``BODY`` frame
    node_frames : mapping body -> int array of the frame ids of its FE nodes
    point_frames : mapping point -> frame id
    q_index : int array, shape (nq,)
        Where each scenario joint angle sits in Pinocchio's configuration vector.
    v_index : int array, shape (nq,)
        Where each joint rate sits in Pinocchio's velocity vector.
    free : bool
        The root is a free flyer (nq_pin = 7 + nq).
    base_frame : int
        Free base: an ``OP_FRAME`` on the free flyer that coincides with the base frame of the
        FE model (the world frame at the neutral configuration), so that the moving base's
        pose, velocity and acceleration are read in the axes the FE model uses; 0 (the
        universe) for a clamped base.
    node_positions : mapping body -> (n, 3) m
        The FE nodes in the body frame (what the node frames were placed at).
    inertias : mapping body -> (mass kg, centre of mass (3,) m, inertia about it (3, 3))
        What the bodies' Pinocchio inertias were made of (body frame), kept so that the
        joint reactions need not project each body's FE mass again.
    """

    model: pin.Model
    body_frame: Mapping[str, int]
    node_frames: Mapping[str, np.ndarray]
    point_frames: Mapping[str, int]
    q_index: np.ndarray
    v_index: np.ndarray
    free: bool
    base_frame: int = 0
    node_positions: Mapping[str, np.ndarray] | None = None
    inertias: Mapping[str, tuple] | None = None


def build_tree(scen: Scenario, node_positions: Mapping[str, np.ndarray],
               inertias: Mapping[str, tuple[float, np.ndarray, np.ndarray]]) -> Tree:
    """Build the Pinocchio model of a scenario.

    Parameters
    ----------
    node_positions
        Body -> FE node positions in the body frame, shape (n, 3), m.
    inertias
        Body -> (mass kg, centre of mass (3,) m in the body frame, inertia about the centre of
        mass (3, 3) kg m^2), appended to the body's Pinocchio joint.
    """
    model = pin.Model()
    model.name = scen.name
    # No gravity: Pinocchio's default (0, 0, -9.81) would put the weight into the rigid joint
    # torques (rnea) that the elastic model, which has no weight load, does not carry; a slew
    # here is in space or on a supporting plane (docs/model.md).
    model.gravity = pin.Motion.Zero()
    # body -> (pinocchio joint, placement of the body frame in that joint's frame, frame id)
    where: dict[str, tuple[int, pin.SE3, int]] = {BASE: (0, pin.SE3.Identity(), 0)}
    q_index, v_index = {}, {}
    free = scen.base == "free"
    base_frame = 0
    for j in scen.joints:  # topological order
        pj, pplace, pframe = where[j.parent]
        local = pin.SE3(rpy_matrix(j.rpy), np.array(j.at, dtype=float))
        placement = pplace * local
        if j.type == "revolute" or (free and j.parent == BASE):
            if j.type == "revolute":
                axis = np.array(j.axis, dtype=float)
                jm = pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis))
            else:
                jm = pin.JointModelFreeFlyer()
            jid = model.addJoint(pj, jm, placement, j.name)
            jframe = model.addJointFrame(jid, pframe)
            if j.type != "revolute":
                base_frame = model.addFrame(pin.Frame("fe_base", jid, jframe,
                                                      placement.inverse(),
                                                      pin.FrameType.OP_FRAME))
            if j.type == "revolute":
                q_index[j.name] = model.joints[jid].idx_q
                v_index[j.name] = model.joints[jid].idx_v
            body_place = pin.SE3.Identity()
        else:
            jid = pj
            jframe = model.addFrame(pin.Frame(j.name, pj, pframe, placement,
                                              pin.FrameType.FIXED_JOINT))
            body_place = placement
        m, c, Ic = inertias[j.child]
        if m > 0:
            try:
                inertia = pin.Inertia(m, np.asarray(c, float), np.asarray(Ic, float))
                model.appendBodyToJoint(jid, inertia, body_place)
            except RuntimeError as exc:  # e.g. "The 3d inertia should be positive."
                raise ScenarioError(scen.path, f"bodies.{j.child}",
                                    "a body whose mass and inertia Pinocchio accepts (positive "
                                    f"and finite; {str(exc).strip().rstrip('.')})",
                                    [m, list(c)]) from None
        bframe = model.addBodyFrame(j.child, jid, body_place, jframe)
        where[j.child] = (jid, body_place, bframe)

    node_frames = {}
    for body, nodes in node_positions.items():
        jid, place, bframe = where[body]
        ids = [model.addFrame(pin.Frame(f"{body}/node{i}", jid, bframe,
                                        place * pin.SE3(np.eye(3), np.asarray(x, float)),
                                        pin.FrameType.OP_FRAME))
               for i, x in enumerate(nodes)]
        node_frames[body] = np.array(ids, dtype=int)
    point_frames = {}
    for p in scen.points:
        jid, place, bframe = where[p.body]
        point_frames[p.name] = model.addFrame(pin.Frame(
            p.name, jid, bframe, place * pin.SE3(np.eye(3), np.array(p.at, float)),
            pin.FrameType.OP_FRAME))
    names = [j.name for j in scen.movable]
    return Tree(model, {b: where[b][2] for b in scen.body_names}, node_frames, point_frames,
                np.array([q_index[n] for n in names], dtype=int),
                np.array([v_index[n] for n in names], dtype=int), free, base_frame,
                {b: np.asarray(x, float) for b, x in node_positions.items()},
                dict(inertias))


def pin_configuration(tree: Tree, q: np.ndarray) -> np.ndarray:
    """Pinocchio configuration for scenario angles q (rad), free flyer (if any) at rest."""
    qp = pin.neutral(tree.model)
    qp[tree.q_index] = np.asarray(q, dtype=float)
    return qp


@dataclass(frozen=True)
class Placement:
    """World (base-frame) placement of every body and FE node at one configuration.

    Attributes
    ----------
    rotation : mapping body -> (3, 3)
        Columns are the body axes in the base frame.
    origin : mapping body -> (3,) m
    nodes : mapping body -> (n, 3) m
    """

    rotation: Mapping[str, np.ndarray]
    origin: Mapping[str, np.ndarray]
    nodes: Mapping[str, np.ndarray]


def place(tree: Tree, q: np.ndarray) -> Placement:
    """Forward kinematics: bodies and nodes in the base frame at scenario angles q (rad)."""
    data = tree.model.createData()
    pin.forwardKinematics(tree.model, data, pin_configuration(tree, q))
    rot, org, nodes = {}, {}, {}
    for body, fid in tree.body_frame.items():
        oMf = pin.updateFramePlacement(tree.model, data, fid)
        rot[body] = oMf.rotation.copy()  # live views: copy (LIBRARY-NOTES)
        org[body] = oMf.translation.copy()
    # A node is fixed in its body frame: x = o_b + R_b x_body, one product per body instead
    # of a frame placement per node (same point, round-off apart).
    for body, xb in tree.node_positions.items():
        nodes[body] = org[body] + xb @ rot[body].T
    return Placement(rot, org, nodes)


def frame_position(tree: Tree, q: np.ndarray, frame: int) -> np.ndarray:
    """Base-frame position of a frame at angles q, m."""
    return frame_positions(tree, np.asarray(q, float).reshape(1, -1), [frame])[0, 0]


_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
         "JointModelRZ": (0.0, 0.0, 1.0)}


def joint_motions(model, qp: np.ndarray, vp: np.ndarray, ap: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """Pinocchio's forward kinematics (``oMi``, local ``v`` and ``a`` of every joint) for all
    instants at once, in numpy: (nt, J, 3, 3) rotations and (5, nt, J, 3) origin, v_O, omega,
    a_s, alpha, or None for a joint other than revolute or a free flyer. Per joint, parent
    first (Featherstone, Rigid Body Dynamics Algorithms, Sec. 4.1.1 and 5.3, in Pinocchio's
    conventions): ^oM_i = ^oM_l ^lM_i, ^lM_i = placement M_J(q);
    v_i = ^lM_i^-1 v_l + S qd, a_i = ^lM_i^-1 a_l + S qdd + v_i x S qd (revolute: S = [0; s],
    c = 0; free flyer: S = 1). Reading them from Pinocchio one instant at a time costs
    ~20 us a joint, 40x its forward kinematics."""
    nt, J = len(qp), model.njoints
    R = np.zeros((nt, J, 3, 3))
    R[:, 0] = np.eye(3)
    x = np.zeros((5, nt, J, 3))
    for i in range(1, J):
        jm = model.joints[i]
        name = jm.shortname()
        iq, iv = jm.idx_q, jm.idx_v
        if name == "JointModelFreeFlyer":
            pj = qp[:, iq:iq + 3]
            qx, qy, qz, qw = qp[:, iq + 3:iq + 7].T
            Rj = np.stack([1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw),
                           2 * (qx * qz + qy * qw), 2 * (qx * qy + qz * qw),
                           1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
                           2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw),
                           1 - 2 * (qx * qx + qy * qy)], axis=1).reshape(nt, 3, 3)
            vJ, aJ = vp[:, iv:iv + 6], ap[:, iv:iv + 6]
        elif name in _AXES or name == "JointModelRevoluteUnaligned":
            ax = np.array(_AXES[name] if name in _AXES else jm.extract().axis, float)
            th = qp[:, iq]
            K = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
            Rj = (np.eye(3) + np.sin(th)[:, None, None] * K
                  + (1 - np.cos(th))[:, None, None] * (K @ K))
            pj = np.zeros((nt, 3))
            vJ = np.concatenate([np.zeros((nt, 3)), vp[:, iv, None] * ax], axis=1)
            aJ = np.concatenate([np.zeros((nt, 3)), ap[:, iv, None] * ax], axis=1)
        else:
            return None
        pl = model.jointPlacements[i]
        Rl = pl.rotation @ Rj  # ^lM_i
        tl = pl.translation + pj @ pl.rotation.T
        lam = model.parents[i]
        R[:, i] = R[:, lam] @ Rl
        x[0, :, i] = x[0, :, lam] + np.einsum("tij,tj->ti", R[:, lam], tl)
        lv, wv = _act_inv(Rl, tl, x[1, :, lam], x[2, :, lam])
        x[1, :, i], x[2, :, i] = lv + vJ[:, :3], wv + vJ[:, 3:]
        la, wa = _act_inv(Rl, tl, x[3, :, lam], x[4, :, lam])
        v_i, w_i = x[1, :, i], x[2, :, i]
        x[3, :, i] = la + aJ[:, :3] + np.cross(w_i, vJ[:, :3]) + np.cross(v_i, vJ[:, 3:])
        x[4, :, i] = wa + aJ[:, 3:] + np.cross(w_i, vJ[:, 3:])
    return R, x


def _act_inv(R: np.ndarray, p: np.ndarray, lin: np.ndarray, ang: np.ndarray):
    """M^-1 applied to motions (nt, 3) and (nt, 3), M = (R (nt, 3, 3), p (nt, 3)): R^T
    (v - p x w), R^T w (Featherstone, Sec. 2.8)."""
    return (np.einsum("tji,tj->ti", R, lin - np.cross(p, ang)),
            np.einsum("tji,tj->ti", R, ang))


def frame_positions(tree: Tree, q: np.ndarray, frames) -> np.ndarray:
    """Base-frame positions (n, len(frames), 3) m of frames at n configurations q (n, nq):
    one forward-kinematics pass per configuration, only the frames asked for."""
    return frame_placements(tree, q, frames)[0]


def frame_placements(tree: Tree, q: np.ndarray, frames) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame positions (n, f, 3) m and rotations (n, f, 3, 3) of f frames at n
    configurations q (n, nq): ^oM_f = ^oM_i M_f, the frame's placement M_f on its joint i,
    all configurations at once by :func:`joint_motions` (Pinocchio's updateFramePlacement
    one configuration at a time where a joint is of another type)."""
    model = tree.model
    q = np.asarray(q, float).reshape(len(q), -1)
    qp = np.tile(pin.neutral(model), (len(q), 1))
    qp[:, tree.q_index] = q
    zero = np.zeros((len(q), model.nv))
    fk = joint_motions(model, qp, zero, zero)
    if fk is not None:
        fr = [model.frames[int(f)] for f in frames]
        Ri = fk[0][:, [f.parentJoint for f in fr]]
        oi = fk[1][0][:, [f.parentJoint for f in fr]]
        Rf = np.array([f.placement.rotation for f in fr]).reshape(-1, 3, 3)
        tf = np.array([f.placement.translation for f in fr]).reshape(-1, 3)
        return oi + np.einsum("tfij,fj->tfi", Ri, tf), Ri @ Rf
    data = model.createData()
    qp = pin.neutral(model)
    pos = np.zeros((q.shape[0], len(frames), 3))
    rot = np.zeros((q.shape[0], len(frames), 3, 3))
    for i, qi in enumerate(q):
        qp[tree.q_index] = qi
        pin.forwardKinematics(model, data, qp)
        for j, f in enumerate(frames):
            placement = pin.updateFramePlacement(model, data, int(f))
            pos[i, j], rot[i, j] = placement.translation, placement.rotation
    return pos, rot
