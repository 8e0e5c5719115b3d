"""Finite-element meshes of single bodies, in the body frame.

A :class:`BodyMesh` (:mod:`modal_db.bodymesh`, re-exported here) is the geometry of one body's
nodes and elements, independent of the configuration: node positions in the body frame,
element connectivity, sections and element axes. Beams get a uniform mesh with extra nodes
where points or attachments fall between nodes; lattices are generated from their parameters;
a rigid body is a single node at its frame origin carrying its inertia. Nothing here knows
about joints or Pinocchio.

Bodies read from other tools carry more than sections: a Nastran deck's elements bring their
own element matrices (Nastran's mass conventions, :mod:`modal_db.nastran_mesh`), its springs
and exported matrices a stiffness and mass given directly in body axes (a superelement,
:mod:`modal_db.matrices`), and its rigid links or a matrix file's missing DOFs a constraint
(:mod:`modal_db.constraints`). These fields are None for the bodies of a TOML scenario.
:func:`body_mesh` meshes any body spec, handing decks and matrices to their modules.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .bodymesh import BodyMesh, Inertia, element_axes
from .scenario import BeamSpec, LatticeSpec, RigidSpec
from .specs import MatricesSpec, NastranSpec

__all__ = ["BodyMesh", "Inertia", "element_axes", "beam_mesh", "rigid_mesh", "lattice_mesh",
           "body_mesh", "with_inertias"]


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
