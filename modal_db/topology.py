"""The configuration-independent part of the assembly: DOF maps, local matrices, patterns.

Pinocchio splits a ``Model`` (built once) from a ``Data`` (filled per configuration); this
module is our ``Model`` side. :func:`build_model` runs once per structure and records

* the local (element-axis) stiffness and mass of every element and the body-frame 6x6 mass
  of every rigid inertia, with the full DOFs they sit on;
* the sparsity patterns of ``K_full`` and ``M_full`` (6 DOFs per node, block-diagonal by
  body), with the slot of every element entry in them;
* the constraint map ``u_full = T u`` (reduced DOFs u) as a fixed pattern whose values are
  a recipe in the node positions and joint axes; :func:`modal_db.assembly.assemble` fills
  it at each configuration with a few vectorised gathers.

The constraint map (e.g. Cook et al., Concepts and Applications of FEA, 4th ed., Sec. 9.2):

* an ordinary ("master") node keeps its 6 DOFs as reduced DOFs (u_x, u_y, theta_z only in
  a planar structure);
* the root nodes of a body follow the attachment point on the parent rigidly. Following the
  chain of attachments down to the first master node m (or to a clamped base), a root node
  s moves as

      u_s     = u_m + theta_m x (x_s - x_m) + sum_j alpha_j a_j x (x_s - x_Pj)
      theta_s = theta_m + sum_j alpha_j a_j

  with alpha_j the elastic rotation of every elastic joint j on the chain, a_j its axis and
  x_Pj its point (the child body's frame origin), all in the base frame;
* an elastic joint adds one reduced DOF alpha (strain energy k alpha^2 / 2); a clamped base
  has no DOF at all.

The column order is topological: for each joint, its elastic rotation (if any), then the
child's master nodes in order, 6 (or 3) DOFs each, then the child's relative scalars.

A body with a constraint of its own (a Nastran deck's rigid links, the DOFs exported
matrices do not have, condensed massless DOFs: :mod:`modal_db.constraints`) has its full DOFs
given by ``u_body = C x`` in body axes; its dependent DOFs get no column here, its relative
scalars (a hinge's rotation) one each, like an elastic joint's rotation, and the assembly
applies C after turning the coordinates into body axes. Stiffness and mass given directly
(a deck's springs, exported matrices) are added to ``K_body`` and ``M_body``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .beams import geometric_stiffness, section_arrays
from .bodies import inertia_matrix, local_element_matrices, rotate_blocks
from .frames import BASE
from .mesh import BodyMesh

PLANAR_DOFS = (0, 1, 5)
OUT_OF_PLANE_DOFS = (2, 3, 4)

# Kinds of entries of T and what their value is (see TRecipe).
KIND_ONE, KIND_LEVER, KIND_AXIS, KIND_AXIS_LEVER = 0, 1, 2, 3
# -[l]x[i, k] = sign * l[comp] for the off-diagonal (i, k) of the skew matrix.
_SKEW = {(0, 1): (1.0, 2), (0, 2): (-1.0, 1), (1, 0): (-1.0, 2), (1, 2): (1.0, 0),
         (2, 0): (1.0, 1), (2, 1): (-1.0, 0)}


@dataclass(frozen=True)
class Pattern:
    """A fixed CSR pattern and where the entries of a list of dense blocks go in it.

    Attributes
    ----------
    indptr, indices : CSR structure, shape (n + 1,) and (nnz,)
    slot : ndarray of int, shape (entries,)
        Position in the CSR data of each block entry (blocks raveled in order); duplicates
        are summed (``np.bincount``).
    shape : (n, n)
    """

    indptr: np.ndarray
    indices: np.ndarray
    slot: np.ndarray
    shape: tuple[int, int]

    def data(self, values: np.ndarray) -> np.ndarray:
        """CSR data of the summed block entries ``values`` (entries,)."""
        return np.bincount(self.slot, weights=values, minlength=len(self.indices))


def pattern(rows: np.ndarray, cols: np.ndarray, n: int) -> Pattern:
    """The CSR pattern of entries at (rows, cols) of an n x n matrix, duplicates merged."""
    key = rows.astype(np.int64) * n + cols
    uniq, slot = np.unique(key, return_inverse=True)
    r, c = np.divmod(uniq, n)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, r + 1, 1)
    return Pattern(np.cumsum(indptr), c.astype(np.int64), slot.ravel(), (n, n))


def _summed(pat: Pattern, *blocks: np.ndarray) -> sp.csr_matrix:
    """The sum of dense blocks (in the order the pattern was made from) as a CSR matrix."""
    values = np.concatenate([b.ravel() for b in blocks])
    return sp.csr_matrix((pat.data(values), pat.indices, pat.indptr), shape=pat.shape)


@dataclass(frozen=True)
class TRecipe:
    """The constraint map T (6 N x n) as a CSR pattern plus the recipe of its values.

    Entry e has value, by ``kind[e]``:

    * ``KIND_ONE``: 1;
    * ``KIND_LEVER``: ``sign[e] (x[a[e], comp[e]] - x[b[e], comp[e]])``, an entry of
      ``-[x_s - x_m]x`` (a = s, b = m);
    * ``KIND_AXIS``: ``axis[b[e], comp[e]]``, the elastic joint b's axis;
    * ``KIND_AXIS_LEVER``: ``(axis_b x (x_a - origin_b))[comp]``, with x the node positions
      and origin_b the joint's point, all in the base frame at the configuration.
    """

    indptr: np.ndarray
    indices: np.ndarray
    kind: np.ndarray
    a: np.ndarray
    b: np.ndarray
    comp: np.ndarray
    sign: np.ndarray
    shape: tuple[int, int]

    def values(self, x: np.ndarray, axis: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """The entries' values, CSR order, at node positions x (N, 3) m, elastic joint
        axes (J, 3) and joint points (J, 3) m, all in the base frame."""
        v = np.ones(len(self.kind))
        m = self.kind == KIND_LEVER
        v[m] = self.sign[m] * (x[self.a[m], self.comp[m]] - x[self.b[m], self.comp[m]])
        m = self.kind == KIND_AXIS
        v[m] = axis[self.b[m], self.comp[m]]
        m = self.kind == KIND_AXIS_LEVER
        if m.any():
            i1, i2 = (self.comp[m] + 1) % 3, (self.comp[m] + 2) % 3
            aj, lv = axis[self.b[m]], x[self.a[m]] - origin[self.b[m]]
            r = np.arange(len(aj))
            v[m] = aj[r, i1] * lv[r, i2] - aj[r, i2] * lv[r, i1]
        return v


@dataclass(frozen=True)
class RotationPattern:
    """CSR pattern of a reduced-DOF operator applying one 3x3 block per body to every node's
    translation and rotation triples (identity on elastic joint rotations).

    Entry e is ``block[body[e]][i[e], j[e]]``, or 1 where ``body[e]`` is -1 (a joint's
    rotation). See :func:`modal_db.assembly.node_operator`.
    """

    indptr: np.ndarray
    indices: np.ndarray
    body: np.ndarray
    i: np.ndarray
    j: np.ndarray
    shape: tuple[int, int]


def _rotation_pattern(node_col: np.ndarray, col_row: np.ndarray, node_body: np.ndarray
                      ) -> RotationPattern:
    """Entries (c, c') between the reduced DOFs of one node triple, d = row of c, d' of c'."""
    n = len(col_row)
    rows, cols, body, bi, bj = [], [], [], [], []
    joints = np.flatnonzero(col_row < 0)
    rows.append(joints)
    cols.append(joints)
    body.append(np.full(len(joints), -1))
    bi.append(np.zeros(len(joints), dtype=np.int64))
    bj.append(np.zeros(len(joints), dtype=np.int64))
    nodes_c = np.flatnonzero(col_row >= 0)
    node, d = np.divmod(col_row[nodes_c], 6)
    for j in range(3):
        other = node_col[node, 3 * (d // 3) + j]
        ok = other >= 0
        rows.append(nodes_c[ok])
        cols.append(other[ok])
        body.append(node_body[node[ok]])
        bi.append(d[ok] % 3)
        bj.append(np.full(int(ok.sum()), j))
    r, c = np.concatenate(rows), np.concatenate(cols)
    order = np.lexsort((c, r))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, r + 1, 1)
    return RotationPattern(np.cumsum(indptr), c[order], np.concatenate(body)[order],
                           np.concatenate(bi)[order], np.concatenate(bj)[order], (n, n))


@dataclass(frozen=True)
class AssemblyModel:
    """What :func:`modal_db.assembly.assemble` needs that does not depend on q.

    Attributes
    ----------
    body_names : tuple of str
        Scenario body order (``node_body`` and ``elem_body`` index it).
    node_body : (N,) int
    nodes_body : (N, 3) m, each node in its body's frame
    elem_body : (E,) int
    elem_axes : (E, 3, 3) element axes in the body frame
    k_local, m_local : (E, 12, 12) element-axis stiffness and mass
    elem_dofs : (E, 12) int, full DOFs of each element
    body_elements : mapping body -> slice of its elements
    inert_body : (I,) int; inert_node : (I,) int
    inert_block : (I, 6, 6) body-frame mass of each rigid inertia about its node
    K_body, M_body : csr_matrix (6 N, 6 N)
        Stiffness and mass of the free bodies with every node's DOFs in its body's axes:
        constant, ``K_full(q) = L(q) K_body L(q)^T`` with L the nodes' body rotations.
    K_pattern : Pattern of K_body (the element blocks), for matrices of the same sparsity
    kg_body : (E, 12, 12) each element's geometric stiffness per unit axial force, body axes
        (:func:`modal_db.beams.geometric_stiffness`), 1/m
    axial_stiffness : (E,) EA / L of each element, N/m
    T : TRecipe
    rotation : RotationPattern, of the operators that turn every node's triples with its body
    master_rows : (n,) int
        The full DOF each reduced DOF is (``u_full[master_rows[c]] = u[c]``); -1 for an
        elastic joint's rotation.
    joint_names : tuple of str, the elastic joints
    joint_cols : (J,) int, their reduced DOF
    joint_stiffness : (J,) N m/rad
    joint_body : (J,) int, the child body of each elastic joint
    joint_axis : (J, 3), the axis in the child's frame
    reference_dofs : (r,) int
        Free base: reduced DOFs of one node whose removal makes K regular; empty otherwise.
    rigid_dirs : tuple of int, the rigid directions (all six, or (0, 1, 5) if planar)
    free, planar : bool
    constraint : csr_matrix (6 N, 6 N + S) or None
        The bodies' own constraints, block-diagonal, body axes: the full DOFs from the node
        DOFs and the S relative scalars (:mod:`modal_db.constraints`); None if no body has
        one (then ``T`` alone maps the reduced DOFs).
    scalar_select : csr_matrix (S, n) or None
        Each relative scalar from the reduced DOFs (its own column; none out of plane).
    extra_stiffness : csr_matrix (6 N, 6 N) or None
        The stiffness given directly (springs, exported matrices), body axes, for the
        strain-energy labels.
    """

    body_names: tuple[str, ...]
    node_body: np.ndarray
    nodes_body: np.ndarray
    elem_body: np.ndarray
    elem_axes: np.ndarray
    k_local: np.ndarray
    m_local: np.ndarray
    elem_dofs: np.ndarray
    body_elements: Mapping[str, slice]
    inert_body: np.ndarray
    inert_node: np.ndarray
    inert_block: np.ndarray
    K_body: sp.csr_matrix
    M_body: sp.csr_matrix
    K_pattern: Pattern
    kg_body: np.ndarray
    axial_stiffness: np.ndarray
    T: TRecipe
    rotation: RotationPattern
    master_rows: np.ndarray
    joint_names: tuple[str, ...]
    joint_cols: np.ndarray
    joint_stiffness: np.ndarray
    joint_body: np.ndarray
    joint_axis: np.ndarray
    reference_dofs: np.ndarray
    rigid_dirs: tuple[int, ...]
    free: bool
    planar: bool
    constraint: sp.csr_matrix | None = None
    scalar_select: sp.csr_matrix | None = None
    extra_stiffness: sp.csr_matrix | None = None

    @property
    def n(self) -> int:
        """Number of reduced DOFs."""
        return len(self.master_rows)

    @property
    def n_full(self) -> int:
        """Number of full DOFs, 6 per node."""
        return 6 * len(self.node_body)


def _element_data(meshes: Mapping[str, BodyMesh], node_offset: Mapping[str, int]):
    """Local matrices, axes and DOFs of all elements and inertias, body by body."""
    names = list(meshes)
    kl, ml, axes, dofs, ebody, slices = [], [], [], [], [], {}
    gl, ea = [], []
    ib, inode, iblk = [], [], []
    start = 0
    for b, (name, mesh) in enumerate(meshes.items()):
        k, m = local_element_matrices(mesh)
        e = len(k)
        kl.append(k)
        ml.append(m)
        if e:
            Le = np.linalg.norm(mesh.nodes[mesh.elements[:, 1]] - mesh.nodes[mesh.elements[:, 0]],
                                axis=1)
            sec = section_arrays(list(mesh.sections))
            gl.append(mesh.element_matrices[2] if mesh.element_matrices is not None
                      else geometric_stiffness(Le, sec["A"], sec["Iy"], sec["Iz"]))
            ea.append(sec["E"] * sec["A"] / Le)
        else:
            gl.append(np.zeros((0, 12, 12)))
            ea.append(np.zeros(0))
        axes.append(mesh.axes.reshape(-1, 3, 3) if e else np.zeros((0, 3, 3)))
        off = node_offset[name]
        dofs.append((6 * (off + mesh.elements[:, :, None]) + np.arange(6)).reshape(-1, 12)
                    if e else np.zeros((0, 12), dtype=int))
        ebody.append(np.full(e, b))
        slices[name] = slice(start, start + e)
        start += e
        for inert in mesh.inertias:
            ib.append(b)
            inode.append(off + inert.node)
            iblk.append(inertia_matrix(inert.mass, np.asarray(inert.offset, float),
                                       np.asarray(inert.inertia, float)))
    return (names, np.concatenate(kl), np.concatenate(ml), np.concatenate(axes),
            np.concatenate(gl), np.concatenate(ea),
            np.concatenate(dofs).astype(np.int64), np.concatenate(ebody).astype(int), slices,
            np.array(ib, dtype=int), np.array(inode, dtype=np.int64),
            np.array(iblk).reshape(-1, 6, 6))


def _direct_matrices(meshes: Mapping[str, BodyMesh], node_offset: Mapping[str, int],
                     n_full: int) -> tuple[sp.csr_matrix | None, sp.csr_matrix | None]:
    """The stiffness and mass the bodies give directly, placed on the full DOFs (body
    axes); None where no body gives any."""
    out = []
    for key in ("direct_stiffness", "direct_mass"):
        parts = [(node_offset[name], getattr(m, key)) for name, m in meshes.items()
                 if getattr(m, key) is not None]
        if not parts:
            out.append(None)
            continue
        rows, cols, vals = [], [], []
        for off, A in parts:
            A = A.tocoo()
            rows.append(A.row + 6 * off)
            cols.append(A.col + 6 * off)
            vals.append(A.data)
        out.append(sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                         np.concatenate(cols))),
                                 shape=(n_full, n_full)))
    return out[0], out[1]


