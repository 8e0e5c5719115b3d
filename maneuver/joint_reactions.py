"""Joint reactions along a slew: all six components of the wrench each joint transmits.

The reaction of joint j is the wrench W_j = [F; C] (N, N m) that the parent exerts on the
child through the joint, C about the joint point o_j, in the joint frame: the child's body
frame (its origin is the joint point; its axes turn with the joint, and a revolute joint's
axis is the scenario's ``axis`` in them). Newton-Euler for the subtree S_j the joint carries
(the child and everything beyond it; Featherstone, Rigid Body Dynamics Algorithms, 2008,
Sec. 5.3: the RNEA's f_i, which Pinocchio's ``data.f`` holds for its own joints) gives

    F_j = sum_{b in S_j} dp_b/dt - F_ext,     C_j = sum_{b in S_j} dh_b/dt - C_ext,

momenta p, h (about o_j) and the loads acting on S_j. No gravity, as in the torques
(``modal_db.kinematics``). The displacement field is split as everywhere in the model, and so
is the wrench:

* rigid: each body's mass m, centre of mass c and inertia I about it, from its own FE mass
  (:func:`modal_db.bodies.rigid_inertia`, what the Pinocchio tree holds), moving with its
  frame (origin o_b, omega, alpha; classical acceleration a_O, Shabana, Dynamics of Multibody
  Systems, Sec. 2.7):

      F_b = m (a_O + alpha x c + omega x (omega x c)),
      C_b = I alpha + omega x (I omega) + (o_b + c - o_j) x F_b      (c, I in base axes);

* elastic: the inertial forces of the elastic accelerations of every node,
  f = M_full u'' (u'' = T Phi eta'', the run's modal accelerations on the database's node
  shapes), moved to o_j: W = G_j^T f with G_j the six unit rigid motions of S_j about o_j
  (:func:`modal_db.bodies.rigid_field`). With J_j = G_j s_j the joint's motion field (s_j
  its unit rate in the joint frame), s_j^T W is the torque's elastic part
  J_j^T M_full T Phi eta'' = L^T eta'': the torque is one component of this wrench;
* loads: minus each force or moment acting on S_j, moved to o_j.

Linear in the elastic field like the model: the moments use the rigid positions and the
joint frame is the rigid one. Without the node shapes (``[database] node_shapes = false``)
the elastic part of the five components off the axis is not known; the axis moment then
takes the torque's elastic part L^T eta'' alone (``elastic = "axis"``).

This module computes; the results layout is :mod:`maneuver.results`'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from modal_db.bodies import rigid_inertia
from modal_db.database import state_weights
from modal_db.frames import BASE

from .rigid import body_motions

#: How a run's reactions hold the elastic part (docs/results-format.md).
ELASTIC = {"complete": "rigid, elastic and loads",
           "axis": "rigid and loads; elastic part about the joint axis only (no node shapes)",
           "engine": "the engine's joint constraint forces"}


@dataclass(frozen=True)
class JointReactions:
    """Every joint's reaction along a run.

    wrench : joint -> (nt, 6), F_x, F_y, F_z (N) and C_x, C_y, C_z (N m, about the joint
        point), the parent's wrench on the child, joint frame
    elastic : one of :data:`ELASTIC`, what the wrench holds
    """

    wrench: dict
    elastic: str


def reaction_joints(scen) -> tuple[str, ...]:
    """The joints that transmit a reaction, scenario order: all but a free base's root."""
    return tuple(j.name for j in scen.joints if not (scen.base == "free" and j.parent == BASE))


def subtree(scen, joint: str) -> tuple[str, ...]:
    """The bodies a joint carries: its child and every body beyond it, scenario order."""
    child = next(j.child for j in scen.joints if j.name == joint)
    out = {child}
    for j in scen.joints:  # topological: a parent comes before its children
        if j.parent in out:
            out.add(j.child)
    return tuple(b for b in scen.body_names if b in out)


@dataclass(frozen=True)
class Frames:
    """The bodies' frames along a run, base frame, scenario body order: ``rotation``
    (nt, B, 3, 3), columns the body axes; ``origin`` (nt, B, 3) m."""

    rotation: np.ndarray
    origin: np.ndarray


