"""The joint-angle grid of a modal database: the ``[database]`` section, validated.

A tensor grid over some of the scenario's revolute joints; the other joints stay at the
file's angles. Points are numbered in C order (the last listed joint varies fastest) and the
edges join grid neighbours along each axis. Angles are degrees in the file, radians here.
Nothing in this module computes modes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .fields import MAX_AXIS_POINTS, MAX_GRID_POINTS, MAX_MODES, Reader

PRECISIONS = ("float32", "float64")
#: Default points per warm-start chain. A chain's first two points are solved cold (from one
#: predecessor a warm start costs more than that); from the third on, the start space of two
#: predecessors usually passes with no Krylov block (modal_db.warm). Longer chains amortise
#: the first two, fewer chains leave less to share among workers: 8 gave 2.4x the cold eigsh
#: throughput against 2.1x for 4 and 2.5x for 12 on the lattice boom (benchmarks/README.md).
WARM_CHAIN = 8
_FIELDS = ("modes", "guard", "full_shapes", "precision", "compression", "node_shapes",
           "warm_start", "warm_chain", "joints", "tracking", "refine", "section_forces")
_AXIS_FIELDS = ("from_deg", "to_deg", "step_deg", "count", "values_deg")
_TRACKING_FIELDS = ("min_mac", "veering_mac")
_REFINE_FIELDS = ("min_mac", "max_frequency_jump", "levels", "min_step_deg")


@dataclass(frozen=True)
class TrackingSpec:
    """Thresholds of mode tracking (see :mod:`modal_db.tracking`).

    ``min_mac``: a match between neighbours below this MAC is not trusted as one mode;
    ``veering_mac``: a group of unmatched modes whose subspaces overlap by at least this much
    is a veering (treated as one subspace).
    """

    min_mac: float = 0.8
    veering_mac: float = 0.9


@dataclass(frozen=True)
class RefineSpec:
    """Local grid refinement (``[database.refine]``; see :mod:`modal_db.refine`).

    A grid interval is bisected when, across an edge in it, a tracked mode's MAC falls
    below ``min_mac`` or its frequency changes by more than ``max_frequency_jump``
    (relative), for at most ``levels`` rounds and never below ``min_step_deg`` of spacing.
    """

    min_mac: float = 0.9
    max_frequency_jump: float = 0.1
    levels: int = 2
    min_step_deg: float = 0.5


@dataclass(frozen=True)
class DatabaseSpec:
    """What to compute and how to store it.

    Attributes
    ----------
    joints : tuple of str
        Grid joints, in grid-axis order.
    axes : tuple of ndarray
        Angles of each axis, rad, ascending, no duplicates.
    q_fixed : ndarray, shape (nq,)
        The scenario's configuration; grid joints are overwritten point by point.
    modes : int
        Tracked modes per point.
    guard : int
        Extra modes computed and stored beyond ``modes``, to catch modes entering the band.
    full_shapes : bool
        Store the reduced mode shapes (n x (modes + guard)) per point.
    precision : str
        ``"float32"`` or ``"float64"``: dtype of the stored full shapes.
    compression : int
        gzip level 0-9 of the per-point datasets (0: none).
    node_shapes : bool
        Store displacement and rotation of every FE node per mode (for a viewer).
    warm_start : bool
        Warm-start solves from the two previous points of the same chain (:mod:`.warm`).
    warm_chain : int
        Points per chain along the last axis; each chain starts with two cold solves, so
        warm starts need 3 or more.
    tracking : TrackingSpec
    refine : RefineSpec or None
        Local refinement, if ``[database.refine]`` is given.
    turns : tuple of str
        Joints that only turn the whole flexible structure (:func:`rigid_turn_joints`) and
        have no grid axis or a one-point one: a slew may turn them to any angle.
    section_forces : bool
        Store every element's section forces per mode and the static ones per forcing
        column (:mod:`modal_db.section_forces`), for the loads along a slew.
    """

    joints: tuple[str, ...]
    axes: tuple[np.ndarray, ...]
    q_fixed: np.ndarray
    modes: int
    guard: int
    full_shapes: bool
    precision: str
    compression: int
    node_shapes: bool
    warm_start: bool
    warm_chain: int
    tracking: TrackingSpec
    refine: RefineSpec | None = None
    turns: tuple[str, ...] = ()
    section_forces: bool = False

    @property
    def count(self) -> int:
        """Modes computed and stored per point (tracked + guard)."""
        return self.modes + self.guard

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))


def database_spec(scen) -> DatabaseSpec:
    """The scenario's ``[database]`` (validated when it was read), for what needs a grid.

    Parameters
    ----------
    scen
        The scenario (:class:`modal_db.specs.Scenario`).

    Raises
    ------
    ScenarioError
        When the file has no ``[database]`` section.
    """
    if scen.database is None:
        raise Reader(scen.path).fail("database", "a [database] section with a grid "
                                     "([database.joints.<name>])")
    return scen.database


def parse_database(rd: Reader, t, scen) -> DatabaseSpec | None:
    """Validate ``[database]`` of a scenario (None: the file has none).

    Parameters
    ----------
    rd
        The scenario file's reader (errors name it and the field).
    t
        The ``[database]`` table as read, or None.
    scen
        The scenario's structure, validated (its joints and their angles).

    Raises
    ------
    ScenarioError
        Naming ``database.<field>``: an unknown joint, an empty range, a step that does not
        divide the range, an angle outside the joint's ``limits_deg``, ...
    """
    if t is None:
        return None
    if not isinstance(t, Mapping):
        raise rd.fail("database", "a table", t)
    rd.known(t, "database", _FIELDS)
    modes = rd.integer(t, "modes", "database", default=scen.mode_count, minimum=1,
                       maximum=MAX_MODES)
    guard = rd.integer(t, "guard", "database", default=2, minimum=0, maximum=MAX_MODES)
    compression = rd.integer(t, "compression", "database", default=0, minimum=0)
    if compression > 9:
        raise rd.fail("database.compression", "a gzip level 0-9", compression)
    movable = {j.name: (i, j) for i, j in enumerate(scen.movable)}
    turns = rigid_turn_joints(scen)
    # Joints that only turn the whole flexible structure need no axis; when no other joint
    # is left, the grid is the file's configuration alone, a one-point axis of one of them.
    only_turns = bool(turns) and len(turns) == len(movable)
    jt = rd.table(t, "joints", "database", required=not only_turns)
    if not jt and not only_turns:
        raise rd.fail("database.joints", "at least one [database.joints.<name>] table")
    if not jt:
        jt = {turns[0]: {"values_deg": [math.degrees(movable[turns[0]][1].angle)]}}
    names, axes = [], []
    for name, at in jt.items():
        p = f"database.joints.{name}"
        if name not in movable:
            raise rd.fail(p, "the name of a revolute joint: " + ", ".join(movable)
                          if movable else "a revolute joint (this structure has none)", name)
        if not isinstance(at, Mapping):
            raise rd.fail(p, "a table", at)
        names.append(name)
        axes.append(_axis(rd, at, p, movable[name][1]))
        if math.prod(len(a) for a in axes) > MAX_GRID_POINTS:
            raise rd.fail("database.joints", f"a grid of at most {MAX_GRID_POINTS:,} points",
                          math.prod(len(a) for a in axes))
    tr = rd.table(t, "tracking", "database")
    rd.known(tr, "database.tracking", _TRACKING_FIELDS)
    tracking = TrackingSpec(
        min_mac=_fraction(rd, tr, "min_mac", "database.tracking", TrackingSpec.min_mac),
        veering_mac=_fraction(rd, tr, "veering_mac", "database.tracking",
                              TrackingSpec.veering_mac))
    return DatabaseSpec(
        joints=tuple(names), axes=tuple(axes), q_fixed=scen.q0.copy(), modes=modes,
        guard=guard,
        full_shapes=rd.boolean(t, "full_shapes", "database", default=False),
        precision=rd.string(t, "precision", "database", default="float64", choices=PRECISIONS),
        compression=compression,
        node_shapes=rd.boolean(t, "node_shapes", "database", default=False),
        warm_start=rd.boolean(t, "warm_start", "database", default=True),
        warm_chain=rd.integer(t, "warm_chain", "database", default=WARM_CHAIN, minimum=1),
        tracking=tracking, refine=_refine(rd, t),
        turns=tuple(j for j in turns if j not in names or len(axes[names.index(j)]) == 1),
        section_forces=rd.boolean(t, "section_forces", "database", default=False))


def rigid_turn_joints(scen) -> tuple[str, ...]:
    """The revolute joints whose motion only turns the whole flexible structure rigidly, so
    that the modes, in body axes, do not change along them: they need no grid axis.

    A joint qualifies when the base is clamped and everything outside its subtree is rigid
    and locked: rigid bodies only, every joint there without stiffness. Turning the joint
    then turns the subtree, which holds every flexible body and every elastic joint, about a
    fixed axis; its own spring, if it has one, turns about its own axis and stays the same.
    The modal data of such a joint need no grid axis, and a slew may turn it without limit
    (:func:`maneuver.grid_checks.check_within_grid`). A free base does not qualify: turning a
    subtree moves the system's centre of mass and inertia relative to the hub.
    """
    from .specs import RigidSpec

    if scen.base != "clamped":
        return ()
    rigid = {b.name for b in scen.bodies if isinstance(b, RigidSpec)}
    out = []
    for j in scen.movable:
        inside = subtree(scen, j.child)
        outside = [b.name for b in scen.bodies if b.name not in inside]
        locked = all(k.stiffness is None for k in scen.joints if k.child not in inside)
        if locked and all(b in rigid for b in outside):
            out.append(j.name)
    return tuple(out)


def subtree(scen, body: str) -> set[str]:
    """``body`` and every body below it in the scenario's tree."""
    out, stack = set(), [body]
    while stack:
        b = stack.pop()
        out.add(b)
        stack += [k.child for k in scen.joints if k.parent == b]
    return out


