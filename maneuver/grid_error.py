"""The grid part of a slew's error estimate, and where to refine the database for a slew.

The integrator interpolates the modal data between grid points (the cubic Hermite stencil by
default); its error along the slew is estimated by Richardson's two-level argument: the same
slew, on the same time samples, integrated on the database and on the database with every
other grid value dropped along the axes the slew moves (:func:`modal_db.subgrid.coarsened`;
no eigen-solve). For an interpolation of order p in the grid step h, the output u obeys
u_h - u = c h^p + ..., so

    u_2h - u_h = (2^p - 1) (u_h - u),        e_h = |u_2h - u_h| / (2^p - 1).

The order p of the response is not that of one interpolant: the cubic stencil's values
converge as h^3 (cubic Hermite with second-order slopes), the basis rates it carries
(second-order differences of the overlaps, :func:`modal_db.database.basis_rates`) as h^2,
and the response mixes both. Measured on the variant family of the tests (payloads moved
and made heavier, a softer outer link, elbow grids of 10 to 30 deg, the unfold at 5 to
15 deg and at two rates), d1 / e = |u_2h - u_h| / |u_h - u_fine| ranged from 3.0 to 10.7
against a grid four times finer; a three-level estimate of p from the run itself
(|u_4h - u_2h| / |u_2h - u_h|) predicted it worse (0.39 to 3.9 of the measured error, the
coarse levels being outside the asymptotic range), so the divisor is fixed:
2^p - 1 = 5.5 for the cubic stencil (p = 2.7, the middle of that range, within a factor 2
of every case), 3 for the multilinear blend (p = 2, its order).

Refinement for a slew (:func:`maneuver.run.run_slew` with a tolerance) bisects, on each axis
holding a large share of the estimate (:func:`axis_shares`), the intervals the slew passes
through where the coarse level's data disagree with the stored values most
(:func:`intervals_for`).

Not in this part: the modes kept, the FE mesh, and the model's own omissions (their parts
are :func:`maneuver.system_modes.error_estimate`'s).
"""

from __future__ import annotations

import math

import numpy as np

from modal_db.database import Database, interpolate_many
from modal_db.refine import Interval
from modal_db.subgrid import coarsened, every_other

#: 2^p - 1 of the two-level estimate, per interpolation (module docstring).
DIVISOR = {"cubic": 5.5, "linear": 3.0}


def moving_axes(db: Database, q: np.ndarray) -> tuple[int, ...]:
    """The grid axes (indices into ``db.axes``) of at least 3 values along which the slew's
    configurations q (n, nq) rad move."""
    return tuple(d for d, (c, axis) in enumerate(zip(db.joint_index, db.axes))
                 if len(axis) >= 3 and np.ptp(q[:, c]) > 0.0)


def coarse(db: Database, axes: tuple[int, ...]) -> Database:
    """``db`` with every other value dropped along ``axes`` (ends kept)."""
    return coarsened(db, tuple(every_other(len(a)) if d in axes else np.arange(len(a))
                               for d, a in enumerate(db.axes)))


def relative_difference(u: dict, v: dict) -> np.ndarray:
    """|u - v| over time (n,), the largest over the points, as a fraction of each point's
    peak |u| (point -> (n, 3) each)."""
    return _difference(u, v)[0]


def _difference(u: dict, v: dict) -> tuple[np.ndarray, float]:
    """|u - v| over time (n,), the largest over the points, as a fraction of each point's
    peak |u|, and its maximum."""
    n = len(next(iter(u.values())))
    out = np.zeros(n)
    for name, x in u.items():
        peak = float(np.linalg.norm(x, axis=1).max())
        if peak > 0.0:
            out = np.maximum(out, np.linalg.norm(x - v[name], axis=1) / peak)
    return out, float(out.max()) if n else 0.0


