"""Mode tracking across the grid: one identity per mode, continuous signs, crossings and
veerings told apart.

Input: every point's frequencies in solver order and, for every grid edge (a, b), the
cross-orthogonality ``C = Phi_a^T M_a Phi_b`` (the mass matrix of the lower-index point a).
Its squared entries are the mass-weighted modal assurance criterion between the two sets
(MAC: Allemang & Brown, "A correlation coefficient for modal vector analysis", 1st IMAC,
1982; the mass-weighted form is the cross-orthogonality check of test-analysis
correlation, e.g. Ewins, Modal Testing, 2nd ed., Sec. 8.3). Each shape is mass-normalised in
its own M, so the entries are exact overlaps only up to O(|M_b - M_a|); that is far below
the thresholds used here.

Procedure (deterministic: it depends only on the stored data, never on build order):

1. Walk a spanning tree of the grid in C order: point p is reached from its neighbour one
   step back along the last axis, or, at the start of a row, along the nearest earlier axis.
2. On each tree edge, the optimal assignment of a's identities to b's modes maximises the
   summed MAC (``scipy.optimize.linear_sum_assignment``; Kuhn-Munkres).
3. Identities matched with MAC below ``min_mac`` are examined as groups (connected through
   entries above :data:`MIX_MAC`): a group whose modes span the same subspace on both sides
   (mean summed MAC >= ``veering_mac``) and whose frequencies lie within
   :data:`VEERING_GAP` of each other is a **veering**; it is treated as one subspace and
   its identities follow the frequency branches (the lowest of the group stays lowest), the
   only smooth choice when shapes exchange while frequencies repel (Leissa, ZAMP 25, 1974).
   Any other weak match is reported as **weak**: a mode entered or left the computed
   band, or the grid step is too coarse for the change there.
4. Two confidently matched identities whose frequency order flips are a **crossing**.
5. Signs: each identity's shape at b is multiplied by the sign of its overlap with the
   shape at a, so that ``C[t, t] > 0`` along tree edges.
6. The other edges (2-D grids) are checked against the tree's identities; a disagreement is
   reported as **inconsistent** (a loop around a veering, for example).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Overlap (MAC) above which two modes are considered mixed when grouping a veering.
MIX_MAC = 0.1
#: A veering's frequencies lie within this relative spread; modes farther apart that mix
#: are a grid step too coarse for the change, not a veering ("weak").
VEERING_GAP = 0.25


#: What each kind of event means for a user of the database (``modal-db info`` prints the
#: line of each kind it lists; docs/modal-database.md holds the same).
EVENT_MEANING = {
    "crossing": "two modes pass each other in frequency with their shapes intact; tracking "
                "follows each shape, so the interpolation is smooth",
    "veering": "two modes exchange shapes while their frequencies repel; they are tracked as "
               "one subspace along the frequency branches",
    "weak": "a mode's best match across the edge is below min_mac: it entered or left the "
            "computed band, or the grid step is too coarse for how fast it changes there "
            "(add guard modes or refine the grid; the interpolation there is not to be "
            "trusted)",
    "inconsistent": "on a 2-D grid, an edge off the tracking tree disagrees with the tree's "
                    "identities (a loop around a veering): the modes' identity there is "
                    "ambiguous",
}


@dataclass(frozen=True)
class Event:
    """A tracking event on edge ``edge`` involving identities ``modes``.

    ``kind``: ``"crossing"``, ``"veering"``, ``"weak"`` or ``"inconsistent"``.
    """

    kind: str
    edge: int
    modes: tuple[int, ...]


@dataclass(frozen=True)
class Tracking:
    """Identities of the modes over the grid.

    Attributes
    ----------
    order : ndarray of int, shape (P, m)
        ``order[p, t]``: the solver column at point p that is identity t.
    sign : ndarray of int8, shape (P, m)
        Multiply that column by ``sign[p, t]`` for continuous signs.
    edge_mac : ndarray, shape (E, m)
        MAC of identity t across each edge.
    events : tuple of Event
    """

    order: np.ndarray
    sign: np.ndarray
    edge_mac: np.ndarray
    events: tuple[Event, ...]


def tree_parent(shape: tuple[int, ...], p: int) -> int:
    """The point from which point p is reached in the spanning tree (-1 for the origin)."""
    idx = list(np.unravel_index(p, shape))
    for d in range(len(shape) - 1, -1, -1):
        if idx[d] > 0:
            idx[d] -= 1
            return int(np.ravel_multi_index(idx, shape))
    return -1


def _assign(mac: np.ndarray, omega_a: np.ndarray, omega_b: np.ndarray, min_mac: float,
            veering_mac: float) -> tuple[np.ndarray, list[tuple[str, tuple[int, ...]]]]:
    """Match identities (rows, in a's identity order) to b's columns.

    Returns the column of each identity and the (kind, identities) of groups that needed
    the subspace treatment.
    """
    # Imported here: scipy.optimize costs 0.1 s of start-up, and a slew on an existing
    # database never tracks.
    from scipy.optimize import linear_sum_assignment

    m = mac.shape[0]
    rows, cols = linear_sum_assignment(-mac)
    col = np.empty(m, dtype=int)
    col[rows] = cols
    weak = [t for t in range(m) if mac[t, col[t]] < min_mac]
    groups: list[tuple[str, tuple[int, ...]]] = []
    seen: set[int] = set()
    for t0 in weak:
        if t0 in seen:
            continue
        # Connected component of weak identities and b-columns through mixed entries.
        ids, cs, stack = {t0}, set(), [t0]
        while stack:
            t = stack.pop()
            for c in np.nonzero(mac[t] > MIX_MAC)[0]:
                if c not in cs:
                    cs.add(int(c))
                    for u in np.nonzero(mac[:, c] > MIX_MAC)[0]:
                        if u not in ids and u in weak:
                            ids.add(int(u))
                            stack.append(int(u))
        seen |= ids
        ids_l = sorted(ids)
        cs_l = sorted(cs | {int(col[t]) for t in ids_l})
        sub = mac[np.ix_(ids_l, cs_l)].sum() / len(ids_l)
        w = np.concatenate([omega_a[ids_l], omega_b[cs_l]])
        close = w.max() <= (1.0 + VEERING_GAP) * max(w.min(), 1e-300)
        if len(ids_l) >= 2 and len(cs_l) == len(ids_l) and sub >= veering_mac and close:
            # One subspace: identities follow the frequency branches.
            by_freq_a = sorted(ids_l, key=lambda t: omega_a[t])
            by_freq_b = sorted(cs_l, key=lambda c: omega_b[c])
            for t, c in zip(by_freq_a, by_freq_b):
                col[t] = c
            groups.append(("veering", tuple(ids_l)))
        else:
            groups.append(("weak", tuple(ids_l)))
    return col, groups


def track(omega: np.ndarray, edges: np.ndarray, overlaps: np.ndarray,
          shape: tuple[int, ...], min_mac: float = 0.8, veering_mac: float = 0.9) -> Tracking:
    """Track modes over a grid (see the module docstring).

    Parameters
    ----------
    omega : (P, m) rad/s, solver order at each point
    edges : (E, 2) int, flat point indices a < b
    overlaps : (E, m, m) ``Phi_a^T M_a Phi_b`` in solver order
    shape : grid shape, prod(shape) = P
    """
    P, m = omega.shape
    edge_of = {(int(a), int(b)): e for e, (a, b) in enumerate(edges)}
    order = np.zeros((P, m), dtype=np.int64)
    sign = np.ones((P, m), dtype=np.int8)
    order[0] = np.arange(m)
    events: list[Event] = []
    tree_edges = set()
    for p in range(1, P):
        a = tree_parent(shape, p)
        e = edge_of[(a, p)]
        tree_edges.add(e)
        C = overlaps[e][order[a]] * sign[a][:, None]  # rows: a's identities, signed
        col, groups = _assign(C**2, omega[a][order[a]], omega[p], min_mac, veering_mac)
        order[p] = col
        s = np.sign(C[np.arange(m), col])
        sign[p] = np.where(s == 0, 1, s).astype(np.int8)
        events += [Event(kind, e, ids) for kind, ids in groups]
        confident = np.array([(C[t, col[t]] ** 2) >= min_mac for t in range(m)])
        wa, wb = omega[a][order[a]], omega[p][col]
        for t in range(m):
            for u in range(t + 1, m):
                if confident[t] and confident[u] and (wa[t] - wa[u]) * (wb[t] - wb[u]) < 0:
                    events.append(Event("crossing", e, (t, u)))
    edge_mac = np.zeros((len(edges), m))
    for e, (a, b) in enumerate(edges):
        C = overlaps[e][order[a]][:, order[b]] * sign[a][:, None] * sign[b][None, :]
        edge_mac[e] = np.diag(C) ** 2
        if e not in tree_edges:
            col, _ = _assign(overlaps[e][order[a]] ** 2, omega[a][order[a]], omega[b],
                             min_mac, veering_mac)
            bad = tuple(int(t) for t in np.nonzero(col != order[b])[0])
            if bad:
                events.append(Event("inconsistent", e, bad))
    return Tracking(order, sign, edge_mac, tuple(events))
