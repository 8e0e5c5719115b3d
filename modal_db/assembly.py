"""K(q) and M(q) of a whole structure at one configuration: the per-configuration ``Data``.

:func:`assemble` fills an :class:`Assembly` from the configuration-independent
:class:`modal_db.topology.AssemblyModel` (built once, in :func:`modal_db.structure.
build_structure`) with vectorised operations only: forward kinematics of the bodies, one
batched rotation of all element and inertia blocks (``k_g = L k_l L^T``), their sums into the
fixed patterns of ``K_full`` and ``M_full``, the values of the constraint map ``u_full = T u``
from its recipe, and

    K = T^T K_full T + K_joints,    M = T^T M_full T

(Cook et al., Concepts and Applications of FEA, 4th ed., Sec. 9.2, transformation of
constraint equations). Two levels of degrees of freedom:

* **full** DOFs: 6 per node of every body, ``[u_x, u_y, u_z, theta_x, theta_y, theta_z]`` in
  the base frame; each body's nodes are separate, so ``K_full`` and ``M_full`` are
  block-diagonal by body;
* **reduced** DOFs: what remains after the joints, the base condition and the planar
  restriction (see :mod:`modal_db.topology` for the map).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .bodies import rigid_field
from .frames import nodal_rotation
from .kinematics import place
from .structure import Structure
from .topology import AssemblyModel


@dataclass(frozen=True)
class Assembly:
    """K(q), M(q) at one configuration: the data filled by :func:`assemble` from the model
    built once (:class:`modal_db.topology.AssemblyModel`, Pinocchio's model/data split). What
    does not depend on q is read from the model (the properties below), not copied.

    Attributes
    ----------
    q : ndarray, shape (nq,)
        Joint angles, rad.
    K, M : csr_matrix, shape (n, n)
        Reduced stiffness (N/m, N, N m/rad) and mass (kg, kg m, kg m^2), base frame.
    T : csr_matrix, shape (6 N, n)
        Full nodal DOFs from reduced DOFs.
    L : csr_matrix, shape (6 N, 6 N)
        Every node's translation and rotation triples turned with its body, body axes to
        base frame.
    model : AssemblyModel
        What the assembly was filled from (``K_full``, ``M_full`` and ``elements`` are
        computed from it on first use).
    positions : ndarray, shape (N, 3)
        Node positions in the base frame, m.
    body_rotation : dict body -> (3, 3)
    rigid : ndarray, shape (n, 6)
        Reduced DOFs of the unit rigid motions about the base origin (base-excitation
        influence vectors; exact rigid-body modes for a free base).

    From the model: ``node_body`` (N,) each node's body index in scenario order;
    ``rigid_dirs`` the rigid directions that exist (all six in 3D, (0, 1, 5) if planar);
    ``free``, ``planar``; ``joint_dof`` joint -> reduced index of its elastic rotation;
    ``joint_stiffness`` joint -> N m/rad; ``reference_dofs`` for a free base, the reduced
    DOFs of one node whose removal makes K regular; ``master_rows`` (n,) the full DOF each
    reduced DOF is (-1 for a joint's elastic rotation).
    """

    q: np.ndarray
    K: sp.csr_matrix
    M: sp.csr_matrix
    T: sp.csr_matrix
    L: sp.csr_matrix
    model: AssemblyModel
    positions: np.ndarray
    body_rotation: dict
    rigid: np.ndarray

    @property
    def n(self) -> int:
        return self.K.shape[0]

    @property
    def node_body(self) -> np.ndarray:
        return self.model.node_body

    @property
    def rigid_dirs(self) -> tuple[int, ...]:
        return self.model.rigid_dirs

    @property
    def free(self) -> bool:
        return self.model.free

    @property
    def planar(self) -> bool:
        return self.model.planar

    @property
    def reference_dofs(self) -> np.ndarray:
        return self.model.reference_dofs

    @property
    def master_rows(self) -> np.ndarray:
        return self.model.master_rows

    @cached_property
    def joint_dof(self) -> dict:
        return dict(zip(self.model.joint_names, self.model.joint_cols.tolist()))

    @cached_property
    def joint_stiffness(self) -> dict:
        return dict(zip(self.model.joint_names, self.model.joint_stiffness.tolist()))

    @cached_property
    def K_full(self) -> sp.csr_matrix:
        """Unconstrained stiffness, base frame, ``L K_body L^T``, shape (6 N, 6 N)."""
        return (self.L @ self.model.K_body @ self.L.T).tocsr()

    @cached_property
    def M_full(self) -> sp.csr_matrix:
        """Unconstrained mass, base frame, ``L M_body L^T``, shape (6 N, 6 N)."""
        return (self.L @ self.model.M_body @ self.L.T).tocsr()

    @cached_property
    def elements(self) -> dict:
        """body -> (global DOFs (e, 12), element axes in the base frame (e, 3, 3), local
        stiffness (e, 12, 12)), for strain-energy bookkeeping."""
        m = self.model
        out = {}
        for name, sl in m.body_elements.items():
            Re = np.einsum("ij,ejk->eik", self.body_rotation[name], m.elem_axes[sl])
            out[name] = (m.elem_dofs[sl], Re, m.k_local[sl])
        return out


def node_operator(structure: Structure, blocks: np.ndarray, joint: float = 1.0
                  ) -> sp.csr_matrix:
    """The reduced-DOF operator applying a 3x3 block per body to every node's translation and
    rotation triples, ``joint`` times identity on elastic joint rotations (the one rotation
    operator): 1 for a rotation (a relative angle about the joint's axis keeps its value in
    any axes), 0 for an operator built of [omega]x (the angle is a scalar, with no cross
    product: a 1 there put 2 M[:, j] omega into the gyroscopic and centrifugal operators).

    With ``blocks`` the body rotations R_b (``body_rotations``), it is the rotation G from
    body-attached to base-frame components, ``u_base = G u_body``; with ``[omega_b]x`` it is
    the angular-velocity operator of the floating-frame equations. G is orthogonal when
    every node keeps its three translations and rotations, or, for a planar structure, when
    the bodies turn about z.

    Parameters
    ----------
    blocks : (B, 3, 3), one per body in scenario order

    Returns
    -------
    csr_matrix, shape (n, n)
    """
    rp = structure.model.rotation
    return sp.csr_matrix((node_operator_values(structure, blocks, joint), rp.indices,
                          rp.indptr), shape=rp.shape)


def node_operator_values(structure: Structure, blocks: np.ndarray, joint: float = 1.0
                         ) -> np.ndarray:
    """The stored entries of :func:`node_operator` (in the order of
    ``structure.model.rotation``), without making the matrix."""
    rp = structure.model.rotation
    blocks = np.asarray(blocks, dtype=float)
    v = np.full(len(rp.body), float(joint))
    m = rp.body >= 0
    v[m] = blocks[rp.body[m], rp.i[m], rp.j[m]]
    return v


def body_rotations(structure: Structure, asm: Assembly) -> np.ndarray:
    """The body rotations of ``asm`` stacked in scenario body order, shape (B, 3, 3)."""
    return np.array([asm.body_rotation[b] for b in structure.model.body_names]).reshape(-1, 3, 3)


def body_axes(structure: Structure, asm: Assembly) -> sp.csr_matrix:
    """The rotation G from body-attached to base-frame components of the reduced DOFs,
    :func:`node_operator` of the body rotations.

    In body axes, a subtree that only turns with its joint keeps the same components, which
    is why the warm starts of the modal database carry modes from one grid point to the next
    as ``G(q_b) G(q_a)^T phi_a``.
    """
    return node_operator(structure, body_rotations(structure, asm))


def assemble(structure: Structure, q: np.ndarray) -> Assembly:
    """K(q) and M(q) of the whole structure with every joint locked or elastic at angles q.

    Parameters
    ----------
    structure
        From :func:`modal_db.structure.build_structure`.
    q
        Joint angles of the scenario's revolute joints, rad, shape (nq,).
    """
    model = structure.model
    scen = structure.scenario
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape[0] != len(scen.movable):
        raise ValueError(f"q has {q.shape[0]} angles; the structure has {len(scen.movable)} "
                         "revolute joints")
    pl = place(structure.tree, q)
    names = model.body_names
    Rb = np.array([pl.rotation[b] for b in names]).reshape(-1, 3, 3)
    nodes_world = np.concatenate([pl.nodes[b] for b in names]).reshape(-1, 3)

    # Every node's triples turned with its body.
    L = nodal_rotation(Rb[model.node_body])

    # The constraint map at q, in base-frame and in body axes, and the reduced matrices:
    # K = T^T K_full T = (L^T T)^T K_body (L^T T), the element matrices never rotated.
    axis = np.einsum("jik,jk->ji", Rb[model.joint_body], model.joint_axis)
    point = np.array([pl.origin[names[b]] for b in model.joint_body]).reshape(-1, 3)
    T = sp.csr_matrix((model.T.values(nodes_world, axis, point), model.T.indices,
                       model.T.indptr), shape=model.T.shape)
    Tb = (L.T @ T).tocsr()
    if model.constraint is not None:
        # The bodies' own constraints act in body axes (modal_db.constraints): their
        # coordinates are the node DOFs turned into body axes and the relative scalars.
        Tb = (model.constraint @ sp.vstack([Tb, model.scalar_select]).tocsr()).tocsr()
        T = (L @ Tb).tocsr()
    Tbt = Tb.T.tocsr()
    ncol = model.n
    jc = model.joint_cols
    Kj = sp.csr_matrix((model.joint_stiffness, (jc, jc)), shape=(ncol, ncol))
    K = Tbt @ model.K_body @ Tb + Kj
    M = Tbt @ model.M_body @ Tb
    K = 0.5 * (K + K.T)
    M = 0.5 * (M + M.T)

    # Rigid field on reduced DOFs: a master column takes the value of its own row.
    R_full = rigid_field(nodes_world, np.zeros(3))
    rigid = np.zeros((ncol, 6))
    is_node = model.master_rows >= 0
    rigid[is_node] = R_full[model.master_rows[is_node]]

    return Assembly(q=q, K=K.tocsr(), M=M.tocsr(), T=T, L=L, model=model,
                    positions=nodes_world, body_rotation=dict(pl.rotation), rigid=rigid)


def axial_forces(structure: Structure, asm: Assembly, u: np.ndarray) -> np.ndarray:
    """Axial force of every element (E,), N, tension positive, for reduced displacements u
    (n,) at ``asm``: ``N = EA / L e_x . (u_2 - u_1)`` with e_x the element axis (the
    displacements read in body axes, where the element axes are stored). For u (n, c),
    c displacement fields at once, (E, c)."""
    return body_axial_forces(structure.model, asm.L.T @ (asm.T @ u))


def body_axial_forces(model: AssemblyModel, ub: np.ndarray) -> np.ndarray:
    """:func:`axial_forces` from the full nodal displacements in body axes, ub (6 N,) or
    (6 N, c): (E,) or (E, c), N."""
    ub = ub.reshape(-1, 6, *np.shape(ub)[1:])
    n1, n2 = model.elem_dofs[:, 0] // 6, model.elem_dofs[:, 6] // 6
    ex = model.elem_axes[:, :, 0]
    stiff = model.axial_stiffness.reshape(-1, *([1] * (ub.ndim - 2)))
    return stiff * np.einsum("ei,ei...->e...", ex, ub[n2, :3] - ub[n1, :3])


def modal_geometric_stiffness(structure: Structure, asm: Assembly, shapes: np.ndarray
                              ) -> np.ndarray:
    """Each element's geometric stiffness per unit axial force in the modes ``shapes``
    (n, k), shape (E, k, k): ``Phi^T K_G(N) Phi = sum_e N_e B_e``, the same sum as
    :func:`geometric_stiffness_matrix` taken element by element, so that many stress states
    cost one contraction each instead of one sparse assembly."""
    model = structure.model
    xb = (asm.L.T @ (asm.T @ shapes))  # (6 N, k), body axes
    xe = xb[model.elem_dofs]  # (E, 12, k)
    return np.einsum("eak,eab,ebl->ekl", xe, model.kg_body, xe, optimize=True)


def geometric_stiffness_matrix(structure: Structure, asm: Assembly, N: np.ndarray
                               ) -> sp.csr_matrix:
    """The geometric stiffness K_G (n, n) of element axial forces N (E,), N, reduced DOFs in
    the base frame: ``T^T L (sum_e N_e k_G,e) L^T T`` with the element matrices of
    :func:`modal_db.beams.geometric_stiffness` (in body axes, built once)."""
    model = structure.model
    kp = model.K_pattern
    G = sp.csr_matrix((kp.data((N[:, None, None] * model.kg_body).ravel()), kp.indices,
                       kp.indptr), shape=kp.shape)
    Tb = (asm.L.T @ asm.T).tocsr()
    out = Tb.T.tocsr() @ G @ Tb
    return (0.5 * (out + out.T)).tocsr()
