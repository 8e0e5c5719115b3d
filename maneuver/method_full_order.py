"""``--method direct`` and ``--method floating-frame``: the full-order references of a plan.

What it holds: the adapter from a :class:`~maneuver.plan.Plan` to
:func:`maneuver.fullorder.integrate_full_order` (and, for torque-driven joints,
:func:`maneuver.fullorder_driven.integrate_full_order_driven`), its section loads and
stresses, and the viewer frames; the physics is in those modules.
"""

from __future__ import annotations

import numpy as np

from modal_db.errors import ScenarioError

from .plan import Motion, Plan
from .results_assembly import viewer_frames
from .section_loads import bodies_of
from .stresses import with_stresses


def full_order_motion(p: Plan, fps, scale, live, stresses=None, control=None) -> Motion:
    """The plan run by the full-order references, direct or floating-frame (``p.method``;
    :func:`maneuver.fullorder.integrate_full_order`).

    Parameters
    ----------
    p
        The plan; with torque-driven joints its grid and joint motion become the run's.
    fps, scale
        The viewer frames' rate (frames/s) and deformation scale (None: chosen); the
        frames sample ``p.keep``.
    live
        A :class:`~maneuver.viewer.live.LiveViewer` streamed while integrating, or None.
    stresses
        The ``[stresses]`` section (:class:`maneuver.stresses.StressSpec`): every
        element's section forces from the whole field, and the stresses; or None.
    control
        Torque-driven joints (:mod:`maneuver.fullorder_driven`), or None.

    Returns
    -------
    Motion
    """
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
    frames = viewer_frames(p.scen, p.st, p.t, p.q, run.u_record, p.keep, p.method, fps, scale) \
        if len(p.keep) else None
    sections = None if run.sections is None else with_stresses(
        bodies_of(p.st, run.sections, p.method), stresses)
    return Motion(run.elastic, run.elastic_torque, np.zeros((len(p.t), 0)),
                  {"energy": run.energy}, np.zeros((0, 5)), [], frames, sections=sections)


def _full_order_driven(p: Plan, control, fps, points, on_record):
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
