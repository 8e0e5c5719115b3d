"""Scripted slews: joint angles q(t) with analytic rates and accelerations.

A slew script gives, per revolute joint, a sequence of segments that start where the previous
one ended:

* ``move``: rest-to-rest to ``to_deg`` in ``duration`` s, with a normalised motion law
  s(tau), tau = t / T in [0, 1], s(0) = 0, s(1) = 1, s'(0) = s'(1) = 0:

  - ``cycloidal``: s = tau - sin(2 pi tau) / (2 pi) (zero acceleration at both ends);
  - ``polynomial-345``: s = 10 tau^3 - 15 tau^4 + 6 tau^5;
  - ``trapezoidal``: bang-coast-bang velocity, accelerating over ``accel_fraction`` of T;
  - ``jerk-limited``: the same with the acceleration ramped over ``jerk_fraction`` of each
    acceleration phase (an S-curve);

  q = q0 + (q1 - q0) s, q' = (q1 - q0) s' / T, q'' = (q1 - q0) s'' / T^2
  (e.g. Biagiotti & Melchiorri, Trajectory Planning for Automatic Machines and Robots, 2008,
  Ch. 2-3);
* ``hold``: stay for ``duration`` s;
* ``waypoints``: rest-to-rest moves through (t, angle) pairs with strictly increasing times;
* ``path``: one motion through the same kind of (t, angle) pairs without stopping at them:
  the interpolating quintic spline (C4, so rate and acceleration are continuous) with rest,
  q' = q'' = 0, at both ends (de Boor, A Practical Guide to Splines, 2001, Ch. XIII;
  ``scipy.interpolate.make_interp_spline``). With one pair it is the 3-4-5 polynomial; a
  midway pair on the straight line leaves it so (the spline space holds the polynomial,
  and the interpolant is unique).

* ``rate``: bring the joint's rate from where it is to ``rate_deg_s`` over ``duration`` s,
  the rate following a motion law, q' = w0 + (w1 - w0) s(tau); the joint then turns at that
  rate until the next segment or the end of the slew (a ``hold`` after it coasts at the
  rate; a ``move``, ``waypoints`` or ``path`` needs the joint at rest first). With the
  cycloidal law from rest this is Kane, Ryan & Banerjee's spin-up (J. Guidance 10(2), 1987,
  139-151): q' = W / Ts (t - Ts / (2 pi) sin(2 pi t / Ts)) for t < Ts, W after. Laws
  ``cycloidal``, ``polynomial-345`` and ``linear`` (constant acceleration), whose
  integrals S(tau) = int_0^tau s are closed forms: q = q0 + w0 t + (w1 - w0) T S(tau).

``[slew.limits.<joint>]`` may bound a joint's rate and acceleration (``rate_deg_s``,
``accel_deg_s2``); every script is checked against them and against the joint's angle
limits between its samples (a path can overshoot its waypoints).

After its last segment a joint holds. Trapezoidal and jerk-limited laws are built by exact
integration of a piecewise-linear acceleration, so all laws share one mechanism.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from modal_db.fields import MAX_MODES, Reader
from modal_db.scenario import Scenario

LAWS = ("cycloidal", "polynomial-345", "trapezoidal", "jerk-limited")

#: ``[slew] basis``: the interpolated modes as blended, or made mass-orthonormal
#: (:func:`modal_db.database.gram_correction`; measured in docs/slews-and-sweeps.md).
BASES = ("blended", "orthonormal")

#: ``[slew] model``: the paper's quasistatic modal equations, or the complete linear model
#: with the inertial coupling maps of :mod:`modal_db.inertial`.
MODELS = ("quasistatic", "complete")

#: ``[slew] interpolation``: the database's data between grid points, multilinear in the
#: cell or by the grid's cubic Hermite stencil (:func:`modal_db.database.stencil_many`).
INTERPOLATIONS = ("linear", "cubic")

#: ``[slew] kinematics``: the named points' displacement with the beams' second-order
#: kinematics (their foreshortening, :mod:`modal_db.second_order`) or linear in the modes.
KINEMATICS = ("second-order", "linear")


@dataclass(frozen=True)
class PiecewiseLinearAccel:
    """Normalised motion law whose s'' is piecewise linear through (tau_k, a_k), with jumps
    allowed (repeated tau). Integrated exactly; scaled so that s(1) = 1."""

    tau: tuple[float, ...]
    acc: tuple[float, ...]

    @property
    def breaks(self) -> tuple[float, ...]:
        """Inner tau where s'' jumps or kinks: samples of the time grid."""
        return tuple(sorted({t for t in self.tau if 0.0 < t < 1.0}))

    def _pieces(self):
        # Exact integration, piece by piece: on [t0, t1], a = a0 + m (t - t0).
        out, v, s = [], 0.0, 0.0
        for t0, t1, a0, a1 in zip(self.tau[:-1], self.tau[1:], self.acc[:-1], self.acc[1:]):
            h = t1 - t0
            if h <= 0:
                continue
            m = (a1 - a0) / h
            out.append((t0, t1, a0, m, v, s))
            v1 = v + a0 * h + 0.5 * m * h * h
            s = s + v * h + 0.5 * a0 * h * h + m * h**3 / 6.0
            v = v1
        return out, s

    def __call__(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pieces, total = self._pieces()
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
        s, ds, dds = np.zeros_like(tau), np.zeros_like(tau), np.zeros_like(tau)
        for i, (t0, t1, a0, m, v, s0) in enumerate(pieces):
            last = i == len(pieces) - 1
            sel = (tau >= t0) & ((tau <= t1) if last else (tau < t1))
            x = tau[sel] - t0
            dds[sel] = a0 + m * x
            ds[sel] = v + a0 * x + 0.5 * m * x * x
            s[sel] = s0 + v * x + 0.5 * a0 * x * x + m * x**3 / 6.0
        return s / total, ds / total, dds / total


def trapezoidal_law(accel_fraction: float) -> PiecewiseLinearAccel:
    a = accel_fraction
    return PiecewiseLinearAccel((0.0, 0.0, a, a, 1 - a, 1 - a, 1.0, 1.0),
                                (0.0, 1.0, 1.0, 0.0, 0.0, -1.0, -1.0, 0.0))


def jerk_limited_law(accel_fraction: float, jerk_fraction: float) -> PiecewiseLinearAccel:
    a, j = accel_fraction, jerk_fraction * accel_fraction
    return PiecewiseLinearAccel((0.0, j, a - j, a, 1 - a, 1 - a + j, 1 - j, 1.0),
                                (0.0, 1.0, 1.0, 0.0, 0.0, -1.0, -1.0, 0.0))


def motion_law(name: str, accel_fraction: float = 0.25, jerk_fraction: float = 0.5):
    """The normalised law s(tau) -> (s, s', s'') of a move."""
    if name == "cycloidal":
        def law(tau):
            tau = np.clip(np.asarray(tau, float), 0.0, 1.0)
            w = 2 * np.pi * tau
            return tau - np.sin(w) / (2 * np.pi), 1 - np.cos(w), 2 * np.pi * np.sin(w)
        return law
    if name == "polynomial-345":
        def law(tau):
            t = np.clip(np.asarray(tau, float), 0.0, 1.0)
            return (10 * t**3 - 15 * t**4 + 6 * t**5, 30 * t**2 - 60 * t**3 + 30 * t**4,
                    60 * t - 180 * t**2 + 120 * t**3)
        return law
    if name == "trapezoidal":
        return trapezoidal_law(accel_fraction)
    return jerk_limited_law(accel_fraction, jerk_fraction)


@dataclass(frozen=True)
class Segment:
    """One piece of a joint's script: from angle q0 at t0 to q1 at t0 + T (rad, s)."""

    t0: float
    T: float
    q0: float
    q1: float
    law: object | None  # None: hold

    def evaluate(self, t: np.ndarray):
        if self.law is None or self.q1 == self.q0:
            return np.full_like(t, self.q0), np.zeros_like(t), np.zeros_like(t)
        s, ds, dds = self.law((t - self.t0) / self.T)
        d = self.q1 - self.q0
        return self.q0 + d * s, d * ds / self.T, d * dds / self.T**2


@dataclass(frozen=True)
class PathSegment:
    """A motion through waypoints without stopping (module docstring), from q0 at t0 to q1 at
    t0 + T (rad, s). ``spline``: the quintic B-spline of q over t - t0."""

    t0: float
    T: float
    q0: float
    q1: float
    spline: object
    law: str = "path"  # not None: a motion, for the time grid's rules
    scale: float = 1.0  # the spline's time runs 1 / scale as fast (a stretched copy)

    def evaluate(self, t: np.ndarray):
        c = self.scale
        x = np.clip((np.asarray(t, float) - self.t0) / c, 0.0, self.T / c)
        return self.spline(x), self.spline(x, 1) / c, self.spline(x, 2) / (c * c)

    def stretched(self, f: float) -> PathSegment:
        """This path run f times slower, from f t0: the same spline, its time scaled."""
        from dataclasses import replace
        return replace(self, t0=self.t0 * f, T=self.T * f, scale=self.scale * f)


RATE_LAWS = ("cycloidal", "polynomial-345", "linear")


@dataclass(frozen=True)
class RateLaw:
    """A normalised rate law: (S, s, s') at tau in [0, 1], s the rate's fraction of its
    change (s(0) = 0, s(1) = 1) and S = int_0^tau s, both in closed form."""

    name: str

    @property
    def breaks(self) -> tuple[float, ...]:
        return ()

    def __call__(self, tau):
        t = np.clip(np.asarray(tau, float), 0.0, 1.0)
        if self.name == "linear":
            return 0.5 * t * t, t, np.ones_like(t)
        if self.name == "polynomial-345":
            return (2.5 * t**4 - 3 * t**5 + t**6, 10 * t**3 - 15 * t**4 + 6 * t**5,
                    30 * t**2 - 60 * t**3 + 30 * t**4)
        w = 2 * np.pi * t  # cycloidal: s = tau - sin(2 pi tau) / (2 pi)
        return (0.5 * t * t + (np.cos(w) - 1.0) / (4 * np.pi**2), t - np.sin(w) / (2 * np.pi),
                1.0 - np.cos(w))


@dataclass(frozen=True)
class RateSegment:
    """A change of a joint's rate from w0 to w1 (rad/s) over T s from angle q0 (rad) at t0
    (module docstring); the joint turns at w1 after it. A coast is w0 = w1."""

    t0: float
    T: float
    q0: float
    w0: float
    w1: float
    law: RateLaw

    @property
    def q1(self) -> float:
        """The angle at the segment's end, rad."""
        return self.q0 + self.w0 * self.T + (self.w1 - self.w0) * self.T * float(self.law(1.0)[0])

    @property
    def end_rate(self) -> float:
        return self.w1

    def evaluate(self, t: np.ndarray):
        x = np.clip(np.asarray(t, float) - self.t0, 0.0, self.T)
        S, r, dr = self.law(x / self.T)
        d = self.w1 - self.w0
        return self.q0 + self.w0 * x + d * self.T * S, self.w0 + d * r, d * dr / self.T

    def stretched(self, f: float) -> RateSegment:
        """This change run f times slower, from f t0: q(t) = Q(t / f), the rates over f."""
        from dataclasses import replace
        return replace(self, t0=self.t0 * f, T=self.T * f, w0=self.w0 / f, w1=self.w1 / f)


def path_segment(t0: float, times: list[float], angles: list[float], q0: float
                 ) -> PathSegment:
    """The rest-to-rest quintic spline through (0, q0) and (times[k], angles[k]), times
    relative to t0 (s, increasing), angles in rad."""
    from scipy.interpolate import make_interp_spline

    x = np.concatenate([[0.0], times])
    y = np.concatenate([[q0], angles])
    rest = [(1, 0.0), (2, 0.0)]
    spline = make_interp_spline(x, y, k=5, bc_type=(rest, rest))
    return PathSegment(t0, float(x[-1]), q0, float(y[-1]), spline)


@dataclass(frozen=True)
class JointScript:
    joint: str
    q_start: float
    segments: tuple[Segment, ...]

    @property
    def end_time(self) -> float:
        return self.segments[-1].t0 + self.segments[-1].T if self.segments else 0.0

    def evaluate(self, t: np.ndarray):
        t = np.asarray(t, dtype=float)
        q = np.full_like(t, self.q_start)
        v = np.zeros_like(t)
        a = np.zeros_like(t)
        for seg in self.segments:
            sel = t >= seg.t0
            qs, vs, as_ = seg.evaluate(t[sel])
            q[sel], v[sel], a[sel] = qs, vs, as_
            # Right limits: from its end on, a segment holds (a trapezoid's law would keep
            # its final deceleration, s''(1) = -a_max, at rest).
            done = t >= seg.t0 + seg.T
            w = getattr(seg, "end_rate", 0.0)  # a rate segment turns on at its rate
            q[done] = seg.q1 + w * (t[done] - seg.t0 - seg.T)
            v[done], a[done] = w, 0.0
        return q, v, a


@dataclass(frozen=True)
class Slew:
    """A scenario's slew: one script per revolute joint (in ``Scenario.movable`` order) and
    the simulated duration (s), which may extend past the scripts (free vibration); and the
    rest of ``[slew]``: the loads applied (names of ``[loads]`` tables), the modal damping
    ratio and the transfer between grid cells of the system-modes integrator."""

    duration: float
    scripts: tuple[JointScript, ...]
    loads: tuple[str, ...] = ()
    damping_ratio: float = 0.0
    transfer: str = "interpolate"
    basis: str = "blended"
    model: str = "complete"
    kinematics: str = "second-order"
    tolerance: float = 0.01
    interpolation: str = "cubic"
    refine: bool = False  # refine the database along the slew until its grid part meets
    #                       the tolerance (maneuver.grid_error)
    #: ``[slew.limits]``: (rate deg/s, acceleration deg/s^2) per joint; empty: none.
    limits: tuple[tuple[float, float], ...] = ()

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, q', q'' at times t: arrays of shape (len(t), nq) (rad, rad/s, rad/s^2)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = [s.evaluate(t) for s in self.scripts]
        if not out:
            z = np.zeros((t.shape[0], 0))
            return z, z, z
        return tuple(np.stack([o[i] for o in out], axis=1) for i in range(3))

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Segment starts and ends, and the inner instants where a law's q'' jumps or kinks
        (trapezoidal phases, a shaper's copies): every one a sample of the time grid."""
        inner = {seg.t0 + seg.T * b for s in self.scripts for seg in s.segments
                 for b in getattr(seg.law, "breaks", ())}
        return tuple(sorted({seg.t0 for s in self.scripts for seg in s.segments}
                            | {seg.t0 + seg.T for s in self.scripts for seg in s.segments}
                            | inner))

    def left_accelerations(self, t, a: np.ndarray | None = None) -> np.ndarray:
        """q'' at times t as the left limit where a breakpoint falls on t (a trapezoid's or
        a shaper copy's acceleration jumps there), shape (len(t), nq); elsewhere q''(t).
        ``a``: q''(t) if already evaluated. The left limit is the left piece evaluated
        ``LEFT_EPS`` (relative to the scripted motion) before the breakpoint: exact to that
        times the jerk, ~1e-9 of the acceleration."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        a = self(t)[2] if a is None else a
        bps = np.array(self.breakpoints)
        if not len(bps) or not self.scripts:
            return a
        # Relative to the scripted motion, not to the simulated duration: a slew stretched in
        # time by f takes its left limits at f times the distance (a sweep relies on it).
        span = max(max(s.end_time for s in self.scripts), 1e-300)
        eps = LEFT_EPS * span
        k = np.searchsorted(bps, t)
        near = np.zeros(len(t), dtype=bool)
        for kk in (k - 1, k):
            ok = (kk >= 0) & (kk < len(bps))
            near[ok] |= np.abs(t[ok] - bps[kk[ok]]) <= 1e-12 * max(self.duration, 1.0)
        if not near.any():
            return a
        out = a.copy()
        out[near] = self(t[near] - eps)[2]
        return out

    def peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """max |q'| (rad/s) and max |q''| (rad/s^2) per joint, each motion sampled at
        ``CHECK_SAMPLES`` points (the same samples the limits are checked on)."""
        rate, acc = np.zeros(len(self.scripts)), np.zeros(len(self.scripts))
        for j, script in enumerate(self.scripts):
            for seg in script.segments:
                if seg.law is not None:
                    _, v, a, _ = segment_samples(seg)
                    rate[j] = max(rate[j], np.abs(v).max())
                    acc[j] = max(acc[j], np.abs(a).max())
        return rate, acc

    def max_rate(self) -> np.ndarray:
        """max |q'| per joint (rad/s): :meth:`peaks`, sampled per segment at the same
        fractions of it (midpoints included), so that a slew stretched in time by f has
        exactly its base's peak rate over f (a sweep relies on it)."""
        return self.peaks()[0]


#: How far before a breakpoint its left limit is evaluated, relative to the scripted motion.
LEFT_EPS = 1e-9

#: The longest slew or segment, s (three years): past it, t / T and T^2 lose meaning long
#: before the time-sample limit is reached (and a Python float T^2 overflows at 1e154).
MAX_DURATION = 1e8


def _duration(rd: Reader, tbl, path: str) -> float:
    T = rd.number(tbl, "duration", path, positive=True, unit="s")
    if T > MAX_DURATION:
        raise rd.fail(f"{path}.duration", f"a duration <= {MAX_DURATION:g} s", T)
    return T


def default_model(scen: Scenario, transfer: str = "interpolate") -> str:
    """``[slew] model`` when the scenario does not set it: "complete" (much more
    accurate where the rates or the motion call for it, at most 0.1 point of the peak less
    elsewhere, where it agrees with floating-frame; benchmarks/README.md), except
    where the complete model is not available: a body given as exported matrices (its
    geometric stiffness is not known from K and M) or ``transfer = "project"``; there the
    paper's quasistatic model."""
    from modal_db.specs import MatricesSpec

    if transfer == "project" or any(isinstance(b, MatricesSpec) for b in scen.bodies):
        return "quasistatic"
    return "complete"


def slew_for(scen, structure=None) -> Slew:
    """The scenario's ``[slew]`` (validated when it was read), its shaped moves tuned to the
    structure's modes (:func:`maneuver.shaping.tune`) and then checked against the limits.

    Parameters
    ----------
    scen
        The scenario, read by :func:`maneuver.scenario.load_scenario`.
    structure
        Its structure (:func:`modal_db.structure.build_structure`), if built already; built
        here only if a shaped move needs it.

    Raises
    ------
    ScenarioError
        When the file has no ``[slew]`` section; a tuned move past ``[slew.limits]``.
    """
    from .shaping import PendingShaper, tune

    slew = slew_section(scen)
    if any(isinstance(seg.law, PendingShaper) for s in slew.scripts for seg in s.segments):
        if structure is None:
            from modal_db.structure import build_structure
            structure = build_structure(scen)
        slew = tune(slew, structure, scen.path)
        check_limits(Reader(scen.path), scen, slew)
    return slew


def slew_section(scen) -> Slew:
    """The scenario's ``[slew]`` as read (shaped moves not tuned yet: :func:`slew_for`).

    Parameters
    ----------
    scen
        The scenario, read by :func:`maneuver.scenario.load_scenario`.

    Raises
    ------
    ScenarioError
        When the file has no ``[slew]`` section.
    TypeError
        For a scenario read without the slew's sections (:func:`modal_db.load_scenario`).
    """
    if not hasattr(scen, "slew"):
        raise TypeError("a scenario read by maneuver.load_scenario (modal_db.load_scenario "
                        "reads the structure's sections only)")
    if scen.slew is None:
        raise Reader(scen.path).fail("slew", "a [slew] table with duration and "
                                     "[[slew.joints.<joint>]] segments", None)
    return scen.slew


def parse_slew(rd: Reader, t, scen: Scenario) -> Slew:
    """Validate ``[slew]``: ``duration`` and ``[[slew.joints.<joint>]]`` segment tables.

    Shaped moves are left to be tuned to the structure's modes (:func:`slew_for`), and the
    limits then checked; every other move's limits are checked here.

    Parameters
    ----------
    rd
        The scenario file's reader (errors name it and the field).
    t
        The ``[slew]`` table as read.
    scen
        The scenario's structure, validated (its joints).
    """
    from .shaping import PendingShaper

    if not isinstance(t, Mapping):
        raise rd.fail("slew", "a [slew] table with duration and [[slew.joints.<joint>]] "
                      "segments", t)
    rd.known(t, "slew", ("duration", "joints", "loads", "damping_ratio", "transfer", "limits",
                         "basis", "model", "kinematics", "tolerance", "interpolation",
                         "refine"))
    duration = _duration(rd, t, "slew")
    loads = t.get("loads", [])
    if not isinstance(loads, list) or any(not isinstance(n, str) for n in loads):
        raise rd.fail("slew.loads", "a list of load names", loads)
    zeta = rd.ratio(t, "damping_ratio", "slew", default=0.0)
    transfer = rd.string(t, "transfer", "slew", default="interpolate",
                         choices=("interpolate", "project"))
    basis = rd.string(t, "basis", "slew", default="blended", choices=BASES)
    model = rd.string(t, "model", "slew", default=default_model(scen, transfer),
                      choices=MODELS)
    kinematics = rd.string(t, "kinematics", "slew", default="second-order",
                           choices=KINEMATICS)
    tolerance = rd.number(t, "tolerance", "slew", default=0.01, positive=True)
    if tolerance >= 1:
        raise rd.fail("slew.tolerance", "a fraction of the peak in (0, 1), e.g. 0.01",
                      tolerance)
    if model == "complete":
        from modal_db.specs import MatricesSpec
        for b in scen.bodies:
            if isinstance(b, MatricesSpec):
                # Its geometric stiffness is not known from K and M (as for floating-frame).
                raise rd.fail("slew.model", "\"quasistatic\" with exported matrices (the "
                              f"geometric stiffness of bodies.{b.name} is not known from its "
                              "K and M)", model)
    if model == "complete" and transfer == "project":
        raise rd.fail("slew.transfer", "\"interpolate\" with model = \"complete\"", transfer)
    # Cubic by default (the two-link arm: 0.16 % of the peak from Exudyn against
    # 0.81 % multilinear on the shipped 10 deg elbow grid); the two options that work on the
    # cell's corners keep the multilinear blend.
    cells = transfer == "project" or basis == "orthonormal"
    interpolation = rd.string(t, "interpolation", "slew",
                              default="linear" if cells else "cubic", choices=INTERPOLATIONS)
    if interpolation == "cubic" and cells:
        raise rd.fail("slew.interpolation", "\"linear\" with transfer = \"project\" or basis "
                      "= \"orthonormal\" (both work on the cell's corners)", interpolation)
    joints_t = rd.table(t, "joints", "slew")
    names = [j.name for j in scen.movable]
    for name in joints_t:
        if name not in names:
            raise rd.fail(f"slew.joints.{name}", "the name of a revolute joint: "
                          + ", ".join(names), name)
    scripts = []
    for j in scen.movable:
        segs_t = joints_t.get(j.name, [])
        p = f"slew.joints.{j.name}"
        if not isinstance(segs_t, list):
            raise rd.fail(p, "an array of tables [[slew.joints.<joint>]]", segs_t)
        q, t0, w, segments = j.angle, 0.0, 0.0, []
        for k, st in enumerate(segs_t):
            new = _segment(rd, j, st, f"{p}[{k}]", t0, q, w)
            segments += new
            q, t0 = new[-1].q1, new[-1].t0 + new[-1].T
            _ends_by(rd, f"{p}[{k}]", st, t0, duration)
            w = getattr(new[-1], "end_rate", 0.0)
        scripts.append(JointScript(j.name, j.angle, tuple(segments)))
    refine = rd.boolean(t, "refine", "slew", default=False)
    if refine and transfer == "project":
        raise rd.fail("slew.refine", "false with transfer = \"project\" (the grid estimate "
                      "that drives the refinement interpolates)", refine)
    slew = Slew(duration, tuple(scripts), tuple(loads), zeta, transfer, basis, model,
                kinematics, tolerance, interpolation, refine,
                _limits(rd, scen, rd.table(t, "limits", "slew")))
    if not any(isinstance(seg.law, PendingShaper) for s in scripts for seg in s.segments):
        check_limits(rd, scen, slew)
    return slew


def _ends_by(rd: Reader, sp: str, st, t1: float, duration: float) -> None:
    """Refuse segment ``sp`` (table ``st``) ending at t1 (s) after the slew's duration: it
    would be cut there, unseen."""
    if t1 > duration * (1 + 1e-12):
        raise rd.fail(sp, f"segments that end by [slew] duration = {duration:g} s (this one "
                      f"ends at {t1:g} s; lengthen the duration or shorten the segments)",
                      st.get("type"))


def _segment(rd: Reader, joint, st, sp: str, t0: float, q: float, w: float = 0.0) -> list:
    """The segments of table ``st`` of joint ``joint``'s script (field path ``sp``),
    starting at t0 (s) from angle q (rad) and rate w (rad/s): one, or one per waypoint."""
    from .shaping import SHAPERS, PendingShaper

    if not isinstance(st, Mapping):
        raise rd.fail(sp, "a table", st)
    kind = rd.string(st, "type", sp, choices=("move", "hold", "waypoints", "path", "rate"))
    if kind == "rate":
        rd.known(st, sp, ("type", "rate_deg_s", "duration", "profile"))
        w1 = math.radians(rd.number(st, "rate_deg_s", sp, unit="deg/s"))
        law = RateLaw(rd.string(st, "profile", sp, default="cycloidal", choices=RATE_LAWS))
        return [RateSegment(t0, _duration(rd, st, sp), q, w, w1, law)]
    if kind == "hold":
        rd.known(st, sp, ("type", "duration"))
        T = _duration(rd, st, sp)
        if w != 0.0:  # a turning joint coasts at its rate
            return [RateSegment(t0, T, q, w, w, RateLaw("linear"))]
        return [Segment(t0, T, q, q, None)]
    if w != 0.0:
        raise rd.fail(f"{sp}.type", f"a \"rate\" or \"hold\" segment while the joint turns at "
                      f"{math.degrees(w):g} deg/s (bring it to rest with rate_deg_s = 0 first)",
                      kind)
    if kind == "path":
        rd.known(st, sp, ("type", "t", "deg"))
        ts, ds = _waypoints(rd, st, sp)
        for di in ds:
            _within(rd, joint, math.radians(di), f"{sp}.deg")
        return [path_segment(t0, ts, [math.radians(d) for d in ds], q)]
    law_name = rd.string(st, "profile", sp, default="cycloidal", choices=LAWS)
    af = rd.number(st, "accel_fraction", sp, default=0.25, positive=True)
    jf = rd.number(st, "jerk_fraction", sp, default=0.5, positive=True)
    if af > 0.5:
        raise rd.fail(f"{sp}.accel_fraction", "a fraction in (0, 0.5]", af)
    if jf > 1.0:
        raise rd.fail(f"{sp}.jerk_fraction", "a fraction in (0, 1]", jf)
    law = motion_law(law_name, af, jf)
    if "shaper" in st:
        law = PendingShaper(law, rd.string(st, "shaper", sp, choices=SHAPERS),
                            rd.integer(st, "shaper_mode", sp, default=1, minimum=1,
                                       maximum=MAX_MODES))
    elif "shaper_mode" in st:
        raise rd.fail(f"{sp}.shaper_mode", "a shaper (shaper = \"zv\", \"zvd\" or \"ei\") "
                      "to tune to the mode", st["shaper_mode"])
    laws = ("profile", "accel_fraction", "jerk_fraction", "shaper", "shaper_mode")
    if kind == "move":
        rd.known(st, sp, ("type", "to_deg", "duration") + laws)
        targets = [(_duration(rd, st, sp), math.radians(rd.number(st, "to_deg", sp,
                                                                     unit="deg")))]
        fields = [f"{sp}.to_deg"]
    else:  # waypoints: a rest-to-rest move to each
        rd.known(st, sp, ("type", "t", "deg") + laws)
        ts, ds = _waypoints(rd, st, sp)
        targets = [(b - a, math.radians(d)) for a, b, d in zip([0.0] + list(ts[:-1]), ts, ds)]
        fields = [f"{sp}.deg"] * len(ts)
    out = []
    for (T, q1), fld in zip(targets, fields):
        _within(rd, joint, q1, fld)
        out.append(Segment(t0, T, q, q1, law))
        q, t0 = q1, t0 + T
    return out


def _waypoints(rd: Reader, st: Mapping, sp: str) -> tuple[list[float], list[float]]:
    """The (t, deg) lists of a waypoints or path segment, checked."""
    ts = rd.number_list(st, "t", sp)
    ds = rd.number_list(st, "deg", sp)
    if not ts or len(ts) != len(ds):
        raise rd.fail(f"{sp}.deg", f"as many angles as times ({len(ts)})", len(ds))
    if ts[0] <= 0 or any(b <= a for a, b in zip(ts, ts[1:])):
        raise rd.fail(f"{sp}.t", "strictly increasing times after the segment's "
                      "start, relative to it (s)", list(ts))
    if ts[-1] > MAX_DURATION:
        raise rd.fail(f"{sp}.t", f"times <= {MAX_DURATION:g} s", ts[-1])
    return ts, ds


def _within(rd: Reader, joint, q: float, fld: str) -> None:
    lo, hi = joint.limits
    if not lo - 1e-12 <= q <= hi + 1e-12:
        raise rd.fail(fld, f"an angle within the joint limits [{math.degrees(lo):g}, "
                      f"{math.degrees(hi):g}] deg", math.degrees(q))


#: Samples per segment for the checks between waypoints: a quintic's overshoot and its peak
#: rate are found to < 1e-6 of their size (the error of a sampled maximum is quadratic in
#: the spacing, (T / 2000)^2 relative to the curvature scale T^2).
CHECK_SAMPLES = 2001


def segment_samples(seg) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """q, q', q'' of a segment at ``CHECK_SAMPLES`` instants over it, and the instants."""
    tk = seg.t0 + seg.T * np.linspace(0.0, 1.0, CHECK_SAMPLES)
    q, v, a = seg.evaluate(tk)
    return q, v, a, tk


def _limits(rd: Reader, scen: Scenario, limits: Mapping) -> tuple[tuple[float, float], ...]:
    """``[slew.limits.<joint>]``: (rate deg/s, acceleration deg/s^2) per revolute joint, in
    ``Scenario.movable`` order (inf: no limit)."""
    names = [j.name for j in scen.movable]
    for name in limits:
        if name not in names:
            raise rd.fail(f"slew.limits.{name}", "the name of a revolute joint: "
                          + ", ".join(names), name)
    out = []
    for j in scen.movable:
        lim = rd.table(limits, j.name, "slew.limits")
        p = f"slew.limits.{j.name}"
        rd.known(lim, p, ("rate_deg_s", "accel_deg_s2"))
        out.append((rd.number(lim, "rate_deg_s", p, default=math.inf, positive=True,
                              unit="deg/s"),
                    rd.number(lim, "accel_deg_s2", p, default=math.inf, positive=True,
                              unit="deg/s^2")))
    return tuple(out)


def check_limits(rd: Reader, scen: Scenario, slew: Slew) -> None:
    """Angles between the samples within the joint limits; rates and accelerations within
    ``[slew.limits.<joint>]`` (deg/s, deg/s^2, :attr:`Slew.limits`).

    Parameters
    ----------
    rd
        The scenario file's reader (errors name it and the field).
    scen
        The scenario's structure (its joints' angle limits).
    slew
        The slew, its moves tuned.
    """
    limits = slew.limits or ((math.inf, math.inf),) * len(scen.movable)
    for j, script, (rate, acc) in zip(scen.movable, slew.scripts, limits):
        p = f"slew.limits.{j.name}"
        if script.segments and getattr(script.segments[-1], "end_rate", 0.0):
            q_end = float(script.evaluate(np.array([slew.duration]))[0][0])
            lo, hi = j.limits
            if not lo - 1e-9 <= q_end <= hi + 1e-9:
                raise rd.fail(f"slew.joints.{j.name}", "a joint that still turns at the end to "
                              f"stay within its limits [{math.degrees(lo):g}, "
                              f"{math.degrees(hi):g}] deg until the slew's duration (widen "
                              f"joints.{j.name}.limits_deg)",
                              f"{math.degrees(q_end):.4g} deg at t = {slew.duration:.4g} s")
        for k, seg in enumerate(script.segments):
            if seg.law is None:
                continue
            q, v, a, tk = segment_samples(seg)
            sp = f"slew.joints.{j.name}[{k}]"
            lo, hi = j.limits
            worst = int(np.argmax(np.maximum(lo - q, q - hi)))
            if not lo - 1e-9 <= q[worst] <= hi + 1e-9:
                raise rd.fail(sp, f"a motion within the joint limits [{math.degrees(lo):g}, "
                              f"{math.degrees(hi):g}] deg between its waypoints",
                              f"{math.degrees(q[worst]):.4g} deg at t = {tk[worst]:.4g} s")
            for what, x, bound, unit in (("rate", v, rate, "deg/s"),
                                         ("acceleration", a, acc, "deg/s^2")):
                peak = math.degrees(float(np.abs(x).max()))
                if peak > bound * (1 + 1e-9):
                    raise rd.fail(sp, f"a peak {what} within {p} ({bound:g} {unit})",
                                  f"{peak:.4g} {unit}")
