"""The plain data a scenario is made of: bodies, joints, points, components, the scenario.

Frozen dataclasses only, in SI units and radians; :mod:`modal_db.scenario` reads and validates
them from TOML, :mod:`modal_db.urdf` from a URDF file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .beams import Section
from .errors import ScenarioError


@dataclass(frozen=True)
class BeamSpec:
    """A straight flexible member starting at its body frame's origin.

    ``direction`` is the beam axis in the body frame (unit), ``section_y`` the section's y axis
    (unit, normal to the axis). ``elements`` is the element count of a uniform mesh; nodes are
    added where points and attachments fall between nodes.
    """

    name: str
    length: float
    section: Section
    elements: int
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    section_y: tuple[float, float, float] = (0.0, 1.0, 0.0)


@dataclass(frozen=True)
class RigidSpec:
    """A rigid body: mass (kg), centre of mass (m, body frame), inertia about the centre of
    mass (kg m^2, body axes, 3x3) and a drawing shape."""

    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    shape: Mapping = field(default_factory=dict)


@dataclass(frozen=True)
class LatticeSpec:
    """A square-section lattice boom along the body x axis: ``bays`` bays of ``bay_length``,
    corner longerons ``width`` apart, a batten frame at every station and one diagonal per
    face per bay. Every member is meshed with ``elements_per_member`` frame elements."""

    name: str
    bays: int
    bay_length: float
    width: float
    section: Section
    elements_per_member: int


@dataclass(frozen=True)
class DeckElement:
    """One bar, beam or rod of a Nastran deck, in SI units (see :mod:`modal_db.nastran`).

    ``kind`` is ``"bar"`` (CBAR, CBEAM: axial, torsion, two bending planes) or ``"rod"``
    (CROD, CONROD: axial and torsion only). ``nodes`` are the indices of GA and GB in the
    body's grid order; ``y_axis`` the element y axis in the body frame (unit, normal to the
    element; the v vector of the card made normal). ``I1`` bends in plane 1 (element x-y,
    about element z), ``I2`` in plane 2. ``k1``, ``k2`` are the shear area factors of planes
    1 and 2, None for no shear flexibility. ``nsm`` is the nonstructural mass, kg/m.
    ``offsets`` are the bar's ends from GA and GB (WA, WB; m, body axes), rigid arms;
    ``pins`` the DOFs released at each end (PA, PB; 0-5, element axes). ``nsi`` is the
    nonstructural mass moment of inertia about the axis, kg m (PBEAM NSI). ``stations``
    are a tapered PBEAM's or PBEAML's rows (x / L, A, I1, I2, J, nsm, k1, k2, I12; SI, k NaN
    for no shear flexibility), the properties varying linearly between them
    (:mod:`modal_db.nastran_taper`; A to nsm above are then their averages); () for a
    prismatic element. ``I12`` is the product of area int y z dA (m^4, element axes; 0 when
    they are principal), then with its own column in each station row, and a
    PBEAM's NSI (kg m) after it.
    """

    card: str
    eid: int
    kind: str
    nodes: tuple[int, int]
    y_axis: tuple[float, float, float]
    E: float
    G: float
    A: float
    I1: float
    I2: float
    J: float
    rho: float
    nsm: float
    k1: float | None
    k2: float | None
    offsets: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pins: tuple[tuple[int, ...], tuple[int, ...]] = ((), ())
    nsi: float = 0.0
    stations: tuple[tuple[float, ...], ...] = ()
    I12: float = 0.0

    def canonical(self) -> dict:
        """What identifies the element for the structure hash: every field, ``stations`` and
        ``I12`` only when set (a prismatic element with principal axes hashes as before
        these were read, so databases of such decks stay valid)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__
                if k not in ("stations", "I12") or getattr(self, k)}


@dataclass(frozen=True)
class DeckMass:
    """A CONM2, or a CONM1 of a rigid body's form: mass (kg) at node ``node``, its centre of
    mass at ``offset`` from the node (m, body frame) and its inertia about the centre of mass
    (kg m^2, body axes)."""

    card: str
    eid: int
    node: int
    mass: float
    offset: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class DeckLink:
    """An RBE2: the dependent nodes follow the independent node rigidly in ``components``
    (0-5: the card's CM digits 1-6 less one, body axes)."""

    eid: int
    independent: int
    dependent: tuple[int, ...]
    components: tuple[int, ...]


@dataclass(frozen=True)
class DeckSpring:
    """A CELAS1 or CELAS2 between two coincident nodes on one component (0-5, body axes),
    stiffness N/m or N m/rad."""

    card: str
    eid: int
    nodes: tuple[int, int]
    component: int
    stiffness: float


