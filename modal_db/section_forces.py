"""Section forces of the beam elements: what the modes and the static loads do inside a beam.

Mode-displacement recovery (Craig & Kurdila, Fundamentals of Structural Dynamics, 2nd ed.,
2006, Ch. 11, the mode-displacement and mode-acceleration methods; the element forces of the
displacement method, Przemieniecki, Theory of Matrix Structural Analysis, 1968, Ch. 6): an
element's end forces are its stiffness applied to its end displacements in element axes,

    f_e = k_e Lambda_e^T u_e    (12,),  Lambda_e = diag(A_e, A_e, A_e, A_e),

A_e the element's axes (columns x, y, z) in its body's axes and u_e the element's nodal DOFs
in body axes. f_e holds the forces and moments the two nodes apply to the element, so the
internal resultants at its two ends, **the force and moment that the part of the beam beyond
the section (towards end 2) applies to the part before it**, are

    s_e = [-f_e[0:6], f_e[6:12]]  (2, 6): N, V_y, V_z, T, M_y, M_z at end 1 and end 2,

in element axes: N > 0 is tension, M_z bends in the element's x-y plane (a cantilever along
x loaded by P along y at its tip has M_z = P L at the root, V_y = P). Element axes turn with
their body, so the maps are body-fixed and are blended along a slew like scalars.

The element's stiffness is self-equilibrated (its rigid motions are in its null space), so
the forces at end 2 follow from those at end 1 and the element's length l (:func:`both_ends`):

    N, V_y, V_z, T equal at both ends,  M_y2 = M_y1 + l V_z,  M_z2 = M_z1 - l V_y,

and the database keeps end 1 only. For a unit modal coordinate this is the map S_k (per grid
point, ``section_forces``, (E, 6, m)); the section forces of a field eta are
sum_k S_k eta_k (mode displacement). Mode acceleration (Craig & Kurdila, Ch. 11) replaces
the truncated modal sum by the static response to the forcing F(t) and the modes'
inertia:

    u = K^-1 F(t) - sum_k phi_k eta''_k / omega_k^2,

which, with eta''_k = phi_k^T F - omega_k^2 eta_k (undamped), is
u = sum_k phi_k eta_k + (K^-1 F - sum_k phi_k phi_k^T F / omega_k^2): the modal part plus
the static response of the modes left out. F is the quasistatic model's forcing,
f_ext - T^T M_full a_r, a sum of known columns times known scalars (the loads' unit vectors
times their profile values, the rigid accelerations' loads times -q'' and -q'_i q'_j); the
database stores each column's static section forces (``static_section_forces``, (E, 6, C),
C = L + nq + nq^2, end 1) and the run combines them. A free base has no K^-1 (the rigid
modes); it gets mode displacement only (C = 0).

What the end forces are: the element's nodal forces. Where a load is spread along the
element (the inertia of a distributed mass), they differ from the exact internal resultant
at the node by the element's share of that load, a difference that vanishes as the mesh is
refined; for a rod the two end values are the element's mean axial force.

Bodies: every element of the model (beams, lattice members, a deck's bars and beams, in
the element axes of the mesh, not Nastran's own sign convention); exported matrices have no
elements and so no section forces.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from .assembly import Assembly
from .frames import turn_nodal
from .loads import load_vector
from .reduced import inertial_fields
from .structure import Structure

#: The six resultants at each end, in element axes, and their units.
COMPONENTS = ("N", "Vy", "Vz", "T", "My", "Mz")
UNITS = ("N", "N", "N", "N m", "N m", "N m")


def body_axes_field(structure: Structure, asm: Assembly, u: np.ndarray) -> np.ndarray:
    """Reduced displacements u (n, c) as every node's DOFs in its body's axes, (6 N, c)."""
    names = list(structure.meshes)
    Rn = np.array([asm.body_rotation[names[b]] for b in asm.node_body]).reshape(-1, 3, 3)
    return turn_nodal(Rn, asm.T @ u, True)


def element_section_forces(structure: Structure, xb: np.ndarray) -> np.ndarray:
    """Section forces s_e of the module docstring for body-axes nodal fields.

    Parameters
    ----------
    xb : (6 N, c) every node's displacement (m) and rotation (rad) in its body's axes

    Returns
    -------
    (E, 2, 6, c) N and N m: N, V_y, V_z, T, M_y, M_z at end 1 and end 2, element axes
    """
    model = structure.model
    c = xb.shape[1]
    if model.elem_dofs.shape[0] == 0:
        return np.zeros((0, 2, 6, c))
    xe = xb[model.elem_dofs].reshape(-1, 4, 3, c)  # (E, 4 triples, 3, c)
    # Lambda^T: body-axes triples into element axes, A^T v (A's columns are the axes).
    local = np.einsum("eji,epjc->epic", model.elem_axes, xe).reshape(-1, 12, c)
    f = np.matmul(model.k_local, local).reshape(-1, 2, 6, c)
    f[:, 0] *= -1.0  # end 1: the resultant on the part before the section is -f_1
    return f


#: Nastran's element force components at each end of a CBAR, CBEAM or CROD (the f06's
#: FORCES IN BAR / BEAM ELEMENTS columns, per end): bending moments in plane 1 and plane 2,
#: shears in plane 1 and plane 2, axial force, torque.
NASTRAN_COMPONENTS = ("M1", "M2", "V1", "V2", "F", "T")


def nastran_element_forces(s: np.ndarray) -> np.ndarray:
    """Section forces (..., 2, 6) (N, V_y, V_z, T, M_y, M_z at end 1 and end 2, element
    axes, as :func:`element_section_forces`) in Nastran's CBAR / CBEAM convention,
    (..., 2, 6): M1, M2, V1, V2, axial force, torque at end A (end 1, GA) and end B.

    Nastran's element axes are ours for a deck's element (x from GA to GB, y from the
    orientation vector, z = x cross y; :mod:`modal_db.nastran_mesh`), plane 1 being x-y and
    plane 2 x-z. Its signs, derived by hand from a published MSC Nastran 2005 f06 (a CBAR
    clamped at end B: K_e of the f06's own displacements at end A against its FORCES IN BAR
    ELEMENTS row and its SPC forces; ``tests/test_joint_reactions.py``), are

        M1 = M_z,  M2 = -M_y,  V1 = V_y,  V2 = V_z,  F = N (tension),  T = T,

    our resultants being those the part beyond the section applies to the part before it.
    The same holds for a CBEAM's end stations in that f06 (its SPC forces). A CROD carries
    F and T alone. The f06 prints a CBAR's shears and axial force once: those at end A."""
    s = np.asarray(s, float)
    return np.stack([s[..., 5], -s[..., 4], s[..., 1], s[..., 2], s[..., 0], s[..., 3]],
                    axis=-1)


