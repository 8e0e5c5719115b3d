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

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from modal_db.errors import DatabaseError, ScenarioError, asking
from modal_db.fields import Reader
from modal_db.kinematics import frame_placements, frame_positions
from modal_db.scenario import Scenario

from .database_cache import resolve_database, scenario_hash
from .grid_checks import check_turned_loads, check_within_grid, check_within_spec
from .joint_reactions import JointReactions, elastic_on_run, joint_reactions
from .results import SlewResults
from .rigid import rigid_torques_many
from .section_loads import bodies_of, body_sections, check_sections
from .slew import Slew, slew_for, slew_section
from .stresses import with_stresses
from .time_steps import EXCITED_STEPS, excited_shares, slew_loads, time_grid, top_frequency
from .viewer.colours import with_load_colours

METHODS = ("system-modes", "direct", "floating-frame", "exudyn")


def _world_point(st, q, base_q, fid, u_base_axes):
    import pinocchio as pin

    from modal_db.kinematics import pin_configuration
    model = st.tree.model
    data = model.createData()
    qp = pin_configuration(st.tree, q)
    qp[:7] = base_q
    pin.framesForwardKinematics(model, data, qp)
    R = data.oMf[st.tree.base_frame].rotation
    return data.oMf[fid].translation + R @ u_base_axes


@dataclass
class _Plan:
    """What every method shares: the slew, its loads, the structure, the time grid and the
    rigid motion on it (for a free base, the base's own motion too)."""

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
        """Move everything sampled on the grid to new samples t."""
        self.t = t
        self.q, self.v, self.a = self.slew(t)
        if self.bm is not None:
            from .base import free_base_motion
            self.bm = free_base_motion(self.st, t, self.q, self.v, self.a, self.loads,
                                       self.slew)


@dataclass
class _Motion:
    """What a method computed on the plan's grid: elastic point displacements, the elastic
    joint torque (None: the method gives the whole torque, ``torque``), modal coordinates,
    monitor, switches, warnings, viewer frames; and, for Exudyn, the points' total positions
    and the base pose it computed."""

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


