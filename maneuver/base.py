"""The motion of a free-floating base during a slew: the rigid tree's momentum is conserved.

A spacecraft's hub is not driven: when its appendages slew, it moves so that the total linear
and angular momentum of the rigid tree stays what it was, here zero (starting at rest). With
Pinocchio's centroidal momentum matrix A_g(q) (Orin, Goswami & Lee, Auton. Robots 35, 2013),
h = A_g [v_b; q'] = 0 splits as

    v_b = -A_b^-1 A_q q',        a_b = -A_b^-1 (A_q q'' + A_g' [v_b; q']),

with A_b the base's six columns. v_b is the free flyer's twist in its own frame, which does not
depend on where the base is, so it follows from the joint motion alone; the base pose is then
integrated on SE(3) with the midpoint twist of each step (second order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from modal_db.kinematics import pin_configuration
from modal_db.structure import Structure


@dataclass(frozen=True)
class BaseMotion:
    """Free-flyer configuration (nt, 7) (xyz, quaternion xyzw), twist (nt, 6) and spatial
    acceleration (nt, 6), both in the free flyer's own frame (linear first), at times t."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


def free_base_motion(structure: Structure, t: np.ndarray, q: np.ndarray, v: np.ndarray,
                     a: np.ndarray) -> BaseMotion:
    """Base motion conserving zero momentum, along a joint slew sampled at t."""
    vb, ab = base_rates(structure, q, v, a)
    qb = np.zeros((len(t), 7))
    qb[0] = pin.neutral(structure.tree.model)[:7]
    ff = pin.Model()
    ff.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    for i in range(len(t) - 1):
        dt = t[i + 1] - t[i]
        qb[i + 1] = pin.integrate(ff, qb[i], 0.5 * (vb[i] + vb[i + 1]) * dt)
    return BaseMotion(qb, vb, ab)


def attitude_change(t: np.ndarray, pose: np.ndarray) -> tuple[float, np.ndarray, float, float]:
    """How far a free base turned from its first pose: (the angle at the end, rad; its unit
    axis (3,) in the first pose's frame, zero if it did not turn; the largest angle along
    the run, rad; its time, s), from the poses (nt, 7) (xyz, quaternion xyzw) at t (nt,)
    (``/monitor/base_pose``)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(pose[:, 3:7])  # scalar last, as stored
    turn = (R[0].inv() * R).as_rotvec()
    angle = np.linalg.norm(turn, axis=1)
    i = int(np.argmax(angle))
    axis = turn[-1] / angle[-1] if angle[-1] > 0 else np.zeros(3)
    return float(angle[-1]), axis, float(angle[i]), float(t[i])


def base_rates(structure: Structure, q: np.ndarray, v: np.ndarray, a: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """The base's twist and spatial acceleration (n, 6) each, its own frame, at n joint
    states (module docstring): algebraic in (q, q', q''), so a slew run f times slower has
    them 1 / f and 1 / f^2 times as large."""
    tree = structure.tree
    model = tree.model
    data = model.createData()
    nt = len(q)
    vb = np.zeros((nt, 6))
    ab = np.zeros((nt, 6))
    for i in range(nt):
        qp = pin_configuration(tree, q[i])  # base at rest pose: v_b is frame-local
        vp = np.zeros(model.nv)
        vp[tree.v_index] = v[i]
        Ag = pin.computeCentroidalMap(model, data, qp)
        vb[i] = -np.linalg.solve(Ag[:, :6], Ag[:, tree.v_index] @ v[i])
        vp[:6] = vb[i]
        dAg = pin.computeCentroidalMapTimeVariation(model, data, qp, vp)
        ab[i] = -np.linalg.solve(Ag[:, :6], Ag[:, tree.v_index] @ a[i] + dAg @ vp)
    return vb, ab
