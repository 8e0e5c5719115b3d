"""Frames and angles: the base frame's name, the URDF roll-pitch-yaw convention, the skew
operator, Rodrigues' rotation and the rotation of full nodal DOF vectors. A leaf module: it
imports nothing from the package, so that the scenario reader, the URDF reader, the
kinematics, the bodies and the assembly can all use it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import scipy.sparse as sp

#: Name of the base frame, the parent of a structure's root joints.
BASE = "base"


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x such that [v]x w = v x w; v shape (3,), result (3, 3); for v (..., 3), one
    matrix per vector, (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def nodal_rotation(R: np.ndarray) -> sp.csr_matrix:
    """The rotation of full nodal DOF vectors (a translation and a rotation triple per node,
    in node order): node n's two triples turned by its own R[n], ``u_base = L u_local``.

    Parameters
    ----------
    R : (N, 3, 3) one rotation per node

    Returns
    -------
    csr_matrix, shape (6 N, 6 N): 3 x 3 blocks along the diagonal, every entry stored (zeros
    too), so that the pattern does not depend on the angles.
    """
    R = np.asarray(R, dtype=float)
    n = 6 * R.shape[0]
    return sp.csr_matrix((np.repeat(R, 2, axis=0).ravel(),
                          np.repeat(np.arange(n).reshape(-1, 3), 3, axis=0).ravel(),
                          np.arange(0, 3 * n + 1, 3)), shape=(n, n))


def turn_nodal(R: np.ndarray, v: np.ndarray, transpose: bool = False) -> np.ndarray:
    """``L v`` (``L^T v`` with ``transpose``) of :func:`nodal_rotation`, without making the
    matrix: node n's translation and rotation triples of v turned by R[n] (or R[n]^T).

    Parameters
    ----------
    R : (N, 3, 3) one rotation per node
    v : (6 N,) or (6 N, c) full nodal DOF vectors

    Returns
    -------
    ndarray, the shape of v
    """
    R = np.asarray(R, dtype=float)
    v = np.asarray(v)
    w = v.reshape(R.shape[0], 2, 3, v.shape[1] if v.ndim == 2 else 1)  # no -1: N may be 0
    return np.einsum("nji,nsjc->nsic" if transpose else "nij,nsjc->nsic", R, w
                     ).reshape(np.shape(v))


def rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """Rotation Rz(yaw) Ry(pitch) Rx(roll), the URDF convention, shape (3, 3)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), \
        math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula exp(angle [axis]x), axis a unit vector (3,), angle in rad; (3, 3)."""
    k = skew(np.asarray(axis, dtype=float))
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def joint_world_frames(joints, angles: Mapping[str, float]
                       ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World rotation of each joint's child frame and its origin, by plain matrix products.

    Used to validate a scenario before any model exists (the model itself goes through
    Pinocchio, :mod:`modal_db.kinematics`).

    Parameters
    ----------
    joints
        Joint specifications in topological order (``name``, ``parent``, ``child``, ``type``,
        ``rpy`` rad, ``at`` m, ``axis``), e.g. ``Scenario.joints``.
    angles
        Joint name -> angle, rad, for the revolute joints.

    Returns
    -------
    dict
        ``{joint: (R (3, 3) including the joint angle, origin (3,) m)}``.
    """
    body_frame = {BASE: (np.eye(3), np.zeros(3))}
    out = {}
    for j in joints:
        Rp, pp = body_frame[j.parent]
        R = Rp @ rpy_matrix(j.rpy)
        if j.type == "revolute":
            R = R @ axis_rotation(np.array(j.axis), angles[j.name])
        origin = pp + Rp @ np.array(j.at)
        out[j.name] = (R, origin)
        body_frame[j.child] = (R, origin)
    return out
