"""The rigid motion of a slew: velocities and accelerations of every FE DOF, and joint torques.

For each body, Pinocchio gives the classical acceleration a_O, the angular velocity omega and
the angular acceleration alpha of its frame (LOCAL_WORLD_ALIGNED). A point P of the rigid body
at r = P - O then has (e.g. Shabana, Dynamics of Multibody Systems, Sec. 2.7)

    v_P = v_O + omega x r,        a_P = a_O + alpha x r + omega x (omega x r),

and a node's rotational DOFs take the body's omega and alpha. On the reduced DOFs this is the
field a_r = J(q) q'' + h(q, q') with J the motion field of unit joint rates
(:func:`modal_db.reduced.node_jacobian`); the modal forcing
of the slew is -Phi^T M a_r. The torques of the rigid slew come from ``pinocchio.rnea`` with
the bodies' inertias; the elastic reaction adds J^T M u''_elastic (virtual work of the elastic
inertial forces on each joint's motion field).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from modal_db.assembly import Assembly
from modal_db.kinematics import joint_motions as _joint_motions
from modal_db.kinematics import pin_configuration
from modal_db.structure import Structure


def _pin_rates(tree, x: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    out = np.zeros(tree.model.nv)
    out[tree.v_index] = x
    if base is not None:
        out[:6] = base
    return out


def _pin_q(tree, q: np.ndarray, base_q: np.ndarray | None) -> np.ndarray:
    qp = pin_configuration(tree, q)
    if base_q is not None:
        qp[:7] = base_q
    return qp


def _pin_many(tree, q: np.ndarray, v: np.ndarray, a: np.ndarray, base: tuple | None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pinocchio's q, v, a (nt, nq_pin), (nt, nv) of a slew at once, as :func:`_pin_q` and
    :func:`_pin_rates` give them one instant at a time (the loops then call Pinocchio
    alone)."""
    nt = len(q)
    qp = np.tile(pin.neutral(tree.model), (nt, 1))
    qp[:, tree.q_index] = q
    vp = np.zeros((nt, tree.model.nv))
    ap = np.zeros((nt, tree.model.nv))
    vp[:, tree.v_index] = v
    ap[:, tree.v_index] = a
    if base is not None:
        qp[:, :7] = base[0]
        vp[:, :6] = base[1]
        ap[:, :6] = base[2]
    return qp, vp, ap


def _read_joints(model, data, qp, vp, ap, jids):
    """As :func:`_joint_motions`, Pinocchio's forward kinematics one instant at a time, for
    the joints ``jids`` (any joint type)."""
    nt, J = len(qp), len(jids)
    Rj = np.zeros((nt, J, 3, 3))
    x = np.zeros((5, nt, J, 3))
    for i in range(nt):
        pin.forwardKinematics(model, data, qp[i], vp[i], ap[i])
        for k, jid in enumerate(jids):
            oMi, vi, ai = data.oMi[jid], data.v[jid], data.a[jid]
            Rj[i, k] = oMi.rotation
            x[:, i, k] = oMi.translation, vi.linear, vi.angular, ai.linear, ai.angular
    return Rj, x