def grid_estimate(fine: dict, coarser: dict, interpolation: str) -> np.ndarray:
    """The grid part of the estimate, (n,) fractions of each point's peak: |u_2h - u_h|
    over 2^p - 1 (:data:`DIVISOR`).

    Parameters
    ----------
    fine, coarser
        point -> (n, 3) m elastic displacement on the database and on it coarsened
        (:func:`coarse`), on the same time samples.
    interpolation
        ``"cubic"`` or ``"linear"``, the run's ``[slew] interpolation``.
    """
    return _difference(fine, coarser)[0] / DIVISOR[interpolation]


def axis_shares(fine: dict, per_axis: dict[int, dict], interpolation: str
                ) -> dict[int, float]:
    """Each moving axis' share of the grid estimate: the largest change of the outputs when
    only that axis is coarsened, scaled as :func:`grid_estimate` (``per_axis``: axis ->
    outputs)."""
    return {d: _difference(fine, u)[1] / DIVISOR[interpolation] for d, u in per_axis.items()}


def intervals_for(db: Database, q: np.ndarray, d: int, share: float = 0.25,
                  cubic: bool = False) -> list[Interval]:
    """The intervals of axis d to bisect for a slew through configurations q (n, nq): those
    the slew passes through whose coarse-level data error is at least ``share`` of the
    largest along the path. The data error of an interval is that of the coarse cell
    holding it, measured at the dropped grid value inside it: the stored frequencies and
    load and rigid-influence maps against their interpolation on the coarsened axis
    (``cubic``: by the cubic stencil the slew interpolates with, else multilinearly),
    relative to their size (the interpolation error the coarse level makes there, which
    decides how much a bisection gains). On an axis of an even number of values the last
    coarse cell is a fine one and holds no dropped value: its interval takes the error of
    the nearest dropped value (its neighbour's), so that it can be chosen too."""
    axis = db.axes[d]
    c = db.joint_index[d]
    lo, hi = float(q[:, c].min()), float(q[:, c].max())
    cdb = coarse(db, (d,))
    dropped = np.setdiff1d(np.arange(len(axis)), every_other(len(axis)))
    # The data error at each dropped value, the worst over the other axes' points.
    err = np.zeros(len(axis))
    for i in dropped:
        idx = np.nonzero(np.isclose(db.q[:, c], axis[i], rtol=0, atol=1e-12))[0]
        if not len(idx):
            continue
        est = interpolate_many(cdb, db.q[idx], cubic=cubic and len(cdb.axes[d]) > 1)
        e = 0.0
        for name in ("omega", "rigid_influence", "load_maps"):
            x, y = db.data[name][idx], est[name]
            scale = float(np.abs(x).max()) if x.size else 0.0
            if scale > 0.0:
                e = max(e, float(np.abs(x - y).max()) / scale)
        err[i] = e
    # An interval takes the error of the dropped value of its coarse cell.
    cell = np.zeros(len(axis) - 1)
    for i in range(len(axis) - 1):
        j = i + 1 if i % 2 == 0 else i  # the dropped value beside interval i
        if not (j < len(axis) and j in dropped) and len(dropped):
            j = int(dropped[np.argmin(np.abs(dropped - i))])  # a fine last cell
        cell[i] = err[j] if j < len(axis) and j in dropped else 0.0
    passed = [i for i in range(len(axis) - 1)
              if axis[i + 1] > lo + 1e-12 and axis[i] < hi - 1e-12]
    if not passed:
        return []
    top = max(cell[i] for i in passed)
    chosen = [i for i in passed if top == 0.0 or cell[i] >= share * top]
    return [Interval(db.joints[d], d, float(axis[i]), float(axis[i + 1]), 1.0, 0.0, ())
            for i in chosen]


def describe_points(added: dict[str, list[tuple[float, float]]]) -> str:
    """'elbow 0..120 deg (12 intervals)'-style summary of the bisected intervals."""
    parts = []
    for joint, ivs in added.items():
        a, b = min(x for x, _ in ivs), max(y for _, y in ivs)
        parts.append(f"{joint} {math.degrees(a):g}..{math.degrees(b):g} deg "
                     f"({len(ivs)} intervals)")
    return ", ".join(parts)
