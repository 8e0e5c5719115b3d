"""Finite-element meshes of single bodies, in the body frame.

A :class:`BodyMesh` is the geometry of one body's nodes and elements, independent of the
configuration: node positions in the body frame, element connectivity, sections and element
axes. Beams get a uniform mesh with extra nodes where points or attachments fall between
nodes; lattices are generated from their parameters; a rigid body is a single node at its
frame origin carrying its inertia. Nothing here knows about joints or Pinocchio.

Bodies read from other tools carry more than sections: a Nastran deck's elements bring their
own element matrices (Nastran's mass conventions, :mod:`modal_db.nastran_mesh`), its springs
and exported matrices a stiffness and mass given directly in body axes (a superelement,
:mod:`modal_db.matrices`), and its rigid links or a matrix file's missing DOFs a constraint
(:mod:`modal_db.constraints`). These fields are None for the bodies of a TOML scenario.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from .beams import Section
from .scenario import BeamSpec, LatticeSpec, RigidSpec
from .specs import MatricesSpec, NastranSpec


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


def beam_mesh(spec: BeamSpec, stations: list[float]) -> BodyMesh:
    """Uniform mesh of ``spec.elements`` elements, plus nodes at ``stations`` (m along the axis)
    that fall more than 1e-6 L from an existing node."""
    L = spec.length
    s = list(np.linspace(0.0, L, spec.elements + 1))
    for st in stations:
        st = min(max(st, 0.0), L)
        if min(abs(st - x) for x in s) > 1e-6 * L:
            s.append(st)
    s = np.array(sorted(s))
    d = np.array(spec.direction)
    nodes = s[:, None] * d[None, :]
    n = len(s)
    elements = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    axes = element_axes(np.tile(d, (n - 1, 1)), np.tile(np.array(spec.section_y), (n - 1, 1)))
    return BodyMesh(spec.name, nodes, elements, (spec.section,) * (n - 1), axes,
                    np.array([0]), ())


def rigid_mesh(spec: RigidSpec) -> BodyMesh:
    """A single node at the body origin carrying the body's inertia."""
    inertia = Inertia(0, spec.mass, np.array(spec.com), np.array(spec.inertia))
    return BodyMesh(spec.name, np.zeros((1, 3)), np.zeros((0, 2), dtype=int), (),
                    np.zeros((0, 3, 3)), np.array([0]), (inertia,))


def lattice_mesh(spec: LatticeSpec) -> BodyMesh:
    """Square lattice boom along body x: corner longerons, batten squares, one diagonal per face
    per bay (alternating), each member split into ``elements_per_member`` elements."""
    h = spec.width / 2.0
    corners = np.array([[0, -h, -h], [0, h, -h], [0, h, h], [0, -h, h]], dtype=float)
    nodes = [corners + [k * spec.bay_length, 0.0, 0.0] for k in range(spec.bays + 1)]
    nodes = list(np.concatenate(nodes))

    def cid(k: int, c: int) -> int:
        return 4 * k + c

    members = []
    for k in range(spec.bays + 1):
        members += [(cid(k, c), cid(k, (c + 1) % 4)) for c in range(4)]  # battens
        if k < spec.bays:
            members += [(cid(k, c), cid(k + 1, c)) for c in range(4)]  # longerons
            for c in range(4):  # diagonals, alternating per bay so the bracing is symmetric
                a, b = (c, (c + 1) % 4) if k % 2 == 0 else ((c + 1) % 4, c)
                members.append((cid(k, a), cid(k + 1, b)))
    epm = spec.elements_per_member
    elements = []
    for a, b in members:
        chain = [a]
        for i in range(1, epm):
            nodes.append(nodes[a] + (nodes[b] - nodes[a]) * i / epm)
            chain.append(len(nodes) - 1)
        chain.append(b)
        elements += list(zip(chain[:-1], chain[1:]))
    nodes = np.array(nodes)
    elements = np.array(elements, dtype=int)
    d = nodes[elements[:, 1]] - nodes[elements[:, 0]]
    dn = d / np.linalg.norm(d, axis=1, keepdims=True)
    # Section y: body z x axis, or body y for members along z (tubes: the choice is immaterial).
    hint = np.cross(np.array([0.0, 0.0, 1.0]), dn)
    along_z = np.linalg.norm(hint, axis=1) < 1e-9
    hint[along_z] = [0.0, 1.0, 0.0]
    axes = element_axes(d, hint)
    return BodyMesh(spec.name, nodes, elements, (spec.section,) * len(elements), axes,
                    np.arange(4), ())


def body_mesh(spec, stations: list[float]) -> BodyMesh:
    """Mesh of any body spec; ``stations`` only matter for beams."""
    if isinstance(spec, BeamSpec):
        return beam_mesh(spec, stations)
    if isinstance(spec, RigidSpec):
        return rigid_mesh(spec)
    if isinstance(spec, LatticeSpec):
        return lattice_mesh(spec)
    if isinstance(spec, NastranSpec):
        from .nastran_mesh import deck_mesh
        return deck_mesh(spec)
    if isinstance(spec, MatricesSpec):
        from .matrices import matrices_mesh
        return matrices_mesh(spec)
    raise TypeError(f"unknown body spec {type(spec).__name__}")


def with_inertias(mesh: BodyMesh, extra: list[Inertia]) -> BodyMesh:
    """The same mesh carrying more rigid inertias."""
    return replace(mesh, inertias=mesh.inertias + tuple(extra))
