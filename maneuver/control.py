"""Torque-driven joints: the ``[control]`` section and the laws that give each joint's torque.

A joint listed under ``[control.joints.<joint>]`` is driven by a torque instead of following
its script: its angle becomes a state of the coupled rigid-elastic equations
(:mod:`maneuver.driven`). Its law is one of

* ``"torque"``: an open-loop torque profile, tau(t) (N m): any load profile
  (:mod:`maneuver.profiles`: step, ramp, impulse, harmonic, table) or ``"bang-bang"``, a
  rest-to-rest +T / -T pair with linear ramps of ``smoothing`` s at each switch;
* ``"pd"`` / ``"pid"``: tracking of the joint's ``[slew]`` script, which becomes the
  reference q_r(t), q_r'(t):

      tau = kp (q_r - q) + kd (q_r' - q') + ki int (q_r - q) dt  [+ tau_ff(t)],

  with ``feedforward = true`` adding the rigid inverse-dynamics torque of the reference,
  tau_ff = RNEA(q_r, q_r', q_r'') (Pinocchio), the rigid structure following the script.

Either law may be sampled (``sample_period``, s): the torque is computed at t = n T from the
sensors then and held until the next sample (a zero-order hold, as flight software at 10-100
Hz does), and limited (``limit``, N m: |tau| <= limit, a motor's or a reaction wheel's torque
saturation). The commanded torque is the law's, the applied one the limited one.

* ``"controller"``: the torque of a linear state-space controller (``[control] controller``,
  a ``.npz`` or ``.mat`` file as ``modal-db export`` writes a plant; a python-control object
  through the API), fed the measurements less their references (:mod:`maneuver.controller`),
  discrete ones at their own sample period.

A Python law ``law(t, sensors) -> torques`` can be given through the API
(:func:`maneuver.driven.integrate_driven`), ``sensors`` a :class:`Sensors`: the joints, and
the named points and bodies it names (:attr:`Control.sensors`, :mod:`maneuver.sensing`). A
PD law may measure a point instead of its joint: ``measure = "point:<name>"``, the point's
angle about the joint axis seen from the joint, and ``measure_rate`` (the same, ``"joint"``,
or ``"gyro:<name>"``) for its rate term.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from modal_db.fields import Reader

from .base_control import BaseLaw, parse_base_law
from .controller import Controller, advance, measurements, read_controller
from .controller import torques as controller_torques
from .profiles import Profile, Table, parse_profile

LAWS = ("torque", "pd", "pid", "controller")


@dataclass(frozen=True)
class Sensors:
    """What a law sees at time t, over the driven joints (scenario order of
    :attr:`Control.joints`): angles q (nd,) rad, rates v (nd,) rad/s, the reference angles
    and rates q_ref, v_ref (nd,) (the joints' scripts; the initial angle and 0 where a joint
    has none), and the integral of the tracking error, int (q_ref - q) dt (nd,) rad s;
    eta, deta (k,) the tracked modes' coordinates and rates (the reduced model's state);
    controller_state (n,) the state of the ``"controller"`` law's model (None: none)."""

    q: np.ndarray
    v: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    error_integral: np.ndarray
    eta: np.ndarray | None = None
    deta: np.ndarray | None = None
    controller_state: np.ndarray | None = None

    #: (nd,) rad and rad/s: what each law measures, its joint's angle and rate, or with
    #: ``measure = "point:<name>"`` those plus the point's angle about the joint axis seen
    #: from the joint (:func:`maneuver.sensing.seen_from`); None: the joints'.
    measured: np.ndarray | None = None
    measured_rate: np.ndarray | None = None
    #: point -> :class:`maneuver.sensing.PointReading` (world frame: position m, velocity
    #: m/s, acceleration m/s^2, elastic rotation rad, gyro rad/s) of the points the laws
    #: read (:attr:`Control.sensors`, the PD laws' ``measure``); the accelerations only at
    #: a sampled law's samples (before its new torque: a continuous law would need the
    #: torque it is computing), else None.
    points: Mapping | None = None
    #: body -> (3,) rad/s, a gyro on the body: its frame's angular velocity, world axes.
    bodies: Mapping | None = None