def run_slew(scen: Scenario, method: str = "system-modes", db_path: str | None = None,
             log=None, fps: float | None = 30.0, scale: float | None = None,
             live=None, engine_options: dict | None = None,
             slew: Slew | None = None, tolerance: float | None = None) -> SlewResults:
    """Simulate the scenario's slew (module docstring: the choices of time grid and cache).

    Parameters
    ----------
    scen
        The scenario, with its ``[slew]`` (:func:`modal_db.scenario.load_scenario`).
    method
        ``"system-modes"`` (on the modal database), ``"direct"`` or ``"floating-frame"``
        (full-order references), ``"exudyn"`` (the independent engine).
    db_path
        The database for system modes; None: the cache ``<scenario>.db.h5`` beside the
        scenario, reused, completed or built.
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
    plan = _plan(scen, method, db_path, log, fps, engine_options, slew, tolerance)
    if control is not None and method == "system-modes":
        _drive(plan, control, fps, log)
    if method == "system-modes":
        recovery = check_sections(plan.db, stress_spec)
        m = _system_modes(plan, log, fps, scale, live)
        if plan.slew.refine:
            plan, m = _refined(plan, m, log, fps, scale, live, engine_options)
        if recovery is not None:
            m = _with_sections(plan, m, stress_spec, recovery)
    elif method == "exudyn":
        m = _exudyn(plan, fps, scale, control, log, stress_spec)
    else:
        m = _full_order(plan, fps, scale, live, stress_spec, control)
    return _results(plan, m)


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


def _drive(p: _Plan, control, fps, log) -> None:
    """Torque-driven joints (:mod:`maneuver.driven`): their motion integrated with the
    modes, then the plan's joint motion replaced by it, so that the system-modes run
    that follows (outputs, monitor, estimate) is that of the motion the torques made."""
    from .control import breakpoints
    from .driven import integrate_driven
    from .driven_free import integrate_free
    from .driven_step import integrate_stepped
    from .viewer.frames import decimate

    base = (("base", control.base.law),) if control.base else ()
    pairs = tuple((w.joint, w.law) for w in control.laws) + base
    log(f"torque-driven: {', '.join(j for j, _ in pairs)} ({', '.join(w for _, w in pairs)})")
    integrate = integrate_stepped if control.integrator == "stepped" else integrate_driven
    if p.scen.base == "free":
        integrate = integrate_free
    run = integrate(p.db, p.st, p.slew, control, p.t, p.loads, p.slew.damping_ratio,
                    p.slew.model == "complete", p.slew.interpolation == "cubic",
                    breakpoints(control), p.scen.path)
    p.t, p.q, p.v, p.a, p.a_left = run.t, run.q, run.v, run.a, run.a_left
    p.keep = decimate(run.t, fps) if fps else np.zeros(0, dtype=int)
    p.driven = run
    check_within_grid(p.scen, p.db, p.t, p.q)
    if p.scen.base == "free":  # the base's motion is the one the torques made
        from .rigid import base_frame_motion
        p.bm = bm = run.base
        terms = [base_frame_motion(p.st, p.q[i], (bm.q[i], bm.v[i], bm.a[i]))
                 for i in range(len(p.t))]
        p.base_acc = np.array([x[0] for x in terms])
        p.base_rate = np.array([x[1] for x in terms])


def _plan(scen: Scenario, method: str, db_path, log, fps, engine_options,
          given: Slew | None = None, tolerance: float | None = None,
          workers: int | None = None, create: bool = False) -> _Plan:
    """Validate, build the structure, choose the time grid (and open the database or set up
    the engine), and sample the rigid motion on it. ``workers``, ``create``: of a database
    built for it (:func:`resolve_database`)."""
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
    plan = _Plan(scen, method, slew, loads, st, attrs, t, q, v, a, keep, db, engine)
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
    if spec is not None and not (db_path and Path(db_path).exists()):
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


def _system_modes(p: _Plan, log, fps, scale, live) -> _Motion:
    """The system-modes integrator on the database, with the grid part of its estimate."""
    from modal_db.database import interpolate_node_shapes, node_displacements, node_shapes

    from .quasistatic import guard_response, integrate_system_modes

    db, t, q = p.db, p.t, p.q
    ortho = p.slew.basis == "orthonormal"
    cubic = p.slew.interpolation == "cubic"
    names = db.load_names
    values = np.zeros((len(t), len(names)))
    left = np.zeros((len(t), len(names)))
    for spec, prof in p.loads:
        values[:, names.index(spec.name)] = prof.value(t)
        left[:, names.index(spec.name)] = prof.value(t, left=True)
    stream = None
    if live is not None and live.active and len(p.keep):
        try:
            live_shapes = node_shapes(db)
        except DatabaseError:
            live_shapes = None
        keep_set = set(int(k) for k in p.keep)

        def stream(i, eta_i):
            if i in keep_set and live_shapes is not None:
                u_i = (interpolate_node_shapes(db, live_shapes, q[i], ortho, cubic)
                       @ eta_i).reshape(-1)
                live.show(q[i], u_i, float(t[i]))
    points = tuple(pt.name for pt in p.scen.points)
    # The stored points' body rotations at the grid points and along the slew: the point
    # maps are carried in body axes, so that a joint's rigid rotation is exact.
    fids = [p.st.tree.point_frames[name] for name in db.point_names]
    along = frame_placements(p.st.tree, q, fids)[1]
    a_left = p.slew.left_accelerations(t, p.a) if p.a_left is None else p.a_left

    def integrate(on, on_step=None, monitor=False):
        return integrate_system_modes(on, t, q, p.v, p.a, values, p.slew.damping_ratio,
                                      points, transfer=p.slew.transfer, on_step=on_step,
                                      base_acc=p.base_acc, base_rate=p.base_rate,
                                      frames=(frame_placements(p.st.tree, on.q, fids)[1],
                                              along),
                                      a_left=a_left, load_left=left, orthonormal=ortho,
                                      complete=p.slew.model == "complete",
                                      second_order=p.slew.kinematics == "second-order",
                                      tolerance=p.slew.tolerance, cubic=cubic,
                                      monitor=monitor)
    def beyond(wide):
        return guard_response(wide, db.modes, t, q, p.v, p.a, values, p.slew.damping_ratio,
                              points, (frame_placements(p.st.tree, wide.q, fids)[1], along),
                              cubic, p.base_acc, p.base_rate)
    run = integrate(db, stream, monitor=True)
    run = _with_estimate_parts(run, db, q, integrate, beyond, p)
    frames = None
    if len(p.keep):
        try:
            shapes = node_shapes(db)
        except DatabaseError:
            log(f"no animation: {db.path} keeps no node shapes ([database] node_shapes)")
        else:
            rows = node_displacements(db, shapes, q[p.keep], run.eta[p.keep], ortho,
                                      cubic).reshape(len(p.keep), -1)
            frames = _frames(p.scen, p.st, t, q, rows, p.keep, p.method, fps, scale)
    return _Motion(run.elastic, run.elastic_torque, run.eta, run.monitor,
                   np.array(run.switches, float).reshape(-1, 5), run.warnings, frames,
                   eta_dd=run.eta_dd)


#: Refinement rounds a slew may add to its database (each halves the intervals it picks).
REFINE_ROUNDS = 4


def _refined(plan: _Plan, m: _Motion, log, fps, scale, live, engine_options,
             workers: int | None = None) -> tuple[_Plan, _Motion]:
    """Refine the database along the slew until the grid part of the estimate meets the
    tolerance (:mod:`maneuver.grid_error`), at most :data:`REFINE_ROUNDS` rounds: each
    round bisects, on the axes holding at least a quarter of the largest axis' share, the
    intervals the slew passes through that :func:`~maneuver.grid_error.intervals_for`
    picks, by the database builder's own refinement (resumable, bitwise). A database that
    already meets it is not touched. The run's attrs say what was added. Both
    ``maneuver run --tolerance`` and ``modal-db build --for`` (:func:`refine_for_slew`)
    refine through here."""
    from modal_db.build import build_database
    from modal_db.lock import database_lock

    from . import grid_error as ge

    added: dict[str, list] = {}
    n0 = int(np.prod(plan.db.shape))
    for _ in range(REFINE_ROUNDS):
        est = m.monitor.get("estimate_grid")
        if est is None or est.max() <= plan.slew.tolerance or not plan.grid_shares:
            break
        shares = plan.grid_shares()
        top = max(shares.values())
        ivs = [iv for d, x in shares.items() if x >= 0.25 * top
               for iv in ge.intervals_for(plan.db, plan.q, d,
                                           cubic=plan.slew.interpolation == "cubic")]
        if not ivs:
            break
        log(f"refining {plan.db.path} along the slew: grid estimate "
            f"{100 * est.max():.3g} % > {100 * plan.slew.tolerance:g} %")
        with database_lock(plan.db.path, log):  # one build of a file at a time
            report = build_database(plan.scen.path, plan.db.path, workers=workers,
                                    progress=False, bisect=tuple(ivs))
        if not report.rounds:
            break  # every picked interval is at the refinement floor
        for iv in report.rounds[-1].intervals:
            added.setdefault(iv.joint, []).append((iv.lo, iv.hi))
        plan = _plan(plan.scen, plan.method, str(plan.db.path), log, fps, engine_options,
                     plan.slew)
        m = _system_modes(plan, log, fps, scale, live)
    n1 = int(np.prod(plan.db.shape))
    plan.attrs["refinement"] = (f"{n1 - n0} points added ({n0} -> {n1}): "
                                + ge.describe_points(added)) if added else \
        "none needed" if m.monitor.get("estimate_grid", np.zeros(1)).max() <= \
        plan.slew.tolerance else "none possible"
    return plan, m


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
    makes (:func:`_refined`; the same file, dataset for dataset, resumable, bitwise).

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
    plan = _plan(scen, "system-modes", db_path, log, 0, None, None, tolerance, workers,
                 create=True)
    n0 = int(np.prod(plan.db.shape))
    plan, m = _refined(plan, _system_modes(plan, log, 0, None, None), log, 0, None, None,
                       None, workers)
    est = m.monitor.get("estimate_grid")
    return SlewRefinement(Path(plan.db.path), plan.attrs["refinement"],
                          (n0, int(np.prod(plan.db.shape))),
                          0.0 if est is None else float(est.max()), plan.slew.tolerance,
                          plan.attrs["grid_estimate"])


def _with_estimate_parts(run, db, q: np.ndarray, integrate, beyond, p: _Plan):
    """The run with the grid, modal-truncation and mesh parts of its error estimate in its
    monitor (``estimate_grid``, ``estimate_modes``, ``estimate_mesh``, added to
    ``error_estimate``) and warnings; when the slew refines, ``p.grid_shares`` returns the
    per-axis shares of the grid part (axis -> fraction), computed on first call.

    * grid (:mod:`maneuver.grid_error`): none when the slew moves along no grid axis of
      >= 3 values;
    * modes kept: the response of the database's guard modes to the same slew, each alone
      (:func:`maneuver.quasistatic.guard_response` on the database opened with them,
      ``beyond``), the leading part of what the k modes leave out (the static remainder of
      the modes above them is not in it); none without guard modes;
    * the FE mesh (:mod:`maneuver.mesh_error`): one level of refinement of the beams and
      lattices at a few grid points, propagated through the same slew; none without them.

    ``integrate(db)`` runs the slew on a database, ``beyond(wide)`` the guard response.
    """
    from modal_db.database import open_database

    from . import grid_error as ge
    from .mesh_error import mesh_estimate
    from .quasistatic import estimate_warnings

    mon = dict(run.monitor)
    total = mon.get("error_estimate")
    axes = ge.moving_axes(db, q)
    if not run.elastic:
        return run
    if axes:
        interp = p.slew.interpolation
        mon["estimate_grid"] = ge.grid_estimate(run.elastic, integrate(ge.coarse(db, axes)
                                                                       ).elastic, interp)
        p.attrs["grid_estimate"] = (f"against the grid coarsened along "
                                    f"{', '.join(db.joints[d] for d in axes)}, divided by "
                                    f"{ge.DIVISOR[interp]:g}")
        if p.slew.refine:  # computed only if a refinement needs them
            one = {axes[0]: float(mon["estimate_grid"].max())}
            p.grid_shares = (lambda: ge.axis_shares(
                run.elastic, {d: integrate(ge.coarse(db, (d,))).elastic for d in axes},
                interp)) if len(axes) > 1 else (lambda: one)
    else:
        p.attrs["grid_estimate"] = "none: the slew moves along no grid axis of 3 values"
    if db.path is not None:
        wide = open_database(db.path, guard=True)
        if wide.modes > db.modes:
            extra = beyond(wide)  # the run with the next modes' response added, against it
            mon["estimate_modes"] = ge.relative_difference(
                run.elastic, {n: u + extra[n] for n, u in run.elastic.items()})
            p.attrs["modes_estimate"] = (f"the response of {wide.modes - db.modes} guard "
                                         "modes, each alone")
    mesh = mesh_estimate(p.scen, db, q, run.elastic, integrate)
    if mesh is not None:
        mon["estimate_mesh"] = mesh.values
    p.attrs["mesh_estimate"] = mesh.covers if mesh else "none: no beam or lattice to refine"
    for part in ("estimate_grid", "estimate_modes", "estimate_mesh"):
        if part in mon:
            total = mon[part] if total is None else total + mon[part]
    mon["error_estimate"] = total
    return replace(run, monitor=mon, warnings=estimate_warnings(mon, p.t, p.slew.tolerance))


def _exudyn(p: _Plan, fps, scale, control=None, log=None, stresses=None) -> _Motion:
    """The independent engine, Exudyn; ``control``: torque-driven joints, whose law runs
    on the engine's own states (:mod:`maneuver.exudyn_drive`); with a ``[stresses]``
    section, its beams' section forces (:mod:`maneuver.exudyn_sections`)."""
    from .exudyn_engine import engine_motion, simulate

    free = p.scen.base == "free"
    if control is not None:
        _engine_sampling(p, control, fps, log)
    run = simulate(p.st, p.slew, p.scen.q0, p.loads, p.engine, p.slew.duration,
                   node_steps=None if free else p.keep, source=p.scen.path, control=control,
                   sections=stresses is not None and stresses.given)
    if len(run.t) != len(p.t) or np.abs(run.t - p.t).max() > 1e-9 * p.slew.duration:
        # Exudyn shortened steps where Newton struggled: its own samples are the record,
        # and everything sampled on the planned grid follows them.
        p.resample(run.t)
    if run.driven is not None:  # the driven joints' motion is the engine's
        D = [j.name for j in p.scen.movable]
        D = [D.index(j) for j in run.driven.joints]
        p.q[:, D], p.v[:, D], p.a[:, D] = run.driven.q, run.driven.v, run.driven.a
        p.driven = run.driven
    motion = engine_motion(p.st, run, p.q, p.keep)
    p.attrs["engine_wall_s"] = run.wall
    frames = _frames(p.scen, p.st, p.t, p.q, motion.u_record, p.keep, p.method, fps, scale) \
        if len(p.keep) else None
    return _Motion(motion.elastic, None, np.zeros((len(p.t), 0)), {}, np.zeros((0, 5)), [],
                   frames, torque=run.torque, total=motion.total,
                   base_pose=motion.base_pose if free else None,
                   reactions=_engine_reactions(p, run.reaction),
                   sections=None if run.sections is None else with_stresses(
                       bodies_of(p.st, run.sections, p.method), stresses))


