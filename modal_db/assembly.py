"""Sparse assembly of K(q) and M(q) in the base frame, with joints and boundary conditions.

Two levels of degrees of freedom:

* **full** DOFs: 6 per node of every body, ``[u_x, u_y, u_z, theta_x, theta_y, theta_z]`` in
  the base frame; each body's nodes are separate, so ``K_full`` and ``M_full`` are
  block-diagonal by body (elements, rigid bodies and point masses only);
* **reduced** DOFs: what remains after the joints, the base condition and the planar
  restriction, through a sparse map ``u_full = T u`` (constraint elimination):

  - a locked joint makes the child's root nodes follow the parent's attachment point
    rigidly: ``u_c = u_n + theta_n x (r + d)``, ``theta_c = theta_n``, with r the point's offset
    from the parent node n and d the root node's offset from the point;
  - an elastic joint adds one DOF alpha, the relative rotation about the joint axis a (base
    frame): ``theta_c = theta_n + a alpha``, with strain energy k alpha^2 / 2;
  - a clamped base sets the roots' DOFs to zero; a planar structure keeps only u_x, u_y and
    theta_z.

  Then ``K = T^T K_full T + K_joints`` and ``M = T^T M_full T`` (e.g. Cook et al., Concepts and
  Applications of FEA, 4th ed., Sec. 9.2, transformation of constraint equations).

Element matrices are rotated with ``k_g = L k_l L^T``, L = blockdiag(R, R, R, R), R the
element axes in the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from .beams import frame_element_matrices, section_arrays
from .mesh import BodyMesh

if TYPE_CHECKING:
    from .structure import Structure

PLANAR_DOFS = (0, 1, 5)
OUT_OF_PLANE_DOFS = (2, 3, 4)


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x such that [v]x w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def local_element_matrices(mesh: BodyMesh) -> tuple[np.ndarray, np.ndarray]:
    """Element-frame k and m of a body's elements, shape (e, 12, 12) each."""
    if len(mesh.elements) == 0:
        return np.zeros((0, 12, 12)), np.zeros((0, 12, 12))
    L = np.linalg.norm(mesh.nodes[mesh.elements[:, 1]] - mesh.nodes[mesh.elements[:, 0]], axis=1)
    return frame_element_matrices(L, **section_arrays(list(mesh.sections)))