@dataclass(frozen=True)
class JointLaw:
    """One torque-driven joint's law (module docstring). Gains in N m / rad, N m s / rad and
    N m / (rad s); ``torque`` the open-loop profile (law ``"torque"``); ``limit`` N m or
    None; ``sample_period`` s or None (continuous); ``rotor_inertia`` kg m^2, the motor's
    rotor inertia reflected through its gear (n^2 J_rotor), added to the joint's own."""

    joint: str
    law: str
    kp: float = 0.0
    kd: float = 0.0
    ki: float = 0.0
    feedforward: bool = False
    torque: Profile | None = None
    limit: float | None = None
    sample_period: float | None = None
    rotor_inertia: float = 0.0
    #: the named point whose angle seen from the joint a PD law measures instead of the
    #: joint's (``measure = "point:<name>"``), and the one whose rate (``measure_rate``,
    #: in a scenario the same as ``measure`` unless given; ``"gyro:<name>"``: that point's
    #: gyro about the joint axis); None: the joint's
    measure: str | None = None
    measure_rate: str | None = None
    #: N m/s or None: the applied torque's change from one sample to the next is at most
    #: rate_limit x sample_period (sampled laws: an actuator's slew rate)
    rate_limit: float | None = None


@dataclass(frozen=True)
class Control:
    """The ``[control]`` section: the driven joints (scenario order) and their laws, or a
    Python ``law`` (API only) for all of them at once, ``law(t, Sensors) -> (nd,)`` N m;
    ``integrator``: ``"adaptive"`` (DOP853 or Radau at 1e-9) or ``"stepped"`` (the modes'
    exact update at the output samples, the joints implicit, second order: faster, ~1e-4
    of the motion; :mod:`maneuver.driven_step`)."""

    joints: tuple[str, ...]
    laws: tuple[JointLaw, ...]
    law: Callable | None = None
    integrator: str = "adaptive"  # or "stepped" (maneuver.driven_step)
    controller: Controller | None = None  # the "controller" law's model
    #: the named points and bodies a Python law reads (:attr:`Sensors.points`, ``bodies``)
    sensors: tuple[str, ...] = ()
    #: a free base's attitude law (``[control.base]``, :mod:`maneuver.base_control`)
    base: BaseLaw | None = None

    def __post_init__(self):
        # The joints a discrete controller drives hold their torques between its samples:
        # their sample period is its dt, however the laws were built (file or API).
        c = self.controller
        if c is not None and c.discrete:
            object.__setattr__(self, "laws", tuple(
                replace(w, sample_period=c.dt) if w.law == "controller" else w
                for w in self.laws))

    @property
    def continuous_states(self) -> int:
        """The states a continuous controller adds to the integrator's (0: none)."""
        c = self.controller
        return c.states if c is not None and not c.discrete else 0

    @property
    def sample_period(self) -> float | None:
        """The shortest sample period of the sampled laws, s (None: all continuous). Every
        sampled law holds its torque between its own samples; the integration stops at
        the samples of each."""
        periods = [w.sample_period for w in self.laws if w.sample_period]
        return min(periods) if periods else None

    @property
    def feedforward(self) -> bool:
        return any(w.feedforward for w in self.laws)


def bang_bang(magnitude: float, duration: float, start: float = 0.0,
              smoothing: float = 0.0) -> Table:
    """A rest-to-rest bang-bang torque: +magnitude over the first half of ``duration`` from
    ``start``, -magnitude over the second, each switch (start, middle, end) a linear ramp
    of ``smoothing`` s centred on it (start >= smoothing / 2). The profile is odd about the
    middle, so its net impulse is zero; each half's is magnitude (duration / 2 -
    smoothing / 4). Without smoothing the ramps are 1e-9 of the duration wide: a table
    needs increasing times."""
    s = max(smoothing, 1e-9 * duration)
    h = 0.5 * duration
    t = [start - 0.5 * s, start + 0.5 * s, start + h - 0.5 * s, start + h + 0.5 * s,
         start + duration - 0.5 * s, start + duration + 0.5 * s]
    v = [0.0, magnitude, magnitude, -magnitude, -magnitude, 0.0]
    return Table(tuple(t), tuple(v))