def _engine_sampling(p: _Plan, control, fps, log=None) -> None:
    """The engine's step shortened to divide the shortest sample period
    (:func:`maneuver.exudyn_drive.engine_step`), and the plan's grid with it."""
    from .exudyn_drive import engine_step
    from .viewer.frames import decimate

    step = engine_step(control, p.engine.step)
    if step == p.engine.step:
        return
    p.engine = replace(p.engine, step=step)
    p.attrs["engine_settings"] = p.engine.describe(p.st)
    n = max(1, math.ceil(p.slew.duration / step - 1e-9))
    if log is not None:
        log(f"exudyn: step {1e3 * step:.4g} ms, {n} steps (it divides the sample period "
            f"{1e3 * control.sample_period:.4g} ms)")
    p.resample(np.linspace(0.0, p.slew.duration, n + 1))
    p.keep = decimate(p.t, fps) if fps else np.zeros(0, dtype=int)


def _engine_reactions(p: _Plan, world: dict):
    """The engine's joint reactions (world axes) in the joint frames of the rigid slew
    (the child body's frame at q(t)), or None if it gives none (a 3D model)."""
    if not world:
        return None
    tree = p.st.tree
    child = {j.name: j.child for j in p.scen.joints}
    rot = frame_placements(tree, p.q, [tree.body_frame[child[j]] for j in world])[1]
    out = {}
    for k, (joint, w) in enumerate(world.items()):
        Rt = rot[:, k]
        out[joint] = np.concatenate([np.einsum("tji,tj->ti", Rt, w[:, :3]),
                                     np.einsum("tji,tj->ti", Rt, w[:, 3:])], axis=1)
    return JointReactions(out, "engine")


