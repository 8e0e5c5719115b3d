"""Reading a modal database: the modal set at a grid point or interpolated at any q.

::

    db = open_database("scenarios/l_beam_unfold.db.h5", scenario="scenarios/l_beam_unfold.toml")
    mp = grid_point(db, 3)                 # tracked, sign-aligned modal data of point 3
    mp = interpolate(db, np.radians([42.0]))
    C = overlap(db, 3, 4)                  # Phi_3^T M_3 Phi_4, tracked order

Everything but the full shapes is read into memory when the file is opened (the reduced data
of a point is a few kilobytes whatever the model size), so a query costs the same on a
100-DOF and on a 20,000-DOF model. Data are returned in **tracked order** (identity t is the
same physical mode at every point) with **aligned signs**, which is what makes interpolating
between points meaningful. Interpolation is multilinear in the grid cell that holds q, on
omega^2 for the frequencies (the stiffness is linear in the element matrices) and on the
reduced maps for the rest.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .errors import DatabaseError, DatabaseIncomplete
from .modes import DEGENERATE_GAP
from .store import (  # MODE_AXIS: the mode axis of each per-point dataset
    MODE_AXIS,
    MODEL_CHANGE,
    MODEL_VERSION,
    PAIR_AXES,
    SECTION_AXES,
    check_structure,
    check_values,
    finite_rows,
    loads_hash,
    open_file,
    read_all,
    spec_from_json,
)


@dataclass(frozen=True)
class ModalPoint:
    """The tracked modal set at one configuration (k tracked modes).

    Attributes
    ----------
    q : (nq,) rad
    omega : (k,) rad/s
    point_maps : (npts, 6, k), per named point (``point_names``)
    load_maps : (L, k), per load (``load_names``)
    rigid_influence : (k, nq); velocity_influence : (k, nq, nq); base_influence : (k, 6)
    base_rate_influence : (k, 3 + nq, 3 + nq) for a free base, (k, 0, 0) otherwise
    """

    q: np.ndarray
    omega: np.ndarray
    point_maps: np.ndarray
    load_maps: np.ndarray
    rigid_influence: np.ndarray
    velocity_influence: np.ndarray
    base_influence: np.ndarray
    base_rate_influence: np.ndarray
    point_names: tuple[str, ...]
    load_names: tuple[str, ...]

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)


@dataclass(frozen=True)
class Database:
    """An opened, complete database, in memory (full shapes stay in the file).

    ``data[name]`` are the tracked, sign-aligned per-point arrays, shape (P, ...);
    ``overlaps`` (E, k, k) tracked; ``axes`` the grid angles (rad) per grid joint;
    ``rotation`` (P, k, k) the orthogonal alignment applied within groups of degenerate modes
    (:func:`align_degenerate`), identity elsewhere.
    """

    path: Path
    joints: tuple[str, ...]
    joint_index: tuple[int, ...]
    axes: tuple[np.ndarray, ...]
    q: np.ndarray
    modes: int
    data: dict
    edges: np.ndarray
    overlaps: np.ndarray
    edge_mac: np.ndarray
    order: np.ndarray
    sign: np.ndarray
    structure_hash: str
    point_names: tuple[str, ...]
    load_names: tuple[str, ...]
    attrs: dict
    rotation: np.ndarray | None = None
    steps: np.ndarray | None = None  # (P, G) edge to the upper neighbour, see _corner_steps
    overlaps_all: np.ndarray | None = None  # (E, m, m) tracked, guard modes included
    turns: tuple[str, ...] = ()  # joints any angle of which the data hold (DatabaseSpec)

    @cached_property
    def with_guard(self) -> Database:
        """This database with its guard modes as tracked modes too
        (:func:`open_database` with ``guard = True``), read from its file on first use and
        kept: the error estimate's next-modes part of every run on it."""
        return open_database(self.path, guard=True)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)


def _strs(ds) -> tuple[str, ...]:
    return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in ds[()])


def _scenario_check(f, path: Path, scenario, st_hash: str | None = None) -> None:
    from .scenario import load_scenario
    from .store import structure_hash
    from .structure import build_structure

    scen = load_scenario(scenario) if isinstance(scenario, (str, Path)) else scenario
    if st_hash is None:
        st_hash = structure_hash(build_structure(scen))
    check_structure(f, path, st_hash, scen.path)
    if str(f.attrs["loads_hash"]) != loads_hash(scen.loads):
        raise DatabaseError(path, f"load maps of the [loads] of {scen.path}",
                            "maps of other loads (rebuild the database)")


def model_version(f) -> int:
    """The ``model_version`` attribute of an open database file (1 if absent)."""
    try:
        return int(f.attrs.get("model_version", 1))
    except (TypeError, ValueError):
        return 0