def parse_control(rd: Reader, t, scen, slew) -> Control | None:
    """Validate ``[control]`` (None: no joint is torque-driven). Every field error names the
    file and the field (:class:`~modal_db.errors.ScenarioError`).

    Parameters
    ----------
    rd
        The scenario file's reader.
    t
        The ``[control]`` table as read, or None.
    scen
        The scenario's structure, validated (its joints and base).
    slew
        Its ``[slew]`` (:func:`maneuver.slew.parse_slew`), or None: a joint's script is the
        reference of a feedback law and is refused for an open-loop torque.
    """
    if t is None:
        return None
    if not isinstance(t, Mapping):
        raise rd.fail("control", "a [control] table with [control.joints.<joint>] tables", t)
    rd.known(t, "control", ("joints", "integrator", "controller", "base"))
    integrator = rd.string(t, "integrator", "control", default="adaptive",
                           choices=("adaptive", "stepped"))
    base = parse_base_law(rd, t, scen, _torque_profile)
    joints_t = rd.table(t, "joints", "control", required=base is None)
    if not joints_t and base is None:
        raise rd.fail("control.joints", "at least one [control.joints.<joint>] table", {})
    names = [j.name for j in scen.movable]
    if scen.base != "clamped" and integrator == "stepped":
        raise rd.fail("control.integrator", "\"adaptive\" on a free base (the stepped rule "
                      "takes the joints alone)", integrator)
    scripted = {s.joint: bool(s.segments) for s in (slew.scripts if slew else ())}
    laws = []
    for name in names:  # scenario order
        if name not in joints_t:
            continue
        laws.append(_joint_law(rd, joints_t[name], name, scripted, scen))
    for name in joints_t:
        if name not in names:
            raise rd.fail(f"control.joints.{name}", "the name of a revolute joint: "
                          + ", ".join(names), name)
    if scen.base != "clamped":
        _free_base_laws(rd, laws)
    controlled = tuple(w.joint for w in laws if w.law == "controller")
    controller = None
    if "controller" in t or controlled:
        if not controlled:
            raise rd.fail("control.controller", "a joint whose law is \"controller\" "
                          "([control.joints.<joint>] law = \"controller\")", t["controller"])
        if "controller" not in t:
            raise rd.fail("control.controller", f"the controller's file (.npz or .mat) for "
                          f"{', '.join(controlled)} (law = \"controller\"); the field is "
                          "missing")
        path = rd.local_file(t, "controller", "control", Path(scen.path).parent)
        controller = read_controller(path, "control.controller", scen.path,
                                     tuple(w.joint for w in laws), controlled, None)
    for w in laws:
        if w.rate_limit is not None and w.law == "controller" and not controller.discrete:
            raise rd.fail(f"control.joints.{w.joint}.rate_limit", "a discrete controller "
                          "(dt > 0 in its file: the rate limit bounds the change of its "
                          "torque from one sample to the next)", w.rate_limit)
    if controller is not None and not controller.discrete and controller.states \
            and integrator == "stepped":
        raise rd.fail("control.integrator", "\"adaptive\" with a continuous controller that "
                      "has states (or a discrete controller: dt > 0 in its file)", integrator)
    return Control(tuple(w.joint for w in laws), tuple(laws), integrator=integrator,
                   controller=controller, base=base)


def _free_base_laws(rd: Reader, laws: list) -> None:
    """What a joint law may not do on a free base yet (:mod:`maneuver.driven_free`):
    measure a point, run a state-space controller or limit its torque's rate."""
    for w in laws:
        p = f"control.joints.{w.joint}"
        if w.law == "controller":
            raise rd.fail(f"{p}.law", "\"torque\", \"pd\" or \"pid\" on a free base (a "
                          "state-space controller drives joints of a clamped base)", w.law)
        if w.measure is not None or w.measure_rate is not None:
            raise rd.fail(f"{p}.measure", "\"joint\" on a free base (the points' sensors "
                          "are those of a clamped base)", w.measure or w.measure_rate)
        if w.rate_limit is not None:
            raise rd.fail(f"{p}.rate_limit", "no rate limit on a free base (not "
                          "implemented there yet)", w.rate_limit)


