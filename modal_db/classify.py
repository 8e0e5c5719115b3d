"""Names for modes: which body dominates and what kind of motion it is.

A mode is attributed to the body (or elastic joint) that stores the largest share of its strain
energy, and named after the deformation that dominates there. For a beam the element strain
energy splits exactly into axial, torsion and the two bending planes, because the element
stiffness is block-diagonal in those DOF groups (see :mod:`modal_db.beams`). For a lattice the
members' strain says little about the boom's global shape, so the boom's corner nodes are fitted
station by station with a rigid section motion (translation and twist) and the kinetic share of
each global motion names the mode. Stiffness given directly counts as one more group of its
body: ``spring`` for a deck's springs, ``elastic`` for exported matrices. Purely descriptive:
nothing downstream depends on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import Assembly
from .scenario import LatticeSpec
from .structure import Structure

#: Bodies whose strain energy in a mode is within this fraction of the largest are a tie
#: (mirror images): far above round-off (1e-12 here), far below any real asymmetry.
TIE = 1e-6

_GROUPS = {
    "axial": [0, 6],
    "torsion": [3, 9],
    "bending_z": [1, 5, 7, 11],  # in the element x-y plane, about the section z axis
    "bending_y": [2, 4, 8, 10],  # in the element x-z plane, about the section y axis
}


@dataclass(frozen=True)
class ModeLabel:
    """``where`` (a body or joint name), ``kind`` (e.g. "in-plane bending") and the share of the
    mode's strain energy stored in ``where`` (0..1)."""

    where: str
    kind: str
    share: float

    def __str__(self) -> str:
        return f"{self.where} {self.kind}"


def strain_energy_by_group(asm: Assembly, u: np.ndarray, joint_angles: dict | None = None
                           ) -> dict[tuple[str, str], np.ndarray]:
    """Strain energy 1/2 u^T k u of each (body, group) and (joint, "joint"), per shape.

    Parameters
    ----------
    u : ndarray, shape (n_full, k)
        Full nodal DOFs of k shapes.
    joint_angles
        Joint -> (k,) elastic joint rotations of the shapes, rad.

    Returns
    -------
    dict (where, group) -> ndarray (k,), J per unit modal amplitude.
    """
    out = {}
    for body, (dofs, Re, kl) in asm.elements.items():
        if len(dofs) == 0:
            continue
        ue = u[dofs]  # (e, 12, k)
        ul = np.einsum("eji,eajk->eaik", Re, ue.reshape(-1, 4, 3, ue.shape[-1]))
        ul = ul.reshape(-1, 12, ue.shape[-1])
        for g, idx in _GROUPS.items():
            ug = ul[:, idx, :]
            kg = kl[:, idx][:, :, idx]
            out[(body, g)] = 0.5 * np.einsum("eik,eij,ejk->k", ug, kg, ug)
    Kd = asm.model.extra_stiffness
    if Kd is not None:
        # Stiffness given directly (a deck's springs, exported matrices), in body axes.
        ub = asm.L.T @ u
        for b, body in enumerate(asm.model.body_names):
            rows = (6 * np.flatnonzero(asm.node_body == b)[:, None] + np.arange(6)).ravel()
            Kb = Kd[rows][:, rows]
            if Kb.nnz == 0:
                continue
            group = "spring" if (asm.model.elem_body == b).any() else "elastic"
            out[(body, group)] = 0.5 * np.einsum("ik,ik->k", ub[rows], Kb @ ub[rows])
    for joint, alpha in (joint_angles or {}).items():
        out[(joint, "joint")] = 0.5 * asm.joint_stiffness[joint] * alpha**2
    return out


def _bending_name(structure: Structure, asm: Assembly, body: str, group: str) -> str:
    if asm.planar:
        return "in-plane bending"
    return "bending about " + ("z" if group == "bending_z" else "y")


def _lattice_kind(structure: Structure, asm: Assembly, body: str, u_full: np.ndarray) -> str:
    spec = structure.scenario.body(body)
    ncorner = 4 * (spec.bays + 1)
    off = structure.node_offset[body]
    R = asm.body_rotation[body]
    u = u_full.reshape(-1, 6)[off:off + ncorner, :3] @ R  # body frame, (nc, 3)
    u = u.reshape(spec.bays + 1, 4, 3)
    r = structure.meshes[body].nodes[:ncorner].reshape(spec.bays + 1, 4, 3)
    r = r - r.mean(axis=1, keepdims=True)
    t = u.mean(axis=1)  # (stations, 3)
    twist = np.sum(np.cross(r, u)[..., 0], axis=1) / np.sum(r[..., 1] ** 2 + r[..., 2] ** 2,
                                                             axis=1)
    fitted = t[:, None, :] + twist[:, None, None] * np.cross([1.0, 0.0, 0.0], r)
    e = {
        "axial": np.sum(t[:, 0] ** 2),
        "bending (y)": np.sum(t[:, 1] ** 2),
        "bending (z)": np.sum(t[:, 2] ** 2),
        "torsion": np.sum(twist**2 * np.mean(r[..., 1] ** 2 + r[..., 2] ** 2, axis=1)),
        "local member motion": np.sum((u - fitted) ** 2) / 4.0,
    }
    return max(e, key=e.get)


def label_modes(structure: Structure, asm: Assembly, shapes: np.ndarray) -> list[ModeLabel]:
    """One :class:`ModeLabel` per column of ``shapes`` (reduced DOFs, shape (n, k))."""
    return label_full_shapes(structure, asm, asm.T @ shapes,
                             {j: shapes[c] for j, c in asm.joint_dof.items()})


def label_full_shapes(structure: Structure, asm: Assembly, u: np.ndarray,
                      joint_angles: dict | None = None) -> list[ModeLabel]:
    """One :class:`ModeLabel` per column of ``u`` (full nodal DOFs, shape (n_full, k)); used
    for component modes too, whose shapes live on one body's DOFs."""
    energy = strain_energy_by_group(asm, u, joint_angles)
    keys = list(energy)
    E = np.array([energy[k] for k in keys])  # (groups, k)
    labels = []
    for m in range(u.shape[1]):
        per_where: dict[str, float] = {}
        for (where, _), e in zip(keys, E[:, m]):
            per_where[where] = per_where.get(where, 0.0) + e
        total = sum(per_where.values())
        where = max(per_where, key=per_where.get)
        share = per_where[where] / total if total > 0 else 0.0
        groups = {g: E[i, m] for i, (w, g) in enumerate(keys) if w == where}
        # Mirror-image bodies share a mode's energy equally, and which one is "largest" is
        # then round-off: name them all (in scenario order), so the label is reproducible.
        ties = [w for w, e in per_where.items() if e >= (1.0 - TIE) * per_where[where]]
        if len(ties) > 1:
            where = "+".join(ties)
            share = sum(per_where[w] for w in ties) / total
        g = max(groups, key=groups.get)
        first = where.split("+")[0]
        if g == "joint":
            kind = "joint flexure"
        elif len(ties) == 1 and isinstance(structure.scenario.body(where), LatticeSpec):
            kind = _lattice_kind(structure, asm, where, u[:, m])
        elif g.startswith("bending"):
            kind = _bending_name(structure, asm, first, g)
        else:
            kind = g
        labels.append(ModeLabel(where, kind, share))
    return labels
