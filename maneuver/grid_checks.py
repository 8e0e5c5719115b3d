"""The slew against the database grid, checked before anything is integrated or built.

Shared by ``maneuver run`` (:mod:`maneuver.plan`) and ``maneuver sweep``'s prepare
(:func:`maneuver.sweep.prepare`): a slew that leaves the grid, moves a joint the database
holds fixed, or puts a base-frame load on a body that a joint without a grid axis turns, is
refused with a :class:`~modal_db.errors.ScenarioError` naming the scenario's field. Checks
only: this module reads the scenario, the slew and a database (or its ``[database]`` grid
before it is built), and opens, builds or integrates nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modal_db.errors import ScenarioError
from modal_db.scenario import Scenario

from .slew import Slew


def check_within_grid(scen: Scenario, db, t: np.ndarray, q: np.ndarray) -> None:
    """Stop before integrating if the slew leaves the database grid (joint, time, limit).
    A joint that turns the structure rigidly and has no grid axis (``db.turns``) may move
    anywhere (:func:`check_turned_loads`)."""
    for c, name, axis in zip(db.joint_index, db.joints, db.axes):
        if len(axis) == 1 and name in db.turns:  # turns the structure rigidly: any angle
            continue
        lo, hi = axis.min(), axis.max()
        bad = np.flatnonzero((q[:, c] < lo - 1e-9) | (q[:, c] > hi + 1e-9))
        if len(bad):
            i = bad[0]
            raise ScenarioError(scen.path, f"slew.joints.{name}",
                                f"angles within the database grid [{math.degrees(lo):g}, "
                                f"{math.degrees(hi):g}] deg of {db.path}",
                                f"{math.degrees(q[i, c]):.4g} deg at t = {t[i]:.4g} s")
    fixed = [j for j in range(q.shape[1]) if j not in db.joint_index
             and scen.movable[j].name not in db.turns]
    for j in fixed:
        q0 = db.q[0, j]
        if np.abs(q[:, j] - q0).max() > 1e-9:
            name = scen.movable[j].name
            raise ScenarioError(scen.path, f"slew.joints.{name}",
                                f"no motion: the database holds {name} at "
                                f"{math.degrees(q0):g} deg", "a moving joint")


@dataclass(frozen=True)
class _SpecGrid:
    """A ``[database]`` grid not built yet, as :func:`check_within_grid` reads a database."""

    path: Path
    joints: tuple
    axes: tuple
    turns: tuple
    joint_index: tuple
    q: np.ndarray  # (1, nq) rad: the fixed joints' angles


def check_within_spec(scen: Scenario, spec, slew: Slew, db_path=None,
                      samples: int = 2001) -> None:
    """:func:`check_within_grid` against the ``[database]`` grid ``spec``
    (:class:`modal_db.grid.DatabaseSpec`) before it is built, on ``samples`` uniform times:
    a slew leaving it costs no build and leaves no file. The run's own samples are checked
    again on the built database."""
    from modal_db.build import default_output

    names = [j.name for j in scen.movable]
    view = _SpecGrid(Path(db_path) if db_path else default_output(scen.path), spec.joints,
                     spec.axes, spec.turns, tuple(names.index(n) for n in spec.joints),
                     np.asarray(spec.q_fixed, float)[None, :])
    t = np.linspace(0.0, slew.duration, samples)
    check_within_grid(scen, view, t, slew(t)[0])


def check_turned_loads(scen: Scenario, turns: tuple[str, ...], slew: Slew, loads) -> None:
    """Refuse a load of the slew (``loads``: (LoadSpec, profile) pairs) that acts in the base
    frame on a body that a joint without a grid axis turns (``turns``,
    :attr:`modal_db.grid.DatabaseSpec.turns`): that load's modal map changes with the
    angle, and the database holds it at one."""
    from modal_db.grid import subtree

    points = {p.name: p.body for p in scen.points}
    for joint, script in zip(scen.movable, slew.scripts):
        if joint.name not in turns or all(s.law is None for s in script.segments):
            continue
        inside = subtree(scen, joint.child)
        for spec, _ in loads:
            if spec.frame == "base" and points.get(spec.point) in inside:
                raise ScenarioError(scen.path, f"loads.{spec.name}.frame", "\"body\" for a "
                                    f"load on a body that {joint.name} turns (it has no grid "
                                    "axis, and a base-frame load's modal forcing changes with "
                                    f"its angle; or give {joint.name} a grid axis)", spec.frame)
