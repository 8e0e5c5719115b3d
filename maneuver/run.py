"""``maneuver run``: a scenario's slew by one method, from scenario to results file.

Choices written down:

* External loads act during a slew only if ``[slew] loads`` names them (the paper scenarios
  define loads for the transient study; a slew does not apply them unless asked).
* The time step: every slew and load breakpoint on the grid; at least 200 steps per move; the
  joint angle changes by at most a tenth of the database's grid step per step (so the
  switching and interpolation see every cell); 10 steps per shortest load feature. The
  full-order references also put 20 steps in the period of the highest mode the database
  retains, because Newmark, unlike the exact modal update, needs them.
* Without ``--db``, the database is ``<scenario>.db.h5`` next to the scenario
  (:func:`modal_db.build.default_output`): reused when it was built for this structure and
  complete, completed when it is partial, and refused (with a message) when it belongs to
  another structure, rather than overwritten: it may have cost hours.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from modal_db.errors import DatabaseError, ScenarioError
from modal_db.fields import Reader
from modal_db.kinematics import frame_positions
from modal_db.loads import parse_loads
from modal_db.scenario import Scenario
from modal_db.structure import build_structure

from .profiles import parse_profile
from .results import SlewResults
from .rigid import rigid_torques_many
from .slew import Slew, parse_slew

METHODS = ("system-modes", "direct", "floating-frame", "exudyn")


def slew_loads(scen: Scenario, slew: Slew):
    """The loads named in ``[slew] loads``, with their profiles."""
    rd = Reader(scen.path)
    names = slew.loads
    specs = {ld.name: ld for ld in parse_loads(scen)}
    out = []
    for n in names:
        if n not in specs:
            raise rd.fail("slew.loads", "names of [loads.<name>] tables: " + ", ".join(specs), n)
        out.append((specs[n], parse_profile(rd, specs[n].profile, f"loads.{n}.profile")))
    return out


def time_grid(slew: Slew, load_breaks: list[float], grid_step: float | None,
              f_max: float | None) -> np.ndarray:
    """Time samples (s) following the rules in the module docstring."""
    moves = [seg.T for s in slew.scripts for seg in s.segments if seg.law is not None]
    dt = slew.duration / 200.0
    if moves:
        dt = min(dt, min(moves) / 200.0)
    rate = float(np.max(slew.max_rate())) if slew.scripts else 0.0
    if grid_step and rate > 0:
        dt = min(dt, grid_step / (10.0 * rate))
    bps = sorted({b for b in list(slew.breakpoints) + list(load_breaks)
                  if 0.0 < b < slew.duration})
    gaps = [b - a for a, b in zip([0.0] + bps, bps + [slew.duration]) if b - a > 1e-12]
    if load_breaks:
        lb = sorted(set(load_breaks))
        lgaps = [b - a for a, b in zip(lb, lb[1:]) if b - a > 1e-12]
        if lgaps:
            dt = min(dt, min(lgaps) / 10.0)
    if f_max:
        dt = min(dt, 1.0 / (20.0 * f_max))
    # Piecewise uniform between breakpoints, so every breakpoint is a sample.
    t = [0.0]
    start = 0.0
    for g in gaps:
        n = max(1, math.ceil(g / dt - 1e-9))
        t.extend(start + g * np.arange(1, n + 1) / n)
        start += g
    return np.array(t)


def _structure_hash(st) -> str:
    from modal_db.store import structure_hash
    return structure_hash(st)


def _scenario_hash(scen: Scenario, st_hash: str) -> str:
    h = hashlib.sha256(st_hash.encode())
    h.update(repr(sorted(scen.extra.get("slew", {}).items())).encode())
    h.update(repr(sorted(scen.extra.get("loads", {}).items())).encode())
    return h.hexdigest()


def resolve_database(scen: Scenario, db_path: str | None, log,
                     st_hash: str | None = None) -> tuple[object, str]:
    """Open ``db_path``, or reuse / complete / build the cached database. Returns the opened
    database and a sentence saying which. ``st_hash``: the structure hash, if known."""
    from modal_db.build import build_database, default_output
    from modal_db.database import open_database
    if db_path:
        return open_database(db_path, scen, st_hash), f"database {db_path} (given)"
    path = default_output(scen.path)
    if path.exists():
        try:
            return open_database(path, scen, st_hash), f"reused cached database {path}"
        except DatabaseError as exc:
            if "points done" not in str(exc):
                raise DatabaseError(path, "a cached database of this structure (delete it, or "
                                    "pass --db)", str(exc).split(": ", 1)[-1]) from None
            log(f"completing the cached database {path} ...")
            build_database(scen.path, path, progress=True)
            return open_database(path, scen), f"completed cached database {path}"
    log(f"building the modal database {path} ...")
    build_database(scen.path, path, progress=True)
    return open_database(path, scen), f"built database {path}"


def check_within_grid(scen: Scenario, db, t: np.ndarray, q: np.ndarray) -> None:
    """Stop before integrating if the slew leaves the database grid (joint, time, limit)."""
    for c, name, axis in zip(db.joint_index, db.joints, db.axes):
        lo, hi = axis.min(), axis.max()
        bad = np.flatnonzero((q[:, c] < lo - 1e-9) | (q[:, c] > hi + 1e-9))
        if len(bad):
            i = bad[0]
            raise ScenarioError(scen.path, f"slew.joints.{name}",
                                f"angles within the database grid [{math.degrees(lo):g}, "
                                f"{math.degrees(hi):g}] deg of {db.path}",
                                f"{math.degrees(q[i, c]):.4g} deg at t = {t[i]:.4g} s")
    fixed = [j for j in range(q.shape[1]) if j not in db.joint_index]
    for j in fixed:
        q0 = db.q[0, j]
        if np.abs(q[:, j] - q0).max() > 1e-9:
            name = scen.movable[j].name
            raise ScenarioError(scen.path, f"slew.joints.{name}",
                                f"no motion: the database holds {name} at "
                                f"{math.degrees(q0):g} deg", "a moving joint")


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


def run_slew(scen: Scenario, method: str = "system-modes", db_path: str | None = None,
             log=None, fps: float | None = 30.0, scale: float | None = None,
             live=None, engine_options: dict | None = None) -> SlewResults:
    """Simulate the scenario's slew; see the module docstring. With ``fps``, the results carry
    the viewer's frames of the deforming structure at that rate (system modes need the
    database's node shapes, ``[database] node_shapes = true``; without them, no frames).
    ``live``: a :class:`~maneuver.viewer.live.LiveViewer` to stream those frames to while
    integrating. ``engine_options``: ``split`` and ``step`` overrides of the Exudyn model
    (:func:`maneuver.exudyn_engine.choose_settings`). ``log``: where the progress lines go
    (the command layer passes a printer); None: nowhere."""
    from modal_db import __version__
    from modal_db.assembly import assemble
    from modal_db.modes import system_modes

    if log is None:
        def log(msg: str) -> None:
            pass

    from .viewer.frames import decimate

    slew = parse_slew(scen)
    loads = slew_loads(scen, slew)
    st = build_structure(scen)
    rd = Reader(scen.path)
    zeta = slew.damping_ratio
    points = tuple(p.name for p in scen.points)
    st_hash = _structure_hash(st)
    attrs = {"scenario": str(scen.path), "scenario_hash": _scenario_hash(scen, st_hash),
             "structure_hash": st_hash, "method": method,
             "software_version": __version__, "units": "SI; angles in rad"}
    load_breaks = [b for _, prof in loads for b in prof.breakpoints]
    db = None
    if method == "system-modes":
        db, how = resolve_database(scen, db_path, log, st_hash)
        log(how)
        attrs["database"] = str(db.path)
        attrs["database_hash"] = db.structure_hash
        steps = [float(np.min(np.abs(np.diff(a)))) for a in db.axes if len(a) > 1]
        t = time_grid(slew, load_breaks, min(steps) if steps else None, None)
    else:
        if zeta:
            raise rd.fail("slew.damping_ratio", f"0 for --method {method} (modal damping is "
                          "a system-modes option)", zeta)
        if method == "exudyn":
            from .exudyn_engine import check_representable, exudyn_version
            attrs["engine"] = f"exudyn {exudyn_version(scen.path)}"
            check_representable(st, scen.path, loads)
        asm0 = assemble(st, scen.q0)
        f_max = system_modes(asm0, scen.mode_count).frequencies_hz.max()
        t = time_grid(slew, load_breaks, None, f_max)
        attrs["database_hash"] = ""
    engine = None
    if method == "exudyn":
        from .exudyn_engine import choose_settings
        engine = choose_settings(st, float(np.min(np.diff(t))), **(engine_options or {}))
        n = max(1, math.ceil(slew.duration / engine.step - 1e-9))
        t = np.linspace(0.0, slew.duration, n + 1)
        log(f"exudyn {attrs['engine'].split()[-1]}: {engine.describe(st)}, {n} steps")
        attrs["engine_settings"] = engine.describe(st)
    q, v, a = slew(t)
    if db is not None:
        check_within_grid(scen, db, t, q)
    bm, base_of, base_acc = None, (lambda i: None), None
    if scen.base == "free":
        from .base import free_base_motion
        from .rigid import base_acceleration
        bm = free_base_motion(st, t, q, v, a)

        def base_of(i):
            return (bm.q[i], bm.v[i], bm.a[i])
        base_acc = np.array([base_acceleration(st, q[i], base_of(i)) for i in range(len(t))])
    keep = decimate(t, fps) if fps else np.zeros(0, dtype=int)

    if method == "system-modes":
        from .quasistatic import integrate_system_modes
        names = db.load_names
        values = np.zeros((len(t), len(names)))
        for spec, prof in loads:
            values[:, names.index(spec.name)] = prof.value(t)
        transfer = slew.transfer
        stream = None
        if live is not None and live.active and len(keep):
            from modal_db.database import interpolate_node_shapes, node_shapes
            try:
                live_shapes = node_shapes(db)
            except DatabaseError:
                live_shapes = None
            keep_set = set(int(k) for k in keep)

            def stream(i, eta_i):
                if i in keep_set and live_shapes is not None:
                    u_i = (interpolate_node_shapes(db, live_shapes, q[i]) @ eta_i).reshape(-1)
                    live.show(q[i], u_i, float(t[i]))
        run = integrate_system_modes(db, t, q, v, a, values, zeta, points, transfer=transfer,
                                     on_step=stream, base_acc=base_acc)
        elastic, tau_el, eta = run.elastic, run.elastic_torque, run.eta
        monitor = run.monitor
        switches = np.array(run.switches, float).reshape(-1, 5)
        warnings = run.warnings
        frames = None
        if len(keep):
            from modal_db.database import interpolate_node_shapes, node_shapes
            try:
                shapes = node_shapes(db)
            except DatabaseError:
                log(f"no animation: {db.path} keeps no node shapes ([database] node_shapes)")
            else:
                rows = np.array([(interpolate_node_shapes(db, shapes, q[k]) @ eta[k]).reshape(-1)
                                 for k in keep])
                frames = _frames(scen, st, t, q, rows, keep, method, fps, scale)
    elif method == "exudyn":
        from .exudyn_engine import engine_motion, simulate
        free = scen.base == "free"
        run = simulate(st, slew, scen.q0, loads, engine, slew.duration,
                       node_steps=None if free else keep, source=scen.path)
        if len(run.t) != len(t) or np.abs(run.t - t).max() > 1e-9 * slew.duration:
            # Exudyn shortened steps where Newton struggled: its own samples are the record,
            # and everything sampled on the planned grid follows them.
            t = run.t
            q, v, a = slew(t)
            if bm is not None:
                from .base import free_base_motion
                bm = free_base_motion(st, t, q, v, a)
        motion = engine_motion(st, run, q, keep)
        attrs["engine_wall_s"] = run.wall
        elastic, eta = motion.elastic, np.zeros((len(t), 0))
        tau_el = None  # the engine gives the whole torque, below
        monitor = {}
        switches = np.zeros((0, 5))
        warnings = []
        frames = _frames(scen, st, t, q, motion.u_record, keep, method, fps, scale) \
            if len(keep) else None
    else:
        from .fullorder import integrate_full_order
        on_record = None
        if live is not None and live.active:
            def on_record(i, u_i):
                live.show(q[i], u_i, float(t[i]))
        run = integrate_full_order(st, t, q, v, a, [(s, p.value(t)) for s, p in loads],
                                   method, points, record=keep, on_record=on_record,
                                   base=bm)
        elastic, tau_el, eta = run.elastic, run.elastic_torque, np.zeros((len(t), 0))
        monitor = {"energy": run.energy}
        switches = np.zeros((0, 5))
        warnings = []
        frames = _frames(scen, st, t, q, run.u_record, keep, method, fps, scale) \
            if len(keep) else None
    tau_rigid = rigid_torques_many(st, q, v, a, None if bm is None else (bm.q, bm.v, bm.a)) \
        if q.shape[1] else np.zeros((len(t), 0))
    if method == "exudyn":
        tau_el = run.torque - tau_rigid
    total = {}
    for p in points:
        if method == "exudyn":
            total[p] = motion.total[p]
            continue
        fid = st.tree.point_frames[p]
        if bm is None:
            rigid_pos = frame_positions(st.tree, q, [fid])[:, 0]
            total[p] = rigid_pos + elastic[p]
        else:  # world position; the elastic field is carried by the moving base frame
            total[p] = np.array([_world_point(st, q[i], bm.q[i], fid, elastic[p][i])
                                 for i in range(len(t))])
    if method == "exudyn" and bm is not None:
        monitor["base_pose"] = motion.base_pose
    elif bm is not None:
        monitor["base_pose"] = bm.q
    attrs["warnings"] = "\n".join(warnings)
    return SlewResults(t=t, joints=tuple(j.name for j in scen.movable), q=q, qd=v, qdd=a,
                       eta=eta, elastic=elastic, total=total, torque=tau_rigid + tau_el,
                       torque_rigid=tau_rigid, monitor=monitor, switches=switches,
                       attrs=attrs, frames=frames)


def _frames(scen: Scenario, st, t, q, u_rows, keep, method, fps, scale):
    from .viewer.frames import frames_from_motion

    u = np.zeros((len(t), st.n_full_dofs))
    u[keep] = u_rows
    return frames_from_motion(st, t, q, u, fps=fps, scale=scale,
                              title=f"{scen.name} ({method})")


def engine_options(scen: Scenario, args) -> dict:
    """``--exudyn-split`` / ``--exudyn-step``, checked; only with ``--method exudyn``."""
    out = {}
    for opt, key, ok, what in (("--exudyn-split", "split", lambda x: 1 <= x <= 64,
                                "an integer in [1, 64]"),
                               ("--exudyn-step", "step", lambda x: 1e-6 <= x <= 1.0,
                                "a step in [1e-6, 1] s")):
        value = getattr(args, opt[2:].replace("-", "_"), None)
        if value is None:
            continue
        if args.method != "exudyn":
            raise ScenarioError(scen.path, opt, "--method exudyn with this option",
                                args.method)
        if not (math.isfinite(value) and ok(value)):
            raise ScenarioError(scen.path, opt, what, value)
        out[key] = value
    return out