def _joint_law(rd: Reader, jt, name: str, scripted: Mapping, scen) -> JointLaw:
    """One ``[control.joints.<name>]`` table's law (module docstring)."""
    p = f"control.joints.{name}"
    if not isinstance(jt, Mapping):
        raise rd.fail(p, "a table with law = \"torque\", \"pd\", \"pid\" or \"controller\"",
                      jt)
    law = rd.string(jt, "law", p, choices=LAWS)
    common = ("law", "limit", "rate_limit", "sample_period", "rotor_inertia")
    allowed = {"torque": common + ("torque",),
               "pd": common + ("kp", "kd", "feedforward", "measure", "measure_rate"),
               "pid": common + ("kp", "kd", "ki", "feedforward", "measure", "measure_rate"),
               "controller": ("law", "limit", "rate_limit", "rotor_inertia",
                              "feedforward")}[law]
    rd.known(jt, p, allowed)
    limit = rd.number(jt, "limit", p, default=None, positive=True, unit="N m")
    rate = rd.number(jt, "rate_limit", p, default=None, positive=True, unit="N m/s")
    period = rd.number(jt, "sample_period", p, default=None, positive=True, unit="s")
    if rate is not None and period is None and law != "controller":
        raise rd.fail(f"{p}.rate_limit", "a sample_period too (the rate limit bounds the "
                      "change of a sampled law's torque from one sample to the next)", rate)
    rotor = rd.number(jt, "rotor_inertia", p, default=0.0, nonnegative=True, unit="kg m^2")
    if law == "torque":
        if scripted.get(name):
            raise rd.fail(f"slew.joints.{name}", f"no script for a joint driven by an "
                          f"open-loop torque ({p} law = \"torque\"; a script is the "
                          f"reference of law = \"pd\" or \"pid\")", "a script")
        pt = rd.table(jt, "torque", p, required=True)
        return JointLaw(name, law, torque=_torque_profile(rd, pt, f"{p}.torque"), limit=limit,
                        sample_period=period, rotor_inertia=rotor, rate_limit=rate)
    if law == "controller":  # its sample period is the controller's
        return JointLaw(name, law, feedforward=rd.boolean(jt, "feedforward", p, default=False),
                        limit=limit, rotor_inertia=rotor, rate_limit=rate)
    return replace(_feedback(rd, jt, p, name, law, scen), limit=limit, sample_period=period,
                   rotor_inertia=rotor, rate_limit=rate)


def _feedback(rd: Reader, jt: Mapping, p: str, name: str, law: str, scen) -> JointLaw:
    """A ``"pd"`` or ``"pid"`` law's gains, feed-forward and what it measures."""
    kp = rd.number(jt, "kp", p, positive=True, unit="N m/rad")
    kd = rd.number(jt, "kd", p, default=0.0, nonnegative=True, unit="N m s/rad")
    ki = rd.number(jt, "ki", p, default=0.0, nonnegative=True, unit="N m/(rad s)") \
        if law == "pid" else 0.0
    ff = rd.boolean(jt, "feedforward", p, default=False)
    return JointLaw(name, law, kp, kd, ki, ff, measure=_measure(rd, jt, p, law, scen),
                    measure_rate=_measure(rd, jt, p, law, scen, "measure_rate"))


def _measure(rd: Reader, jt: Mapping, p: str, law: str, scen, key: str = "measure"
             ) -> str | None:
    """A PD law's ``measure`` (or ``measure_rate``, by default the same): ``"joint"`` (the
    default) or ``"point:<name>"``, a named point of the scenario (None: the joint; else
    the point's name); ``measure_rate`` also ``"gyro:<name>"`` (kept so)."""
    choices = ["joint"] + [f"point:{pt.name}" for pt in scen.points]
    if key == "measure_rate":
        choices += [f"gyro:{pt.name}" for pt in scen.points]
    if key not in jt:
        return _measure(rd, jt, p, law, scen) if key != "measure" else None
    if law != "pd":
        raise rd.fail(f"{p}.{key}", "law = \"pd\" (the error integral of a PID is the "
                      "joint's)", law)
    m = rd.string(jt, key, p, choices=tuple(choices))
    return None if m == "joint" else m if m.startswith("gyro:") else m.split(":", 1)[1]


def _torque_profile(rd: Reader, t: Mapping, p: str) -> Profile:
    """An open-loop torque: a load profile (:func:`maneuver.profiles.parse_profile`) or
    ``type = "bang-bang"`` (:func:`bang_bang`)."""
    if t.get("type") != "bang-bang":
        return parse_profile(rd, t, p)
    rd.known(t, p, ("type", "magnitude", "duration", "start", "smoothing"))
    duration = rd.number(t, "duration", p, positive=True, unit="s")
    smoothing = rd.number(t, "smoothing", p, default=0.0, nonnegative=True, unit="s")
    if smoothing >= 0.5 * duration:
        raise rd.fail(f"{p}.smoothing", f"a ramp shorter than half the duration "
                      f"({0.5 * duration:g} s)", smoothing)
    start = rd.number(t, "start", p, default=0.5 * smoothing, nonnegative=True, unit="s")
    if start < 0.5 * smoothing:
        raise rd.fail(f"{p}.start", f"at least half the smoothing ({0.5 * smoothing:g} s): "
                      "the first ramp is centred on the start", start)
    return bang_bang(rd.number(t, "magnitude", p, unit="N m"), duration, start, smoothing)


