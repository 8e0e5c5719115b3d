"""Constraints inside one body: rigid links, DOFs a body does not have, massless DOFs.

One mechanism serves three ideas. A body's full DOFs (6 per node, body axes) are a fixed
linear map of its coordinates,

    u = C x,    x = [the 6 n node DOFs; s relative scalars],

where a node DOF that is *dependent* is not a coordinate (its column of C is empty) and is
given by its row of C instead. Because C is constant in body axes, it holds at every
configuration: the assembly (:func:`modal_db.assembly.assemble`) turns the coordinates with
the body and multiplies (``T_body = C [L^T T; S]``), so everything that reads the full DOFs
(point maps, shapes, the viewer, energies) sees the constrained motion.

* A **rigid link** (Nastran's RBE2) makes a dependent node follow an independent node m
  rigidly: ``u_s = u_m + theta_m x (x_s - x_m)``, ``theta_s = theta_m`` (Cook et al.,
  Concepts and Applications of FEA, 4th ed., Sec. 9.2). On the components the link does not
  hold, the dependent node moves relative to that rigid motion by one scalar coordinate per
  component (an RBE2 with CM = 12345 and a spring on 6 is a hinge; the scalar is its
  rotation). Relative scalars vanish in a rigid motion and do not turn with the body, like an
  elastic joint's rotation, which is how the assembly treats them. A chain of links (the
  independent node of one is dependent in another) is resolved by substitution.
* A DOF the body **does not have** (a solid's node rotations in exported matrices) is
  dependent with an empty row: zero.
* A **massless** coordinate (the rotations of a lumped-mass Nastran deck: Nastran's lumped
  bar mass has no rotary inertia) is condensed statically: with c the massless coordinates
  and r the rest, ``x_c = -K_cc^+ K_cr x_r``. This is exact for the eigenproblem and for any
  load on r (Guyan, AIAA J. 3(2), 1965: a DOF without mass and load carries no inertia, so
  its equilibrium is static), and it keeps M positive definite, which the dense eigen-solver
  requires. K_cc is positive semi-definite; its pseudo-inverse sets a coordinate with neither
  stiffness nor mass to zero, which eliminates it (a rod-only node's rotations). The
  condensed body is dense in its retained coordinates, so the number condensed is limited
  (:data:`MAX_CONDENSED`).

A node keeps or loses its translations and its rotations as whole triples, so that the
coordinates that remain turn with the body as vectors; a map that splits a triple is refused
by the callers (which know the file and card to name). One exception, inside a body: a node
whose rotary inertia is singular but not zero (a lumped CBEAM's, about the beam's own axis
only) has its rotations replaced by relative scalars along the principal axes of that
inertia, and the massless ones are condensed (:func:`_rotation_scalars`).

This module knows nothing of files, joints or Pinocchio.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .frames import skew

#: Most massless coordinates one body may have condensed: the condensed stiffness is dense in
#: the body's retained coordinates (a pseudo-inverse of this order costs seconds on 2 cores).
MAX_CONDENSED = 3000


class ConstraintError(ValueError):
    """A constraint that cannot be built: ``node`` is the node (index in the body) it is
    about, -1 if none; ``expected`` what a valid body has there, ``got`` what it has (one
    phrase each). The caller names the file and the node."""

    def __init__(self, node: int, expected: str, got: str):
        self.node, self.expected, self.got = node, expected, got
        super().__init__(f"expected {expected}, got {got}")


@dataclass(frozen=True, eq=False)
class BodyConstraint:
    """``u = matrix @ x``: a body's full DOFs from its coordinates, body axes.

    Attributes
    ----------
    matrix : csr_matrix, shape (6 n, 6 n + s)
        Columns: the node DOFs (empty where dependent), then the s relative scalars.
    dependent : ndarray of bool, shape (n, 6)
        Node DOFs that are not coordinates.
    scalar_dofs : ndarray of int, shape (s,)
        The body DOF (6 node + component) each relative scalar moves.
    follows : ndarray of int, shape (n,)
        For a node that follows another rigidly in all six DOFs (no scalar), that node; -1
        otherwise. A child body attached at such a node is attached at its master.
    """

    matrix: sp.csr_matrix
    dependent: np.ndarray
    scalar_dofs: np.ndarray
    follows: np.ndarray

    @property
    def n_scalars(self) -> int:
        return len(self.scalar_dofs)


def identity(n: int) -> BodyConstraint:
    """No constraint on a body of n nodes."""
    return BodyConstraint(sp.identity(6 * n, format="csr"), np.zeros((n, 6), dtype=bool),
                          np.zeros(0, dtype=np.int64), np.full(n, -1, dtype=np.int64))


def _link_rows(r: np.ndarray) -> np.ndarray:
    """The 6x6 rigid map [[I, -[r]x], [0, I]] from a node's DOFs to a point at r from it."""
    G = np.eye(6)
    G[:3, 3:] = -skew(r)
    return G


