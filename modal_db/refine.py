"""Local grid refinement: where neighbouring modal sets disagree, insert grid values.

After a database level is complete and tracked, every grid edge (a, b) is checked over the
tracked modes t (guard modes excluded):

* **MAC** of t across the edge, ``C_ab[t, t]^2`` with ``C_ab = Phi_a^T M Phi_b`` in tracked
  order (the cross-orthogonality of :mod:`modal_db.tracking`). In a degenerate group (modes
  whose frequencies agree to :data:`modal_db.modes.DEGENERATE_GAP` at both ends, e.g. the
  two bending planes of a square boom; groups may reach into the guard modes) single shapes
  are arbitrary, so the group's subspace MAC ``||C_GG||_F^2 / |G|`` (mean squared cosine of
  the principal angles) is used instead;
* **frequency jump** ``|f_b - f_a| / min(f_a, f_b)``.

An edge with MAC below ``refine.min_mac`` or a jump above ``refine.max_frequency_jump``
flags the interval it spans on its axis. Each flagged interval is bisected: its midpoint is
inserted into that axis, so the grid stays a tensor grid (the interpolation and the state
transfer of the integrator need one) and the insertion is local along the axis. An interval
already narrower than ``2 min_step_deg`` is not split and is reported as unresolved, as is
any interval still flagged when ``levels`` rounds are done.

Why these measures: the integrator interpolates modal data between grid points and moves
its state across cells; both are accurate where neighbouring sets are nearly the same modes
(MAC near 1) with nearly the same frequencies, and that is what the thresholds bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .grid import DatabaseSpec, RefineSpec


@dataclass(frozen=True)
class Interval:
    """A grid interval flagged for refinement.

    Attributes
    ----------
    joint : str
    axis : int
        Grid axis.
    lo, hi : float
        The interval's ends, rad.
    min_mac : float
        Lowest MAC of a tracked mode across the interval's edges.
    max_jump : float
        Largest relative frequency change of a tracked mode across them.
    modes : tuple of int
        The tracked modes (1-based) that flagged it.
    """

    joint: str
    axis: int
    lo: float
    hi: float
    min_mac: float
    max_jump: float
    modes: tuple[int, ...]

    def describe(self) -> str:
        return (f"{self.joint} {math.degrees(self.lo):g}..{math.degrees(self.hi):g} deg "
                f"(min MAC {self.min_mac:.3f}, frequency jump {100 * self.max_jump:.1f} %, "
                f"modes {', '.join(map(str, self.modes))})")

    def as_dict(self) -> dict:
        return {"joint": self.joint, "from_deg": math.degrees(self.lo),
                "to_deg": math.degrees(self.hi), "min_mac": self.min_mac,
                "max_frequency_jump": self.max_jump, "modes": list(self.modes)}


def tracked_mac(omega_a: np.ndarray, omega_b: np.ndarray, C: np.ndarray,
                gap: float) -> np.ndarray:
    """MAC of each tracked mode across an edge, degenerate groups as subspaces.

    Parameters
    ----------
    omega_a, omega_b : (m,) rad/s, tracked order
    C : (m, m) overlaps in tracked order (rows a, columns b)
    gap : relative frequency gap below which neighbours (at both ends) are one group
    """
    m = len(omega_a)
    mac = np.diag(C) ** 2
    start = 0
    for t in range(1, m + 1):
        split = t == m or not (
            abs(omega_a[t] - omega_a[t - 1]) <= gap * abs(omega_a[t])
            and abs(omega_b[t] - omega_b[t - 1]) <= gap * abs(omega_b[t]))
        if split:
            if t - start > 1:
                g = slice(start, t)
                mac[g] = np.sum(C[g, g] ** 2) / (t - start)
            start = t
    return mac


def flagged_intervals(spec: DatabaseSpec, omega: np.ndarray, order: np.ndarray,
                      overlaps: np.ndarray, edges: np.ndarray, edge_axis: np.ndarray
                      ) -> list[Interval]:
    """Intervals of the grid axes where a tracked mode disagrees across an edge.

    Parameters
    ----------
    spec
        The database's spec (its ``axes`` are the current, possibly refined, grid).
    omega : (P, count) rad/s, solver order
    order : (P, count) tracking order (``order[p, t]`` is identity t's solver column)
    overlaps : (E, count, count) ``Phi_a^T M Phi_b`` in solver order
    edges : (E, 2), edge_axis : (E,)
    """
    from .modes import DEGENERATE_GAP

    r = spec.refine
    m = spec.modes
    idx = np.array(np.unravel_index(edges[:, 0], spec.shape)).T if len(edges) else \
        np.zeros((0, len(spec.shape)), int)
    worst: dict[tuple[int, int], list] = {}
    for e, (a, b) in enumerate(edges):
        # Groups are formed over every stored mode, so that a degenerate pair cut by the
        # tracked/guard boundary is still judged as a pair; only tracked modes can flag.
        oa, ob = order[a], order[b]
        wa, wb = omega[a, oa], omega[b, ob]
        mac = tracked_mac(wa, wb, overlaps[e][oa][:, ob], DEGENERATE_GAP)[:m]
        jump = (np.abs(wb - wa) / np.maximum(np.minimum(wa, wb), 1e-300))[:m]
        bad = (mac < r.min_mac) | (jump > r.max_frequency_jump)
        if not bad.any():
            continue
        d = int(edge_axis[e])
        key = (d, int(idx[e, d]))
        w = worst.setdefault(key, [1.0, 0.0, set()])
        w[0] = min(w[0], float(mac.min()))
        w[1] = max(w[1], float(jump.max()))
        w[2].update(int(t) + 1 for t in np.nonzero(bad)[0])
    return [Interval(spec.joints[d], d, float(spec.axes[d][i]), float(spec.axes[d][i + 1]),
                     w[0], w[1], tuple(sorted(w[2])))
            for (d, i), w in sorted(worst.items())]


def refine_axes(spec: DatabaseSpec, intervals: list[Interval]
                ) -> tuple[DatabaseSpec, list[Interval], list[Interval]]:
    """Bisect the flagged intervals that are wide enough.

    Returns
    -------
    spec : the spec with the midpoints inserted into its axes
    split : the intervals bisected
    unresolved : the intervals too narrow to bisect (narrower than ``2 min_step_deg``)
    """
    # Without [database.refine] (a slew's own refinement), RefineSpec's default floor.
    min_step = math.radians(spec.refine.min_step_deg if spec.refine is not None
                            else RefineSpec().min_step_deg)
    axes = [list(a) for a in spec.axes]
    split, unresolved = [], []
    for iv in intervals:
        if (iv.hi - iv.lo) / 2 >= min_step * (1 - 1e-9):
            axes[iv.axis].append(0.5 * (iv.lo + iv.hi))
            split.append(iv)
        else:
            unresolved.append(iv)
    new = replace(spec, axes=tuple(np.array(sorted(a)) for a in axes))
    return new, split, unresolved


def index_map(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """For each value of a refined axis, its index in the coarser axis, or -1 (inserted).
    Values kept by refinement are copied, so they compare exactly."""
    pos = {float(v): i for i, v in enumerate(old)}
    return np.array([pos.get(float(v), -1) for v in new], dtype=int)


def level_maps(old: DatabaseSpec, new: DatabaseSpec, old_edges: np.ndarray,
               new_edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which points and edges of a refined grid the coarser grid already has.

    Returns
    -------
    points : (P_new,) int, the old flat index of each new point, -1 if inserted
    edges : (E_new,) int, the old edge index of each new edge, -1 if new (an end inserted,
        or its ends no longer neighbours)
    """
    maps = [index_map(o, n) for o, n in zip(old.axes, new.axes)]
    multi = np.array(np.unravel_index(np.arange(new.n_points), new.shape))  # (D, P_new)
    old_multi = np.array([mp[i] for mp, i in zip(maps, multi)])
    kept = (old_multi >= 0).all(axis=0)
    points = np.full(new.n_points, -1, dtype=int)
    points[kept] = np.ravel_multi_index(old_multi[:, kept], old.shape)
    old_edge = {(int(a), int(b)): e for e, (a, b) in enumerate(old_edges)}
    edges = np.array([old_edge.get((int(points[a]), int(points[b])), -1)
                      if points[a] >= 0 and points[b] >= 0 else -1
                      for a, b in new_edges], dtype=int)
    return points, edges
