"""Matrices of one body alone: element matrices, rigid inertias, rigid-motion fields.

Everything here is about a single body's mesh (:class:`modal_db.mesh.BodyMesh`) in a given
orientation; nothing knows about joints. The assembly of a whole structure is
:mod:`modal_db.topology` (configuration-independent) and :mod:`modal_db.assembly` (per
configuration).

Element matrices are rotated with ``k_g = L k_l L^T``, L = blockdiag(R, R, R, R), R the
element axes in the base frame (Cook et al., Concepts and Applications of FEA, 4th ed.,
Sec. 2.10).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .beams import frame_element_matrices, section_arrays
from .frames import nodal_rotation, skew
from .mesh import BodyMesh


def local_element_matrices(mesh: BodyMesh) -> tuple[np.ndarray, np.ndarray]:
    """Element-frame k and m of a body's elements, shape (e, 12, 12) each: the mesh's own
    (a Nastran deck's) or the frame elements of its sections."""
    if mesh.element_matrices is not None:
        return mesh.element_matrices[0], mesh.element_matrices[1]
    if len(mesh.elements) == 0:
        return np.zeros((0, 12, 12)), np.zeros((0, 12, 12))
    L = np.linalg.norm(mesh.nodes[mesh.elements[:, 1]] - mesh.nodes[mesh.elements[:, 0]], axis=1)
    return frame_element_matrices(L, **section_arrays(list(mesh.sections)))


def rotate_blocks(mat: np.ndarray, R: np.ndarray) -> np.ndarray:
    """L mat L^T for L = blockdiag(R, R, ...) of 3x3 blocks.

    Parameters
    ----------
    mat : (e, 3 b, 3 b)
    R : (e, 3, 3)
    """
    b = mat.shape[1] // 3
    m4 = mat.reshape(-1, b, 3, b, 3)
    out = np.einsum("eij,eajbk,elk->eaibl", R, m4, R, optimize=True)
    return out.reshape(mat.shape)


def inertia_matrix(mass: float, r: np.ndarray, Jc: np.ndarray) -> np.ndarray:
    """6x6 mass matrix of a rigid inertia about a node it is offset from.

    With v = v_n + omega x r = [I, -[r]x] [v_n; omega], kinetic energy gives
    ``[[m I, -m [r]x], [m [r]x, J_c - m [r]x [r]x]]`` (Shabana, Dynamics of Multibody Systems,
    Sec. 3.4); r and J_c in the same frame as the DOFs.
    """
    S = skew(r)
    out = np.zeros((6, 6))
    out[:3, :3] = mass * np.eye(3)
    out[:3, 3:] = -mass * S
    out[3:, :3] = mass * S
    out[3:, 3:] = Jc - mass * S @ S
    return out


def body_matrices(mesh: BodyMesh, R: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Stiffness and mass of one body alone (6 DOF per node), axes rotated by R (body to base):
    its elements, rigid inertias and any stiffness and mass given directly. The body's
    constraint (:mod:`modal_db.constraints`) is not applied.

    Returns
    -------
    K, M : csr_matrix, shape (6 n, 6 n)
    """
    n = 6 * mesh.n_nodes
    kl, ml = local_element_matrices(mesh)
    Re = np.einsum("ij,ejk->eik", R, mesh.axes) if len(kl) else np.zeros((0, 3, 3))
    kg, mg = rotate_blocks(kl, Re), rotate_blocks(ml, Re)
    dofs = (6 * mesh.elements[:, :, None] + np.arange(6)[None, None, :]).reshape(-1, 12)
    rows = np.repeat(dofs, 12, axis=1).ravel()
    cols = np.tile(dofs, (1, 12)).ravel()
    K = sp.coo_matrix((kg.ravel(), (rows, cols)), shape=(n, n))
    mr, mc, mv = [rows], [cols], [mg.ravel()]
    for inert in mesh.inertias:
        blk = inertia_matrix(inert.mass, R @ inert.offset, R @ inert.inertia @ R.T)
        d = 6 * inert.node + np.arange(6)
        mr.append(np.repeat(d, 6))
        mc.append(np.tile(d, 6))
        mv.append(blk.ravel())
    M = sp.coo_matrix((np.concatenate(mv), (np.concatenate(mr), np.concatenate(mc))),
                      shape=(n, n))
    K, M = K.tocsr(), M.tocsr()
    if mesh.direct_stiffness is not None or mesh.direct_mass is not None:
        Lb = nodal_rotation(np.broadcast_to(R, (mesh.n_nodes, 3, 3)))
        if mesh.direct_stiffness is not None:
            K = (K + Lb @ mesh.direct_stiffness @ Lb.T).tocsr()
        if mesh.direct_mass is not None:
            M = (M + Lb @ mesh.direct_mass @ Lb.T).tocsr()
    return K, M


def rigid_field(positions: np.ndarray, about: np.ndarray) -> np.ndarray:
    """Nodal displacements of the six unit rigid motions about a point.

    Columns: translations x, y, z, then rotations about x, y, z through ``about``
    (u = e_i x (x - about), theta = e_i). Shape (6 n, 6).
    """
    n = positions.shape[0]
    out = np.zeros((n, 6, 6))
    out[:, 0:3, 0:3] = np.eye(3)
    rel = positions - about
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        out[:, 0:3, 3 + i] = np.cross(e, rel)
        out[:, 3 + i, 3 + i] = 1.0
    return out.reshape(6 * n, 6)


def rigid_inertia(mesh: BodyMesh) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass (kg), centre of mass (m, body frame) and inertia about it (kg m^2) of a body,
    from its own consistent mass matrix projected on rigid motions (exact for the FE model).

    The 6x6 rigid mass about the origin is [[m I, -m [c]x], [m [c]x, I_o]] with
    I_o = I_c - m [c]x [c]x (parallel axis).
    """
    _, M = body_matrices(mesh, np.eye(3))
    Rg = rigid_field(mesh.nodes, np.zeros(3))
    M6 = Rg.T @ (M @ Rg)
    m = M6[0, 0]
    if m <= 0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    S = M6[3:, :3] / m  # [c]x
    c = np.array([S[2, 1], S[0, 2], S[1, 0]])
    Ic = M6[3:, 3:] + m * skew(c) @ skew(c)
    return float(m), c, 0.5 * (Ic + Ic.T)
