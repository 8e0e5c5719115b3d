"""Where loads act and where responses are read: named points mapped onto the reduced DOFs.

Only the spatial part of a load lives here (point, force or moment, direction, frame), so the
modal database can store modal forcing maps without knowing about time. The time profile of a
load (``[loads.<name>.profile]``) is the business of :mod:`maneuver.profiles`; this module keeps
it verbatim.

A named point P on body b sits at offset r (base frame) from the body's nearest node n. Its
motion is ``u_P = u_n + theta_n x r``, ``theta_P = theta_n``, so with the full-DOF map T,
``[u_P; theta_P] = G S T u`` where S picks node n's six DOFs and G = [[I, -[r]x], [0, I]].
By virtual work the generalized force of a force F and moment C at P is
``f = (G S T)^T [F; C]``.
"""

from __future__ import annotations

import numpy as np

from .assembly import Assembly
from .frames import skew
from .load_tables import LoadSpec
from .structure import Structure


def point_map(structure: Structure, asm: Assembly, point: str) -> np.ndarray:
    """Displacement and rotation of a named point from the reduced DOFs.

    Returns
    -------
    ndarray, shape (6, n)
        Rows: u_x, u_y, u_z (m), theta_x, theta_y, theta_z (rad) of the point, base frame.
    """
    spec = next(p for p in structure.scenario.points if p.name == point)
    node, off_body = structure.node_index(spec.body, np.array(spec.at))
    r = asm.body_rotation[spec.body] @ off_body
    G = np.eye(6)
    G[:3, 3:] = -skew(r)
    rows = asm.T[6 * node:6 * node + 6].toarray()
    return G @ rows


def load_vector(structure: Structure, asm: Assembly, load: LoadSpec) -> np.ndarray:
    """Generalized force of a unit-magnitude load at the configuration of ``asm``, shape (n,)
    (N or N m per unit of the profile's value)."""
    P = point_map(structure, asm, load.point)
    d = np.array(load.direction)
    if load.frame == "body":
        body = next(p for p in structure.scenario.points if p.name == load.point).body
        d = asm.body_rotation[body] @ d
    w = np.zeros(6)
    if load.type == "force":
        w[:3] = d
    else:
        w[3:] = d
    return P.T @ w
