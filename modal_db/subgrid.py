"""A coarser view of an opened database: the same data on every other grid value of chosen axes.

The grid part of a slew's error estimate compares a run on the database with a run on the
same database coarsened twice along the axes the slew moves (Richardson's deferred approach
to the limit: two grid spacings of one interpolation scheme, the difference of their
answers measuring the finer one's error; Richardson 1927, and the reduced-basis literature's
"two-level" a-posteriori estimates). The coarse view needs no eigen-solve: its points are a
subset of the stored ones. Its overlaps across the wider cells are the products of the
stored overlaps along each chain of edges, C_ac ~ C_ab C_bc, a resolution of the identity
over the stored modes (guard modes included), so the coarse cells see the same tracked,
sign-aligned basis as the fine ones.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .database import DERIVED, Database, basis_rates, corner_steps, cross_rates
from .grid import grid_edges


def every_other(n: int) -> np.ndarray:
    """Indices of every other value of an axis of n values, both ends kept (n >= 1)."""
    idx = list(range(0, n, 2))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    return np.array(idx, dtype=int)


def coarsened(db: Database, keep: tuple[np.ndarray, ...]) -> Database:
    """The database restricted to the grid values ``keep[d]`` (indices into ``db.axes[d]``,
    increasing, ends included) on each axis d.

    Parameters
    ----------
    db
        An opened database.
    keep
        Per grid axis, the indices of the values kept.

    Returns
    -------
    Database
        The same per-point data on the kept points; overlaps of the new edges from the
        chained products of the stored ones (module docstring); the basis rates derived
        from them as on opening (:func:`modal_db.database.basis_rates`).
    """
    keep = tuple(np.asarray(k, dtype=int) for k in keep)
    shape = tuple(len(k) for k in keep)
    axes = tuple(a[k] for a, k in zip(db.axes, keep))
    grids = np.meshgrid(*keep, indexing="ij")
    sel = np.ravel_multi_index(tuple(g.reshape(-1) for g in grids), db.shape)
    edges, edge_axis = grid_edges(shape)
    old_edge = {(int(a), int(b)): e for e, (a, b) in enumerate(db.edges)}
    full = db.overlaps_all if db.overlaps_all is not None else db.overlaps
    k = db.modes
    m = full.shape[1] if len(full) else k
    chained = np.zeros((len(edges), m, m))
    for e, (a, b) in enumerate(edges):
        d = int(edge_axis[e])
        ia = list(np.unravel_index(int(sel[a]), db.shape))
        ib = np.unravel_index(int(sel[b]), db.shape)
        C = np.eye(m)
        while ia[d] < ib[d]:  # a < b on axis d: the chain of stored edges, lower end first
            lo = int(np.ravel_multi_index(ia, db.shape))
            ia[d] += 1
            C = C @ full[old_edge[(lo, int(np.ravel_multi_index(ia, db.shape)))]]
        chained[e] = C
    tracked = chained[:, :k, :k].copy()
    data = {name: x[sel] for name, x in db.data.items() if name not in DERIVED}
    steps = corner_steps(edges, shape)
    data["basis_rate"], data["basis_rate2"] = basis_rates(tracked, steps, axes)
    data["basis_cross"] = cross_rates(data["basis_rate"], axes)
    return replace(db, axes=axes, q=db.q[sel], data=data, edges=edges, overlaps=tracked,
                   overlaps_all=chained,
                   edge_mac=np.einsum("eii->ei", tracked) ** 2,
                   order=db.order[sel], sign=db.sign[sel],
                   rotation=None if db.rotation is None else db.rotation[sel], steps=steps)
