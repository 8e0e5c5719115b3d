"""``--method exudyn``: a plan run in the independent engine.

What it holds: the adapter from a :class:`~maneuver.plan.Plan` to
:func:`maneuver.exudyn_engine.simulate` (the engine's step shortened for sampled laws, its
own samples taken as the record where it shortened steps, its joint reactions in the joint
frames); the engine model itself is in :mod:`maneuver.exudyn_engine`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from modal_db.kinematics import frame_placements

from .joint_reactions import JointReactions
from .plan import Motion, Plan
from .results_assembly import viewer_frames
from .section_loads import bodies_of
from .stresses import with_stresses


def exudyn_motion(p: Plan, fps, scale, control=None, log=None, stresses=None) -> Motion:
    """The plan run in the independent engine, Exudyn (:func:`maneuver.exudyn_engine.simulate`).

    Parameters
    ----------
    p
        The plan, with the engine's settings (``p.engine``); moved to the engine's own
        samples if it shortened steps, and its driven joints' motion the engine's.
    fps, scale
        The viewer frames' rate (frames/s) and deformation scale (None: chosen); the
        frames sample ``p.keep``.
    control
        Torque-driven joints (:class:`maneuver.control.Control`), whose law runs on the
        engine's own states (:mod:`maneuver.exudyn_drive`), or None.
    log
        Called with each progress line, or None.
    stresses
        The ``[stresses]`` section: its beams' section forces from the engine
        (:mod:`maneuver.exudyn_sections`), or None.

    Returns
    -------
    Motion
        With the whole torque, total positions, the base pose and the joint reactions.
    """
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
    frames = viewer_frames(p.scen, p.st, p.t, p.q, motion.u_record, p.keep, p.method, fps, scale) \
        if len(p.keep) else None
    return Motion(motion.elastic, None, np.zeros((len(p.t), 0)), {}, np.zeros((0, 5)), [],
                  frames, torque=run.torque, total=motion.total,
                  base_pose=motion.base_pose if free else None,
                  reactions=_engine_reactions(p, run.reaction),
                  sections=None if run.sections is None else with_stresses(
                      bodies_of(p.st, run.sections, p.method), stresses))


def _engine_sampling(p: Plan, control, fps, log=None) -> None:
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


def _engine_reactions(p: Plan, world: dict):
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
