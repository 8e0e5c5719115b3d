"""The ``[loads.<name>]`` tables: where each load acts, validated when the scenario is read.

Only the spatial part of a load is the database's (point, force or moment, direction,
frame): its modal forcing maps do not depend on time. The time profile
(``[loads.<name>.profile]``) is the slew's (:mod:`maneuver.profiles` validates it when the
maneuver package reads the file); here it is kept as given.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .fields import Reader, check_name

LOAD_TYPES = ("force", "moment")
LOAD_FRAMES = ("base", "body")


@dataclass(frozen=True)
class LoadSpec:
    """The spatial part of a load: a unit force or moment at a named point.

    ``direction`` is a unit vector in the base frame (``frame = "base"``) or in the body's frame
    (``frame = "body"``, it then turns with the body). ``profile`` is the
    ``[loads.<name>.profile]`` table as given (validated by :mod:`maneuver.profiles`).
    """

    name: str
    point: str
    type: str
    direction: tuple[float, float, float]
    frame: str
    profile: Mapping = field(default_factory=dict)


def read_loads(rd: Reader, tables, points: set[str]) -> tuple[LoadSpec, ...]:
    """Validate the ``[loads]`` table (its ``[loads.<name>]`` tables).

    Parameters
    ----------
    rd
        The scenario file's reader (errors name it and the field).
    tables
        The ``[loads]`` table as read, or None when the file has none.
    points
        The names of the scenario's ``[points]``: a load acts at one of them.
    """
    if tables is None:
        return ()
    if not isinstance(tables, Mapping):
        raise rd.fail("loads", "a table of [loads.<name>] tables", tables)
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