def _full_order(p: _Plan, fps, scale, live, stresses=None, control=None) -> _Motion:
    """The full-order references, direct and floating-frame; with a ``[stresses]`` section
    (``stresses``, :class:`maneuver.stresses.StressSpec`), every element's section forces
    from the whole field, and the stresses; ``control``: torque-driven joints
    (:mod:`maneuver.fullorder_driven`)."""
    from .fullorder import integrate_full_order

    on_record = None
    if live is not None and live.active:
        def on_record(i, u_i):
            live.show(p.q[i], u_i, float(p.t[i]))
    points = tuple(pt.name for pt in p.scen.points)
    if control is not None:
        if stresses is not None and stresses.given:
            raise ScenarioError(p.scen.path, "stresses", "no [stresses] with torque-driven "
                                "joints in the full-order references (not implemented)",
                                p.method)
        run = _full_order_driven(p, control, fps, points, on_record)
    else:
        run = integrate_full_order(p.st, p.t, p.q, p.v, p.a,
                                   [(s, pr.value(p.t)) for s, pr in p.loads], p.method,
                                   points, record=p.keep, on_record=on_record, base=p.bm,
                                   second_order=p.slew.kinematics == "second-order",
                                   sections=stresses is not None and stresses.given)
    frames = _frames(p.scen, p.st, p.t, p.q, run.u_record, p.keep, p.method, fps, scale) \
        if len(p.keep) else None
    sections = None if run.sections is None else with_stresses(
        bodies_of(p.st, run.sections, p.method), stresses)
    return _Motion(run.elastic, run.elastic_torque, np.zeros((len(p.t), 0)),
                   {"energy": run.energy}, np.zeros((0, 5)), [], frames, sections=sections)


