"""K(q), M(q) and the geometric stiffness in body-attached axes, for integrators that step
through configurations: a constant part built once, and a small joint block per q.

The full-order references write the elastic DOFs in body axes, w = G(q)^T u
(:func:`modal_db.assembly.body_axes`). There the reduced matrices are congruences of the
constant body-axis matrices of :class:`modal_db.topology.AssemblyModel`:

    M_w = Z^T C^T M_body C Z,   K_w = Z^T C^T K_body C Z + K_joints,
    K_G,w = Z^T C^T K_G,body(N) C Z,     Z(q) = [L^T T G; S_select]

(C the bodies' own constraints, identity if none; ``T = L C Z G^T``). A master node's rows of
Z are ``R_b^T R_b = I``, constant, when its translation and rotation triples are complete (or
planar, turned about z). Only the rows V of the nodes that follow another node (a child's
root nodes, through the joint's lever and axis) or that miss part of a triple change with q.
With ``Z = P + S(q)``, P constant and S non-zero on the rows V and a few columns I:

    Z^T X Z = P^T X P + (S^T H + H^T S + S^T X_VV S) on I x I,
    H = (C^T X C)[V, :] P,  X_VV = (C^T X C)[V, V],

so a configuration costs the small dense S (|V| x |I|, from the recipe of T) and a scatter
into a fixed sparsity pattern, with no sparse products (Pinocchio's model/data split: this
module's :class:`BodyAxesModel` is built once, :func:`joint_block` fills the data). The
geometric stiffness is linear in the element forces N, so its constant part is one sparse
map of N.

This module computes matrices only; it may not touch time stepping or loads
(:mod:`maneuver.fullorder`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .frames import turn_nodal
from .structure import Structure
from .topology import KIND_AXIS_LEVER, KIND_LEVER, KIND_ONE, TRecipe

#: Up to this many DOFs the matrices are held dense: a scipy.sparse product's fixed cost
#: (~5-10 us, plus ~15 us to make the matrix) is then more than the dense arithmetic
#: (a 48 x 48 product takes ~1 us).
DENSE_MAX = 200


@dataclass(frozen=True)
class BodyAxesModel:
    """What :func:`joint_block` and the congruences need that does not depend on q.

    Attributes
    ----------
    n : number of reduced DOFs; n_full : 6 N, the full DOFs
    indptr, indices : CSC structure of every matrix here (structurally symmetric), (n + 1,)
        and (nnz,)
    transpose : (nnz,) int, the slot of entry (j, i) for the entry (i, j) in each slot
    m0, k0 : (nnz,) ``P^T M' P`` and ``P^T K' P + K_joints`` (kg, N/m and their rotational
        counterparts), symmetrised
    g_map : csr (nnz, E), ``P^T K_G'(N) P`` data from the element axial forces N (1/m)
    prow, pcol : (p,) int, the entries of P (``Z[prow, pcol] = 1``)
    rows_v : (|V|,) int, rows of Z that vary with q (all six of each varying node)
    cols_i : (|I|,) int, the reduced columns S and the H blocks live on
    slot_ii : (|I|, |I|) int, the slot of each (cols_i[a], cols_i[b])
    h_m, vv_m, h_k, vv_k : dense H (|V|, |I|) and X_VV (|V|, |V|) of M' and K'
    h_g_map, vv_g_map : csr (|V| |I|, E) and (|V|^2, E), the same of K_G'(N)
    t_v : TRecipe of T's entries on the varying nodes' rows (row r of it is full row
        rows_v[r]; columns are positions in cols_i; node indices into ``ref_nodes``)
    t_flat : (entries,) int, each entry's position in the raveled dense (|V|, |I|) block
    ref_nodes, ref_body : (r,) int, the nodes the recipe reads positions of, their bodies
    v_body : (|V| / 6,) int, the body of each varying node
    r_flat, r_entries, r_body, r_i, r_j : the rotation operator's entries on cols_i x cols_i
        (position in the raveled (|I|, |I|) block, index in ``structure.model.rotation``;
        ``block[r_body][r_i, r_j]``, or 1 where r_body is -1)
    y_out, y_m, y_rot : terms of the product of M_w with a node operator (the gyroscopic
        and inertial matrices ``M_w Y``): ``(M_w Y)[y_out] += M_w[y_m] Y[y_rot]``, y_rot an
        entry of ``structure.model.rotation``
    constraint : csr (6 N, 6 N + S) or None, C
    orthogonal : bool, every node's triples are complete: G is orthogonal, so that
        ``G^T M W G = M_w (G^T W G)`` for a node operator W
    dense_slot : (nnz,) int, each slot's position in a raveled dense (n, n) matrix, up to
        ``DENSE_MAX`` DOFs (None above)
    """

    n: int
    n_full: int
    indptr: np.ndarray
    indices: np.ndarray
    transpose: np.ndarray
    m0: np.ndarray
    k0: np.ndarray
    g_map: sp.csr_matrix
    prow: np.ndarray
    pcol: np.ndarray
    rows_v: np.ndarray
    cols_i: np.ndarray
    slot_ii: np.ndarray
    h_m: np.ndarray
    vv_m: np.ndarray
    h_k: np.ndarray
    vv_k: np.ndarray
    h_g_map: sp.csr_matrix
    vv_g_map: sp.csr_matrix
    t_v: TRecipe
    ref_nodes: np.ndarray
    ref_body: np.ndarray
    v_body: np.ndarray
    t_flat: np.ndarray
    r_flat: np.ndarray
    r_entries: np.ndarray
    r_body: np.ndarray
    r_i: np.ndarray
    r_j: np.ndarray
    y_out: np.ndarray
    y_m: np.ndarray
    y_rot: np.ndarray
    constraint: sp.csr_matrix | None
    orthogonal: bool
    dense_slot: np.ndarray | None

    def matrix(self, data: np.ndarray) -> sp.csc_matrix | np.ndarray:
        """The (n, n) matrix with ``data`` (nnz,) in this model's pattern: CSC, or a dense
        array up to ``DENSE_MAX`` DOFs."""
        if self.dense_slot is not None:
            out = np.zeros(self.n * self.n)
            out[self.dense_slot] = data
            return out.reshape(self.n, self.n)
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


def _congruence_terms(A: sp.csr_matrix, B: sp.csr_matrix, rows: np.ndarray,
                      cols: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray]:
    """The terms of ``A^T X B`` for X with entries k at (rows[k], cols[k]):
    ``(A^T X B)[i, j] = sum over terms of coef x_k``. Returns (i, j, k, coef)."""
    na = np.diff(A.indptr)[rows]
    nb = np.diff(B.indptr)[cols]
    cnt = na * nb
    k = np.repeat(np.arange(len(rows)), cnt)
    off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    pa = A.indptr[rows[k]] + off // nb[k]
    pb = B.indptr[cols[k]] + off % nb[k]
    return A.indices[pa], B.indices[pb], k, A.data[pa] * B.data[pb]


def _entries(X: sp.spmatrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and values of the stored entries of X (explicit zeros kept)."""
    X = sp.csr_matrix(X)
    return np.repeat(np.arange(X.shape[0]), np.diff(X.indptr)), X.indices, X.data