def _refine(rd: Reader, t: Mapping) -> RefineSpec | None:
    if "refine" not in t:
        return None
    p = "database.refine"
    r = rd.table(t, "refine", "database")
    rd.known(r, p, _REFINE_FIELDS)
    d = RefineSpec()
    return RefineSpec(
        min_mac=_fraction(rd, r, "min_mac", p, d.min_mac),
        max_frequency_jump=rd.number(r, "max_frequency_jump", p, default=d.max_frequency_jump,
                                     positive=True),
        levels=rd.integer(r, "levels", p, default=d.levels, minimum=1),
        min_step_deg=rd.number(r, "min_step_deg", p, default=d.min_step_deg, positive=True,
                               unit="deg"))


def _fraction(rd: Reader, t: Mapping, key: str, p: str, default: float) -> float:
    v = rd.number(t, key, p, default=default)
    if not 0.0 < v <= 1.0:
        raise rd.fail(f"{p}.{key}", "a number in (0, 1]", v)
    return v


def _axis(rd: Reader, t: Mapping, p: str, joint) -> np.ndarray:
    rd.known(t, p, _AXIS_FIELDS)
    if "values_deg" in t:
        if any(k in t for k in ("from_deg", "to_deg", "step_deg", "count")):
            raise rd.fail(f"{p}.values_deg", "either values_deg or a range (from_deg, to_deg "
                          "and step_deg or count), not both")
        deg = np.array(rd.number_list(t, "values_deg", p))
        if deg.size > MAX_AXIS_POINTS:
            raise rd.fail(f"{p}.values_deg", f"at most {MAX_AXIS_POINTS:,} angles", deg.size)
        if deg.size == 0:
            raise rd.fail(f"{p}.values_deg", "a non-empty list of angles (deg)", [])
    else:
        lo = rd.number(t, "from_deg", p, unit="deg")
        hi = rd.number(t, "to_deg", p, unit="deg")
        if lo == hi:
            raise rd.fail(f"{p}.to_deg", f"an angle other than from_deg = {lo:g} (the range is "
                          "empty; use values_deg = [angle] for a single point)", hi)
        if ("step_deg" in t) == ("count" in t):
            raise rd.fail(p, "exactly one of step_deg or count")
        if "count" in t:
            count = rd.integer(t, "count", p, minimum=2, maximum=MAX_AXIS_POINTS)
        else:
            step = rd.number(t, "step_deg", p, positive=True, unit="deg")
            span = abs(hi - lo) / step
            if span >= MAX_AXIS_POINTS:
                raise rd.fail(f"{p}.step_deg", f"a step giving at most {MAX_AXIS_POINTS:,} "
                              f"points from {lo:g} to {hi:g} deg", step)
            if abs(span - round(span)) > 1e-9 * max(1.0, span) or round(span) < 1:
                raise rd.fail(f"{p}.step_deg", f"a step that divides the range {lo:g} to "
                              f"{hi:g} deg into whole steps", step)
            count = int(round(span)) + 1
        deg = np.linspace(lo, hi, count)
    if len(np.unique(deg)) != len(deg):
        raise rd.fail(f"{p}.values_deg", "distinct angles", deg.tolist())
    lo_lim, hi_lim = (math.degrees(v) for v in joint.limits)
    bad = deg[(deg < lo_lim - 1e-9) | (deg > hi_lim + 1e-9)]
    if bad.size:
        raise rd.fail(p, f"angles within the limits of joint {joint.name!r} "
                      f"[{lo_lim:g}, {hi_lim:g}] deg", float(bad[0]))
    return np.sort(np.radians(deg))