@dataclass(frozen=True)
class DeckBush:
    """A CBUSH between two nodes: springs ``stiffness`` (K1-K6: N/m on the element's
    translations, N m/rad on its rotations) on the relative motion of the two nodes at
    ``point`` (m, body frame), each node reaching it by a rigid link; ``axes`` the element
    axes (columns x, y, z, body frame)."""

    card: str
    eid: int
    nodes: tuple[int, int]
    point: tuple[float, float, float]
    axes: tuple[tuple[float, float, float], ...]
    stiffness: tuple[float, ...]


#: The version of the deck conventions the reader and the element matrices follow (the
#: structure hash takes it, so that a database built under other conventions is refused).
DECK_CONVENTIONS = 2


@dataclass(frozen=True)
class NastranSpec:
    """A body read from a Nastran bulk data deck (``type = "nastran"``), in SI units.

    The body frame is the deck's basic coordinate system moved to ``root_grid``: node 0 is
    the root grid, at the origin, the other grids follow in increasing id.

    Attributes
    ----------
    name, file : the body's name and the deck it was read from
    units : the deck's declared unit system (``modal_db.units.UnitSystem``)
    root_grid : the GRID id that the parent joint holds
    coupled_mass : PARAM,COUPMASS > 0 (consistent element mass); else lumped, Nastran's
        default
    wtmass : PARAM,WTMASS (already applied to every mass below)
    grid_ids : (n,) GRID ids, node order
    positions : (n, 3) m, body frame
    elements, masses, links, springs : the cards, as :class:`DeckElement`,
        :class:`DeckMass`, :class:`DeckLink`, :class:`DeckSpring`
    notes : what was read and ignored (SPCs, loads, parameters), one line each
    bushes : the CBUSHes, as :class:`DeckBush`
    """

    name: str
    file: Path
    units: object
    root_grid: int
    coupled_mass: bool
    wtmass: float
    grid_ids: tuple[int, ...]
    positions: tuple[tuple[float, float, float], ...]
    elements: tuple[DeckElement, ...]
    masses: tuple[DeckMass, ...]
    links: tuple[DeckLink, ...]
    springs: tuple[DeckSpring, ...]
    notes: tuple[str, ...] = ()
    bushes: tuple[DeckBush, ...] = ()

    def canonical(self) -> dict:
        """What identifies the body for the structure hash: every field but the deck's path
        and the notes (the same deck elsewhere is the same structure), and the version of
        the conventions that turn it into matrices."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__
               if k not in ("file", "notes")}
        out["conventions"] = DECK_CONVENTIONS
        return out

    def grid_position(self, grid: int) -> tuple[float, float, float] | None:
        """Position (m, body frame) of GRID ``grid``, None if the deck has none."""
        try:
            return self.positions[self.grid_ids.index(grid)]
        except ValueError:
            return None


@dataclass(frozen=True, eq=False)
class MatricesSpec:
    """A body given by its stiffness and mass matrices (``type = "matrices"``), in SI units
    and body axes (see :mod:`modal_db.matrices`).

    The body frame is the coordinate table's frame moved to the root node: node 0 is the
    root node, at the origin, the other nodes follow in the table's order.

    Attributes
    ----------
    name : str
    files : mapping field -> Path of every file read (stiffness, mass, nodes, dof_map)
    units : the files' declared unit system (``modal_db.units.UnitSystem``)
    root_node : the node id that the parent joint holds
    node_ids : (n,) ids of the coordinate table, node order
    positions : (n, 3) m, body frame
    dofs : (m,) int, the body DOF (6 node + component) of every matrix row
    K, M : csr_matrix (m, m), N/m ... and kg ..., the rows in ``dofs`` order
    digest : SHA-256 of the files' content, what the structure hash uses instead of the
        matrices
    notes : what the reader did that the user should know (massless rows condensed), one
        line each (not part of the structure hash)
    """

    name: str
    files: Mapping
    units: object
    root_node: int
    node_ids: tuple[int, ...]
    positions: np.ndarray
    dofs: np.ndarray
    K: object
    M: object
    digest: str
    notes: tuple[str, ...] = ()

    def grid_position(self, grid: int) -> tuple[float, float, float] | None:
        """Position (m, body frame) of node ``grid``, None if the table has none."""
        try:
            return tuple(float(v) for v in self.positions[self.node_ids.index(grid)])
        except ValueError:
            return None

    def canonical(self) -> dict:
        """What identifies the body for the structure hash: its fields, the matrices by
        their files' digest (hashing every entry of a large K would cost more than the
        build's first point)."""
        return {"name": self.name, "units": self.units, "root_node": self.root_node,
                "node_ids": list(self.node_ids), "positions": self.positions,
                "dofs": self.dofs, "digest": self.digest}