def rotate_blocks(mat: np.ndarray, R: np.ndarray) -> np.ndarray:
    """L mat L^T for L = blockdiag(R, R, R, R); mat (e, 12, 12), R (e, 3, 3)."""
    m4 = mat.reshape(-1, 4, 3, 4, 3)
    out = np.einsum("eij,eajbk,elk->eaibl", R, m4, R, optimize=True)
    return out.reshape(-1, 12, 12)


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
    """Stiffness and mass of one body alone (6 DOF per node), axes rotated by R (body to base).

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
    return K.tocsr(), M.tocsr()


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


@dataclass(frozen=True)
class Assembly:
    """K(q), M(q) and the bookkeeping needed to read the DOFs.

    Attributes
    ----------
    q : ndarray, shape (nq,)
        Joint angles, rad.
    K, M : csr_matrix, shape (n, n)
        Reduced stiffness (N/m, N, N m/rad) and mass (kg, kg m, kg m^2), base frame.
    T : csr_matrix, shape (6 N, n)
        Full nodal DOFs from reduced DOFs.
    K_full, M_full : csr_matrix, shape (6 N, 6 N)
        Unconstrained, block-diagonal by body.
    positions : ndarray, shape (N, 3)
        Node positions in the base frame, m.
    node_body : ndarray of int, shape (N,)
        Index of each node's body in the scenario's body order.
    body_rotation : dict body -> (3, 3)
    rigid : ndarray, shape (n, 6)
        Reduced DOFs of the unit rigid motions about the base origin (base-excitation
        influence vectors; exact rigid-body modes for a free base).
    rigid_dirs : tuple of int
        The rigid directions that exist: all six in 3D, (0, 1, 5) if planar.
    joint_dof : dict joint -> reduced index of its elastic rotation
    joint_stiffness : dict joint -> N m/rad
    reference_dofs : ndarray of int
        For a free base: reduced DOFs of one node whose removal makes K regular.
    master_rows : ndarray of int, shape (n,)
        The full DOF each reduced DOF is (u_full[master_rows[c]] = u[c]); -1 for a joint's
        elastic rotation.
    elements : dict body -> (global DOFs (e, 12), element axes in base frame (e, 3, 3),
        local stiffness (e, 12, 12)) for strain-energy bookkeeping.
    """

    q: np.ndarray
    K: sp.csr_matrix
    M: sp.csr_matrix
    T: sp.csr_matrix
    K_full: sp.csr_matrix
    M_full: sp.csr_matrix
    positions: np.ndarray
    node_body: np.ndarray
    body_rotation: dict
    rigid: np.ndarray
    rigid_dirs: tuple[int, ...]
    free: bool
    planar: bool
    joint_dof: dict
    joint_stiffness: dict
    reference_dofs: np.ndarray
    elements: dict
    master_rows: np.ndarray

    @property
    def n(self) -> int:
        return self.K.shape[0]


def body_axes(structure: Structure, asm: Assembly) -> sp.csr_matrix:
    """The rotation G from body-attached to base-frame components of the reduced DOFs.

    Each node's displacement and rotation triplets turn with its body:
    ``u_base = R_b u_body`` (R_b from ``asm.body_rotation``); a joint's elastic rotation is a
    scalar and stays. In body axes, a subtree that only turns with its joint keeps the same
    components, which is why the warm starts of the modal database carry modes from one grid
    point to the next as ``G(q_b) G(q_a)^T phi_a``. G is orthogonal when every node keeps
    its three translations and rotations, or, for a planar structure, when the bodies turn
    about z.

    Returns
    -------
    csr_matrix, shape (n, n)
    """
    rows_of = np.full(asm.T.shape[0], -1, dtype=int)
    node_cols = np.nonzero(asm.master_rows >= 0)[0]
    rows_of[asm.master_rows[node_cols]] = node_cols
    node, d = np.divmod(asm.master_rows[node_cols], 6)
    names = list(structure.meshes)  # node_body indexes the scenario's body order
    Rn = np.array([asm.body_rotation[names[b]] for b in asm.node_body[node]])  # (c, 3, 3)
    ri, ci, vi = [np.nonzero(asm.master_rows < 0)[0]], [np.nonzero(asm.master_rows < 0)[0]], \
        [np.ones(int((asm.master_rows < 0).sum()))]
    for j in range(3):
        other = rows_of[6 * node + 3 * (d // 3) + j]
        ok = other >= 0
        ri.append(node_cols[ok])
        ci.append(other[ok])
        vi.append(Rn[ok, d[ok] % 3, j])
    n = asm.n
    return sp.csr_matrix((np.concatenate(vi), (np.concatenate(ri), np.concatenate(ci))),
                         shape=(n, n))


def assemble(structure: Structure, q: np.ndarray) -> Assembly:
    """K(q) and M(q) of the whole structure with every joint locked or elastic at angles q.

    Parameters
    ----------
    structure
        From :func:`modal_db.structure.build_structure`.
    q
        Joint angles of the scenario's revolute joints, rad, shape (nq,).
    """
    from .kinematics import place

    scen = structure.scenario
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape[0] != len(scen.movable):
        raise ValueError(f"q has {q.shape[0]} angles; the structure has {len(scen.movable)} "
                         "revolute joints")
    pl = place(structure.tree, q)
    planar = scen.planar
    free = scen.base == "free"
    nodes_world = np.concatenate([pl.nodes[b] for b in structure.meshes])
    node_body = np.concatenate([np.full(m.n_nodes, i) for i, m in
                                enumerate(structure.meshes.values())])

    # Element and rigid matrices, body by body, in the base frame.
    K_blocks, M_blocks, elements = [], [], {}
    for name, mesh in structure.meshes.items():
        Kb, Mb = body_matrices(mesh, pl.rotation[name])
        K_blocks.append(Kb)
        M_blocks.append(Mb)
        kl, _ = local_element_matrices(mesh)
        off = structure.node_offset[name]
        dofs = (6 * (off + mesh.elements[:, :, None]) + np.arange(6)).reshape(-1, 12)
        elements[name] = (dofs, np.einsum("ij,ejk->eik", pl.rotation[name], mesh.axes), kl)
    K_full = sp.block_diag(K_blocks, format="csr")
    M_full = sp.block_diag(M_blocks, format="csr")

    # Constraint elimination u_full = T u, built row by row in topological order.
    n_full = structure.n_full_dofs
    rows: list[dict[int, float] | None] = [None] * n_full
    col_row: list[int] = []  # the full row a reduced column is the master of, -1 for joints
    joint_dof, joint_k = {}, {}

    def new_col(row: int = -1) -> int:
        col_row.append(row)
        return len(col_row) - 1

    def combo(terms) -> dict[int, float]:
        out: dict[int, float] = {}
        for c, row in terms:
            if c == 0.0:
                continue
            for k, v in row.items():
                out[k] = out.get(k, 0.0) + c * v
        return {k: v for k, v in out.items() if v != 0.0}

    def rigid_follow(src: list[dict], r: np.ndarray) -> list[dict]:
        """Rows of a point at offset r (base frame) from a node with rows src:
        u = u_n - [r]x theta_n, theta = theta_n."""
        S = skew(r)
        trans = [combo([(1.0, src[i])] + [(-S[i, k], src[3 + k]) for k in range(3)])
                 for i in range(3)]
        return trans + [dict(src[3 + k]) for k in range(3)]

    for att in structure.attachments:
        mesh = structure.meshes[att.child]
        off = structure.node_offset[att.child]
        roots = set(int(r) for r in mesh.root_nodes)
        spec = next(j for j in scen.joints if j.name == att.joint)
        if att.parent == "base" and free:
            roots = set()  # the free root's nodes are ordinary nodes
        else:
            if att.parent == "base":  # clamped: the attachment point does not move
                point_rows = [{} for _ in range(6)]
                point_pos = pl.origin[att.child]
            else:
                pn = att.parent_node
                src = [rows[6 * pn + d] for d in range(6)]
                Rp = pl.rotation[att.parent]
                point_rows = rigid_follow(src, Rp @ att.parent_offset)
                point_pos = nodes_world[pn] + Rp @ att.parent_offset
            if spec.stiffness is not None:
                a = pl.rotation[att.child] @ np.array(spec.axis)
                c = new_col()
                joint_dof[att.joint] = c
                joint_k[att.joint] = spec.stiffness
                for k in range(3):
                    point_rows[3 + k] = combo([(1.0, point_rows[3 + k]), (a[k], {c: 1.0})])
            for r in roots:
                d = nodes_world[off + r] - point_pos
                for i, row in enumerate(rigid_follow(point_rows, d)):
                    rows[6 * (off + r) + i] = row
        for i in range(mesh.n_nodes):
            if i in roots:
                continue
            for d in range(6):
                r = 6 * (off + i) + d
                rows[r] = {} if planar and d in OUT_OF_PLANE_DOFS else {new_col(r): 1.0}

    ncol = len(col_row)
    ri, ci, vi = [], [], []
    for r, row in enumerate(rows):
        for c, v in row.items():
            ri.append(r)
            ci.append(c)
            vi.append(v)
    T = sp.csr_matrix((vi, (ri, ci)), shape=(n_full, ncol))
    Kj = sp.csr_matrix((list(joint_k.values()), (list(joint_dof.values()),
                                                 list(joint_dof.values()))), shape=(ncol, ncol))
    K = (T.T @ K_full @ T + Kj).tocsr()
    M = (T.T @ M_full @ T).tocsr()
    K = 0.5 * (K + K.T)
    M = 0.5 * (M + M.T)

    # Rigid field on reduced DOFs: a master column takes the value of its own row.
    R_full = rigid_field(nodes_world, np.zeros(3))
    rigid = np.zeros((ncol, 6))
    col_row_a = np.array(col_row, dtype=int)
    is_node = col_row_a >= 0
    rigid[is_node] = R_full[col_row_a[is_node]]
    rigid_dirs = PLANAR_DOFS if planar else tuple(range(6))

    ref = np.zeros(0, dtype=int)
    if free:
        root_body = scen.joints[0].child
        r0 = structure.node_offset[root_body]
        dof_rows = [6 * r0 + d for d in rigid_dirs]
        ref = np.array([next(iter(rows[r])) for r in dof_rows], dtype=int)

    return Assembly(q=q, K=K.tocsr(), M=M.tocsr(), T=T, K_full=K_full, M_full=M_full,
                    positions=nodes_world, node_body=node_body,
                    body_rotation=dict(pl.rotation), rigid=rigid, rigid_dirs=rigid_dirs,
                    free=free, planar=planar, joint_dof=joint_dof, joint_stiffness=joint_k,
                    reference_dofs=ref, elements=elements, master_rows=col_row_a)