def rigid_wrenches(structure, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                   base: tuple | None = None) -> tuple[np.ndarray, Frames]:
    """Each body's rigid inertial wrench [dp/dt; dh/dt about its own origin] (nt, B, 6),
    N and N m, base-frame axes (module docstring), and the bodies' frames.

    q, v, a : (nt, nq) rad, rad/s, rad/s^2; ``base``: a free base's (q (nt, 7), v (nt, 6),
    a (nt, 6)) (:class:`maneuver.base.BaseMotion`) or None."""
    names = structure.scenario.body_names
    kept = structure.tree.inertias or {}
    inert = [kept[b] if b in kept else rigid_inertia(structure.meshes[b]) for b in names]
    m = np.array([x[0] for x in inert])
    c = np.array([x[1] for x in inert]).reshape(-1, 3)
    Ic = np.array([x[2] for x in inert]).reshape(-1, 3, 3)
    bm = body_motions(structure, q, v, a, base)
    R, o, acc, w, al = bm.rotation, bm.origin, bm.acceleration, bm.omega, bm.alpha
    cw = np.einsum("tbij,bj->tbi", R, c)
    Iw = R @ Ic @ np.swapaxes(R, -1, -2)  # R I R^T (a three-operand einsum: 20x slower)
    F = m[:, None] * (acc + np.cross(al, cw) + np.cross(w, np.cross(w, cw)))
    C = (np.einsum("tbij,tbj->tbi", Iw, al) + np.cross(w, np.einsum("tbij,tbj->tbi", Iw, w))
         + np.cross(cw, F))
    W = np.concatenate([F, C], axis=2)
    return W, Frames(R, o)


def elastic_wrenches(structure, frames: Frames, u_dd: np.ndarray) -> np.ndarray:
    """Each body's wrench of the elastic inertial forces M_full u'' about its own origin
    (nt, B, 6), base-frame axes.

    u_dd : (nt, N, 6) every node's elastic acceleration, m/s^2 and rad/s^2, base frame.
    The mass in body axes, M_body = L^T M_full L, does not depend on q
    (:func:`modal_db.reduced.body_frame_shapes`): f = L M_body L^T u''."""
    names = structure.scenario.body_names
    nt = len(u_dd)
    ub = np.zeros_like(u_dd)
    for k, b in enumerate(names):
        sl = _nodes(structure, b)
        Rt = frames.rotation[:, k]
        ub[:, sl] = np.einsum("tji,tnsj->tnsi", Rt, u_dd[:, sl].reshape(nt, -1, 2, 3)
                              ).reshape(nt, -1, 6)
    f = (structure.model.M_body @ ub.reshape(nt, -1).T).T.reshape(nt, -1, 6)
    W = np.zeros((nt, len(names), 6))
    for k, b in enumerate(names):
        sl = _nodes(structure, b)
        x = structure.meshes[b].nodes  # body frame
        Fb = f[:, sl, :3].sum(axis=1)
        Cb = (np.cross(x[None], f[:, sl, :3]) + f[:, sl, 3:]).sum(axis=1)
        Rt = frames.rotation[:, k]
        W[:, k, :3] = np.einsum("tij,tj->ti", Rt, Fb)
        W[:, k, 3:] = np.einsum("tij,tj->ti", Rt, Cb)
    return W


@dataclass(frozen=True)
class ElasticMaps:
    """The elastic wrenches' maps of every database point, read on a run's instants.

    ``maps`` (P, B, B, 3, 3, 6, k): body b's wrench in its own axes per unit modal
    acceleration and unit entry R_c[j, i] of body c's rotation, point p's node shapes
    (:func:`elastic_maps`); ``corners``, ``weights`` (nt, C): each instant's grid points and
    interpolation weights; ``eta_dd`` (nt, k) the modal accelerations (1/s^2), the mass-
    orthonormal correction already applied."""

    maps: np.ndarray
    corners: np.ndarray
    weights: np.ndarray
    eta_dd: np.ndarray


