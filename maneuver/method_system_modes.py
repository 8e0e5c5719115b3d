"""``--method system-modes``: a plan integrated on the modal database.

What it holds: the integration itself (:func:`system_modes_motion`, with the live viewer's
stream and the viewer frames), the parts of the error estimate (grid, modes kept, FE mesh:
:func:`with_estimate_parts`), the refinement of the database along the slew until the grid
part meets the tolerance (:func:`refined`), torque-driven joints integrated with the modes
(:func:`drive`) and the bodies' section loads from the database's maps
(:func:`with_sections`). The orchestration is :func:`maneuver.run.run_slew`'s.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from modal_db.errors import DatabaseError
from modal_db.kinematics import frame_placements

from .grid_checks import check_within_grid
from .plan import Motion, Plan, make_plan
from .results_assembly import viewer_frames
from .section_loads import body_sections
from .stresses import with_stresses


def drive(p: Plan, control, fps, log) -> None:
    """Torque-driven joints (:mod:`maneuver.driven`): their motion integrated with the
    modes, then the plan's joint motion replaced by it, so that the system-modes run
    that follows (outputs, monitor, estimate) is that of the motion the torques made.

    Parameters
    ----------
    p
        The plan on its database; changed in place (grid, joint motion, a free base's
        motion, ``p.driven``).
    control
        The ``[control]`` section (:class:`maneuver.control.Control`).
    fps
        The viewer frames' rate (frames/s); None or 0: none.
    log
        Called with each progress line.
    """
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


def system_modes_motion(p: Plan, log, fps, scale, live) -> Motion:
    """The plan integrated in system modes on its database
    (:func:`maneuver.system_modes.integrate_system_modes`), with the parts of its error
    estimate (:func:`with_estimate_parts`) and the viewer frames.

    Parameters
    ----------
    p
        The plan, with its database (``p.db``).
    log
        Called with each progress line.
    fps, scale
        The viewer frames' rate (frames/s) and deformation scale (None: chosen); the
        frames sample ``p.keep``.
    live
        A :class:`~maneuver.viewer.live.LiveViewer` streamed while integrating, or None.

    Returns
    -------
    Motion
    """
    from modal_db.database import interpolate_node_shapes, node_displacements, node_shapes

    from .system_modes import guard_response, integrate_system_modes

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
    run = with_estimate_parts(run, db, q, integrate, beyond, p)
    frames = None
    if len(p.keep):
        try:
            shapes = node_shapes(db)
        except DatabaseError:
            log(f"no animation: {db.path} keeps no node shapes ([database] node_shapes)")
        else:
            rows = node_displacements(db, shapes, q[p.keep], run.eta[p.keep], ortho,
                                      cubic).reshape(len(p.keep), -1)
            frames = viewer_frames(p.scen, p.st, t, q, rows, p.keep, p.method, fps, scale)
    return Motion(run.elastic, run.elastic_torque, run.eta, run.monitor,
                  np.array(run.switches, float).reshape(-1, 5), run.warnings, frames,
                  eta_dd=run.eta_dd)


#: Refinement rounds a slew may add to its database (each halves the intervals it picks).
REFINE_ROUNDS = 4


def refined(plan: Plan, m: Motion, log, fps, scale, live, engine_options,
            workers: int | None = None) -> tuple[Plan, Motion]:
    """Refine the database along the slew until the grid part of the estimate meets the
    tolerance (:mod:`maneuver.grid_error`), at most :data:`REFINE_ROUNDS` rounds: each
    round bisects, on the axes holding at least a quarter of the largest axis' share, the
    intervals the slew passes through that :func:`~maneuver.grid_error.intervals_for`
    picks, by the database builder's own refinement (resumable, bitwise). A database that
    already meets it is not touched. The run's attrs say what was added. Both
    ``maneuver run --tolerance`` and ``modal-db build --for``
    (:func:`maneuver.run.refine_for_slew`) refine through here.

    Parameters
    ----------
    plan, m
        The plan and its system-modes motion (:func:`system_modes_motion`).
    log, fps, scale, live, engine_options
        As :func:`maneuver.plan.make_plan` and :func:`system_modes_motion` take them, for
        each new round's plan and run.
    workers
        Local worker processes of the builds.

    Returns
    -------
    tuple of Plan and Motion
        The plan on the refined database (``attrs["refinement"]`` saying what was added)
        and its motion.
    """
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
        plan = make_plan(plan.scen, plan.method, str(plan.db.path), log, fps, engine_options,
                         plan.slew)
        m = system_modes_motion(plan, log, fps, scale, live)
    n1 = int(np.prod(plan.db.shape))
    plan.attrs["refinement"] = (f"{n1 - n0} points added ({n0} -> {n1}): "
                                + ge.describe_points(added)) if added else \
        "none needed" if m.monitor.get("estimate_grid", np.zeros(1)).max() <= \
        plan.slew.tolerance else "none possible"
    return plan, m


def with_estimate_parts(run, db, q: np.ndarray, integrate, beyond, p: Plan):
    """The run with the grid, modal-truncation and mesh parts of its error estimate in its
    monitor (``estimate_grid``, ``estimate_modes``, ``estimate_mesh``, added to
    ``error_estimate``) and warnings; when the slew refines, ``p.grid_shares`` returns the
    per-axis shares of the grid part (axis -> fraction), computed on first call.

    * grid (:mod:`maneuver.grid_error`): none when the slew moves along no grid axis of
      >= 3 values;
    * modes kept: the response of the database's guard modes to the same slew, each alone
      (:func:`maneuver.system_modes.guard_response` on the database opened with them,
      ``beyond``), the leading part of what the k modes leave out (the static remainder of
      the modes above them is not in it); none without guard modes;
    * the FE mesh (:mod:`maneuver.mesh_error`): one level of refinement of the beams and
      lattices at a few grid points, propagated through the same slew; none without them.

    Parameters
    ----------
    run
        The system-modes run (:class:`maneuver.system_modes.ModalRun`).
    db
        Its database.
    q
        (nt, nq) rad, the joint motion.
    integrate
        ``integrate(db)`` runs the slew on a database.
    beyond
        ``beyond(wide)``: the guard modes' response.
    p
        The plan (its attrs take what each part was measured against).

    Returns
    -------
    The run with the parts in its monitor and its warnings.
    """
    from . import grid_error as ge
    from .mesh_error import mesh_estimate
    from .system_modes import estimate_warnings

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
        wide = db.with_guard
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


def with_sections(p: Plan, m: Motion, spec, recovery: str) -> Motion:
    """The run with its bodies' section forces and stresses (:mod:`maneuver.section_loads`,
    :mod:`maneuver.stresses`), from the database's maps and the run's modal state.

    Parameters
    ----------
    p, m
        The plan and its system-modes motion.
    spec
        The ``[stresses]`` section (:class:`maneuver.stresses.StressSpec`).
    recovery
        The recovery :func:`maneuver.section_loads.check_sections` chose.

    Returns
    -------
    Motion
    """
    sections = body_sections(p.db, p.st, p.t, p.q, p.v, p.a, p.loads, m.eta, p.slew,
                             recovery)
    return replace(m, sections=with_stresses(sections, spec))