def _body_constraints(meshes: Mapping[str, BodyMesh], node_offset: Mapping[str, int],
                      n_full: int) -> tuple[sp.csr_matrix | None, list[tuple[int, int]]]:
    """The block-diagonal constraint of all bodies (full DOFs from node DOFs and scalars) and,
    per relative scalar, (global scalar index, full DOF it moves); None if no body has a
    constraint."""
    if all(m.constraint is None for m in meshes.values()):
        return None, []
    rows, cols, vals, scalars = [], [], [], []
    for name, mesh in meshes.items():
        off = 6 * node_offset[name]
        n6 = 6 * mesh.n_nodes
        if mesh.constraint is None:
            idx = off + np.arange(n6)
            rows.append(idx)
            cols.append(idx)
            vals.append(np.ones(n6))
            continue
        C = mesh.constraint.matrix.tocoo()
        node_part = C.col < n6
        rows.append(C.row + off)
        cols.append(np.where(node_part, C.col + off, n_full + len(scalars) + C.col - n6))
        vals.append(C.data)
        scalars += [off + int(d) for d in mesh.constraint.scalar_dofs]
    S = len(scalars)
    C = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n_full, n_full + S))
    return C, list(enumerate(scalars))


def _block_entries(dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the entries of dense blocks on ``dofs`` (blocks, d), raveled."""
    d = dofs.shape[1]
    return np.repeat(dofs, d, axis=1).ravel(), np.tile(dofs, (1, d)).ravel()


@dataclass(frozen=True)
class _Columns:
    """The reduced DOFs of :func:`build_model`: the full-DOF row of each column (-1 for an
    elastic joint's or a body's relative scalar), each node DOF's column (-1: none), the
    nodes that follow a master through joints (slave -> (master, elastic joints on the
    way)), the scalars' columns, and the elastic joints' names, columns, stiffnesses,
    bodies and axes."""

    col_row: list
    node_col: np.ndarray
    follows: dict
    scalar_col: dict
    joints: tuple


def _reduced_columns(scen, meshes, node_offset, attachments, names, scalar_dofs,
                     n_nodes: int) -> _Columns:
    """Reduced columns in topological order; a node is a master or follows (master,
    joints)."""
    planar = scen.planar
    free = scen.base == "free"
    scalar_col: dict[int, int] = {}  # global scalar index -> its reduced column
    col_row: list[int] = []
    node_col = np.full((n_nodes, 6), -1, dtype=np.int64)
    follows: dict[int, tuple[int, tuple[int, ...]]] = {}  # slave node -> (master, joints)
    jnames, jcols, jk, jbody, jaxis = [], [], [], [], []
    joint_of = {j.name: j for j in scen.joints}
    for att in attachments:
        mesh = meshes[att.child]
        off = node_offset[att.child]
        spec = joint_of[att.joint]
        roots = set() if (att.parent == BASE and free) else {int(r) for r in mesh.root_nodes}
        if roots:
            if att.parent == BASE:
                master, chain = -1, ()
            else:
                pn = att.parent_node
                master, chain = follows.get(pn, (pn, ()))
            if spec.stiffness is not None:
                jcols.append(len(col_row))
                col_row.append(-1)
                jnames.append(att.joint)
                jk.append(float(spec.stiffness))
                jbody.append(names.index(att.child))
                jaxis.append(np.asarray(spec.axis, float))
                chain = chain + (len(jnames) - 1,)
            for r in roots:
                follows[off + r] = (master, chain)
        dependent = mesh.constraint.dependent if mesh.constraint is not None else None
        for i in range(mesh.n_nodes):
            if i in roots:
                continue
            for d in range(6):
                if planar and d in OUT_OF_PLANE_DOFS:
                    continue
                if dependent is not None and dependent[i, d]:
                    continue
                node_col[off + i, d] = len(col_row)
                col_row.append(6 * (off + i) + d)
        for k, dof in scalar_dofs:  # the body's relative scalars, as joint rotations are
            if node_offset[att.child] <= dof // 6 < node_offset[att.child] + mesh.n_nodes:
                if planar and dof % 6 in OUT_OF_PLANE_DOFS:
                    continue
                scalar_col[k] = len(col_row)
                col_row.append(-1)
    return _Columns(col_row, node_col, follows, scalar_col, (jnames, jcols, jk, jbody, jaxis))


def _t_recipe(node_col: np.ndarray, follows: dict, jcols: list, planar: bool, n_nodes: int,
              n: int) -> TRecipe:
    """T's entries (full rows, reduced columns), with the recipe of their values: one, a
    master's rotation times the lever arm, an elastic joint's axis (times the lever arm)."""
    n_full = 6 * n_nodes
    rows, cols, kind, a, b, comp, sign = [], [], [], [], [], [], []

    def entry(r, c, k, aa=0, bb=0, cc=0, s=1.0):
        rows.append(r)
        cols.append(c)
        kind.append(k)
        a.append(aa)
        b.append(bb)
        comp.append(cc)
        sign.append(s)

    for node in range(n_nodes):
        for d in range(6):
            if node_col[node, d] >= 0:
                entry(6 * node + d, node_col[node, d], KIND_ONE)
    in_plane = PLANAR_DOFS if planar else tuple(range(6))
    for s, (m, chain) in follows.items():
        for i in (d for d in in_plane if d < 3):  # translations
            if m >= 0:
                if node_col[m, i] >= 0:
                    entry(6 * s + i, node_col[m, i], KIND_ONE)
                for k in range(3):
                    if k != i and node_col[m, 3 + k] >= 0:
                        sg, c = _SKEW[(i, k)]
                        entry(6 * s + i, node_col[m, 3 + k], KIND_LEVER, s, m, c, sg)
            for j in chain:
                entry(6 * s + i, jcols[j], KIND_AXIS_LEVER, s, j, i)
        for k in (d - 3 for d in in_plane if d >= 3):  # rotations
            if m >= 0 and node_col[m, 3 + k] >= 0:
                entry(6 * s + 3 + k, node_col[m, 3 + k], KIND_ONE)
            for j in chain:
                entry(6 * s + 3 + k, jcols[j], KIND_AXIS, 0, j, k)
    rows_a = np.array(rows, dtype=np.int64)
    cols_a = np.array(cols, dtype=np.int64)
    order = np.lexsort((cols_a, rows_a))
    indptr = np.zeros(n_full + 1, dtype=np.int64)
    np.add.at(indptr, rows_a + 1, 1)
    return TRecipe(np.cumsum(indptr), cols_a[order], np.array(kind, dtype=np.int8)[order],
                   np.array(a, dtype=np.int64)[order], np.array(b, dtype=np.int64)[order],
                   np.array(comp, dtype=np.int64)[order], np.array(sign)[order], (n_full, n))


def build_model(scen, meshes: Mapping[str, BodyMesh], node_offset: Mapping[str, int],
                attachments) -> AssemblyModel:
    """Record the DOF maps, local matrices and patterns of a structure (see module doc).

    Parameters
    ----------
    scen : modal_db.scenario.Scenario
    meshes, node_offset, attachments
        As in :class:`modal_db.structure.Structure`.
    """
    planar = scen.planar
    free = scen.base == "free"
    (names, kl, ml, axes, gl, ea, edofs, ebody, slices, ibody, inode, iblk) = \
        _element_data(meshes, node_offset)
    n_nodes = sum(m.n_nodes for m in meshes.values())
    n_full = 6 * n_nodes
    node_body = np.concatenate([np.full(m.n_nodes, i) for i, m in enumerate(meshes.values())])
    nodes_body = np.concatenate([m.nodes for m in meshes.values()]).reshape(-1, 3)

    constraint, scalar_dofs = _body_constraints(meshes, node_offset, n_full)
    cols = _reduced_columns(scen, meshes, node_offset, attachments, names, scalar_dofs,
                            n_nodes)
    col_row, node_col, scalar_col = cols.col_row, cols.node_col, cols.scalar_col
    jnames, jcols, jk, jbody, jaxis = cols.joints
    n = len(col_row)
    T = _t_recipe(node_col, cols.follows, jcols, planar, n_nodes, n)

    er, ec = _block_entries(edofs)
    idofs = (6 * inode[:, None] + np.arange(6)).reshape(-1, 6)
    ir, ic = _block_entries(idofs)
    ref = np.zeros(0, dtype=np.int64)
    rigid_dirs = PLANAR_DOFS if planar else tuple(range(6))
    if free:
        r0 = node_offset[scen.joints[0].child]
        ref = node_col[r0, list(rigid_dirs)]
    K_direct, M_direct = _direct_matrices(meshes, node_offset, n_full)
    K_body = _summed(pattern(er, ec, n_full), rotate_blocks(kl, axes))
    M_body = _summed(pattern(np.concatenate([er, ir]), np.concatenate([ec, ic]), n_full),
                     rotate_blocks(ml, axes), iblk)
    if K_direct is not None:
        K_body = (K_body + K_direct).tocsr()
    if M_direct is not None:
        M_body = (M_body + M_direct).tocsr()
    select = None
    if constraint is not None:
        sc = np.array(sorted(scalar_col.items()), dtype=np.int64).reshape(-1, 2)
        select = sp.csr_matrix((np.ones(len(sc)), (sc[:, 0], sc[:, 1])),
                               shape=(len(scalar_dofs), n))
    return AssemblyModel(
        body_names=tuple(names), node_body=node_body, nodes_body=nodes_body,
        elem_body=ebody, elem_axes=axes, k_local=kl, m_local=ml, elem_dofs=edofs,
        body_elements=slices, inert_body=ibody, inert_node=inode, inert_block=iblk,
        K_body=K_body,
        K_pattern=pattern(er, ec, n_full), kg_body=rotate_blocks(gl, axes), axial_stiffness=ea,
        M_body=M_body,
        T=T, rotation=_rotation_pattern(node_col, np.array(col_row, dtype=np.int64),
                                        node_body),
        master_rows=np.array(col_row, dtype=np.int64), joint_names=tuple(jnames),
        joint_cols=np.array(jcols, dtype=np.int64), joint_stiffness=np.array(jk),
        joint_body=np.array(jbody, dtype=int), joint_axis=np.array(jaxis).reshape(-1, 3),
        reference_dofs=ref, rigid_dirs=rigid_dirs, free=free, planar=planar,
        constraint=constraint, scalar_select=select, extra_stiffness=K_direct)