def open_database(path: str | Path, scenario=None, structure_hash: str | None = None,
                  guard: bool = False) -> Database:
    """Open a complete database.

    Parameters
    ----------
    path
        The database file (:func:`modal_db.build.build_database`).
    scenario
        A scenario (path or :class:`~modal_db.scenario.Scenario`): the file must have been
        built for its structure and loads, else :class:`DatabaseError`.
    structure_hash
        The scenario's structure hash (:func:`modal_db.store.structure_hash`), if the caller
        has it: hashing a large structure costs more than opening the file.
    guard
        Take the guard modes as tracked modes too (``modes + guard`` of them): the modal
        truncation part of a slew's error estimate runs the slew with them.
    """
    path = Path(path)
    with open_file(path) as f:
        version = model_version(f)
        if version != MODEL_VERSION:
            raise DatabaseError(path, f"a database of model version {MODEL_VERSION} (rebuild "
                                f"this file: {MODEL_CHANGE})", f"version {version}")
        if scenario is not None:
            _scenario_check(f, path, scenario, structure_hash)
        spec = spec_from_json(str(f.attrs["spec"]))
        n_done = int(f["points/complete"][()].sum())
        P = f["points/complete"].shape[0]
        if n_done < P or not int(f.attrs["tracking_complete"]):
            raise DatabaseIncomplete(path, n_done, P)
        check_values(f, path)  # before the indices of edges and tracking index anything
        k = spec.count if guard else spec.modes
        order = f["tracking/order"][()][:, :k]
        sign = f["tracking/sign"][()][:, :k].astype(float)
        rows = np.arange(P)[:, None]
        data = {}
        for name, ax in MODE_AXIS.items():
            raw = f["points"][name][()]
            moved = np.moveaxis(raw, ax + 1, 1)[rows, order]  # (P, k, ...)
            if name != "residual" and name != "omega":
                moved = moved * sign.reshape(P, k, *([1] * (moved.ndim - 2)))
            data[name] = np.moveaxis(moved, 1, ax + 1)
        for name, ax in PAIR_AXES.items():  # k x k maps: order and sign on both axes
            raw = np.moveaxis(f["points"][name][()], (ax + 1, ax + 2), (1, 2))
            moved = raw[rows[:, :, None], order[:, :, None], order[:, None, :]]
            moved = moved * (sign[:, :, None] * sign[:, None, :]).reshape(
                P, k, k, *([1] * (moved.ndim - 3)))
            data[name] = np.moveaxis(moved, (1, 2), (ax + 1, ax + 2))
        _read_sections(f, data, order, sign)
        for name, x in data.items():  # read whole anyway: a NaN would reach every slew
            if name != "residual":
                finite_rows(path, f"points/{name}", x)
        edges = f["grid/edges"][()]
        ov = f["edges/overlap"][()] if len(edges) else np.zeros((0, spec.count, spec.count))
        # With the guard modes: the Gram correction's path products across a cell's
        # diagonal go through them (gram_correction).
        order_all = f["tracking/order"][()]
        sign_all = f["tracking/sign"][()].astype(float)
        tracked_all = np.zeros((len(edges),) + (order_all.shape[1],) * 2)
        for e, (a, b) in enumerate(edges):
            tracked_all[e] = (ov[e][order_all[a]][:, order_all[b]] * sign_all[a][:, None]
                              * sign_all[b][None, :])
        tracked = tracked_all[:, :k, :k].copy()
        rotation = align_degenerate(spec.shape, data, edges, tracked)
        for e, (a, b) in enumerate(edges):  # the same alignment, guard modes untouched
            tracked_all[e, :k, :] = rotation[a].T @ tracked_all[e, :k, :]
            tracked_all[e, :, :k] = tracked_all[e, :, :k] @ rotation[b]
        data["basis_rate"], data["basis_rate2"] = basis_rates(
            tracked, corner_steps(edges, spec.shape), spec.axes)
        data["basis_cross"] = cross_rates(data["basis_rate"], spec.axes)
        return Database(
            rotation=rotation, steps=corner_steps(edges, spec.shape), path=path,
            joints=spec.joints, turns=spec.turns,
            joint_index=tuple(json.loads(str(f.attrs["q_columns"]))),
            axes=spec.axes, q=f["grid/q"][()], modes=k, data=data, edges=edges,
            overlaps=tracked, overlaps_all=tracked_all,
            edge_mac=f["tracking/edge_mac"][()][:, :k],
            order=order, sign=sign.astype(np.int8),
            structure_hash=str(f.attrs["structure_hash"]),
            point_names=_strs(f["grid/point_names"]), load_names=_strs(f["grid/load_names"]),
            attrs={k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()})




def _read_sections(f, data: dict, order: np.ndarray, sign: np.ndarray) -> None:
    """The optional section-force maps (``[database] section_forces``) into ``data``: the
    modal ones (P, E, 6, k) in tracked order with aligned signs, the static ones
    (P, E, 6, C) as stored (they belong to no mode)."""
    if "section_forces" not in f["points"]:
        return
    P, k = order.shape
    for name, ax in SECTION_AXES.items():
        raw = np.moveaxis(f["points"][name][()], ax + 1, 1)[np.arange(P)[:, None], order]
        moved = raw * sign.reshape(P, k, *([1] * (raw.ndim - 2)))
        data[name] = np.moveaxis(moved, 1, ax + 1)
    data["static_section_forces"] = f["points"]["static_section_forces"][()]


def align_degenerate(shape: tuple[int, ...], data: dict, edges: np.ndarray,
                     overlaps: np.ndarray) -> np.ndarray:
    """Align the bases of degenerate mode groups between grid points, in place.

    Modes of (nearly) equal frequency, such as the two bending modes of a square boom, span a
    subspace in which the eigen-solver's basis is arbitrary; permutation and sign cannot make
    it consistent from point to point, and interpolating mismatched bases is wrong. Along the
    tracking tree, each point's group basis is rotated by the orthogonal Procrustes solution
    R = V U^T of its overlap block with its parent (U S V^T = SVD of R_parent^T C), so that
    the rotated overlap is as close to the identity as an orthogonal change allows
    (Golub & Van Loan, Matrix Computations, Sec. 6.4.1). Every mode-indexed array, and every
    stored overlap, is transformed consistently; a group of one mode is left alone.

    Returns
    -------
    rotation : (P, k, k), the rotation applied at each point.
    """
    from .tracking import tree_parent

    omega = data["omega"]
    P, k = omega.shape
    rot = np.tile(np.eye(k), (P, 1, 1))
    edge_of = {(int(a), int(b)): e for e, (a, b) in enumerate(edges)}
    changed = False
    for p in range(P):
        a = tree_parent(shape, p)
        if a < 0:
            continue
        w = 0.5 * (omega[a] + omega[p])
        groups, start = [], 0
        for i in range(1, k + 1):
            if i == k or abs(w[i] - w[i - 1]) > DEGENERATE_GAP * w[i]:
                if i - start > 1:
                    groups.append(np.arange(start, i))
                start = i
        if not groups:
            continue
        e = edge_of.get((a, p))
        C = overlaps[e] if e is not None else overlaps[edge_of[(p, a)]].T
        C = rot[a].T @ C  # parent already aligned
        for g in groups:
            U, _, Vt = np.linalg.svd(C[np.ix_(g, g)])
            rot[p][np.ix_(g, g)] = Vt.T @ U.T
            changed = True
    if not changed:
        return rot
    for name in ("point_maps", "load_maps", "section_forces"):
        if name in data:
            data[name] = np.einsum("p...k,pkj->p...j", data[name], rot)
    for name in ("rigid_influence", "base_influence", "base_rate_influence"):
        data[name] = np.einsum("pki,pk...->pi...", rot, data[name])
    data["velocity_influence"] = np.einsum("pki,pkab->piab", rot, data["velocity_influence"])
    for name in PAIR_AXES:  # R^T X R on the two mode axes (the last two)
        data[name] = np.einsum("pki,p...kl,plj->p...ij", rot, data[name], rot)
    for e, (a, b) in enumerate(edges):
        overlaps[e] = rot[a].T @ overlaps[e] @ rot[b]
    return rot


