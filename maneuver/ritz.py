"""Reduced models of the whole structure: system modes, the paper's component modes, and
Craig-Bampton synthesis, all as modal sets of the same reduced FE model.

Each method yields a :class:`ReducedModel`: a basis of the reduced DOFs, and the modes of the
Rayleigh-Ritz problem on it, ``(B^T K B) x = omega^2 (B^T M B) x``. Solving that small problem
once is exact linear algebra, so all methods integrate with the same exact modal update and
differ only in their basis:

* system modes: B = the lowest system modes (the Ritz problem is then already diagonal);
* component modes, as in the paper: each body's own modes under its scenario interface
  (B1: clamped with the outboard inertia; B2: clamped), with the paper's consistent
  kinematics, Eqs. (2) and (4): an appendage's frame moves with the displacement and the
  elastic slope of its parent's attachment point, C_a^c(p). Linearised, a parent mode carries
  every body outboard of it rigidly; an appendage mode is zero on the bodies inboard of it;
* Craig-Bampton: per body, fixed-interface modes with every interface node held, plus one
  static constraint mode per interface DOF, ``Psi = -K_ii^-1 K_ib`` over the whole structure
  (K_ii is block-diagonal by body, so this is the per-body condensation assembled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from modal_db.assembly import Assembly
from modal_db.components import component_modes, constraint_modes
from modal_db.errors import ModeCountError, ModelError
from modal_db.frames import skew
from modal_db.modes import eigen_pairs, system_modes
from modal_db.structure import Structure


@dataclass(frozen=True)
class ReducedModel:
    """A modal set of the reduced FE model.

    Attributes
    ----------
    name : str
    omega : ndarray, shape (k,), rad/s
    shapes : ndarray, shape (n, k)
        Mass-normalised modes of the Ritz problem, expressed on the reduced DOFs.
    basis_size : int
        Number of Ritz vectors (k).
    """

    name: str
    omega: np.ndarray
    shapes: np.ndarray

    @property
    def basis_size(self) -> int:
        return self.shapes.shape[1]


def ritz(name: str, asm: Assembly, B: np.ndarray) -> ReducedModel:
    """Rayleigh-Ritz on basis B (n, m): modes of (B^T K B, B^T M B), mapped back to B x."""
    # Orthonormalise first: component bases can be nearly dependent (e.g. a constraint mode
    # and a low fixed-interface mode), which would make B^T M B ill-conditioned.
    Q, _ = np.linalg.qr(B)
    Kr = Q.T @ (asm.K @ Q)
    Mr = Q.T @ (asm.M @ Q)
    lam, X = sla.eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
    if lam[0] <= 0:
        raise ModelError(f"{name}: the reduced stiffness is singular (a basis that allows rigid "
                         "motion); this method needs a clamped structure")
    return ReducedModel(name, np.sqrt(lam), Q @ X)


def system_mode_model(asm: Assembly, count: int) -> ReducedModel:
    ms = system_modes(asm, count)
    return ReducedModel(f"system modes ({count})", ms.omega, ms.shapes)


def _follow_outboard(structure: Structure, asm: Assembly, body: str, u: np.ndarray) -> None:
    """Fill, in place, the full DOFs u (n_full, k) of every body outboard of ``body`` with the
    rigid motion of its attachment point: u_P = u_n + theta_n x r, theta_P = theta_n."""
    inside = {body}
    for att in structure.attachments:  # topological order
        if att.parent not in inside:
            continue
        inside.add(att.child)
        pn = att.parent_node
        r = asm.body_rotation[att.parent] @ att.parent_offset
        up = u[6 * pn:6 * pn + 3] - skew(r) @ u[6 * pn + 3:6 * pn + 6]
        th = u[6 * pn + 3:6 * pn + 6]
        point = asm.positions[pn] + r
        off = structure.node_offset[att.child]
        for i in range(structure.meshes[att.child].n_nodes):
            d = asm.positions[off + i] - point
            u[6 * (off + i):6 * (off + i) + 3] = up - skew(d) @ th
            u[6 * (off + i) + 3:6 * (off + i) + 6] = th


def component_mode_model(structure: Structure, asm: Assembly, per_body: int) -> ReducedModel:
    """The paper's component-mode model with ``per_body`` modes per flexible body."""
    vectors = []
    for body, mesh in structure.meshes.items():
        if not mesh.flexible:
            continue  # rigid: carried by its parent's modes
        spec = structure.scenario.component(body)
        if spec.interface not in ("clamped", "clamped-outboard-inertia",
                                  "clamped-outboard-rigid"):
            raise ModelError(f"the component-mode method needs a clamped interface for "
                             f"{body!r}; [components.{body}] interface is {spec.interface!r}")
        cm = component_modes(structure, asm, body, spec.interface, per_body)
        u = np.zeros((structure.n_full_dofs, cm.shapes.shape[1]))
        u[cm.dofs] = cm.shapes
        _follow_outboard(structure, asm, body, u)
        vectors.append(_reduced(asm, u))
    return ritz(f"component modes ({per_body}/body)", asm, np.hstack(vectors))


def _reduced(asm: Assembly, u: np.ndarray) -> np.ndarray:
    """Reduced DOFs of a constraint-consistent full field: each master takes its own row;
    elastic joint rotations are zero (the joint moves as locked)."""
    x = np.zeros((asm.n, u.shape[1]))
    node = asm.master_rows >= 0
    x[node] = u[asm.master_rows[node]]
    return x


def interface_dofs(structure: Structure, asm: Assembly) -> np.ndarray:
    """Reduced DOFs shared between bodies: the master DOFs of every attachment node of a joint
    between two bodies, every elastic joint rotation and every relative scalar of a body's
    own constraint (a deck's hinge), which belong to no body's nodes."""
    nodes = {a.parent_node for a in structure.attachments if a.parent != "base"}
    rows = asm.master_rows
    sel = np.isin(np.where(rows >= 0, rows // 6, -1), list(nodes)) & (rows >= 0)
    return np.flatnonzero(sel | (rows < 0))


def craig_bampton_model(structure: Structure, asm: Assembly, per_body: int) -> ReducedModel:
    """Craig-Bampton synthesis with ``per_body`` fixed-interface modes per flexible body."""
    if asm.free:
        raise ModelError("Craig-Bampton synthesis is implemented for clamped structures only")
    b = interface_dofs(structure, asm)
    i = np.setdiff1d(np.arange(asm.n), b)
    K, M = sp.csr_matrix(asm.K), sp.csr_matrix(asm.M)
    psi = constraint_modes(K, i, b)
    body_of = np.where(asm.master_rows >= 0, asm.node_body[asm.master_rows // 6], -1)
    vectors = []
    for ib in range(len(structure.meshes)):
        dofs = i[body_of[i] == ib]
        if len(dofs) == 0:
            continue
        if per_body > len(dofs) - 1:  # (once capped silently, to a basis of every DOF)
            raise ModeCountError(per_body, len(dofs) - 1)
        lam, V, _, _ = eigen_pairs(K[dofs][:, dofs], M[dofs][:, dofs], per_body)
        phi = np.zeros((asm.n, V.shape[1]))
        phi[dofs] = V
        vectors.append(phi)
    return ritz(f"Craig-Bampton ({per_body}/body)", asm, np.hstack(vectors + [psi]))
