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
    extra: Mapping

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
