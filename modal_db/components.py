"""Component modes: the modes of one body alone, under an interface condition.

Interface conditions (``[components.<body>] interface``):

``clamped``
    The body's root nodes (its parent joint) are held; everything outboard is ignored
    (the paper's Table 4 model of B2).
``clamped-outboard-rigid``
    Held at the root, and at each child joint the body carries the rigid 6x6 inertia of the
    whole subtree outboard of it, ``M_o = R_p^T M_sub R_p`` with R_p the subtree's rigid motions
    about the attachment point p: its mass, static moment and inertia about p, exact for the
    FE mass model of a rigid outboard.
``clamped-outboard-inertia``
    The same without the static-moment blocks: the outboard mass on the translations and its
    inertia tensor about p on the rotations. This is the paper's Table 3 model of B1, "a
    cantilever with an equivalent tip mass": with the coupling kept, B1's axial mode moves from
    31.7 Hz (the table) to 43 Hz, so the paper cannot have kept it.
``free``
    No support; the rigid-body modes are kept apart (see :mod:`modal_db.modes`).
``craig-bampton``
    The Craig-Bampton set (Craig & Bampton, AIAA J. 6(7), 1968): fixed-interface normal modes,
    with every interface node held (root and child attachments), plus one static constraint
    mode per interface DOF, ``Psi = -K_ii^-1 K_ib``. Frequencies reported are the
    fixed-interface ones; the reduced matrices are returned for synthesis.

All matrices come from :class:`~modal_db.assembly.Assembly` (the body's block of ``K_full``,
``M_full``), so a component at configuration q is the same body the system model uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .assembly import Assembly
from .bodies import rigid_field
from .errors import ModelError
from .frames import BASE, skew
from .modes import eigen_pairs
from .structure import Structure
from .topology import OUT_OF_PLANE_DOFS, PLANAR_DOFS


@dataclass(frozen=True)
class ComponentModes:
    """Modes of one body.

    Attributes
    ----------
    body, interface : str
    omega : ndarray, shape (k,)
        rad/s (fixed-interface modes for Craig-Bampton).
    dofs : ndarray of int, shape (m,)
        Full-model DOF indices of the component's retained DOFs.
    shapes : ndarray, shape (m, k)
        Mass-normalised normal modes on ``dofs`` (zero on held DOFs).
    rigid_shapes : ndarray, shape (m, r)
        Rigid-body modes of a free component (r = 0 otherwise).
    constraint_modes : ndarray, shape (m, b)
        Craig-Bampton static constraint modes (b interface DOFs; b = 0 otherwise).
    K, M : sparse, shape (m, m)
        The component's stiffness and mass on ``dofs``, with any outboard inertia.
    """

    body: str
    interface: str
    omega: np.ndarray
    dofs: np.ndarray
    shapes: np.ndarray
    rigid_shapes: np.ndarray
    constraint_modes: np.ndarray
    K: sp.csr_matrix
    M: sp.csr_matrix

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2.0 * np.pi)

    def reduced_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ritz basis [normal modes, rigid or constraint modes] and K, M projected on it."""
        B = np.hstack([self.shapes, self.rigid_shapes, self.constraint_modes])
        return B, B.T @ (self.K @ B), B.T @ (self.M @ B)


def _node_dofs(nodes: np.ndarray, planar: bool) -> np.ndarray:
    dirs = np.array(PLANAR_DOFS if planar else range(6))
    return (6 * np.asarray(nodes)[:, None] + dirs[None, :]).ravel()


def subtree(structure: Structure, body: str) -> list[str]:
    """``body`` and every body outboard of it."""
    out = [body]
    for att in structure.attachments:  # topological order
        if att.parent in out:
            out.append(att.child)
    return out