def _full_order_driven(p: _Plan, control, fps, points, on_record):
    """The full-order run of torque-driven joints; the plan's grid takes every sample of
    the sampled laws, and its joint motion becomes the one the torques made."""
    from .fullorder_driven import integrate_full_order_driven, time_samples
    from .viewer.frames import decimate

    t = time_samples(control, p.t)
    if len(t) != len(p.t):
        p.resample(t)
        p.keep = decimate(p.t, fps) if fps else np.zeros(0, dtype=int)
    run, p.driven = integrate_full_order_driven(
        p.st, p.slew, control, p.t, [(s, pr.value(p.t)) for s, pr in p.loads], p.method,
        points, p.keep, on_record, p.slew.kinematics == "second-order")
    p.q, p.v, p.a = p.driven.q, p.driven.v, p.driven.a
    return run


def _with_sections(p: _Plan, m: _Motion, spec, recovery: str) -> _Motion:
    """The run with its bodies' section forces and stresses (:mod:`maneuver.section_loads`,
    :mod:`maneuver.stresses`), from the database's maps and the run's modal state."""
    sections = body_sections(p.db, p.st, p.t, p.q, p.v, p.a, p.loads, m.eta, p.slew,
                             recovery)
    return replace(m, sections=with_stresses(sections, spec))


