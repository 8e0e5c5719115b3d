"""The second-order kinematics of bent beams: the foreshortening a linear model leaves out.

A linear model moves every material point along the tangent of its motion: a beam that
bends by w keeps its length along its axis to first order, so its tip does not come back
towards the root. An inextensible beam does: the arc keeps its length, the chord shortens
by (Przemieniecki, Theory of Matrix Structural Analysis, 1968, Sec. 15.2)

    delta = 1/2 int_0^l (v'^2 + w'^2) dx = 1/2 d^T k_G d,

with k_G the element's geometric stiffness per unit axial force in the cubic bending shapes
(:func:`modal_db.beams.geometric_stiffness`) without its torsion (Wagner) part, since a
twist does not shorten a beam. A point P then moves, on top of its linear displacement, by

    u2(P) = - sum_{e on the path from the root to P} delta_e a_e,

a_e the element's axis in the base frame: each element on the way shortens along itself
and carries everything beyond it back. In the modes Phi of a configuration (d_e = X_e eta)
this is a quadratic form per point and component,

    u2(P)_c = eta^T S_Pc eta,   S_Pc = -1/2 sum_e W_Pe a_ec X_e^T k_G,e X_e   (k x k),

which the modal database stores per grid point (``second_order``, shape (P, 3, k, k)), and
which the full-order references apply to their own field (:func:`second_order_displacement`,
the same sums with k = 1).

On the shipped unfold this is what separates the linear models from the geometrically
exact engine at large deflection: 13.8 % of the peak at a 2.5 s unfold (2.6 m of tip
deflection on a 10 m arm), where the term itself is 13.8 % (docs/slew-simulation.md,
"Second-order kinematics"; ``tests/test_second_order.py``).

What it does not hold: the second-order motion through rigid bodies (a rigid offset r
turned by an elastic rotation theta moves by -|theta|^2 r_perp / 2) and through bodies
without beam elements on the path (decks' springs, exported matrices), and the dynamic
effects of large deflection (the inertia of the foreshortening, the turning of the loads):
those remain in the error estimate's "beyond second order" part.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .assembly import Assembly
from .frames import BASE
from .structure import Structure


def path_elements(structure: Structure) -> np.ndarray:
    """Which elements lie on the path from the structure's root to each named point, (P, E)
    of 0.0 / 1.0 (scenario point order, the model's element order).

    Within a body the path runs from the body's root node (where its joint holds it) to the
    node of the point or of the child's attachment, through the body's elements (breadth
    first: the shortest path, the only one in a tree of beams; in a lattice one of several,
    which is as good as any for an estimate of this size); then on through the parent, to
    the base. Bodies without elements (rigid bodies) add nothing.
    """
    scen, model = structure.scenario, structure.model
    E = model.elem_dofs.shape[0]
    enodes = model.elem_dofs[:, [0, 6]] // 6  # (E, 2) global nodes
    parent_of = {a.child: a for a in structure.attachments}
    out = np.zeros((len(scen.points), E))
    for p, spec in enumerate(scen.points):
        body, (node, _) = spec.body, structure.node_index(spec.body, np.array(spec.at))
        while body != BASE:
            sl = model.body_elements[body]
            mesh = structure.meshes[body]
            roots = [structure.node_offset[body] + int(r) for r in mesh.root_nodes]
            for e in _chain(enodes, sl, roots, node):
                out[p, e] = 1.0
            att = parent_of[body]
            body, node = att.parent, att.parent_node
    return out


def _chain(enodes: np.ndarray, sl: slice, roots: list[int], target: int) -> list[int]:
    """Elements of one body (``sl``) on a shortest path from any of its roots to ``target``
    (global nodes); none if the body has no elements or no root (a free body's hub)."""
    idx = range(sl.start, sl.stop)
    if not len(idx) or not roots:
        return []
    adj: dict[int, list[tuple[int, int]]] = {}
    for e in idx:
        a, b = int(enodes[e, 0]), int(enodes[e, 1])
        adj.setdefault(a, []).append((b, e))
        adj.setdefault(b, []).append((a, e))
    came: dict[int, tuple[int, int]] = {r: (-1, -1) for r in roots}
    todo = deque(roots)
    while todo and target not in came:
        n = todo.popleft()
        for m, e in adj.get(n, ()):
            if m not in came:
                came[m] = (n, e)
                todo.append(m)
    out, n = [], target
    while n in came and came[n][0] >= 0:
        n, e = came[n]
        out.append(e)
    return out


def bending_kg(structure: Structure) -> np.ndarray:
    """Each element's k_G per unit axial force without its torsion part, body axes, (E, 12,
    12). The Wagner term is rt [[1, -1], [-1, 1]] on the rotations about the element's axis
    a (body frame): rt = a^T k_G[3:6, 3:6] a, since the bending rows add nothing there."""
    model = structure.model
    kg = model.kg_body.copy()
    a = model.elem_axes[:, :, 0]  # (E, 3)
    rt = np.einsum("ei,eij,ej->e", a, kg[:, 3:6, 3:6], a)
    aa = rt[:, None, None] * np.einsum("ei,ej->eij", a, a)
    for r, c, s in ((3, 3, 1.0), (9, 9, 1.0), (3, 9, -1.0), (9, 3, -1.0)):
        kg[:, r:r + 3, c:c + 3] -= s * aa
    return kg


def second_order_maps(structure: Structure, asm: Assembly, shapes: np.ndarray,
                      path: np.ndarray | None = None) -> np.ndarray:
    """S_Pc of the module docstring, (P, 3, k, k), base frame, 1/m per unit modal
    coordinate squared: ``u2(P)_c = eta^T S[P, c] eta`` for the reduced-DOF shapes (n, k).
    ``path``: :func:`path_elements`, if already at hand."""
    model = structure.model
    W = path_elements(structure) if path is None else path
    shapes = np.asarray(shapes, dtype=float).reshape(asm.n, -1)
    rot = np.stack([asm.body_rotation[b] for b in model.body_names])  # (B, 3, 3)
    return body_second_order_maps(structure, asm.L.T @ (asm.T @ shapes), rot, W)


def body_second_order_maps(structure: Structure, xb: np.ndarray, rotation: np.ndarray,
                           path: np.ndarray, kg: np.ndarray | None = None) -> np.ndarray:
    """:func:`second_order_maps` from the shapes' full nodal DOFs in body axes, xb (6 N, k),
    and the bodies' rotations (B, 3, 3) (what the full-order references hold at every
    step); ``kg``: :func:`bending_kg`, if already at hand."""
    model = structure.model
    k = xb.shape[1]
    if path.shape[0] == 0 or path.shape[1] == 0:
        return np.zeros((path.shape[0], 3, k, k))
    xe = xb[model.elem_dofs]  # (E, 12, k)
    # X_e^T k_G,e X_e by batched products: einsum's contraction search cost more than the
    # sums for one shape (300 us against 20 us on the 48-DOF unfold).
    B = np.matmul(xe.transpose(0, 2, 1),
                  np.matmul(bending_kg(structure) if kg is None else kg, xe))  # (E, k, k)
    axis = np.einsum("eij,ej->ei", rotation[model.elem_body], model.elem_axes[:, :, 0])
    S = -0.5 * np.tensordot(path[:, :, None] * axis[None], B, axes=([1], [0]))
    return 0.5 * (S + np.swapaxes(S, -1, -2))


def second_order_displacement(structure: Structure, asm: Assembly, u: np.ndarray,
                              path: np.ndarray | None = None) -> np.ndarray:
    """u2 of every named point (P, 3), m, base frame, for reduced displacements u (n,): the
    quadratic forms of :func:`second_order_maps` with the field itself as its one shape."""
    u = np.asarray(u, dtype=float).reshape(-1)
    return second_order_maps(structure, asm, u[:, None], path)[:, :, 0, 0]