def outboard_inertia(structure: Structure, asm: Assembly, joint: str) -> np.ndarray:
    """Rigid 6x6 mass of everything outboard of ``joint`` about its attachment point (base
    frame): mass, static moment and inertia, ``R_p^T M_sub R_p``."""
    att = next(a for a in structure.attachments if a.joint == joint)
    bodies = subtree(structure, att.child)
    nodes = np.concatenate([structure.node_offset[b] + np.arange(structure.meshes[b].n_nodes)
                            for b in bodies])
    d = _node_dofs(nodes, planar=False)
    Msub = asm.M_full[d][:, d]
    point = asm.positions[att.parent_node] + asm.body_rotation[att.parent] @ att.parent_offset
    Rp = rigid_field(asm.positions[nodes], point)
    return Rp.T @ (Msub @ Rp)


def _outboard_at_node(structure: Structure, asm: Assembly, body: str, att,
                      interface: str) -> np.ndarray:
    """The rigid 6x6 inertia (base frame) of everything outboard of ``body``'s child
    attachment ``att``, moved from the attachment point onto the node ``att.parent_node``:
    mass (kg), static moment (kg m) and inertia (kg m^2); without the static moment for
    ``clamped-outboard-inertia``."""
    Mo = outboard_inertia(structure, asm, att.joint)
    if interface == "clamped-outboard-inertia":
        # The paper's reading: the mass and the inertia about the point, without the
        # static moment m [c]x that couples translation and rotation.
        Mo[:3, 3:] = 0.0
        Mo[3:, :3] = 0.0
    r = asm.body_rotation[body] @ att.parent_offset
    # The inertia sits at the point, at offset r from the node: point motion
    # = G [u_n; theta_n], G = [[I, -[r]x], [0, I]].
    G = np.eye(6)
    G[:3, 3:] = -skew(r)
    return G.T @ Mo @ G


def _add_outboard(M: sp.lil_matrix, local: dict, structure: Structure, asm: Assembly,
                  body: str, children: list, interface: str) -> None:
    """Add to the component's mass M (m, m), in place, the outboard inertia at each child
    attachment (``local``: full-model DOF -> row of M)."""
    planar = asm.planar
    for att in children:
        Mn = _outboard_at_node(structure, asm, body, att, interface)
        nd = _node_dofs(np.array([att.parent_node]), planar)
        sel = np.array(PLANAR_DOFS if planar else range(6))
        idx = [local[int(d)] for d in nd]
        M[np.ix_(idx, idx)] = M[np.ix_(idx, idx)].toarray() + Mn[np.ix_(sel, sel)]


def _interface_nodes(structure: Structure, body: str, children: list,
                     root: set[int]) -> set[int]:
    """Craig-Bampton interface nodes of ``body`` (full-model node indices; ``root``: its root
    nodes, ``children``: its child attachments)."""
    # Constraint modes at every connection to another body; a root clamped to the base is
    # a support, not an interface, and stays held without one.
    interface_nodes = set(int(a.parent_node) for a in children)
    parent = next(a for a in structure.attachments if a.child == body).parent
    if parent != BASE:
        interface_nodes |= root
    return interface_nodes


def _dof_mask(n_dofs: int, local: dict, nodes: set[int], planar: bool) -> np.ndarray:
    """Boolean mask (n_dofs,) of the component's DOFs at ``nodes`` (full-model node indices;
    ``local``: full-model DOF -> component DOF)."""
    m = np.zeros(n_dofs, dtype=bool)
    for n in nodes:
        for d in _node_dofs(np.array([n]), planar):
            m[local[int(d)]] = True
    return m