def _results(p: _Plan, m: _Motion) -> SlewResults:
    """Rigid torques and total positions added; everything in the results layout."""
    st, t, q, bm = p.st, p.t, p.q, p.bm
    tau_rigid = rigid_torques_many(st, q, p.v, p.a, None if bm is None else (bm.q, bm.v, bm.a)) \
        if q.shape[1] else np.zeros((len(t), 0))
    tau_el = m.torque - tau_rigid if m.tau_el is None else m.tau_el
    total = {}
    for name in (pt.name for pt in p.scen.points):
        if m.total is not None:
            total[name] = m.total[name]
            continue
        fid = st.tree.point_frames[name]
        if bm is None:
            total[name] = frame_positions(st.tree, q, [fid])[:, 0] + m.elastic[name]
        else:  # world position; the elastic field is carried by the moving base frame
            total[name] = np.array([_world_point(st, q[i], bm.q[i], fid, m.elastic[name][i])
                                    for i in range(len(t))])
    monitor = dict(m.monitor)
    if m.base_pose is not None:
        monitor["base_pose"] = m.base_pose
    elif bm is not None:
        monitor["base_pose"] = bm.q
    p.attrs["warnings"] = "\n".join(m.warnings)
    reactions = m.reactions if m.reactions is not None else _reactions(p, m, tau_el)
    p.attrs["tolerance"] = p.slew.tolerance
    p.attrs["model"] = p.slew.model
    p.attrs["kinematics"] = p.slew.kinematics
    return SlewResults(t=t, joints=tuple(j.name for j in p.scen.movable), q=q, qd=p.v,
                       qdd=p.a, eta=m.eta, elastic=m.elastic, total=total,
                       torque=tau_rigid + tau_el, torque_rigid=tau_rigid, monitor=monitor,
                       switches=m.switches, attrs=p.attrs,
                       frames=with_load_colours(m.frames, t, m.sections or {}), slew=p.slew,
                       sections=m.sections or {}, reactions=reactions,
                       control=_control_outputs(p))