def grid_point(db: Database, index: int | tuple[int, ...]) -> ModalPoint:
    """The tracked modal set at a grid point (flat index or multi-index)."""
    p = index if isinstance(index, (int, np.integer)) else int(np.ravel_multi_index(index,
                                                                                    db.shape))
    return ModalPoint(q=db.q[p].copy(), **{k: db.data[k][p].copy() for k in MODE_AXIS
                                            if k != "residual"},
                      point_names=db.point_names, load_names=db.load_names)


def locate_many(db: Database, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells of many configurations at once: for q (n, nq) rad, the lower grid index of the
    cell on each axis (n, G), the fraction across it (n, G), and the 2^G corners (flat
    indices, (n, 2^G)) with their multilinear weights (n, 2^G), corner ``bits`` taking the
    upper index on axis d where bit d is set. A corner off a one-point axis has weight 0.

    Raises
    ------
    DatabaseError
        If a q lies outside the grid, naming the joint and the grid's range.
    """
    q = np.atleast_2d(np.asarray(q, float))
    n, G = q.shape[0], len(db.axes)
    lo = np.zeros((n, G), dtype=int)
    frac = np.zeros((n, G))
    for d, (name, c, axis) in enumerate(zip(db.joints, db.joint_index, db.axes)):
        x = q[:, c]
        if len(axis) == 1 and name in db.turns:  # turns the structure rigidly: any angle
            continue
        bad = np.flatnonzero((x < axis[0] - 1e-12) | (x > axis[-1] + 1e-12))
        if len(bad):
            raise DatabaseError(db.path, f"{name} within the grid "
                                f"[{np.degrees(axis[0]):g}, {np.degrees(axis[-1]):g}] deg",
                                f"{np.degrees(x[bad[0]]):g} deg")
        if len(axis) == 1:
            continue
        i = np.clip(np.searchsorted(axis, x, side="right") - 1, 0, len(axis) - 2)
        lo[:, d] = i
        frac[:, d] = (x - axis[i]) / (axis[i + 1] - axis[i])
    corners = np.zeros((n, 2 ** G), dtype=int)
    weights = np.zeros((n, 2 ** G))
    for bits in range(2 ** G):
        idx, w = [], np.ones(n)
        for d in range(G):
            up = (bits >> d) & 1
            if up and len(db.axes[d]) == 1:
                w = np.zeros(n)
            idx.append(np.minimum(lo[:, d] + up, len(db.axes[d]) - 1))
            w = w * (frac[:, d] if up else 1.0 - frac[:, d])
        corners[:, bits] = np.ravel_multi_index(idx, db.shape)
        weights[:, bits] = w
    return lo, frac, corners, weights


def nearest_points(db: Database, q: np.ndarray) -> np.ndarray:
    """Flat index of the grid point nearest each q (n, nq) rad, shape (n,): on each axis the
    nearer end of the cell of :func:`locate_many` (a tie takes the lower one)."""
    lo, frac, _, _ = locate_many(db, q)
    return np.ravel_multi_index(tuple((lo + (frac > 0.5)).T), db.shape)


def _node_slopes(axis: np.ndarray) -> np.ndarray:
    """The derivative at each node of the function sampled on ``axis`` (n,) as weights on
    the samples, (n, n): three-point, second order on an uneven grid (centred inside,
    one-sided at the ends; the secant for two nodes)."""
    n = len(axis)
    S = np.zeros((n, n))
    if n == 2:
        S[:, 0], S[:, 1] = -1.0 / (axis[1] - axis[0]), 1.0 / (axis[1] - axis[0])
        return S
    h = np.diff(axis)
    for j in range(1, n - 1):
        hm, hp = h[j - 1], h[j]
        S[j, j - 1:j + 2] = (-hp / (hm * (hm + hp)), (hp - hm) / (hm * hp),
                             hm / (hp * (hm + hp)))
    h1, h2 = h[0], h[1]
    S[0, :3] = (-(2 * h1 + h2) / (h1 * (h1 + h2)), (h1 + h2) / (h1 * h2),
                -h1 / (h2 * (h1 + h2)))
    h1, h2 = h[-1], h[-2]
    S[-1, -3:] = (h1 / (h2 * (h1 + h2)), -(h1 + h2) / (h1 * h2),
                  (2 * h1 + h2) / (h1 * (h1 + h2)))
    return S


def stencil_many(db: Database, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Grid points (flat indices, (n, 4^G)) and weights (n, 4^G) of the cubic Hermite
    interpolation at q (n, nq) rad: on each axis, in the cell [x_i, x_i+1] of width h at
    fraction s, the cubic through f_i and f_i+1 with the slopes m of the three-point
    differences at the two nodes (:func:`_node_slopes`),

        f(s) = h00 f_i + h01 f_i+1 + h (h10 m_i + h11 m_i+1),
        h00 = 2s^3 - 3s^2 + 1, h01 = -2s^3 + 3s^2, h10 = s^3 - 2s^2 + s, h11 = s^3 - s^2,

    (Catmull-Rom on an even grid: third order in h, C1 across the nodes), a tensor product
    over the axes. The weights sum to 1 and are those of the samples i-1 ... i+2 (fewer on
    axes of two or three points, where the unused slots get weight 0). An axis of one point
    takes it whole. Out-of-grid q raises as in :func:`locate_many`."""
    lo, frac, _, _ = locate_many(db, q)
    n, G = lo.shape
    slots, weights = [], []
    for d, axis in enumerate(db.axes):
        m = len(axis)
        if m == 1:
            slots.append(np.zeros((n, 1), dtype=int))
            weights.append(np.ones((n, 1)))
            continue
        S = _node_slopes(np.asarray(axis, float))
        i, s = lo[:, d], frac[:, d]
        h = axis[i + 1] - axis[i]
        width = min(4, m)
        idx = np.clip(i - 1, 0, m - width)[:, None] + np.arange(width)
        # Each instant's weights on its own slots only (no (n, m) array: a long slew on a
        # fine axis would make it hundreds of MB).
        lo_i, hi_i = i[:, None], i[:, None] + 1
        w = ((idx == lo_i) * (2 * s**3 - 3 * s**2 + 1)[:, None]
             + (idx == hi_i) * (-2 * s**3 + 3 * s**2)[:, None]
             + (h * (s**3 - 2 * s**2 + s))[:, None] * S[lo_i, idx]
             + (h * (s**3 - s**2))[:, None] * S[hi_i, idx])
        slots.append(idx)
        weights.append(w)
    corners = np.zeros((n, 1), dtype=int)
    w = np.ones((n, 1))
    stride = 1
    for d in reversed(range(G)):  # C order: the last axis varies fastest
        corners = (slots[d][:, :, None] * stride + corners[:, None, :]).reshape(n, -1)
        w = (weights[d][:, :, None] * w[:, None, :]).reshape(n, -1)
        stride *= len(db.axes[d])
    return corners, w


def locate(db: Database, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corner points (flat indices) and multilinear weights of the cell holding q (nq,),
    the corners of zero weight left out; see :func:`locate_many`."""
    _, _, corners, weights = locate_many(db, np.asarray(q, float).reshape(1, -1))
    keep = weights[0] > 0.0
    return corners[0, keep], weights[0, keep]


def interpolate_many(db: Database, q: np.ndarray, frames: tuple | None = None,
                     orthonormal: bool = False, cubic: bool = False,
                     fields: tuple[str, ...] | None = None) -> dict:
    """The tracked modal data at many q (n, nq) inside the grid, multilinear in the cell (see
    the module docstring; omega^2 is interpolated, not omega): name -> array with a leading
    axis of length n, one entry per field of :class:`ModalPoint` but ``q``.

    ``frames``: (R_grid (P, npts, 3, 3), R_q (n, npts, 3, 3)), the rotation of each named
    point's body (base frame) at every grid point and at each q. The point maps are then
    blended in body axes, ``R_q sum_c w_c R_c^T P_c``, instead of in the base frame: a joint
    that turns a point's body turns its map exactly, where a base-frame map blended across
    the turn shrinks by cos(d/2) at mid-cell (d the cell's width; 3.4 % on a 30 deg grid;
    1 - cos 15 deg). The modal forcing maps need no such care: they are scalars, the same in any
    axes that turn with the structure.

    ``orthonormal``: the maps of the blended basis made mass-orthonormal
    (:func:`gram_correction`), ``[slew] basis = "orthonormal"``. ``fields``: only these
    (an integrator that needs the forcing maps, not the large point maps, at every step).
    """
    if cubic:
        if orthonormal:
            raise ValueError("the Gram correction needs the cell's corners: linear only")
        corners, w = stencil_many(db, q)
    else:
        _, _, corners, w = locate_many(db, q)
    return _blend(db, corners, w, frames, orthonormal, fields)


#: The maps that mode acceleration needs beside the section forces (:func:`section_weights`).
SECTION_FIELDS = ("omega", "load_maps", "rigid_influence", "velocity_influence")


def section_weights(db: Database, q: np.ndarray, orthonormal: bool = False,
                    cubic: bool = False, refs: np.ndarray | None = None) -> dict:
    """What blending the section-force maps (:mod:`modal_db.section_forces`) at many q
    (n, nq) takes, as :func:`interpolate_many` blends the other maps: the grid points of
    each q and their weights (``corners``, ``weights``, (n, c)), the Gram correction
    (``gram``, (n, k, k), or None) with ``orthonormal``, so that the blended section map is
    ``sum_c w_c S_c`` times it, and omega and the forcing maps blended (and corrected);
    ``refs`` (n,): the stored data of these grid points instead (``transfer =
    "project"``). The section maps themselves are left to the caller, who contracts each
    grid point's with the modal state first (they are large; element axes turn with their
    bodies, so they are blended as they are). Empty if the database holds no section
    forces."""
    if "section_forces" not in db.data:
        return {}
    if refs is not None:
        out = {k: db.data[k][refs] for k in SECTION_FIELDS}
        out.update(corners=np.asarray(refs)[:, None], weights=np.ones((len(refs), 1)),
                   gram=None)
        return out
    if cubic:
        corners, w = stencil_many(db, q)
    else:
        _, _, corners, w = locate_many(db, q)
    out = _blend(db, corners, w, None, False, SECTION_FIELDS)
    S = None
    if orthonormal and not cubic:  # as _orthonormalised: S X for the forcing maps
        S = gram_correction(db, corners, w)
        out["load_maps"] = out["load_maps"] @ S
        for name in ("rigid_influence", "velocity_influence"):
            out[name] = np.einsum("nij,nj...->ni...", S, out[name])
    out.update(corners=corners, weights=w, gram=S)
    return out


def body_axes_maps(maps: np.ndarray, R: np.ndarray, inverse: bool = False) -> np.ndarray:
    """Point maps (..., npts, 6, k) turned into the axes of rotations R (..., npts, 3, 3),
    R^T x for both the translation and the rotation rows; ``inverse``: R x, back."""
    rows = maps.reshape(maps.shape[:-2] + (2, 3, maps.shape[-1]))
    Rm = R if inverse else np.swapaxes(R, -1, -2)
    # A batched 3x3 product (matmul), both row blocks at once: several times faster than
    # the equivalent einsum with broadcast axes on 10^5 instants.
    return np.matmul(Rm[..., None, :, :], rows).reshape(maps.shape)


def body_axes_pairs(maps: np.ndarray, R: np.ndarray, inverse: bool = False) -> np.ndarray:
    """Second-order maps (..., npts, 3, k, k) (:mod:`modal_db.second_order`) turned into the
    axes of rotations R (..., npts, 3, 3) like :func:`body_axes_maps`: R^T x on the
    component axis; ``inverse``: R x, back."""
    Rm = R if inverse else np.swapaxes(R, -1, -2)
    flat = maps.reshape(maps.shape[:-2] + (-1,))
    return np.matmul(Rm, flat).reshape(maps.shape)


def basis_rates(overlaps: np.ndarray, steps: np.ndarray, axes) -> tuple[np.ndarray, np.ndarray]:
    """The modes' change along each grid axis, from the stored overlaps C_ab = Phi_a^T M Phi_b
    (body axes, tracked), per grid point: Gamma_d = Phi^T M dPhi/dq_d and Gamma2_d =
    Phi^T M d2Phi/dq_d^2, (P, G, k, k) each (G grid axes; zero along an axis of one point).

    Central differences of the overlaps with both neighbours (second order on an uneven
    grid), one-sided Gamma at the grid's ends with the neighbour's Gamma2: C_a,a+1 is exact,
    not truncated to the stored modes, so Gamma2 is Phi^T M Phi'' itself to O(dq^2). The
    complete model's basis-motion terms (:func:`maneuver.system_modes._coupling`)."""
    shape = tuple(len(a) for a in axes)
    P, G = int(np.prod(shape)), len(shape)
    k = overlaps.shape[1] if len(overlaps) else 0
    g1, g2 = np.zeros((P, G, k, k)), np.zeros((P, G, k, k))
    eye = np.eye(k)
    for d, axis in enumerate(axes):
        if len(axis) < 2:
            continue
        for p in range(P):
            idx = list(np.unravel_index(p, shape))
            i = idx[d]
            up = steps[p, d]
            lo = -1
            if i > 0:
                idx[d] = i - 1
                lo = steps[int(np.ravel_multi_index(idx, shape)), d]
            if up >= 0 and lo >= 0:
                hp, hm = axis[i + 1] - axis[i], axis[i] - axis[i - 1]
                cp, cm = overlaps[up] - eye, overlaps[lo].T - eye
                g1[p, d] = (hm * hm * cp - hp * hp * cm) / (hp * hm * (hp + hm))
                g2[p, d] = 2 * (hm * cp + hp * cm) / (hp * hm * (hp + hm))
            elif up >= 0:
                g1[p, d] = (overlaps[up] - eye) / (axis[i + 1] - axis[i])
            else:
                g1[p, d] = (eye - overlaps[lo].T) / (axis[i] - axis[i - 1])
        if len(axis) >= 3:  # the ends take their neighbour's curvature
            for p in range(P):
                idx = list(np.unravel_index(p, shape))
                if idx[d] in (0, len(axis) - 1):
                    idx[d] = 1 if idx[d] == 0 else len(axis) - 2
                    g2[p, d] = g2[int(np.ravel_multi_index(idx, shape)), d]
    return g1, g2


def cross_rates(g1: np.ndarray, axes) -> np.ndarray:
    """The modes' mixed second derivative along two different grid axes, Gamma2_de =
    Psi^T M d2Psi/dq_d dq_e (d != e), per grid point, (P, G, G, k, k) (zero on the diagonal
    and along an axis of one point), from the first derivatives Gamma_d of
    :func:`basis_rates` (P, G, k, k). The stored overlaps join neighbours along one axis
    only (no cell diagonal), so it is taken from d Gamma_d / dq_e = dPsi/dq_e^T M dPsi/dq_d
    + Gamma2_de with dPsi/dq_e in the tracked span (Psi Gamma_e):

        Gamma2_de = d Gamma_d / dq_e - Gamma_e^T Gamma_d,

    averaged with the same expression in (e, d) (the two are one quantity; their mean halves
    the differencing error), the derivative along the grid by second-order differences on
    the uneven axis (numpy.gradient with the axis' values). The complete model's
    basis-motion term of two grid rates (:func:`maneuver.system_modes._coupling`)."""
    shape = tuple(len(a) for a in axes)
    P, G = g1.shape[:2]
    k = g1.shape[-1]
    out = np.zeros((P, G, G, k, k))
    grid = g1.reshape(shape + (G, k, k))
    for d in range(G):
        for e in range(G):
            if d == e or shape[d] < 2 or shape[e] < 2:
                continue
            de = np.gradient(grid[..., d, :, :], axes[e], axis=e).reshape(P, k, k)
            out[:, d, e] += 0.5 * (de - np.swapaxes(g1[:, e], 1, 2) @ g1[:, d])
            out[:, e, d] += 0.5 * (de - np.swapaxes(g1[:, e], 1, 2) @ g1[:, d])
    return out


def _corner_steps(db: Database) -> np.ndarray:
    """Edge of each grid point to its upper neighbour on each axis, (P, G), -1 where there is
    none: the stored overlap C = Phi_a^T M Phi_b of that edge has a the lower point."""
    if db.steps is not None:
        return db.steps
    return corner_steps(db.edges, db.shape)


def corner_steps(edges: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """See :func:`_corner_steps`; from the edges (E, 2) and the grid shape."""
    up = np.full((int(np.prod(shape)), len(shape)), -1, dtype=int)
    if len(edges) == 0:
        return up
    sub = np.array(np.unravel_index(edges, shape))  # (G, E, 2)
    axis = np.argmax(sub[:, :, 0] != sub[:, :, 1], axis=0)
    up[edges.min(axis=1), axis] = np.arange(len(edges))
    return up


def _corner_overlap(db: Database, up: np.ndarray, corners: np.ndarray, i: int, j: int
                    ) -> np.ndarray:
    """Phi_i^T M Phi_j of cell corners i and j (bit patterns, see :func:`locate_many`) at n
    instants, (n, k, k). Along a grid edge it is the stored overlap; across a cell's diagonal
    the product of the overlaps on a path of edges (bits flipped in axis order), which is
    exact when the corners span the same k-dimensional subspace and otherwise wrong only by
    what leaves it, a second-order amount (the overlaps are near-orthogonal matrices)."""
    n, k = corners.shape[0], db.modes
    ov = db.overlaps if db.overlaps_all is None else db.overlaps_all
    m = ov.shape[1]
    out = np.broadcast_to(np.eye(m), (n, m, m))
    cur = i
    for d in range(len(db.axes)):
        if ((i ^ j) >> d) & 1 == 0:
            continue
        nxt = cur ^ (1 << d)
        lower = corners[:, min(cur, nxt)]
        e = up[lower, d]
        C = np.where((e >= 0)[:, None, None], ov[np.maximum(e, 0)], np.eye(m))
        out = out @ (C if nxt > cur else np.swapaxes(C, 1, 2))
        cur = nxt
    return out[:, :k, :k]


def gram_correction(db: Database, corners: np.ndarray, w: np.ndarray) -> np.ndarray:
    """S = G^{-1/2} (n, k, k) that makes the interpolated modes mass-orthonormal again.

    The blended basis Phi = sum_c w_c Phi_c (body axes, tracked and sign-aligned) has the
    Gram matrix G = Phi^T M_body Phi = sum_c w_c^2 I + sum_{c<d} w_c w_d (C_cd + C_cd^T)
    with C_cd the corners' overlaps (:func:`_corner_overlap`). Where the modes change across
    the cell (a veering), G falls below I: 6 % of a mode's mass at mid-cell on the shipped
    unfold, half of it on the spacecraft's 10 deg cells. Phi S = Phi G^{-1/2} is the
    mass-orthonormal basis nearest Phi in the mass norm (the symmetric, Loewdin
    orthonormalisation; Higham, Functions of Matrices, Sec. 8.1, the polar decomposition), so
    that a blended map X becomes X S along its mode axis (unit modal mass). On a grid point
    S = I exactly. M_body does not depend on q (:func:`modal_db.reduced.body_frame_shapes`),
    so the overlaps give G without the full shapes.

    Parameters
    ----------
    corners, w : (n, 2^G) from :func:`locate_many`
    """
    k = db.modes
    up = _corner_steps(db)
    nc = corners.shape[1]
    G = np.einsum("nc,nc->n", w, w)[:, None, None] * np.eye(k)
    for i in range(nc):
        for j in range(i + 1, nc):
            wij = w[:, i] * w[:, j]
            if not np.any(wij):
                continue
            C = _corner_overlap(db, up, corners, i, j)
            G = G + wij[:, None, None] * (C + np.swapaxes(C, 1, 2))
    lam, V = np.linalg.eigh(G)
    if np.any(lam <= 0.0):
        raise DatabaseError(db.path, "a positive Gram matrix of the interpolated modes (the "
                            "grid is too coarse for the modes' change across a cell)",
                            f"eigenvalue {lam.min():.3g}")
    return np.einsum("nij,nj,nkj->nik", V, 1.0 / np.sqrt(lam), V)


def _orthonormalised(out: dict, S: np.ndarray) -> dict:
    """Every blended map turned by S along its mode axis (:func:`gram_correction`): the point
    and load maps are Phi-linear on the right (X S), the forcing maps on the left (S X)."""
    out["point_maps"] = out["point_maps"] @ S[:, None]
    out["load_maps"] = out["load_maps"] @ S
    for name in ("rigid_influence", "velocity_influence", "base_influence",
                 "base_rate_influence"):
        x = out[name]
        out[name] = np.einsum("nij,nj...->ni...", S, x)
    for name in PAIR_AXES:  # S X S on the last two axes
        out[name] = np.einsum("nij,n...jl,nlm->n...im", S, out[name], S)
    return out


#: Per-point data computed on opening (:func:`basis_rates`), blended like the stored maps.
DERIVED = ("basis_rate", "basis_rate2", "basis_cross")

#: The maps of the named points, blended in their bodies' axes with ``frames``.
_TURNED = {"point_maps": body_axes_maps, "second_order": body_axes_pairs}


def _blend(db: Database, corners: np.ndarray, w: np.ndarray, frames=None,
           orthonormal: bool = False, fields: tuple[str, ...] | None = None) -> dict:
    """sum_j w[:, j] data[corners[:, j]] for every mode-indexed field (omega squared first;
    point maps in body axes with ``frames``, see :func:`interpolate_many`), or for
    ``fields``; with ``orthonormal``, the maps then made those of a mass-orthonormal basis
    (:func:`gram_correction`).

    The weights as a sparse (n, P) matrix over the P grid points, each field one product
    with it (its stored (P, ...) array flattened): one pass over the output, where a
    gather and a multiply-add per corner made 3 x 16 passes on a 2D cubic stencil (the 3D
    arm's run spent 0.7 s of its 1.7 s there). Each row sums its corners in the order of
    their grid points, whatever the other rows: a batch of slews blends each of its
    instants to the same bits as the single run."""
    n, C = corners.shape
    P = int(np.prod(db.shape))
    W = sp.csr_matrix((w.ravel(), (np.repeat(np.arange(n), C), corners.ravel())),
                      shape=(n, P))
    out = {}
    for k in fields or tuple(MODE_AXIS) + tuple(PAIR_AXES) + DERIVED:
        if k == "residual" or k not in db.data:
            continue
        arr = db.data[k]
        sq = k == "omega"
        if frames is not None and k in _TURNED:  # in body axes once per grid point, not
            arr = _TURNED[k](arr, frames[0])        # once per instant and corner
        x = arr * arr if sq else np.asarray(arr)
        acc = np.asarray(W @ x.reshape(P, -1)).reshape((n,) + x.shape[1:])
        out[k] = np.sqrt(acc) if sq else acc
    if orthonormal:
        out = _orthonormalised(out, gram_correction(db, corners, w))
    if frames is not None:
        for k, turn in _TURNED.items():
            if k in out:
                out[k] = turn(out[k], frames[1], True)
    return out


def interpolate(db: Database, q: np.ndarray, orthonormal: bool = False) -> ModalPoint:
    """The tracked modal set at any q inside the grid, multilinear in the cell (see the module
    docstring); joints not on the grid are taken as stored. The same sums as
    :func:`interpolate_many`, over the corners of nonzero weight only."""
    q = np.asarray(q, float).reshape(-1)
    corners, w = locate(db, q)
    out = {k: v[0] for k, v in _blend(db, corners[None], w[None], None, orthonormal).items()
           if k in MODE_AXIS}
    qq = db.q[corners[0]].copy()
    qq[list(db.joint_index)] = q[list(db.joint_index)]
    return ModalPoint(q=qq, point_names=db.point_names, load_names=db.load_names, **out)


def overlap(db: Database, a: int, b: int) -> np.ndarray:
    """Tracked ``Phi_a^T M_a Phi_b`` (k, k) of two neighbouring points (a < b); the mass
    matrix is that of the lower-index point. For state transfer from b to a, use its
    transpose (``eta_b = C^T eta_a`` to first order)."""
    for e, (x, y) in enumerate(db.edges):
        if (x, y) == (a, b):
            return db.overlaps[e].copy()
        if (x, y) == (b, a):
            return db.overlaps[e].T.copy()
    raise DatabaseError(db.path, f"points {a} and {b} to be grid neighbours")


def full_shapes(db: Database, p: int) -> np.ndarray:
    """Tracked, signed full reduced shapes of point p (n, k), if the file keeps them."""
    with open_file(db.path) as f:
        if "shapes" not in f["points"]:
            raise DatabaseError(db.path, "full shapes ([database] full_shapes = true)",
                                "a database without them")
        raw = f["points/shapes"][p]
    out = raw[:, db.order[p]].astype(float) * db.sign[p][None, :]
    return out @ db.rotation[p] if db.rotation is not None else out


def node_shapes(db: Database) -> np.ndarray:
    """Tracked, signed node shapes of every point, (P, N, 6, k): each FE node's displacement
    and rotation (base frame) per unit modal coordinate, if the file keeps them
    (``[database] node_shapes = true``); for drawing the deformed structure."""
    with open_file(db.path) as f:
        if "node_shapes" not in f["points"]:
            raise DatabaseError(db.path, "node shapes ([database] node_shapes = true) to draw "
                                "the deformed structure", "a database without them")
        raw = f["points/node_shapes"][()]
    P = raw.shape[0]
    out = np.zeros(raw.shape[:3] + (db.modes,))
    for p in range(P):
        out[p] = raw[p][:, :, db.order[p]] * db.sign[p][None, None, :]
        if db.rotation is not None:
            out[p] = out[p] @ db.rotation[p]
    return out


def interpolate_node_shapes(db: Database, shapes: np.ndarray, q: np.ndarray,
                            orthonormal: bool = False, cubic: bool = False) -> np.ndarray:
    """Node shapes (N, 6, k) at q, multilinear in the grid cell like :func:`interpolate`
    (and, with ``orthonormal``, made mass-orthonormal like its maps; with ``cubic``, by the
    stencil of :func:`stencil_many`), so that drawing ``shapes @ eta`` shows the
    displacement the integrator's eta stands for."""
    q = np.asarray(q, float).reshape(1, -1)
    if cubic:
        corners, w = stencil_many(db, q)
        return np.tensordot(w[0], shapes[corners[0]], axes=1)
    _, _, corners, w = locate_many(db, q)
    out = np.tensordot(w[0], shapes[corners[0]], axes=1)
    return out @ gram_correction(db, corners, w)[0] if orthonormal else out


def state_weights(db: Database, q: np.ndarray, eta: np.ndarray, orthonormal: bool = False,
                  cubic: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid points (n, c) and weights (n, c) at q (n, nq) rad of the blend the per-point
    data take (``cubic``: the Hermite stencil, else the cell's corners), and the modal
    quantity eta (n, k) as the blended shapes multiply it (``orthonormal``: S eta,
    :func:`gram_correction`): what a field built per grid point from the stored shapes is
    summed with (node displacements, the joint reactions' elastic part)."""
    q = np.atleast_2d(np.asarray(q, float))
    eta = np.atleast_2d(np.asarray(eta, float))
    if cubic:
        corners, w = stencil_many(db, q)
    else:
        _, _, corners, w = locate_many(db, q)
        if orthonormal:
            eta = np.einsum("tkl,tl->tk", gram_correction(db, corners, w), eta)
    return corners, w, eta


def node_displacements(db: Database, shapes: np.ndarray, q: np.ndarray, eta: np.ndarray,
                       orthonormal: bool = False, cubic: bool = False) -> np.ndarray:
    """The nodes' elastic displacement at n instants, (n, N, 6): ``interpolate_node_shapes(db,
    shapes, q[i], ...) @ eta[i]`` for every i at once. The blend is linear in the corners'
    shapes, so it is summed per grid point p over the instants that use it,
    u = sum_p (a_p eta) shapes_p^T with a_p (n,) the weights on p (zero elsewhere): one
    product per grid point in use, not one interpolation per instant (the viewer frames of
    a slew were half of a warm ``maneuver run``, ~0.35 ms a frame on the unfold's grid).
    ``orthonormal``: eta[i] becomes S_i eta[i] (:func:`gram_correction`) first, as the
    single-instant blend applies S to the blended shapes. q (n, nq) rad; eta (n, k);
    shapes (P, N, 6, k)."""
    corners, w, eta = state_weights(db, q, eta, orthonormal, cubic)
    P, N, _, k = shapes.shape
    out = np.zeros((len(q), N * 6))
    for p in np.unique(corners[w != 0.0]):
        a = np.where(corners == p, w, 0.0).sum(axis=1)  # (n,)
        rows = np.flatnonzero(a)
        out[rows] += (a[rows, None] * eta[rows]) @ shapes[p].reshape(N * 6, k).T
    return out.reshape(len(q), N, 6)


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify_database`: ``problems`` is empty when the file is sound."""

    path: Path
    datasets: int
    points_complete: int
    points: int
    edges_complete: int
    edges: int
    problems: tuple[str, ...]


def verify_database(path: str | Path, scenario=None) -> VerifyReport:
    """Read every dataset (fletcher32 checksums), check their values against the layout
    (:func:`modal_db.store.check_values`: dtypes, shapes, index ranges, finite numbers at the
    complete points), check completeness and, with a scenario, that the file belongs to its
    structure and loads.

    Parameters
    ----------
    path
        The database file.
    scenario
        A scenario (path or :class:`~modal_db.scenario.Scenario`) the file must belong to,
        or None.

    Raises
    ------
    DatabaseError
        For a file that is not a database of this schema, of another structure, or whose
        datasets hold values the readers cannot use (the first one named).
    """
    path = Path(path)
    problems = []
    with open_file(path) as f:
        if scenario is not None:
            _scenario_check(f, path, scenario)
        n = [0]
        f.visititems(lambda _, o: n.__setitem__(0, n[0] + isinstance(o, type(f["grid/q"]))))
        bad = read_all(f)
        problems += [f"checksum failure in /{b}" for b in bad]
        if not bad:  # (a failed checksum would fail the reading of the values again)
            check_values(f, path, full=True)
        try:
            pc = f["points/complete"][()]
            ec = f["edges/complete"][()]
        except OSError:
            pc = ec = np.zeros(0)
        if pc.size and not pc.all():
            problems.append(f"incomplete: {int((pc == 0).sum())} of {pc.size} points missing")
        if ec.size and not ec.all():
            problems.append(f"incomplete: {int((ec == 0).sum())} of {ec.size} overlaps missing")
        if not int(f.attrs.get("tracking_complete", 0)):
            problems.append("tracking not written (the build has not finished)")
        return VerifyReport(path, n[0], int(pc.sum()), int(pc.size), int(ec.sum()),
                            int(ec.size), tuple(problems))


def database_info(path: str | Path) -> dict:
    """Grid, modes, tracked mode list with frequency ranges, events, completion, size and
    provenance, as plain JSON-ready data."""
    path = Path(path)
    with open_file(path) as f:
        spec = spec_from_json(str(f.attrs["spec"]))
        pc = f["points/complete"][()]
        ec = f["edges/complete"][()]
        info = {
            "file": str(path), "size_bytes": path.stat().st_size,
            "schema_version": int(f.attrs["schema_version"]),
            "software_version": str(f.attrs["software_version"]),
            "scenario": str(f.attrs["scenario_name"]),
            "structure_hash": str(f.attrs["structure_hash"]),
            "grid": [{"joint": j, "points": len(a), "from_deg": float(np.degrees(a[0])),
                      "to_deg": float(np.degrees(a[-1]))} for j, a in zip(spec.joints, spec.axes)],
            "points": int(pc.size), "points_complete": int(pc.sum()),
            "edges": int(ec.size), "edges_complete": int(ec.sum()),
            "modes": spec.modes, "guard": spec.guard, "full_shapes": spec.full_shapes,
            "provenance": json.loads(str(f.attrs["provenance"])),
            "tracking_complete": bool(int(f.attrs["tracking_complete"])),
            "warm_solves": int(f["points/warm"][()][pc.astype(bool)].sum()),
            "refinement": json.loads(str(f.attrs.get("refinement",
                                                     '{"rounds": [], "unresolved": []}'))),
        }
        if info["tracking_complete"]:
            om = f["points/omega"][()]
            order = f["tracking/order"][()]
            P = om.shape[0]
            fr = om[np.arange(P)[:, None], order] / (2 * np.pi)
            mac = f["tracking/edge_mac"][()]
            info["tracked"] = [{"mode": t + 1, "min_hz": float(fr[:, t].min()),
                                "max_hz": float(fr[:, t].max()),
                                "min_neighbour_mac": float(mac[:, t].min()) if len(mac) else 1.0,
                                "guard": t >= spec.modes}
                               for t in range(spec.count)]
            ev = f["tracking/events"][()]
            edges = f["grid/edges"][()]
            q = f["grid/q"][()]
            info["events"] = [{"kind": e["kind"].decode(), "edge": int(e["edge"]),
                               "modes": [int(e["mode_a"]) + 1] + ([int(e["mode_b"]) + 1]
                                                                  if e["mode_b"] >= 0 else []),
                               "between_deg": [np.degrees(q[int(v)]).round(6).tolist()
                                               for v in edges[int(e["edge"])]]}
                              for e in ev]
    if info["tracking_complete"] and info["points_complete"] == info["points"] \
            and info["edges_complete"] == info["edges"] and info["edges"]:
        db = open_database(path)
        mass = midedge_modal_mass(db)
        e, k = np.unravel_index(int(np.argmin(mass)), mass.shape)
        a, b = db.edges[e]
        info["midedge_modal_mass"] = {
            "worst": float(mass[e, k]), "mode": int(k) + 1,
            "between_deg": [np.degrees(db.q[a]).round(6).tolist(),
                            np.degrees(db.q[b]).round(6).tolist()]}
    return info


def midedge_modal_mass(db: Database) -> np.ndarray:
    """Modal mass of each tracked mode halfway along each grid edge, (E, k), as the
    multilinear interpolation makes it: Phi = (Phi_a + Phi_b) / 2 has
    Phi^T M Phi = (2 I + C + C^T) / 4 with C = Phi_a^T M Phi_b the stored overlap, whose
    diagonal is (1 + C_kk) / 2 (M taken as one end's; its change over an edge is of second
    order). Unit where the modes do not change along the edge; it falls where they do
    (a veering): the interpolated shape is then short by sqrt of it."""
    return 0.5 * (1.0 + np.einsum("ekk->ek", db.overlaps))
