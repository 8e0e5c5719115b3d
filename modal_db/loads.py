"""Where loads act and where responses are read: named points mapped onto the reduced DOFs.

Only the spatial part of a load lives here (point, force or moment, direction, frame), so the
modal database can store modal forcing maps without knowing about time. The time profile of a
load (``[loads.<name>.profile]``) is the business of :mod:`maneuver.profiles`; this module keeps
it verbatim.

A named point P on body b sits at offset r (base frame) from the body's nearest node n. Its
motion is ``u_P = u_n + theta_n x r``, ``theta_P = theta_n``, so with the full-DOF map T,
``[u_P; theta_P] = G S T u`` where S picks node n's six DOFs and G = [[I, -[r]x], [0, I]].
By virtual work the generalized force of a force F and moment C at P is
``f = (G S T)^T [F; C]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .assembly import Assembly
from .fields import Reader, check_name
from .frames import skew
from .structure import Structure

LOAD_TYPES = ("force", "moment")
LOAD_FRAMES = ("base", "body")


@dataclass(frozen=True)
class LoadSpec:
    """The spatial part of a load: a unit force or moment at a named point.

    ``direction`` is a unit vector in the base frame (``frame = "base"``) or in the body's frame
    (``frame = "body"``, it then turns with the body). ``profile`` is the raw
    ``[loads.<name>.profile]`` table.
    """

    name: str
    point: str
    type: str
    direction: tuple[float, float, float]
    frame: str
    profile: Mapping = field(default_factory=dict)


def parse_loads(scenario) -> tuple[LoadSpec, ...]:
    """The ``[loads.<name>]`` tables of a scenario, validated (profiles kept verbatim)."""
    rd = Reader(scenario.path)
    tables = scenario.extra.get("loads", {})
    if not isinstance(tables, Mapping):
        raise rd.fail("loads", "a table of [loads.<name>] tables", tables)
    points = {p.name for p in scenario.points}
    out = []
    for name, t in tables.items():
        check_name(rd, "loads", name)
        p = f"loads.{name}"
        if not isinstance(t, Mapping):
            raise rd.fail(p, "a table", t)
        rd.known(t, p, ("point", "type", "direction", "frame", "profile"))
        point = rd.string(t, "point", p)
        if point not in points:
            raise rd.fail(f"{p}.point", "the name of a point in [points]: "
                          + ", ".join(sorted(points)) if points else "a point defined in "
                          "[points] (there are none)", point)
        d = np.array(rd.vector(t, "direction", p, nonzero=True))
        prof = rd.table(t, "profile", p, required=True)
        out.append(LoadSpec(name, point, rd.string(t, "type", p, default="force",
                                                    choices=LOAD_TYPES),
                            tuple(d / np.linalg.norm(d)),
                            rd.string(t, "frame", p, default="base", choices=LOAD_FRAMES),
                            dict(prof)))
    return tuple(out)


def point_map(structure: Structure, asm: Assembly, point: str) -> np.ndarray:
    """Displacement and rotation of a named point from the reduced DOFs.

    Returns
    -------
    ndarray, shape (6, n)
        Rows: u_x, u_y, u_z (m), theta_x, theta_y, theta_z (rad) of the point, base frame.
    """
    spec = next(p for p in structure.scenario.points if p.name == point)
    node, off_body = structure.node_index(spec.body, np.array(spec.at))
    r = asm.body_rotation[spec.body] @ off_body
    G = np.eye(6)
    G[:3, 3:] = -skew(r)
    rows = asm.T[6 * node:6 * node + 6].toarray()
    return G @ rows


def load_vector(structure: Structure, asm: Assembly, load: LoadSpec) -> np.ndarray:
    """Generalized force of a unit-magnitude load at the configuration of ``asm``, shape (n,)
    (N or N m per unit of the profile's value)."""
    P = point_map(structure, asm, load.point)
    d = np.array(load.direction)
    if load.frame == "body":
        body = next(p for p in structure.scenario.points if p.name == load.point).body
        d = asm.body_rotation[body] @ d
    w = np.zeros(6)
    if load.type == "force":
        w[:3] = d
    else:
        w[3:] = d
    return P.T @ w