def _control_outputs(p: _Plan) -> dict:
    """joint -> {name: (nt,)} for the torque-driven joints (docs/results-format.md), and
    the energy balance (``work``, ``energy``, J) under ``""``; empty for a scripted slew."""
    r = p.driven
    if r is None:
        return {}
    if not hasattr(r, "eta"):  # the engine's (maneuver.exudyn_drive.EngineControl)
        return _engine_control_outputs(r)
    names = [s.joint for s in p.slew.scripts]
    out = {}
    for i, j in enumerate(r.joints):
        out[j] = {"commanded_torque": r.commanded[:, i], "applied_torque": r.applied[:, i],
                  "reference": r.reference[:, i], "rate_reference": r.rate_reference[:, i],
                  "tracking_error": r.reference[:, i] - r.q[:, names.index(j)]}
    out[""] = {"work": r.work, "energy": r.energy}
    if getattr(r, "base", None) is not None:  # a torque-driven free base (driven_free)
        out["base"] = {"commanded_torque": r.base_commanded, "applied_torque": r.base_applied,
                       "attitude_error": r.base_error, "momentum": r.base.momentum}
    return out


def _engine_control_outputs(r) -> dict:
    """As :func:`_control_outputs` from Exudyn's run: the engine's kinetic and elastic
    energy are not computed, so ``""`` holds the torques' work alone."""
    out = {}
    for i, j in enumerate(r.joints):
        out[j] = {"commanded_torque": r.commanded[:, i], "applied_torque": r.applied[:, i],
                  "reference": r.q_ref[:, i], "rate_reference": r.v_ref[:, i],
                  "tracking_error": r.q_ref[:, i] - r.q[:, i]}
    out[""] = {"work": r.work}
    return out


def _reactions(p: _Plan, m: _Motion, tau_el: np.ndarray):
    """Every joint's six-component reaction (:mod:`maneuver.joint_reactions`): the elastic
    part from the run's modal accelerations on the database's node shapes where it keeps
    them, else about the joint axes alone (the torques' elastic part)."""
    from modal_db.database import node_shapes

    elastic = None
    if m.eta_dd is not None and m.eta_dd.shape[1]:
        try:
            shapes = node_shapes(p.db)
        except DatabaseError:
            shapes = None
        if shapes is not None:  # the nodes' u'' = T Phi eta'' never formed: each point's maps
            elastic = elastic_on_run(p.st, p.db, shapes, p.q, m.eta_dd,
                                     p.slew.basis == "orthonormal",
                                     p.slew.interpolation == "cubic")
    bm = p.bm
    return joint_reactions(p.st, p.t, p.q, p.v, p.a, p.loads, None, tau_el,
                           None if bm is None else (bm.q, bm.v, bm.a), elastic)


def _frames(scen: Scenario, st, t, q, u_rows, keep, method, fps, scale):
    from .viewer.frames import frames_from_motion

    u = np.zeros((len(t), st.n_full_dofs))
    u[keep] = u_rows
    return frames_from_motion(st, t, q, u, fps=fps, scale=scale,
                              title=f"{scen.name} ({method})")