@dataclass(frozen=True)
class RigidMotion:
    """Rigid-motion field of one instant on the reduced DOFs, base frame.

    ``velocity`` (n,): m/s and rad/s; ``acceleration`` (n,): m/s^2 and rad/s^2; the same on
    every full nodal DOF in ``velocity_full``, ``acceleration_full`` (6 N,) (a joint's motion
    turns a child's root nodes relative to the parent node they follow, so the full field is
    not in the range of T: inertial forces must use ``T^T M_full a_full``); ``omega``:
    body -> angular velocity (3,), rad/s; ``alpha``: body -> angular acceleration (3,)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    velocity_full: np.ndarray
    acceleration_full: np.ndarray
    omega: dict
    alpha: dict


@dataclass(frozen=True)
class BodyMotion:
    """Every body frame's motion at one instant, base-frame axes, scenario body order.

    ``rotation`` (B, 3, 3): the body axes; ``origin`` (B, 3) m; ``velocity``,
    ``acceleration`` (B, 3): the origin's velocity (m/s) and classical acceleration (m/s^2);
    ``omega``, ``alpha`` (B, 3): angular velocity (rad/s) and acceleration (rad/s^2)."""

    rotation: np.ndarray
    origin: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray


def body_motion(structure: Structure, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                base: tuple | None = None) -> BodyMotion:
    """One forward-kinematics pass of Pinocchio for the bodies' frames (LOCAL_WORLD_ALIGNED),
    expressed in the FE base frame: ``R_base^T (.)``, positions relative to the base origin
    (identity for a clamped base). ``base`` as in :func:`rigid_motion`."""
    b = None if base is None else tuple(np.asarray(x)[None] for x in base)
    many = body_motions(structure, np.asarray(q)[None], np.asarray(v)[None],
                        np.asarray(a)[None], b)
    return BodyMotion(*(x[0] for x in (many.rotation, many.origin, many.velocity,
                                       many.acceleration, many.omega, many.alpha)))


def body_motions(structure: Structure, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                 base: tuple | None = None) -> BodyMotion:
    """:func:`body_motion` along a slew, q, v, a (nt, nq) (``base`` as in
    :func:`rigid_torques_many`): a :class:`BodyMotion` whose arrays have a leading (nt,)
    axis. One forward-kinematics pass per instant reads the joints' placements and motions
    (local: velocity v_O, omega, spatial acceleration a_s, alpha); a frame fixed at p in its
    joint then moves with the classical acceleration a_O + alpha x p + omega x (omega x p),
    a_O = a_s + omega x v_O (Featherstone, Rigid Body Dynamics Algorithms, Sec. 2.11), for
    all instants at once."""
    tree = structure.tree
    model = tree.model
    data = model.createData()
    fids = [tree.base_frame, *tree.body_frame.values()]
    parent = [int(model.frames[f].parentJoint) for f in fids]
    jids = sorted(set(parent))
    qp, vp, ap = _pin_many(tree, q, v, a, base)
    # origin, v_O, omega, a_s, alpha; joint axes but the first
    fk = _joint_motions(model, qp, vp, ap)
    if fk is not None:
        Rj, x = fk[0][:, jids], fk[1][:, :, jids]
    else:
        Rj, x = _read_joints(model, data, qp, vp, ap, jids)
    k = [jids.index(j) for j in parent]
    Rf = np.array([model.frames[f].placement.rotation for f in fids])
    pf = np.array([model.frames[f].placement.translation for f in fids])
    o, vO, w, a_s, al = x[:, :, k]
    R = Rj[:, k]
    aO = a_s + np.cross(w, vO)
    vel = vO + np.cross(w, pf)
    acc = aO + np.cross(al, pf) + np.cross(w, np.cross(w, pf))

    def world(u):
        return np.einsum("tfij,tfj->tfi", R, u)
    rot = np.einsum("tfij,fjk->tfik", R, Rf)
    org = o + world(np.broadcast_to(pf, o.shape))
    # In the FE base frame: R_base^T (.) for every body vector, positions from its origin.
    Rb = rot[:, 0]

    def base_axes(u):
        return np.einsum("tji,tfj->tfi", Rb, u)[:, 1:]
    return BodyMotion(np.einsum("tji,tfjk->tfik", Rb, rot)[:, 1:],
                      base_axes(org - org[:, :1]), base_axes(world(vel)),
                      base_axes(world(acc)), base_axes(world(w)), base_axes(world(al)))


def rigid_motion(structure: Structure, asm: Assembly, q: np.ndarray, v: np.ndarray,
                 a: np.ndarray, base: tuple | None = None) -> RigidMotion:
    """Velocities and accelerations of every reduced DOF for joint angles, rates and
    accelerations q, v, a (rad, rad/s, rad/s^2); ``asm`` must be assembled at q.

    ``base``: for a free base, its (configuration (7,), twist (6,), acceleration (6,)) in
    Pinocchio's free-flyer convention (:mod:`maneuver.base`). Everything is then returned in
    the axes of the moving base frame of the FE model (``Tree.base_frame``), in which the
    assembly is written; quasistatically, the elastic field is carried by that frame."""
    bm = body_motion(structure, q, v, a, base)
    n_nodes = structure.n_nodes
    vel = np.zeros((n_nodes, 6))
    acc = np.zeros((n_nodes, 6))
    omegas, alphas = {}, {}
    for k, body in enumerate(structure.tree.body_frame):
        w, al = bm.omega[k], bm.alpha[k]
        off = structure.node_offset[body]
        n = structure.meshes[body].n_nodes
        r = asm.positions[off:off + n] - bm.origin[k]
        vel[off:off + n, :3] = bm.velocity[k] + np.cross(w, r)
        vel[off:off + n, 3:] = w
        acc[off:off + n, :3] = (bm.acceleration[k] + np.cross(al, r)
                                + np.cross(w, np.cross(w, r)))
        acc[off:off + n, 3:] = al
        omegas[body], alphas[body] = w, al
    rows = asm.master_rows
    node = rows >= 0
    vr, ar = np.zeros(asm.n), np.zeros(asm.n)
    vr[node] = vel.reshape(-1)[rows[node]]
    ar[node] = acc.reshape(-1)[rows[node]]
    return RigidMotion(vr, ar, vel.reshape(-1), acc.reshape(-1), omegas, alphas)


def rigid_torques(structure: Structure, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                  base: tuple | None = None) -> np.ndarray:
    """Joint torques of the rigid slew, ``rnea``, shape (nq,), N m (free base: with the
    base's own motion, ``base`` as in :func:`rigid_motion`)."""
    b = None if base is None else tuple(np.asarray(x)[None] for x in base)
    return rigid_torques_many(structure, np.asarray(q)[None], np.asarray(v)[None],
                              np.asarray(a)[None], b)[0]


def rigid_torques_many(structure: Structure, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                       base: tuple | None = None) -> np.ndarray:
    """:func:`rigid_torques` along a slew: q, v, a (nt, nq), ``base`` (q (nt, 7), v (nt, 6),
    a (nt, 6)) or None; returns (nt, nq) N m. One Pinocchio workspace for all instants."""
    tree = structure.tree
    data = tree.model.createData()
    out = np.zeros((q.shape[0], len(tree.v_index)))
    qp, vp, ap = _pin_many(tree, q, v, a, base)
    for i in range(q.shape[0]):
        out[i] = pin.rnea(tree.model, data, qp[i], vp[i], ap[i])[tree.v_index]
    return out


def base_frame_motion(structure: Structure, q: np.ndarray, base: tuple
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The classical acceleration of the FE base frame's origin and its angular acceleration,
    in its own axes (6,), m/s^2 and rad/s^2: what the database's ``base_influence``
    multiplies; and the frame's angular velocity in its own axes (3,), rad/s: what
    ``base_rate_influence`` and the complete model's maps of a free base multiply."""
    tree = structure.tree
    model = tree.model
    data = model.createData()
    bq, bv, ba = base
    pin.forwardKinematics(model, data, _pin_q(tree, q, bq), _pin_rates(tree, np.zeros_like(q),
                                                                         bv),
                          _pin_rates(tree, np.zeros_like(q), ba))
    acc = pin.getFrameClassicalAcceleration(model, data, tree.base_frame, pin.LOCAL)
    vel = pin.getFrameVelocity(model, data, tree.base_frame, pin.LOCAL)
    return np.concatenate([acc.linear, acc.angular]), np.array(vel.angular)