def element_lengths(structure: Structure) -> np.ndarray:
    """Every element's length (E,), m, in the model's element order (bodies in scenario
    order, each mesh's elements in order)."""
    out = [np.linalg.norm(m.nodes[m.elements[:, 1]] - m.nodes[m.elements[:, 0]], axis=1)
           for m in structure.meshes.values() if len(m.elements)]
    return np.concatenate(out) if out else np.zeros(0)


def both_ends(end1: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Section forces at both ends, (..., E, 2, 6), from those at end 1 (..., E, 6) and the
    elements' lengths (E,) m, by the element's equilibrium (module docstring)."""
    out = np.stack([end1, end1], axis=-2)
    out[..., 1, 4] += lengths * end1[..., 2]
    out[..., 1, 5] -= lengths * end1[..., 1]
    return out


def modal_section_forces(structure: Structure, asm: Assembly, shapes: np.ndarray
                         ) -> np.ndarray:
    """S_k at end 1, (E, 6, k): section forces per unit modal coordinate of reduced shapes
    (n, k) (N or N m per kg^0.5 m)."""
    return element_section_forces(structure, body_axes_field(structure, asm, shapes))[:, 0]


def forcing_columns(structure: Structure, asm: Assembly) -> np.ndarray:
    """The reduced forcing columns whose static responses mode acceleration needs, (n, C):
    each ``[loads]`` entry per unit magnitude (L), then ``T^T M_full J`` per unit joint
    acceleration (nq), then the velocity products ``T^T (M_full dJ_i/dq_j + g_ij)``
    (nq^2, column ``L + nq + i nq + j``): the columns of the database's load maps,
    ``rigid_influence`` and ``velocity_influence`` (:func:`modal_db.reduced.point_data`).
    The forcing is ``sum_l p_l F_l - sum_j q''_j F_j - sum_ij q'_i q'_j F_ij``."""
    nq = asm.q.size
    loads = structure.scenario.loads
    lv = [load_vector(structure, asm, ld) for ld in loads]
    inert = inertial_fields(structure, asm)[:, :nq + nq * nq]
    return np.column_stack(lv + [inert]) if lv else inert


def static_section_forces(structure: Structure, asm: Assembly) -> np.ndarray:
    """Section forces at end 1 of the static response K^-1 F_c to every forcing column of
    :func:`forcing_columns`, (E, 6, C), N and N m per unit of each column's scalar; C = 0
    for a free base (K is singular)."""
    F = forcing_columns(structure, asm)
    if asm.free or F.shape[1] == 0:
        return np.zeros((structure.model.elem_dofs.shape[0], 6, 0))
    u = spla.splu(asm.K.tocsc()).solve(np.asarray(F, float))
    return element_section_forces(structure, body_axes_field(structure, asm, u))[:, 0]
