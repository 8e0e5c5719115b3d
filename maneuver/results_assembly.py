"""A method's motion on its plan, assembled into :class:`~maneuver.results.SlewResults`.

What it holds: the rigid torques and total point positions added to a method's
:class:`~maneuver.plan.Motion`, the joint reactions, the torque-driven joints' outputs
(docs/results-format.md) and the viewer frames of the deforming structure. It computes
outputs only; writing them is :mod:`maneuver.results`'.
"""

from __future__ import annotations

import numpy as np

from modal_db.errors import DatabaseError
from modal_db.kinematics import frame_positions
from modal_db.scenario import Scenario

from .joint_reactions import elastic_on_run, joint_reactions
from .plan import Motion, Plan
from .results import SlewResults
from .rigid import rigid_torques_many
from .viewer.colours import with_load_colours


def assemble_results(p: Plan, m: Motion) -> SlewResults:
    """A method's motion on its plan, with the rigid torques, total positions, joint
    reactions and torque-driven outputs added, in the results layout.

    Parameters
    ----------
    p
        The plan (its attrs are the results' attributes).
    m
        The method's motion on it.

    Returns
    -------
    SlewResults
    """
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


def _control_outputs(p: Plan) -> dict:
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


def _reactions(p: Plan, m: Motion, tau_el: np.ndarray):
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


def viewer_frames(scen: Scenario, st, t, q, u_rows, keep, method, fps, scale):
    """The viewer's frames of the deforming structure
    (:func:`maneuver.viewer.frames.frames_from_motion`).

    Parameters
    ----------
    scen, st
        The scenario (its name titles the frames) and its structure.
    t, q
        (nt,) s and (nt, nq) rad: the grid and the joint motion.
    u_rows
        (len(keep), n_full_dofs): the elastic field at the kept samples (m, rad).
    keep
        Indices of ``t`` sampled by the frames.
    method
        The method's name, in the title.
    fps, scale
        The frames' rate (frames/s) and deformation scale (None: chosen).
    """
    from .viewer.frames import frames_from_motion

    u = np.zeros((len(t), st.n_full_dofs))
    u[keep] = u_rows
    return frames_from_motion(st, t, q, u, fps=fps, scale=scale,
                              title=f"{scen.name} ({method})")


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