@dataclass(frozen=True)
class PointMassSpec:
    """A concentrated mass (kg) with optional rotary inertia (kg m^2 about its own centre),
    at a point of a body (m, body frame)."""

    name: str
    body: str
    at: tuple[float, float, float]
    mass: float
    inertia: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class JointSpec:
    """A joint from ``parent`` (a body or ``"base"``) to ``child``.

    ``at`` is the attachment point in the parent's frame (m); ``rpy`` the child frame's fixed
    orientation relative to the parent at zero joint angle (rad, roll-pitch-yaw about fixed x,
    y, z); ``axis`` the unit rotation axis in the child (joint) frame; ``angle`` the
    configuration (rad). ``stiffness`` (N m/rad) makes the joint elastic in modal analysis;
    ``None`` locks it. ``limits`` are (lower, upper) in rad.
    """

    name: str
    type: str
    parent: str
    child: str
    at: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    angle: float
    stiffness: float | None
    limits: tuple[float, float]


@dataclass(frozen=True)
class PointSpec:
    """A named point on a body (m, body frame), for loads and outputs."""

    name: str
    body: str
    at: tuple[float, float, float]


@dataclass(frozen=True)
class ComponentSpec:
    """How to compute a body's component modes: its interface condition and mode count."""

    body: str
    interface: str
    count: int


@dataclass(frozen=True)
class ReferenceSet:
    """Expected frequencies (Hz) and where they come from."""

    source: str
    frequencies_hz: tuple[float, ...]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    ``bodies`` are in the file's order; ``joints`` in topological order from the base (a
    parent's joint before its children's, otherwise the file's order). ``movable`` lists the
    revolute joints, in that order, which is the order of the configuration vector q (rad).
    """

    path: Path
    name: str
    description: str
    base: str
    planar: bool
    bodies: tuple
    joints: tuple[JointSpec, ...]
    points: tuple[PointSpec, ...]
    point_masses: tuple[PointMassSpec, ...]
    components: tuple[ComponentSpec, ...]
    reference_system: ReferenceSet | None
    reference_components: Mapping[str, ReferenceSet]
    mode_count: int
    urdf: Path | None
    #: What the tree's source file held that the model reads past, locks or renames, one
    #: line each (:func:`modal_db.scenario.scenario_notes` reports them).
    notes: tuple[str, ...] = ()
    #: ``[loads.<name>]``, where each load acts (:class:`modal_db.load_tables.LoadSpec`).
    loads: tuple = ()
    #: ``[database]``, the grid (:class:`modal_db.grid.DatabaseSpec`); None: no section
    #: (:func:`modal_db.grid.database_spec` says so where a grid is needed).
    database: object = None

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)

    @property
    def movable(self) -> tuple[JointSpec, ...]:
        return tuple(j for j in self.joints if j.type == "revolute")

    @property
    def q0(self) -> np.ndarray:
        """The configuration written in the file, shape (nq,), rad."""
        return np.array([j.angle for j in self.movable])

    def body(self, name: str):
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)

    def component(self, body: str) -> ComponentSpec:
        """The component-mode definition of ``body`` (default: clamped, the scenario's count)."""
        for c in self.components:
            if c.body == body:
                return c
        return ComponentSpec(body, "clamped", self.mode_count)

    def q_from_degrees(self, overrides: Mapping[str, float], field: str = "--at") -> np.ndarray:
        """q (rad) from the file's angles with some joints set, in degrees, by name; errors
        name ``field`` (where the overrides came from)."""
        q = self.q0.copy()
        names = [j.name for j in self.movable]
        for key, deg in overrides.items():
            if key not in names:
                raise ScenarioError(self.path, f"{field} {key}",
                                    "the name of a revolute joint: " + ", ".join(names) if names
                                    else "no joint (this structure has no revolute joint)", key)
            j = self.movable[names.index(key)]
            lo, hi = (math.degrees(x) for x in j.limits)
            if not (math.isfinite(deg) and lo - 1e-9 <= deg <= hi + 1e-9):
                raise ScenarioError(self.path, f"{field} {key}",
                                    f"an angle within the joint limits [{lo:g}, {hi:g}] deg", deg)
            q[names.index(key)] = math.radians(deg)
        return q