def elastic_maps(structure, shapes: np.ndarray) -> np.ndarray:
    """:attr:`ElasticMaps.maps` from the database's node shapes (P, N, 6, k) (base frame).

    :func:`elastic_wrenches` is linear in u'' and in each body's rotation entries: with
    ub = R_c^T u on body c's nodes, ub_i = sum_j R_c[j, i] u_j, so body b's wrench in its
    axes is sum_{c, j, i} R_c[j, i] A_b M_body U^{c j i} eta'' with U^{c j i} the shapes'
    component j put in slot i on body c's nodes and A_b the sums of forces and moments
    about b's origin. The interpolation over q is linear in the shapes too, so the maps
    are taken once per database point (9 B^2 k columns of M_body products) and a run
    blends 6 x k blocks instead of every node's acceleration at every instant."""
    names = structure.scenario.body_names
    P, N, _, k = shapes.shape
    B = len(names)
    sl = [_nodes(structure, b) for b in names]
    # G_b (6 N, 6): the sums A_b as a matrix, W_b = G_b^T f (node n of b: F += f_t,
    # C += x_n x f_t + f_r); G_b^T M_body = (M_body^T G_b)^T, 6 columns a body
    G = np.zeros((B, N, 2, 3, 6))
    for b in range(B):
        x = structure.meshes[names[b]].nodes  # body frame
        G[b, sl[b], 0, :, :3] = np.eye(3)
        G[b, sl[b], 0, :, 3:] = -np.cross(x[:, :, None], np.eye(3)[None], axis=1)
        G[b, sl[b], 1, :, 3:] = np.eye(3)
    GM = np.asarray(structure.model.M_body.T @ G.transpose(1, 2, 3, 0, 4).reshape(6 * N, -1))
    GM = GM.reshape(N, 2, 3, B, 6)
    out = np.zeros((P, B, B, 3, 3, 6, k))
    for c in range(B):
        S = shapes[:, sl[c]].reshape(P, -1, 2, 3, k)  # (P, n, s, j, k)
        # out[p, b, c, j, i] = sum_{n, s} GM[n, s, i, b, :] S[p, n, s, j, :]
        g = GM[sl[c]].reshape(-1, 3 * B * 6)  # (n s, i b a)
        # one product per point: each small enough that OpenBLAS keeps to one thread (a
        # single (n s) x (P 3 k) product took 12 ms with two threads on a loaded 2-core
        # machine, 0.3 ms idle)
        y = g.T[None] @ S.reshape(P, len(g), 3 * k)  # (P, i b a, j k)
        out[:, :, c] = y.reshape(P, 3, B, 6, 3, k).transpose(0, 2, 4, 1, 3, 5)
    return out


def elastic_on_run(structure, db, shapes: np.ndarray, q: np.ndarray, eta_dd: np.ndarray,
                   orthonormal: bool = False, cubic: bool = False) -> ElasticMaps:
    """:class:`ElasticMaps` of a run: the points' maps and each instant's grid points and
    weights at q (nt, nq) rad, blended as :func:`modal_db.database.node_displacements`
    blends the node shapes (P, N, 6, k) (``orthonormal``: eta'' becomes S eta''; ``cubic``:
    the Hermite stencil); eta_dd (nt, k) 1/s^2."""
    corners, w, eta_dd = state_weights(db, q, eta_dd, orthonormal, cubic)
    return ElasticMaps(elastic_maps(structure, shapes), corners, w, eta_dd)


def elastic_wrenches_modal(frames: Frames, em: ElasticMaps) -> np.ndarray:
    """:func:`elastic_wrenches` from the modal accelerations and the points' maps (nt, B, 6),
    base-frame axes: the instants' weighted eta'' on their corners' maps (one sparse
    product for all), then each instant's rotations and the turn back to base axes."""
    P, B, _, _, _, _, k = em.maps.shape
    nt, C = em.weights.shape
    # X = sum_c w_c (eta'' on corner c's maps): a sparse (nt, P k) of the weighted eta''
    # times the stacked maps (P k, 9 B^2 6), one product for all instants and corners
    rows = np.repeat(np.arange(nt), C * k)
    cols = (em.corners[:, :, None] * k + np.arange(k)).ravel()
    vals = (em.weights[:, :, None] * em.eta_dd[:, None, :]).ravel()
    Y = sparse.csr_matrix((vals, (rows, cols)), shape=(nt, P * k))
    X = Y @ em.maps.reshape(P, -1, k).transpose(0, 2, 1).reshape(P * k, -1)
    # sum over (c, j, i) of R_c[j, i] X[b, c, j, i, :], one small product per instant
    Wb = (frames.rotation.reshape(nt, 1, 1, B * 9) @ X.reshape(nt, B, B * 9, 6))[:, :, 0]
    R = frames.rotation
    return np.concatenate([np.einsum("tbij,tbj->tbi", R, Wb[..., :3]),
                           np.einsum("tbij,tbj->tbi", R, Wb[..., 3:])], axis=2)


def load_wrenches(structure, frames: Frames, t: np.ndarray, loads) -> np.ndarray:
    """Each body's wrench of the loads acting on it about its own origin (nt, B, 6), base-
    frame axes; ``loads``: the run's (load spec, profile) pairs (:mod:`modal_db.loads`: a
    unit force or moment at a named point, direction in the base or the body frame)."""
    scen = structure.scenario
    names = scen.body_names
    W = np.zeros((len(t), len(names), 6))
    for spec, prof in loads:
        pt = next(p for p in scen.points if p.name == spec.point)
        k = names.index(pt.body)
        Rt = frames.rotation[:, k]
        d = np.array(spec.direction, float)
        d = np.einsum("tij,j->ti", Rt, d) if spec.frame == "body" else np.tile(d, (len(t), 1))
        w = prof.value(t)[:, None] * d
        if spec.type == "force":
            W[:, k, :3] += w
            W[:, k, 3:] += np.cross(np.einsum("tij,j->ti", Rt, np.array(pt.at, float)), w)
        else:
            W[:, k, 3:] += w
    return W