def _free_rigid_modes(asm: Assembly, all_nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid-body motions (m, r) of a free component about its first node, on its DOFs
    (r = 3 planar, 6 spatial), and the indices (r,) of that node's retained DOFs."""
    planar = asm.planar
    dirs = list(PLANAR_DOFS if planar else range(6))
    Rfull = rigid_field(asm.positions[all_nodes], asm.positions[all_nodes[0]])
    rigid = Rfull[[6 * i + d for i in range(len(all_nodes)) for d in range(6)
                   if not (planar and d in OUT_OF_PLANE_DOFS)]][:, dirs]
    ref = np.arange(len(dirs))  # the first node's retained DOFs
    return rigid, ref


def constraint_modes(K: sp.spmatrix, interior: np.ndarray, boundary: np.ndarray
                     ) -> np.ndarray:
    """Craig-Bampton's static constraint modes (Craig & Bampton, AIAA J. 6, 1968): the
    deflection of each unit interface DOF with the others held, ``Psi_i = -K_ii^-1 K_ib``
    on the interior DOFs and the identity on the interface.

    Parameters
    ----------
    K : (n, n) stiffness
    interior, boundary : DOF indices (m,) and (b,); DOFs in neither stay zero

    Returns
    -------
    ndarray, shape (n, b)
    """
    K = sp.csr_matrix(K)
    psi = np.zeros((K.shape[0], len(boundary)))
    if len(boundary):
        lu = spla.splu(sp.csc_matrix(K[interior][:, interior]))
        psi[interior] = -lu.solve(K[interior][:, boundary].toarray())
        psi[boundary] = np.eye(len(boundary))
    return psi


def _on_dofs(X: np.ndarray, keep: np.ndarray, n_dofs: int) -> np.ndarray:
    """Columns X (len(keep), k) on the kept DOFs, extended by zeros to all n_dofs."""
    out = np.zeros((n_dofs, X.shape[1]))
    out[keep] = X
    return out


def component_modes(structure: Structure, asm: Assembly, body: str, interface: str,
                    count: int) -> ComponentModes:
    """Modes of ``body`` alone at the configuration of ``asm``.

    Parameters
    ----------
    structure
        The structure (:func:`modal_db.structure.build_structure`).
    asm
        Its assembly at the configuration (:func:`modal_db.assembly.assemble`).
    body
        The body's name in the scenario.
    interface
        One of ``clamped``, ``clamped-outboard-inertia``, ``clamped-outboard-rigid``, ``free``,
        ``craig-bampton``.
    count
        Number of elastic (for Craig-Bampton: fixed-interface) modes.
    """
    mesh = structure.meshes[body]
    if not mesh.flexible:
        raise ModelError(f"body {body!r} is rigid: it has no component modes")
    if mesh.constraint is not None:
        # Its block of K_full holds the DOFs before the constraint; the component would need
        # the body's own coordinates (modal_db.constraints), which is not built.
        raise ModelError(f"component modes of body {body!r} are not built: it has rigid "
                         "links, DOFs it does not have or massless DOFs condensed")
    off = structure.node_offset[body]
    planar = asm.planar
    all_nodes = off + np.arange(mesh.n_nodes)
    dofs = _node_dofs(all_nodes, planar)
    K = asm.K_full[dofs][:, dofs].tolil()
    M = asm.M_full[dofs][:, dofs].tolil()
    local = {int(d): i for i, d in enumerate(dofs)}

    children = [a for a in structure.attachments if a.parent == body]
    root = set(int(off + r) for r in mesh.root_nodes)
    held: set[int] = set()
    if interface != "free":
        held |= root
    if interface in ("clamped-outboard-inertia", "clamped-outboard-rigid"):
        _add_outboard(M, local, structure, asm, body, children, interface)
    interface_nodes: set[int] = set()
    if interface == "craig-bampton":
        interface_nodes = _interface_nodes(structure, body, children, root)
        held |= interface_nodes
    K, M = K.tocsr(), M.tocsr()
    keep = np.flatnonzero(~_dof_mask(len(dofs), local, held, planar))
    bnd = np.flatnonzero(_dof_mask(len(dofs), local, interface_nodes, planar))

    Kk, Mk = K[keep][:, keep], M[keep][:, keep]
    rigid = None
    ref = None
    if interface == "free":
        rigid, ref = _free_rigid_modes(asm, all_nodes)
    lam, V, _, Rm = eigen_pairs(Kk, Mk, count, rigid, ref)
    shapes = _on_dofs(V, keep, len(dofs))
    rigid_shapes = _on_dofs(Rm, keep, len(dofs))
    psi = constraint_modes(K, keep, bnd)
    return ComponentModes(body, interface, np.sqrt(np.maximum(lam, 0.0)), dofs, shapes,
                          rigid_shapes, psi, K, M)
