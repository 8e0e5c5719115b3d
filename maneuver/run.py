"""``maneuver run``: a scenario's slew by one method, from scenario to results file.

Choices written down:

* External loads act during a slew only if ``[slew] loads`` names them (the paper scenarios
  define loads for the transient study; a slew does not apply them unless asked).
* The time step: :mod:`maneuver.time_steps` (every breakpoint a sample, the database's
  grid and the modes the forcing excites bound it).
* Without ``--db``, the database is the cache ``<scenario>.db.h5`` beside the scenario,
  reused, completed or built: :mod:`maneuver.database_cache`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modal_db.errors import ScenarioError
from modal_db.scenario import Scenario

from .method_exudyn import exudyn_motion
from .method_full_order import full_order_motion
from .method_system_modes import drive, refined, system_modes_motion, with_sections
from .plan import make_plan
from .results import SlewResults
from .results_assembly import assemble_results
from .section_loads import check_sections
from .slew import Slew, slew_section

METHODS = ("system-modes", "direct", "floating-frame", "exudyn")


def run_slew(scen: Scenario, method: str = "system-modes", db_path=None,
             log=None, fps: float | None = 30.0, scale: float | None = None,
             live=None, engine_options: dict | None = None,
             slew: Slew | None = None, tolerance: float | None = None) -> SlewResults:
    """Simulate the scenario's slew (module docstring: the choices of time grid and cache).

    Parameters
    ----------
    scen
        The scenario, with its ``[slew]`` (:func:`maneuver.scenario.load_scenario`).
    method
        ``"system-modes"`` (on the modal database), ``"direct"`` or ``"floating-frame"``
        (full-order references), ``"exudyn"`` (the independent engine).
    db_path
        The database for system modes: its file, or the database opened already
        (:func:`modal_db.database.open_database`; checked against the scenario, not read
        again: a study's many runs open it once); None: the cache ``<scenario>.db.h5``
        beside the scenario, reused, completed or built.
    log
        Called with each progress line (the command layer passes a printer); None: nowhere.
    fps
        With a rate (frames/s), the results carry the viewer's frames of the deforming
        structure (system modes need the database's node shapes, ``[database] node_shapes
        = true``); None or 0: no frames.
    scale
        The frames' deformation scale; None: chosen and stated.
    live
        A :class:`~maneuver.viewer.live.LiveViewer` to stream the frames to while
        integrating, or None.
    engine_options
        ``split`` and ``step`` overrides of the Exudyn model
        (:func:`maneuver.exudyn_engine.choose_settings`).
    slew
        This slew instead of the scenario's ``[slew]`` (a sweep checking one of its family).
    tolerance
        The ``[slew] tolerance`` with ``refine = true`` (the database refined along the slew
        until the grid part of the estimate meets it), overriding the file's; a fraction of
        the peak in (0, 1).

    Returns
    -------
    SlewResults
        Times, joint motion, elastic and total point positions, torques, the monitor and
        the error estimate (docs/results-format.md).
    """
    if log is None:
        def log(msg: str) -> None:
            pass
    slew_section(scen)  # a file without [slew] (or a scenario read without it) is refused
    stress_spec = scen.stresses
    control = scen.control
    if control is not None and (tolerance is not None or _refines(scen)):
        raise _no_refinement(scen)
    if control is not None and scen.base == "free":
        _check_free_drive(scen, control, method)
    plan = make_plan(scen, method, db_path, log, fps, engine_options, slew, tolerance)
    if control is not None and method == "system-modes":
        drive(plan, control, fps, log)
    if method == "system-modes":
        recovery = check_sections(plan.db, stress_spec)
        m = system_modes_motion(plan, log, fps, scale, live)
        if plan.slew.refine:
            plan, m = refined(plan, m, log, fps, scale, live, engine_options)
        if recovery is not None:
            m = with_sections(plan, m, stress_spec, recovery)
    elif method == "exudyn":
        m = exudyn_motion(plan, fps, scale, control, log, stress_spec)
    else:
        m = full_order_motion(plan, fps, scale, live, stress_spec, control)
    return assemble_results(plan, m)


def _no_refinement(scen: Scenario) -> ScenarioError:
    """The refusal of a refinement for torque-driven joints."""
    return ScenarioError(scen.path, "control", "no database refinement with torque-driven "
                         "joints ([slew] refine, --tolerance): not implemented yet", "refine")


def _refines(scen) -> bool:
    return scen.slew is not None and scen.slew.refine


def _check_free_drive(scen: Scenario, control, method: str) -> None:
    """What a torque-driven free base (:mod:`maneuver.driven_free`) does not take yet."""
    if method != "system-modes":
        raise ScenarioError(scen.path, "control", "--method system-modes for a torque-driven "
                            "free base (the engine drives joints of a clamped base)", method)
    if scen.slew.loads:
        raise ScenarioError(scen.path, "slew.loads", "no loads with a torque-driven free "
                            "base (their wrench on the base rows is not implemented yet)",
                            "loads")


@dataclass(frozen=True)
class SlewRefinement:
    """What :func:`refine_for_slew` made of a database.

    Attributes
    ----------
    path : Path
        The database file.
    summary : str
        How many points were added and where ("none needed" if it met the tolerance).
    points : tuple of int
        The grid's points before and after.
    estimate : float
        The grid part of the slew's error estimate on the database as left, a fraction of
        the peak (0 when the slew moves along no grid axis of 3 values).
    tolerance : float
    grid_estimate : str
        What the grid part was measured against (or why there is none).
    """

    path: Path
    summary: str
    points: tuple[int, int]
    estimate: float
    tolerance: float
    grid_estimate: str


def refine_for_slew(scen: Scenario, db_path: str | None = None,
                    tolerance: float | None = None, log=None, workers: int | None = None
                    ) -> SlewRefinement:
    """``modal-db build --for``: build (or complete) the database of the scenario's slew and
    refine it along the slew ahead of time, by the very rounds ``maneuver run --tolerance``
    makes (:func:`refined`; the same file, dataset for dataset, resumable, bitwise).

    Parameters
    ----------
    scen
        The scenario with its ``[slew]`` and ``[database]``.
    db_path
        The database (built there if missing); None: the cache ``maneuver run`` uses.
    tolerance
        The grid part's target, a fraction of the peak in (0, 1); None: ``[slew]
        tolerance``, which then needs ``refine = true``.
    log
        Called with each progress line.
    workers
        Local worker processes of the builds.
    """
    log = log or (lambda msg: None)
    if tolerance is None and not _refines(scen):
        raise ScenarioError(scen.path, "--tolerance", "the grid estimate's target: --tolerance "
                            "T, or [slew] tolerance with refine = true", "neither")
    if scen.control is not None:
        raise _no_refinement(scen)
    plan = make_plan(scen, "system-modes", db_path, log, 0, None, None, tolerance, workers,
                     create=True)
    n0 = int(np.prod(plan.db.shape))
    plan, m = refined(plan, system_modes_motion(plan, log, 0, None, None), log, 0, None, None,
                      None, workers)
    est = m.monitor.get("estimate_grid")
    return SlewRefinement(Path(plan.db.path), plan.attrs["refinement"],
                          (n0, int(np.prod(plan.db.shape))),
                          0.0 if est is None else float(est.max()), plan.slew.tolerance,
                          plan.attrs["grid_estimate"])