def law_torques(control: Control, t: float, s: Sensors, feedforward: np.ndarray | None,
                left: bool = False) -> np.ndarray:
    """The commanded torques of every driven joint at time t (nd,), N m, before limits:
    the laws of the module docstring, or ``control.law(t, s)``. ``feedforward`` (nd,): the
    rigid inverse-dynamics torque of the reference at t (laws with feedforward = true);
    ``left``: an open-loop profile's left limit at t (where it jumps)."""
    if control.law is not None:
        out = np.asarray(control.law(t, s), dtype=float).reshape(-1)
        if out.shape != (len(control.joints),) or not np.all(np.isfinite(out)):
            raise ValueError(f"the control law returned {out!r} at t = {t:g} s: expected "
                             f"{len(control.joints)} finite torques (N m)")
        return out
    tau = np.zeros(len(control.laws))
    c = control.controller
    if c is not None:
        x = s.controller_state if s.controller_state is not None else np.zeros(c.states)
        tau = controller_torques(c, x, measurements(c, s.q, s.v, s.q_ref, s.v_ref, s.eta,
                                                    s.deta), len(control.laws))
    for i, w in enumerate(control.laws):
        if w.law == "controller":
            if w.feedforward and feedforward is not None:
                tau[i] += feedforward[i]
            continue
        if w.law == "torque":
            tau[i] = float(w.torque.value(np.array([t]), left=left)[0])
            continue
        qm = s.q if s.measured is None else s.measured
        vm = s.v if s.measured_rate is None else s.measured_rate
        tau[i] = (w.kp * (s.q_ref[i] - qm[i]) + w.kd * (s.v_ref[i] - vm[i])
                  + w.ki * s.error_integral[i])
        if w.feedforward and feedforward is not None:
            tau[i] += feedforward[i]
    return tau


def controller_rate(control: Control, s: Sensors) -> np.ndarray:
    """The controller's A x_c + B u at the sensors s (n,): a continuous model's state rate,
    a discrete one's next state (:func:`maneuver.controller.advance`)."""
    c = control.controller
    x = s.controller_state if s.controller_state is not None else np.zeros(c.states)
    return advance(c, x, measurements(c, s.q, s.v, s.q_ref, s.v_ref, s.eta, s.deta))


def feedforward_torques(structure, control: Control, driven: np.ndarray, q: np.ndarray,
                        v: np.ndarray, a: np.ndarray) -> np.ndarray | None:
    """The rigid inverse-dynamics torque of a reference q, q', q'' (nq,) at the driven
    joints (columns ``driven`` of q), RNEA of the rigid tree (:func:`maneuver.rigid.
    rigid_torques`) plus each rotor's J_r q_r''; None where no law asks for it. The one
    feed-forward of the system-modes integrator and of the Exudyn engine."""
    if not control.feedforward:
        return None
    from .rigid import rigid_torques

    rotor = np.array([w.rotor_inertia for w in control.laws])
    return rigid_torques(structure, q, v, a)[driven] + rotor * a[driven]


def limited(control: Control, tau: np.ndarray) -> np.ndarray:
    """The applied torques: each law's commanded torque clipped to +-limit (N m)."""
    lim = np.array([w.limit if w.limit is not None else math.inf for w in control.laws])
    return np.clip(tau, -lim, lim) if len(lim) else tau


def rate_limited(control: Control, applied: np.ndarray, previous: np.ndarray,
                 due: np.ndarray) -> np.ndarray:
    """The sampled laws due now (``due`` (nd,) bool) moved from their ``previous`` applied
    torque towards ``applied`` by at most rate_limit x sample_period each (N m; a law
    without a rate limit takes ``applied``); the others keep ``previous``."""
    out = np.where(due, applied, previous)
    for i, w in enumerate(control.laws):
        if due[i] and w.rate_limit is not None:
            step = w.rate_limit * w.sample_period
            out[i] = previous[i] + np.clip(applied[i] - previous[i], -step, step)
    return out


def breakpoints(control: Control) -> tuple[float, ...]:
    """Where an open-loop torque profile jumps or kinks, s: integration boundaries."""
    return tuple(sorted({b for w in control.laws if w.torque is not None
                         for b in w.torque.breakpoints}))
