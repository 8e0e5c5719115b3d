"""The data of one body's finite-element mesh: :class:`BodyMesh` and the rigid inertias its
nodes carry, and the element axes of two-node elements.

Plain data and one helper; who builds a mesh is :mod:`modal_db.mesh` (TOML bodies),
:mod:`modal_db.nastran_mesh` (decks) and :mod:`modal_db.matrices` (exported matrices). This
module imports nothing of the package but the beam section, so that every builder can use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .beams import Section


@dataclass(frozen=True)
class Inertia:
    """A rigid inertia carried by a node: mass (kg), offset of its centre of mass from the node
    (m, body frame) and inertia about its centre of mass (kg m^2, body axes)."""

    node: int
    mass: float
    offset: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class BodyMesh:
    """Nodes and elements of one body.

    Attributes
    ----------
    name : str
    nodes : ndarray, shape (n, 3)
        Node positions in the body frame, m.
    elements : ndarray of int, shape (e, 2)
        Node indices of each two-node element.
    sections : tuple of Section, length e
    axes : ndarray, shape (e, 3, 3)
        Columns are the element's local x (node 1 to node 2), y and z axes in the body frame.
    root_nodes : ndarray of int
        Nodes tied to the body's parent joint: the frame origin for beams and rigid bodies, the
        whole root face for a lattice.
    inertias : tuple of Inertia
        Rigid inertias (the rigid body itself, point masses) carried by nodes.
    element_matrices : (k, m, kg) or None
        Element-axis stiffness, mass and geometric stiffness per unit axial force of every
        element, each (e, 12, 12), when the elements are not the frame elements of their
        sections (a Nastran deck's); None: from ``sections`` (:mod:`modal_db.beams`).
    direct_stiffness, direct_mass : csr_matrix (6 n, 6 n) or None
        Stiffness and mass given directly, body axes, added to the elements' (a deck's
        springs, exported matrices).
    constraint : modal_db.constraints.BodyConstraint or None
        The body's DOFs from its coordinates (rigid links, missing or massless DOFs).
    node_ids : tuple of int or None
        The file's ids of the nodes (GRID ids), for messages; None for TOML bodies.
    id_label : str
        What messages call a node of the file: ``"GRID"`` (a deck) or ``"node"``.
    links : ndarray of int, shape (l, 2), or None
        Node pairs drawn as lines besides the elements: a deck's rigid links, the stiffness
        couplings of exported matrices.
    """

    name: str
    nodes: np.ndarray
    elements: np.ndarray
    sections: tuple[Section, ...]
    axes: np.ndarray
    root_nodes: np.ndarray
    inertias: tuple[Inertia, ...]
    element_matrices: tuple | None = None
    direct_stiffness: sp.csr_matrix | None = None
    direct_mass: sp.csr_matrix | None = None
    constraint: object | None = None
    node_ids: tuple[int, ...] | None = None
    links: np.ndarray | None = None
    id_label: str = "node"

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def flexible(self) -> bool:
        """Elements or a stiffness of its own (a rigid body has neither)."""
        return len(self.elements) > 0 or self.direct_stiffness is not None

    @property
    def edges(self) -> np.ndarray:
        """Node pairs to draw, shape (k, 2): the elements, then the links."""
        if self.links is None or not len(self.links):
            return self.elements
        return np.concatenate([self.elements.reshape(-1, 2), self.links]).astype(int)

    def node_name(self, i: int) -> str:
        """How a message names node i: ``GRID 12`` or ``node 12`` for a file's node (its id),
        ``node 3`` (its index) for a TOML body's."""
        return (f"{self.id_label} {self.node_ids[i]}" if self.node_ids is not None
                else f"node {i}")

    def nearest_node(self, point: np.ndarray) -> int:
        """Index of the node nearest ``point`` (body frame, m)."""
        return int(np.argmin(np.linalg.norm(self.nodes - np.asarray(point), axis=1)))

    def mass(self) -> float:
        """Total mass, kg: rho A L of every element plus the rigid inertias."""
        lengths = np.linalg.norm(self.nodes[self.elements[:, 1]] - self.nodes[self.elements[:, 0]],
                                 axis=1) if len(self.elements) else np.zeros(0)
        return float(sum(s.rho * s.A * L for s, L in zip(self.sections, lengths))
                     + sum(i.mass for i in self.inertias))


def element_axes(d: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """Orthonormal element frame, columns (x, y, z): x along ``d``, y from ``y_hint`` made normal
    to x. Shapes (e, 3) in, (e, 3, 3) out."""
    x = d / np.linalg.norm(d, axis=1, keepdims=True)
    y = y_hint - np.sum(y_hint * x, axis=1, keepdims=True) * x
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=2)