def _nodes(structure, body: str) -> slice:
    off = structure.node_offset[body]
    return slice(off, off + structure.meshes[body].n_nodes)


def joint_wrenches(structure, frames: Frames, W: np.ndarray) -> dict:
    """joint -> (nt, 6): the bodies' wrenches W (nt, B, 6) (about their own origins, base
    axes) summed over each joint's subtree, moved to the joint point (the child's origin),
    C_j = sum_b C_b + (o_b - o_j) x F_b, and turned into the joint frame, R_j^T."""
    scen = structure.scenario
    names = list(scen.body_names)
    out = {}
    for joint in reaction_joints(scen):
        ks = [names.index(b) for b in subtree(scen, joint)]
        c = ks[0]  # the child: first of its subtree in scenario order
        F = W[:, ks, :3]
        C = W[:, ks, 3:] + np.cross(frames.origin[:, ks] - frames.origin[:, c:c + 1], F)
        Rt = frames.rotation[:, c]
        out[joint] = np.concatenate([np.einsum("tji,tj->ti", Rt, F.sum(axis=1)),
                                     np.einsum("tji,tj->ti", Rt, C.sum(axis=1))], axis=1)
    return out


def axis_moment(scen, joint: str) -> np.ndarray | None:
    """A revolute joint's unit axis in its joint frame (3,), None for a fixed joint."""
    j = next(j for j in scen.joints if j.name == joint)
    if j.type != "revolute":
        return None
    s = np.array(j.axis, float)
    return s / np.linalg.norm(s)


def joint_reactions(structure, t: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                    loads=(), u_dd: np.ndarray | None = None,
                    tau_el: np.ndarray | None = None, base: tuple | None = None,
                    elastic: ElasticMaps | None = None) -> JointReactions:
    """Every joint's reaction along a run (module docstring).

    Parameters
    ----------
    t : (nt,) s; q, v, a : (nt, nq) rad, rad/s, rad/s^2
    loads : the run's (load spec, profile) pairs
    u_dd : (nt, N, 6) the nodes' elastic accelerations (base frame), or None
    tau_el : (nt, nq) the torques' elastic part (N m), used about the axis without u_dd
    base : a free base's motion (q, v, a) as in :func:`rigid_wrenches`, or None
    elastic : the elastic part from the modal accelerations and the points' maps, the same
        as u_dd = T Phi eta'' to round-off without every node's acceleration (in place of
        u_dd), or None
    """
    W, frames = rigid_wrenches(structure, q, v, a, base)
    if loads:
        W = W - load_wrenches(structure, frames, t, loads)
    if u_dd is not None:
        W = W + elastic_wrenches(structure, frames, u_dd)
    elif elastic is not None:
        W = W + elastic_wrenches_modal(frames, elastic)
    complete = u_dd is not None or elastic is not None
    out = joint_wrenches(structure, frames, W)
    if not complete and tau_el is not None:
        movable = [j.name for j in structure.scenario.movable]
        for joint, w in out.items():
            s = axis_moment(structure.scenario, joint)
            if s is not None:
                w[:, 3:] += tau_el[:, movable.index(joint), None] * s
    return JointReactions(out, "complete" if complete else "axis")


def peaks(t: np.ndarray, wrench: np.ndarray) -> tuple[float, float, float, float]:
    """A reaction's peak |F| and its time, peak |C| and its time: (N, s, N m, s)."""
    f = np.linalg.norm(wrench[:, :3], axis=1)
    c = np.linalg.norm(wrench[:, 3:], axis=1)
    i, k = int(np.argmax(f)), int(np.argmax(c))
    return float(f[i]), float(t[i]), float(c[k]), float(t[k])


def summary_lines(t: np.ndarray, reactions: JointReactions | None) -> list[str]:
    """The run summary's lines: each joint's peak |force| and |moment| and when."""
    if reactions is None or not reactions.wrench:
        return []
    out = [f"  joint reactions ({ELASTIC[reactions.elastic]}), joint frame:"]
    for joint, w in reactions.wrench.items():
        f, tf, c, tc = peaks(t, w)
        out.append(f"  {joint}: peak reaction force {f:.4g} N at t = {tf:.4g} s, "
                   f"moment {c:.4g} N m at t = {tc:.4g} s")
    return out
