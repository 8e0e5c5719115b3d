"""The plan of a run: what every method shares, chosen before any method integrates.

:func:`make_plan` validates the slew for the method, chooses the time grid
(:mod:`maneuver.time_steps`) on the database it opens (:mod:`maneuver.database_cache`, system
modes) or from the structure's modes (the full-order references, Exudyn, whose settings it
chooses), and samples the rigid motion on it: a :class:`Plan`. Each method's adapter
(:mod:`maneuver.method_system_modes`, :mod:`maneuver.method_full_order`,
:mod:`maneuver.method_exudyn`) turns a plan into a :class:`Motion`;
:mod:`maneuver.results_assembly` turns both into the results. The plan is its own module,
not part of :mod:`maneuver.run`, because the refinement rounds plan again on the refined
database (:func:`maneuver.method_system_modes.refined`) and run.py calls them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from modal_db.errors import ScenarioError, asking
from modal_db.fields import Reader
from modal_db.scenario import Scenario

from .database_cache import resolve_database, scenario_hash
from .grid_checks import check_turned_loads, check_within_grid, check_within_spec
from .slew import Slew, slew_for
from .time_steps import EXCITED_STEPS, excited_shares, slew_loads, time_grid, top_frequency


@dataclass
class Plan:
    """What every method shares: the slew, its loads, the structure, the time grid and the
    rigid motion on it (for a free base, the base's own motion too). Mutable: a method may
    move it to its own samples (:meth:`resample`) or replace the joint motion by the one
    torque-driven joints made.

    Attributes
    ----------
    scen, method, slew, loads, st
        The scenario, the method's name (:data:`maneuver.run.METHODS`), the slew, its loads
        as (LoadSpec, profile) pairs (:func:`maneuver.time_steps.slew_loads`), the structure.
    attrs
        The results' attributes so far (hashes, method, database, engine, estimates).
    t, q, v, a
        (nt,) s and (nt, nq) rad, rad/s, rad/s^2: the grid and the rigid joint motion on it.
    keep
        (nf,) indices of ``t`` that the viewer frames sample (empty: no frames).
    db, engine
        The open database (system modes) or Exudyn's settings (``--method exudyn``), or None.
    bm, base_acc, base_rate
        A free base's motion (:func:`maneuver.base.free_base_motion`) and its frame's
        acceleration terms and angular velocity (nt, 3) in its own axes; None if clamped.
    grid_shares
        () -> {grid axis: its share of the grid estimate}, set when the slew refines.
    a_left
        (nt, nq) left limits of ``a`` (None: the slew's own).
    driven
        The torque-driven joints' run (:class:`maneuver.driven.DrivenRun`, or the
        engine's), or None.
    """

    scen: Scenario
    method: str
    slew: Slew
    loads: list
    st: object
    attrs: dict
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    keep: np.ndarray
    db: object = None
    engine: object = None
    bm: object = None
    base_acc: np.ndarray | None = None
    base_rate: np.ndarray | None = None  # the base frame's angular velocity (nt, 3), own axes
    grid_shares: object = None  # () -> {grid axis: its share of the grid estimate} (refine)
    a_left: np.ndarray | None = None  # left limits of a (None: the slew's)
    driven: object = None  # maneuver.driven.DrivenRun of torque-driven joints, or None

    def resample(self, t: np.ndarray) -> None:
        """Move everything sampled on the grid to new samples ``t`` (nt,) s."""
        self.t = t
        self.q, self.v, self.a = self.slew(t)
        if self.bm is not None:
            from .base import free_base_motion
            self.bm = free_base_motion(self.st, t, self.q, self.v, self.a, self.loads,
                                       self.slew)


@dataclass
class Motion:
    """What a method computed on the plan's grid, before the results are assembled
    (:func:`maneuver.results_assembly.assemble_results`).

    Attributes
    ----------
    elastic
        point -> (nt, 3) m, elastic displacement.
    tau_el
        (nt, nq) N m, the joints' elastic torque; None: the method gives the whole torque
        (``torque``).
    eta
        (nt, k) modal coordinates ((nt, 0) for the full-order methods and the engine).
    monitor, switches, warnings
        The monitor's series, the mode switches (n, 5) and the run's warnings.
    frames
        The viewer frames, or None.
    torque
        (nt, nq) N m, the whole joint torque (the engine), or None.
    total, base_pose
        The points' total positions (m) and the base pose the engine computed, or None.
    sections
        body -> :class:`maneuver.section_loads.BodySections`, or None.
    eta_dd
        (nt, k) modal accelerations (system modes), or None.
    reactions
        :class:`maneuver.joint_reactions.JointReactions` from an engine, or None.
    """

    elastic: dict
    tau_el: np.ndarray | None
    eta: np.ndarray
    monitor: dict
    switches: np.ndarray
    warnings: list
    frames: object
    torque: np.ndarray | None = None
    total: dict | None = None
    base_pose: np.ndarray | None = None
    sections: dict | None = None  # body -> maneuver.section_loads.BodySections
    eta_dd: np.ndarray | None = None  # (nt, k) modal accelerations (system modes)
    reactions: object = None  # maneuver.joint_reactions.JointReactions, from an engine


def make_plan(scen: Scenario, method: str, db_path, log, fps, engine_options,
              given: Slew | None = None, tolerance: float | None = None,
              workers: int | None = None, create: bool = False) -> Plan:
    """Validate, take the structure, choose the time grid (and open the database or set up
    the engine), and sample the rigid motion on it.

    Parameters
    ----------
    scen
        The scenario, with its ``[slew]``.
    method
        One of :data:`maneuver.run.METHODS`.
    db_path
        The database for system modes; None: the cache beside the scenario
        (:func:`maneuver.database_cache.resolve_database`).
    log
        Called with each progress line.
    fps
        The viewer frames' rate (frames/s); None or 0: no frames.
    engine_options
        ``split`` and ``step`` of the Exudyn model, or None.
    given
        This slew instead of the scenario's, or None.
    tolerance
        A ``--tolerance`` (fraction of the peak in (0, 1)): the slew refines, or None.
    workers, create
        Of a database built for it (:func:`maneuver.database_cache.resolve_database`).

    Returns
    -------
    Plan
    """
    from modal_db import __version__
    from modal_db.store import structure_hash

    from .viewer.frames import decimate

    st = scen.structure
    slew = slew_for(scen, st) if given is None else given
    if tolerance is not None:
        if not (math.isfinite(tolerance) and 0.0 < tolerance < 1.0):
            raise ScenarioError(scen.path, "--tolerance", "a fraction of the peak in (0, 1), "
                                "e.g. 0.002", tolerance)
        if method != "system-modes" or slew.transfer == "project":
            raise ScenarioError(scen.path, "--tolerance", "--method system-modes with "
                                "transfer = \"interpolate\" (it refines the database)",
                                method if method != "system-modes" else slew.transfer)
        slew = replace(slew, tolerance=tolerance, refine=True)
    loads = slew_loads(scen, slew)
    rd = Reader(scen.path)
    st_hash = structure_hash(st)
    attrs = {"scenario": str(scen.path), "scenario_hash": scenario_hash(scen, st_hash),
             "structure_hash": st_hash, "method": method,
             "software_version": __version__, "units": "SI; angles in rad"}
    if given is not None:
        attrs["slew"] = "given by the caller, not the scenario's [slew] (a sweep's check)"
    load_breaks = [b for _, prof in loads for b in prof.breakpoints]
    db = engine = None
    if method == "system-modes":
        db, t = _database_grid(scen, slew, loads, load_breaks, db_path, log, st_hash, attrs,
                               workers, create)
    else:
        t = _reference_grid(scen, st, method, slew, loads, load_breaks, rd, attrs)
    if method == "exudyn":
        engine, t = _engine_grid(st, slew, t, engine_options, log, attrs)
    q, v, a = slew(t)
    if db is not None:
        check_within_grid(scen, db, t, q)
    keep = decimate(t, fps) if fps else np.zeros(0, dtype=int)
    plan = Plan(scen, method, slew, loads, st, attrs, t, q, v, a, keep, db, engine)
    if scen.base == "free":
        from .base import free_base_motion
        from .rigid import base_frame_motion
        plan.bm = bm = free_base_motion(st, t, q, v, a, loads, slew)
        terms = [base_frame_motion(st, q[i], (bm.q[i], bm.v[i], bm.a[i])) for i in range(len(t))]
        plan.base_acc = np.array([x[0] for x in terms])
        plan.base_rate = np.array([x[1] for x in terms])
    return plan


def _database_grid(scen: Scenario, slew: Slew, loads, load_breaks, db_path, log, st_hash,
                   attrs: dict, workers: int | None = None, create: bool = False
                   ) -> tuple[object, np.ndarray]:
    """System modes: the database (opened, completed or built) and the slew's time grid on
    it (its grid steps and top frequency bound the time step; :func:`time_grid`)."""
    # The slew's time samples are counted on the scenario's own grid before a database
    # is built for it (a refused slew must not cost a build, nor leave a file).
    spec = scen.database
    spec_steps = [] if spec is None else [float(np.min(np.abs(np.diff(a))))
                                          for a in spec.axes if len(a) > 1]
    if spec is not None:
        check_turned_loads(scen, spec.turns, slew, loads)
    time_grid(slew, load_breaks, min(spec_steps) if spec_steps else None, None,
              scen.path, count_only=True)
    given = db_path is not None and not isinstance(db_path, (str, Path)) or \
        (db_path and Path(db_path).exists())  # an opened Database, or its file
    if spec is not None and not given:
        check_within_spec(scen, spec, slew, db_path)  # the grid that will be built
    db, how = resolve_database(scen, db_path, log, st_hash, workers, create, scen.structure)
    log(how)
    attrs["database"] = str(db.path)
    attrs["database_hash"] = db.structure_hash
    steps = [float(np.min(np.abs(np.diff(a)))) for a in db.axes if len(a) > 1]
    grid_step = min(steps) if steps else None
    shares = excited_shares(scen, slew, loads, load_breaks, db, grid_step)
    f_top = top_frequency(db, shares)
    if shares is not None and f_top is not None:  # 2 steps per period of f_top in grid_plan
        f_top *= EXCITED_STEPS / 2
    t = time_grid(slew, load_breaks, grid_step, None, scen.path, f_top=f_top)
    return db, t


def _reference_grid(scen: Scenario, st, method: str, slew: Slew, loads, load_breaks,
                    rd: Reader, attrs: dict) -> np.ndarray:
    """The full-order references and the engine: what they refuse, and the time grid from
    the highest of the scenario's system modes at q0 (:func:`time_grid`)."""
    from modal_db.assembly import assemble
    from modal_db.modes import system_modes

    if slew.damping_ratio:
        raise rd.fail("slew.damping_ratio", f"0 for --method {method} (modal damping is "
                      "a system-modes option)", slew.damping_ratio)
    if method == "exudyn":
        from .exudyn_engine import check_representable, exudyn_version
        attrs["engine"] = f"exudyn {exudyn_version(scen.path)}"
        check_representable(st, scen.path, loads)
        if scen.control is not None:  # what the engine cannot drive, before any progress
            from .exudyn_drive import check_drivable
            check_drivable(st, scen.control, scen.path)
    elif scen.control is not None:  # what the full-order references cannot drive
        from .fullorder_driven import check_drivable as check_full_order
        check_full_order(st, scen.control, scen.path)
    if method == "floating-frame":
        from modal_db.specs import MatricesSpec
        for b in scen.bodies:
            if isinstance(b, MatricesSpec):
                # Its geometric stiffness (the stiffening of the inertial loads' stress)
                # is not known from K and M; without it the reference would be the
                # biased one: centrifugal softening without the stiffening.
                raise rd.fail(f"bodies.{b.name}.type", "bodies other than exported "
                              "matrices for --method floating-frame (their geometric "
                              "stiffness is not known from K and M)", "matrices")
    asm0 = assemble(st, scen.q0)
    with asking(scen.path, "analysis.modes"):
        f_max = system_modes(asm0, scen.mode_count).frequencies_hz.max()
    attrs["database_hash"] = ""
    return time_grid(slew, load_breaks, None, f_max, scen.path)


def _engine_grid(st, slew: Slew, t: np.ndarray, engine_options, log, attrs: dict):
    """Exudyn's settings (:func:`maneuver.exudyn_engine.choose_settings`, the step from the
    references' grid t unless given) and its uniform time grid."""
    from .exudyn_engine import choose_settings
    engine = choose_settings(st, float(np.min(np.diff(t))), **(engine_options or {}))
    n = max(1, math.ceil(slew.duration / engine.step - 1e-9))
    log(f"exudyn {attrs['engine'].split()[-1]}: {engine.describe(st)}, {n} steps")
    attrs["engine_settings"] = engine.describe(st)
    return engine, np.linspace(0.0, slew.duration, n + 1)