def rigid_links(positions: np.ndarray, links: Iterable[tuple[int, int, Sequence[int]]]
                ) -> BodyConstraint:
    """Rigid links between the nodes of one body (see the module docstring).

    Parameters
    ----------
    positions : (n, 3) node positions, body frame, m
    links : (dependent node, independent node, components held 0-5) per dependent node

    Raises
    ------
    ConstraintError
        A node dependent twice, or a cycle of links.
    """
    x = np.asarray(positions, float)
    n = len(x)
    rows, cols, vals = [], [], []
    dependent = np.zeros((n, 6), dtype=bool)
    scalars: list[int] = []
    direct: dict[int, int] = {}
    pending = []
    for dep, ind, comps in links:
        if dependent[dep].any():
            raise ConstraintError(dep, "a grid dependent in one rigid link at most",
                                  "dependent in two")
        if dep == ind:
            raise ConstraintError(dep, "a rigid link between two grids", "one to itself")
        dependent[dep] = True
        direct[dep] = ind
        pending.append((dep, ind, tuple(comps)))
    for dep, ind, comps in pending:
        G = _link_rows(x[dep] - x[ind])
        for i in range(6):
            for j in np.flatnonzero(G[i]):
                rows.append(6 * dep + i)
                cols.append(6 * ind + j)
                vals.append(G[i, j])
        for c in (c for c in range(6) if c not in comps):
            rows.append(6 * dep + c)
            cols.append(6 * n + len(scalars))
            vals.append(1.0)
            scalars.append(6 * dep + c)
    s = len(scalars)
    free = np.flatnonzero(~dependent.reshape(-1))
    rows += free.tolist()
    cols += free.tolist()
    vals += [1.0] * len(free)
    A = sp.csr_matrix((vals, (rows, cols)), shape=(6 * n, 6 * n + s))
    # Substitute the dependent DOFs that links refer to until none is referred to: P is A on
    # the node DOFs and the identity on the scalars, so C P replaces each reference to a
    # dependent DOF by its own expression. A chain of depth d needs d products.
    P = sp.vstack([A, sp.hstack([sp.csr_matrix((s, 6 * n)), sp.identity(s)])]).tocsr()
    dep_cols = np.flatnonzero(dependent.reshape(-1))
    C = A
    for _ in range(len(pending) + 1):
        if not len(dep_cols) or C[:, dep_cols].nnz == 0:
            break
        C = (C @ P).tocsr()
    else:
        node = int(dep_cols[0] // 6)
        raise ConstraintError(node, "rigid links without a cycle", "a cycle through it")
    C.eliminate_zeros()
    return BodyConstraint(C, dependent, np.array(scalars, dtype=np.int64),
                          _rigid_masters(C, dependent, n))


def _rigid_masters(C: sp.csr_matrix, dependent: np.ndarray, n: int) -> np.ndarray:
    """For every dependent node whose six rows refer to one node's DOFs only (no scalar),
    that node; -1 otherwise."""
    out = np.full(n, -1, dtype=np.int64)
    for node in np.flatnonzero(dependent.all(axis=1)):
        cols = np.unique(C[6 * node:6 * node + 6].indices)
        if len(cols) and cols.max() < 6 * n and len(np.unique(cols // 6)) == 1:
            out[node] = int(cols[0] // 6)
    return out


def without(constraint: BodyConstraint, absent: np.ndarray) -> BodyConstraint:
    """``constraint`` with the node DOFs ``absent`` (n, 6) bool also dependent and zero."""
    absent = np.asarray(absent, bool)
    keep = ~absent.reshape(-1)
    D = sp.diags(keep.astype(float))
    matrix = (D @ constraint.matrix).tocsr()
    matrix.eliminate_zeros()
    # A column of an absent DOF is no coordinate either.
    cols = np.ones(matrix.shape[1])
    cols[:6 * len(absent)] = keep
    matrix = (matrix @ sp.diags(cols)).tocsr()
    matrix.eliminate_zeros()
    return BodyConstraint(matrix, constraint.dependent | absent, constraint.scalar_dofs,
                          np.where(absent.any(axis=1), -1, constraint.follows))


def _rotation_scalars(constraint: BodyConstraint, M: sp.spmatrix, keep: set
                      ) -> tuple[BodyConstraint, np.ndarray]:
    """``constraint`` with the rotations of every node whose rotary inertia is singular but
    not zero (a lumped CBEAM's torsional inertia about its own axis only) made relative
    scalars along the principal axes of that inertia, and which of the scalars are massless.

    A node's rotation triple with rotary inertia I (3x3, body axes) of rank 1 or 2 is
    ``theta = V s``, V the eigenvectors of I: the scalars along its null directions carry no
    mass and are condensed with the other massless coordinates, the others stay. Exact for
    the eigenproblem, as the condensation of whole triples is (module docstring); the body's
    coordinates are body-axis quantities either way. The kept nodes (attachments) keep their
    triples: their rotations are the structure's own.

    Returns
    -------
    constraint, forced : the new constraint and a bool mask over its scalars (True:
        massless by construction, whatever round-off leaves in V^T I V)
    """
    C = constraint.matrix
    n = constraint.dependent.shape[0]
    s = constraint.n_scalars
    Mx = (C.T @ M @ C).tocoo()
    dependent = constraint.dependent.copy()
    # Every node's 3x3 rotary inertia at once (a loop of sparse slices costs seconds).
    on = ((Mx.row < 6 * n) & (Mx.col < 6 * n) & (Mx.row // 6 == Mx.col // 6)
          & (Mx.row % 6 >= 3) & (Mx.col % 6 >= 3))
    blocks = np.zeros((n, 3, 3))
    np.add.at(blocks, (Mx.row[on] // 6, Mx.row[on] % 6 - 3, Mx.col[on] % 6 - 3), Mx.data[on])
    blocks = 0.5 * (blocks + blocks.transpose(0, 2, 1))
    nonzero = np.flatnonzero(np.abs(blocks).reshape(n, 9).max(axis=1) > 0)
    candidates = np.array([i for i in nonzero if i not in keep and not dependent[i, 3:].any()],
                          dtype=np.int64)
    extra_cols, extra_dofs, forced = [], [], []
    if len(candidates) == 0:
        return constraint, np.zeros(s, dtype=bool)
    w_all, V_all = np.linalg.eigh(blocks[candidates])
    heavy_all = w_all > 1e-12 * np.abs(w_all).max(axis=1, keepdims=True)
    singular = ~heavy_all.all(axis=1)  # rank 1 or 2: the ones to turn into scalars
    for node, V, heavy in zip(candidates[singular], V_all[singular], heavy_all[singular]):
        idx = 6 * node + 3 + np.arange(3)
        dependent[node, 3:] = True
        for j in range(3):
            extra_cols.append((idx, V[:, j]))
            extra_dofs.append(6 * node + 3 + int(np.argmax(np.abs(V[:, j]))))
            forced.append(not heavy[j])
    if not extra_cols:
        return constraint, np.zeros(s, dtype=bool)
    # P: old coordinates -> new (the triples' columns dropped, their scalars appended).
    k = len(extra_cols)
    rows, cols, vals = [], [], []
    gone = np.concatenate([c[0] for c in extra_cols])
    for c in np.setdiff1d(np.arange(6 * n + s), gone):
        rows.append(c)
        cols.append(c)
        vals.append(1.0)
    for j, (idx, v) in enumerate(extra_cols):
        rows += idx.tolist()
        cols += [6 * n + s + j] * 3
        vals += v.tolist()
    P = sp.csr_matrix((vals, (rows, cols)), shape=(6 * n + s, 6 * n + s + k))
    follows = np.where(dependent.any(axis=1), -1, constraint.follows)
    new = BodyConstraint((C @ P).tocsr(), dependent,
                         np.concatenate([constraint.scalar_dofs,
                                         np.asarray(extra_dofs, dtype=np.int64)]), follows)
    return new, np.concatenate([np.zeros(s, dtype=bool), np.asarray(forced, dtype=bool)])


def condensed(constraint: BodyConstraint, K: sp.spmatrix, M: sp.spmatrix,
              keep: Iterable[int], planar: bool = False,
              fed: Mapping[int, tuple[bool, bool]] | None = None) -> BodyConstraint:
    """``constraint`` with the body's massless coordinates condensed statically.

    Parameters
    ----------
    K, M : (6 n, 6 n), the body's stiffness and mass in body axes
    keep : nodes whose DOFs stay coordinates whatever their mass (the attachments)
    planar : only the in-plane components (u_x, u_y, theta_z) decide whether a triple has
        mass (the others are held at zero by the planar restriction)
    fed : for the kept nodes whose DOFs are the structure's own (a child joint's grid, the
        root of a free base), whether something outside the body gives their translations
        and their rotations mass (a child's root); the others (a root that follows its
        parent) are not checked. A kept triple without mass of its own or from outside
        would leave the structure's mass matrix singular.

    Raises
    ------
    ConstraintError
        A triple with mass in some directions only, a kept triple with neither mass nor
        stiffness, or without mass from anywhere, or more than :data:`MAX_CONDENSED`
        massless coordinates.
    """
    fed = fed or {}
    keep = set(int(k) for k in keep)
    forced = np.zeros(constraint.n_scalars, dtype=bool)
    if not planar:
        constraint, forced = _rotation_scalars(constraint, M, keep)
    C = constraint.matrix
    n = constraint.dependent.shape[0]
    s = constraint.n_scalars
    Kx = (C.T @ K @ C).tocsr()
    Mx = (C.T @ M @ C).tocsr()
    has_mass = np.asarray(abs(Mx).sum(axis=1)).ravel() > 0.0
    has_mass[6 * n:][forced] = False
    has_stiffness = np.asarray(abs(Kx).sum(axis=1)).ravel() > 0.0
    active = np.concatenate([~constraint.dependent.reshape(-1), np.ones(s, dtype=bool)])
    massless = np.zeros(6 * n + s, dtype=bool)
    what = {0: "translations", 3: "rotations"}
    for node in range(n):
        for t in (0, 3):
            idx = 6 * node + t + np.arange(3)
            if not active[idx].all():
                continue
            counted = ([0, 1] if t == 0 else [2]) if planar else [0, 1, 2]
            m = has_mass[idx[counted]]
            if node in keep:
                if not m.any() and not has_stiffness[idx[counted]].any():
                    raise ConstraintError(node, "an attachment with stiffness or mass in "
                                          "its " + what[t], "neither (only rods or "
                                          "springs reach it?)")
                if node in fed and not m.all() and not fed[node][t // 3]:
                    raise ConstraintError(node, f"an attachment whose {what[t]} have mass "
                                          "about every axis (a lumped bar mass has none on "
                                          "rotations: a CONM2 with inertia at the grid, or "
                                          "PARAM,COUPMASS,1)", ("none" if not m.any() else
                                                                "about some axes only")
                                          + ", nor from the body "
                                          "attached there")
                continue
            if m.any() and not m.all():
                raise ConstraintError(node, f"mass in all directions of its {what[t]} or "
                                      "in none (a lumped bar mass has no rotary inertia: "
                                      "give a CONM all three moments, or use "
                                      "PARAM,COUPMASS,1)", "some directions only")
            massless[idx] = not m.any()
    massless[6 * n:] = ~has_mass[6 * n:]
    c = np.flatnonzero(massless & active)
    if len(c) == 0:
        return constraint
    if len(c) > MAX_CONDENSED:
        raise ConstraintError(-1, f"at most {MAX_CONDENSED:,} massless DOFs to condense "
                              "(give the rotations mass: PARAM,COUPMASS,1)", str(len(c)))
    r = np.flatnonzero(active & ~massless)
    Kcc = Kx[c][:, c].toarray()
    Kcr = Kx[c][:, r].toarray()
    w, V = np.linalg.eigh(0.5 * (Kcc + Kcc.T))
    # Pseudo-inverse: directions of K_cc without stiffness are free of every other
    # coordinate too (K is positive semi-definite), so zero is their exact static value.
    big = w > 1e-12 * max(w.max(), 0.0)
    G = -(V[:, big] / w[big]) @ (V[:, big].T @ Kcr)
    # S maps the retained coordinates (node DOFs keep their column, scalars renumbered) to
    # all coordinates.
    scalar_keep = np.flatnonzero(~massless[6 * n:])
    new_col = np.full(6 * n + s, -1, dtype=np.int64)
    new_col[:6 * n] = np.arange(6 * n)
    new_col[6 * n + scalar_keep] = 6 * n + np.arange(len(scalar_keep))
    rr, cc, vv = [], [], []
    rr += r.tolist()
    cc += new_col[r].tolist()
    vv += [1.0] * len(r)
    gi, gj = np.nonzero(G)
    rr += c[gi].tolist()
    cc += new_col[r[gj]].tolist()
    vv += G[gi, gj].tolist()
    S = sp.csr_matrix((vv, (rr, cc)), shape=(6 * n + s, 6 * n + len(scalar_keep)))
    dependent = constraint.dependent.copy().reshape(-1)
    dependent[c[c < 6 * n]] = True
    dependent = dependent.reshape(n, 6)
    follows = np.where(dependent.any(axis=1) & ~constraint.dependent.any(axis=1), -1,
                       constraint.follows)
    return BodyConstraint((C @ S).tocsr(), dependent, constraint.scalar_dofs[scalar_keep],
                          follows)