def _varying_nodes(model) -> tuple[np.ndarray, np.ndarray]:
    """Nodes whose rows of Z depend on q, and whether every node's triples are complete."""
    N = len(model.node_body)
    node_col = np.full(6 * N, -1, dtype=np.int64)
    is_node = model.master_rows >= 0
    node_col[model.master_rows[is_node]] = np.flatnonzero(is_node)
    T = model.T
    t_rows = np.repeat(np.arange(T.shape[0]), np.diff(T.indptr))
    own = (T.kind == KIND_ONE) & (node_col[t_rows] == T.indices)
    varying = np.zeros(N, dtype=bool)
    varying[t_rows[~own] // 6] = True
    present = (node_col >= 0).reshape(N, 2, 3)
    if model.planar:
        full = np.array([[True, True, False], [False, False, True]])
    else:
        full = np.ones((2, 3), dtype=bool)
    complete = np.all(present == full, axis=2) | ~np.any(present, axis=2)
    incomplete = ~np.all(complete, axis=1)
    return np.flatnonzero(varying | incomplete), ~np.any(incomplete)


def _t_rows_recipe(T: TRecipe, rows: np.ndarray, cols_i: np.ndarray
                   ) -> tuple[TRecipe, np.ndarray]:
    """T's recipe restricted to ``rows`` (renumbered 0..), columns as positions in cols_i,
    node indices renumbered into the returned reference nodes."""
    counts = np.diff(T.indptr)[rows]
    e = np.concatenate([np.arange(T.indptr[r], T.indptr[r + 1]) for r in rows]) \
        if len(rows) else np.zeros(0, dtype=np.int64)
    kind = T.kind[e]
    uses_a = np.isin(kind, (KIND_LEVER, KIND_AXIS_LEVER))
    uses_b = kind == KIND_LEVER
    ref = np.unique(np.concatenate([T.a[e][uses_a], T.b[e][uses_b]]))
    a = np.where(uses_a, np.searchsorted(ref, T.a[e]), T.a[e])
    b = np.where(uses_b, np.searchsorted(ref, T.b[e]), T.b[e])
    indptr = np.concatenate([[0], np.cumsum(counts)])
    sub = TRecipe(indptr, np.searchsorted(cols_i, T.indices[e]), kind, a, b, T.comp[e],
                  T.sign[e], (len(rows), len(cols_i)))
    return sub, ref


def _pattern(n: int, *parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """Sorted column-major keys ``j n + i`` of the union of entries (i, j) and their
    transposes, with the CSC indptr and indices."""
    i = np.concatenate([p[0] for p in parts] + [p[1] for p in parts]).astype(np.int64)
    j = np.concatenate([p[1] for p in parts] + [p[0] for p in parts]).astype(np.int64)
    keys = _unique(j * n + i)
    col, row = np.divmod(keys, n)
    indptr = np.searchsorted(col, np.arange(n + 1))
    return keys, indptr, row


def _unique(keys: np.ndarray) -> np.ndarray:
    """The sorted distinct values of an int64 array (a sort and a mask: numpy's hashing
    unique took seconds on the millions of keys of the 20,000-DOF lattice)."""
    keys = np.sort(keys.astype(np.int64))
    return keys[np.concatenate([[True], keys[1:] != keys[:-1]])] if len(keys) else keys


def _map(keys: np.ndarray, n: int, terms, width: int) -> sp.csr_matrix:
    """The sparse map (len(keys), width) of congruence terms (i, j, k, coef) into a pattern."""
    i, j, k, c = terms
    return sp.csr_matrix((c, (np.searchsorted(keys, j * n + i), k)), shape=(len(keys), width))


def _dense_map(terms, rows_v: np.ndarray, cols: np.ndarray, width: int) -> sp.csr_matrix:
    """The sparse map of terms (i over rows_v positions, j in cols) into a raveled dense
    (|V|, len(cols)) block."""
    i, j, k, c = terms
    pos = i * len(cols) + np.searchsorted(cols, j)
    return sp.csr_matrix((c, (pos, k)), shape=(len(rows_v) * len(cols), width))


def _full_pattern(n: int, terms: dict, joints, block, rp):
    """The pattern of every matrix here: the constant parts' entries, the joint springs,
    the joint block I x I, and the entries of M_w Y for a node operator Y; with the terms of
    that product: for each, the row i and column k of its M_w entry and its entry of Y
    (index in ``rp``). Returns (keys, indptr, indices, (i, k, y_rot))."""
    parts = [(t[0][0], t[0][1]) for t in terms.values()] + [joints, block]
    keys, _, _ = _pattern(n, *parts)
    col, row = np.divmod(keys, n)
    m_keys = _unique(np.concatenate([terms["m"][0][1] * n + terms["m"][0][0],
                                     block[1] * n + block[0]]))
    m_struct = np.zeros(len(keys), dtype=bool)
    m_struct[np.searchsorted(keys, m_keys)] = True
    mi, mk = row[m_struct], col[m_struct]
    cnt = np.diff(rp.indptr)[mk]
    which = np.repeat(np.arange(len(mi)), cnt)
    y_rot = rp.indptr[mk[which]] + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    keys, indptr, indices = _pattern(n, *parts, (mi[which], rp.indices[y_rot]))
    return keys, indptr, indices, (mi[which], mk[which], y_rot)


def body_axes_model(structure: Structure) -> BodyAxesModel:
    """Build the constant part of the body-axes matrices of ``structure`` (see module doc)."""
    model = structure.model
    n, n_full = model.n, model.n_full
    C = model.constraint
    n_z = n_full if C is None else C.shape[1]
    v_nodes, orthogonal = _varying_nodes(model)
    rows_v = (6 * v_nodes[:, None] + np.arange(6)).ravel()
    pcol = np.flatnonzero(model.master_rows >= 0)
    pcol = pcol[~np.isin(model.master_rows[pcol] // 6, v_nodes)]
    prow = model.master_rows[pcol]
    if C is not None:
        sel = model.scalar_select.tocoo()
        prow = np.concatenate([prow, n_full + sel.row])
        pcol = np.concatenate([pcol, sel.col])
    P = sp.csr_matrix((np.ones(len(prow)), (prow, pcol)), shape=(n_z, n))
    V = sp.csr_matrix((np.ones(len(rows_v)), (rows_v, np.arange(len(rows_v)))),
                      shape=(n_z, len(rows_v)))
    QP, QV = (P, V) if C is None else ((C @ P).tocsr(), (C @ V).tocsr())

    kp = model.K_pattern
    E = len(model.axial_stiffness)
    B_g = sp.csr_matrix((model.kg_body.ravel(), (kp.slot, np.repeat(np.arange(E), 144))),
                        shape=(len(kp.indices), E))
    xs = {"m": _entries(model.M_body), "k": _entries(model.K_body),
          "g": (np.repeat(np.arange(n_full), np.diff(kp.indptr)), kp.indices, None)}
    terms = {key: tuple(_congruence_terms(A, B, r, c) for A, B in ((QP, QP), (QV, QP), (QV, QV)))
             for key, (r, c, _) in xs.items()}

    # The columns of S: T's on the varying rows and those the H blocks reach, closed over
    # each node triple (the rotation operator's entries from them): then a node operator
    # keeps the joint block's changes on I x I (M_w Y changes there only), which lets a
    # kept factorization take them exactly (maneuver.keptlu).
    T, rp = model.T, model.rotation
    t_rows = np.repeat(np.arange(T.shape[0]), np.diff(T.indptr))
    rp_rows = np.repeat(np.arange(n), np.diff(rp.indptr))
    cols_i = np.unique(np.concatenate([T.indices[np.isin(t_rows, rows_v)]]
                                      + [terms[x][1][1] for x in terms]))
    cols_i = np.unique(np.concatenate([cols_i, rp.indices[np.isin(rp_rows, cols_i)]]))
    ii_r, ii_c = np.repeat(cols_i, len(cols_i)), np.tile(cols_i, len(cols_i))

    jc = model.joint_cols
    keys, indptr, indices, (mi, mk, y_rot) = _full_pattern(n, terms, (jc, jc), (ii_r, ii_c),
                                                           rp)
    slot = lambda i, j: np.searchsorted(keys, j * n + i)  # noqa: E731
    transpose = slot(indices, np.repeat(np.arange(n), np.diff(indptr)))

    def const(key):
        return _map(keys, n, terms[key][0], len(xs[key][2])) @ xs[key][2]

    m0 = const("m")
    k0 = const("k")
    np.add.at(k0, slot(jc, jc), model.joint_stiffness)
    nv, ni = len(rows_v), len(cols_i)
    t_v, ref = _t_rows_recipe(T, rows_v, cols_i)
    r_m = np.isin(rp_rows, cols_i) & np.isin(rp.indices, cols_i)
    dense = {key: (_dense_map(terms[key][1], rows_v, cols_i, len(xs[key][1])),
                   _dense_map(terms[key][2], rows_v, np.arange(nv), len(xs[key][1])))
             for key in terms}
    index = np.int32 if len(indices) < 2**31 else np.int64  # scipy's own choice: no copies
    return BodyAxesModel(
        n=n, n_full=n_full, indptr=indptr.astype(index), indices=indices.astype(index),
        transpose=transpose,
        m0=0.5 * (m0 + m0[transpose]), k0=0.5 * (k0 + k0[transpose]),
        g_map=(_map(keys, n, terms["g"][0], len(kp.indices)) @ B_g).tocsr(),
        prow=prow, pcol=pcol, rows_v=rows_v, cols_i=cols_i,
        slot_ii=slot(ii_r, ii_c).reshape(ni, ni),
        h_m=(dense["m"][0] @ xs["m"][2]).reshape(nv, ni),
        vv_m=(dense["m"][1] @ xs["m"][2]).reshape(nv, nv),
        h_k=(dense["k"][0] @ xs["k"][2]).reshape(nv, ni),
        vv_k=(dense["k"][1] @ xs["k"][2]).reshape(nv, nv),
        h_g_map=(dense["g"][0] @ B_g).tocsr(), vv_g_map=(dense["g"][1] @ B_g).tocsr(),
        t_v=t_v, ref_nodes=ref, ref_body=model.node_body[ref],
        v_body=model.node_body[v_nodes],
        t_flat=np.repeat(np.arange(nv), np.diff(t_v.indptr)) * ni + t_v.indices,
        r_flat=np.searchsorted(cols_i, rp_rows[r_m]) * ni + np.searchsorted(cols_i,
                                                                           rp.indices[r_m]),
        r_entries=np.flatnonzero(r_m), r_body=rp.body[r_m], r_i=rp.i[r_m], r_j=rp.j[r_m],
        y_out=slot(mi, rp.indices[y_rot]), y_m=slot(mi, mk), y_rot=y_rot,
        constraint=C, orthogonal=bool(orthogonal),
        dense_slot=(indices * n + np.repeat(np.arange(n), np.diff(indptr))
                    if n <= DENSE_MAX else None))


def joint_block(structure: Structure, bam: BodyAxesModel, rotation: np.ndarray,
                origin: np.ndarray) -> np.ndarray:
    """S(q), the varying rows of Z on the columns ``bam.cols_i``, shape (|V|, |I|).

    Parameters
    ----------
    rotation : (B, 3, 3) every body's axes in the base frame at q, scenario body order
    origin : (B, 3) m, every body frame's origin in the base frame

    Row r is ``R_b^T T[rows_v[r]] G`` (b the row's body): T's entries from their recipe at
    the node positions ``x = o_b + R_b x_body`` and joint axes ``R_b a`` of q (as
    :func:`modal_db.assembly.assemble` fills them), turned into the row's body axes and
    multiplied by the rotation G of the columns' nodes.
    """
    model = structure.model
    x = origin[bam.ref_body] + np.einsum("rij,rj->ri", rotation[bam.ref_body],
                                         model.nodes_body[bam.ref_nodes])
    axis = np.einsum("jik,jk->ji", rotation[model.joint_body], model.joint_axis)
    t = bam.t_v
    nv, ni = t.shape
    tv = np.bincount(bam.t_flat, weights=t.values(x, axis, origin[model.joint_body]),
                     minlength=nv * ni)
    zv = turn_nodal(rotation[bam.v_body], tv.reshape(nv, ni), True)
    g = np.ones(len(bam.r_body))
    m = bam.r_body >= 0
    g[m] = rotation[bam.r_body[m], bam.r_i[m], bam.r_j[m]]
    G = np.zeros(ni * ni)
    G[bam.r_flat] = g
    return zv @ G.reshape(ni, ni)


def _with_block(bam: BodyAxesModel, data: np.ndarray, S: np.ndarray, h: np.ndarray,
                vv: np.ndarray) -> np.ndarray:
    """``data`` plus the joint block ``S^T H + H^T S + S^T X_VV S``, symmetrised."""
    d = S.T @ h
    d = d + d.T + S.T @ vv @ S
    out = data.copy()
    out[bam.slot_ii.ravel()] += (0.5 * (d + d.T)).ravel()
    return out


def mass_data(bam: BodyAxesModel, S: np.ndarray) -> np.ndarray:
    """M_w (kg, kg m, kg m^2) in the pattern of ``bam``, (nnz,), for S of :func:`joint_block`."""
    return _with_block(bam, bam.m0, S, bam.h_m, bam.vv_m)


def stiffness_data(bam: BodyAxesModel, S: np.ndarray) -> np.ndarray:
    """K_w with the joint springs (N/m, N, N m/rad) in the pattern of ``bam``, (nnz,)."""
    return _with_block(bam, bam.k0, S, bam.h_k, bam.vv_k)


def geometric_data(bam: BodyAxesModel, S: np.ndarray, N: np.ndarray) -> np.ndarray:
    """K_G,w of element axial forces N (E,), N, in the pattern of ``bam``, (nnz,): the body-axes
    form of :func:`modal_db.assembly.geometric_stiffness_matrix`."""
    g = bam.g_map @ N
    nv, ni = bam.h_m.shape
    return _with_block(bam, 0.5 * (g + g[bam.transpose]), S,
                       (bam.h_g_map @ N).reshape(nv, ni), (bam.vv_g_map @ N).reshape(nv, nv))


def times_node_operator(bam: BodyAxesModel, m: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``M_w Y`` in the pattern of ``bam``, (nnz,), for M_w data m and a node operator Y given
    by its entries ``values`` in the pattern of ``structure.model.rotation``
    (:func:`modal_db.assembly.node_operator`'s data)."""
    return np.bincount(bam.y_out, weights=m[bam.y_m] * values[bam.y_rot],
                       minlength=len(bam.indices))


def to_full(bam: BodyAxesModel, S: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Full nodal DOFs in body axes from body-axes reduced ones, ``C Z w``: (6 N,) or
    (6 N, c) for w (n,) or (n, c)."""
    z = np.zeros((_z_rows(bam), *w.shape[1:]))
    z[bam.prow] = w[bam.pcol]
    z[bam.rows_v] += S @ w[bam.cols_i]
    return z if bam.constraint is None else bam.constraint @ z


def from_full(bam: BodyAxesModel, S: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The transpose of :func:`to_full`: ``Z^T C^T y`` for full body-axes loads y (6 N,) or
    (6 N, c), the generalised forces on the body-axes reduced DOFs."""
    yz = y if bam.constraint is None else bam.constraint.T @ y
    out = np.zeros((bam.n, *y.shape[1:]))
    out[bam.pcol] = yz[bam.prow]
    out[bam.cols_i] += S.T @ yz[bam.rows_v]
    return out


def _z_rows(bam: BodyAxesModel) -> int:
    """Number of rows of Z: 6 N, plus the relative scalars of the bodies' constraints."""
    return bam.constraint.shape[1] if bam.constraint is not None else bam.n_full