def point_q(spec: DatabaseSpec, scen, index: tuple[int, ...]) -> np.ndarray:
    """Configuration (rad, shape (nq,)) of the grid point with multi-index ``index``."""
    names = [j.name for j in scen.movable]
    q = spec.q_fixed.copy()
    for name, axis, i in zip(spec.joints, spec.axes, index):
        q[names.index(name)] = axis[i]
    return q


def grid_points(spec: DatabaseSpec, scen) -> np.ndarray:
    """Every point's configuration, C order, shape (P, nq), rad."""
    return np.array([point_q(spec, scen, idx) for idx in np.ndindex(*spec.shape)])


def grid_edges(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Neighbour pairs of a tensor grid.

    Returns
    -------
    edges : ndarray of int, shape (E, 2)
        Flat point indices (a, b), a < b, b one step further than a along one axis.
    axis : ndarray of int, shape (E,)
        The axis of each edge.
    """
    flat = np.arange(int(np.prod(shape))).reshape(shape)
    pairs, axis = [], []
    for d in range(len(shape)):
        a = np.take(flat, range(shape[d] - 1), axis=d).ravel()
        b = np.take(flat, range(1, shape[d]), axis=d).ravel()
        pairs.append(np.stack([a, b], axis=1))
        axis.append(np.full(a.size, d))
    edges = np.concatenate(pairs) if pairs else np.zeros((0, 2), int)
    ax = np.concatenate(axis) if axis else np.zeros(0, int)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    return edges[order].astype(np.int64), ax[order].astype(np.int64)


def chains(shape: tuple[int, ...], length: int, base: np.ndarray | None = None
           ) -> list[list[int]]:
    """Warm-start chains: runs of at most ``length`` consecutive points along the last axis.

    The chains depend only on the grid and ``length`` (never on the number of workers or on
    completion order), so a warm-started build is reproducible bit for bit.

    ``base`` (bool, one per value of the last axis) marks the values of the grid as first
    given, before local refinement inserted others: the chains run over the base values
    only, as in the unrefined grid, and every inserted value is a chain of its own. So a
    point's solve never depends on what refinement inserted next to it, and a refined
    database is consistent with the points it kept from the coarser one.
    """
    flat = np.arange(int(np.prod(shape))).reshape(-1, shape[-1])
    is_base = np.ones(shape[-1], bool) if base is None else np.asarray(base, bool)
    keep = np.nonzero(is_base)[0]
    out = []
    for row in flat:
        for s in range(0, len(keep), length):
            out.append([int(v) for v in row[keep[s:s + length]]])
        out.extend([int(row[i])] for i in np.nonzero(~is_base)[0])
    return out
