"""The torque-driven equations stepped at the output samples (``method = "stepped"`` of
:func:`maneuver.driven.integrate_driven`): the modes by their exact update, the driven
joints implicitly.

Over a step of length h from t_n, the driven accelerations are taken linear,
q_D''(s) = a_n + (a - a_n) s / h, so that (the linear-acceleration rule)

    q_D(t_n+1) = q_n + h v_n + h^2 (2 a_n + a) / 6,    q_D'(t_n+1) = v_n + h (a_n + a) / 2,

and the modal forcing p - B q_D'' is linear too, from its value at t_n to its value at
t_n+1; with D and K the mean of their values at the step's ends, the modes' update is the
exact one of a linear system under a linear forcing (Van Loan's exponential,
:func:`forcing_maps`), affine in a. The rigid equations at t_n+1,

    (M - B^T B) a + B^T f_e(eta_n+1(a), eta'_n+1(a)) = tau(a) + r - h,

are then linear in a (a PD law's torque through q_D(t_n+1) and q_D'(t_n+1)): solved
``ITERATIONS`` times, first with the coefficients of t_n, then with those at t_n+1
re-evaluated at the state the solve before gave. The modes need no
step of their own (their update is exact whatever the step), and the joints' rule is
implicit. It is second order in the step for the joints' motion (tests/test_driven.py
measures it against DOP853 at 1e-9). It needs each driven joint to keep a share of its inertia
once the modes carry theirs (a motor's rotor inertia gives it): where one keeps almost none,
the pinned structure's top frequency sets a step below the samples' and the rule diverges;
such a slew is refused (the adaptive integrator takes it, with Radau).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import expm

from modal_db.errors import ScenarioError

from .driven import (
    STIFF,
    Diverged,
    DrivenRun,
    Hold,
    Recorder,
    System,
    accelerations,
    boundaries,
    diverged,
    kept_inertia,
    law_outputs,
    merged_samples,
    solve,
    terms,
)

#: Solves of the step's end per step: the first with the coefficients of the step's start
#: (a predictor: no evaluation of its own), the second with those at the first's end
#: state. Against three solves each with the end's coefficients, the joints' motion moved
#: by 7e-7 of the slew on the tests' PD slew at 2.5 ms (its error from DOP853 6.35e-4), and
#: the step evaluates the equations once, not three times (plus the recorded sample's).
ITERATIONS = 2


@functools.cache
def _identities(k: int) -> np.ndarray:
    """Z of :func:`forcing_maps` without its K and D blocks (4k, 4k): the same every step
    (read-only; a step copies it)."""
    Z = np.zeros((4 * k, 4 * k))
    Z[:k, k:2 * k] = np.eye(k)
    Z[k:2 * k, 2 * k:3 * k] = np.eye(k)
    Z[2 * k:3 * k, 3 * k:] = np.eye(k)
    Z.flags.writeable = False
    return Z


def forcing_maps(D: np.ndarray, K: np.ndarray, h: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact step of eta'' + D eta' + K eta = p(s), p linear from p0 to p1 over h, as
    x_1 = Phi x_0 + G0 p0 + G1 p1 (x = [eta; eta'], (2k,); Phi (2k, 2k), G0, G1 (2k, k)).

    With y = [x; p; p'] and y' = Z y, Z = [[A, B, 0], [0, 0, I], [0, 0, 0]] (A = [[0, I],
    [-K, -D]], B = [0; I]), y(h) = expm(Z h) y(0) (Van Loan, IEEE Trans. Autom. Control 23,
    1978): x(h) = E11 x0 + E12 p0 + E13 (p1 - p0) / h."""
    k = len(D)
    Z = _identities(k).copy()
    Z[k:2 * k, :k] = -K
    Z[k:2 * k, k:2 * k] = -D
    E = expm(Z * h)
    E12, E13 = E[:2 * k, 2 * k:3 * k], E[:2 * k, 3 * k:]
    return E[:2 * k, :2 * k], E12 - E13 / h, E13 / h


def _pd_slope(s: System, h: float, cmd: np.ndarray, app: np.ndarray) -> np.ndarray | None:
    """d tau(t_n+1) / d a (nd,): a continuous PD / PID law's torque through the step's end
    state, -(kp h^2 / 6 + kd h / 2); 0 where the law is sampled, open-loop, a Python law or
    at its limit (the torque then does not follow a); None where no law's can follow a."""
    if s.control.law is not None or not s.follows_any:
        return None
    return np.where(s.follows & (cmd == app), -(s.kp * h * h / 6 + s.kd * h / 2), 0.0)


class _Affine:
    """A :class:`~maneuver.driven.Hold`'s torques at one instant taken affine in the joints'
    state: where every law is a plain PD (no error integral, torque profile, Python law,
    controller or sensed point), the commanded torque kp (q_ref - q) + kd (q_ref' - q') +
    feed-forward at t is, from the first state asked at t, that one's less kp dq + kd dq'
    (the same up to round-off, ~1e-16 of it); then clipped, the sampled laws held. A step
    asks the laws three times at its end instant (two solves and the end state): one
    evaluation instead of three."""

    def __init__(self, s: System, hold: Hold):
        self.s, self.hold, self.t = s, hold, None
        self.kp, self.kd = s.kp, s.kd
        lim = np.array([w.limit if w.limit is not None else np.inf for w in s.control.laws])
        self.lim = lim if np.isfinite(lim).any() else None  # maneuver.control.limited's
        # Every law sampled: the held torques whatever the state; none: the laws' own.
        self.held_only, self.none_held = bool(hold.sampled.all()), not hold.sampled.any()

    def at(self, t: float, y: np.ndarray, left: bool = False
           ) -> tuple[np.ndarray, np.ndarray]:
        nd, hold = self.s.nd, self.hold
        if self.held_only:
            return hold.held
        if t != self.t:
            self.t, self.q, self.v = t, y[:nd].copy(), y[nd:2 * nd].copy()
            self.cmd = law_outputs(self.s, t, y, left, hold.xc)[0]
        cmd = self.cmd - self.kp * (y[:nd] - self.q) - self.kd * (y[nd:2 * nd] - self.v)
        app = cmd if self.lim is None else np.clip(cmd, -self.lim, self.lim)
        if self.none_held:
            return cmd, app
        return (np.where(hold.sampled, hold.held[0], cmd),
                np.where(hold.sampled, hold.held[1], app))


def _step(s: System, t0: float, t1: float, y: np.ndarray, a0: np.ndarray, tau_of
          ) -> tuple[np.ndarray, np.ndarray]:
    """The state at t1 and the driven accelerations there (left limit) from the state y and
    accelerations a0 at t0; ``tau_of(t, y) -> (commanded, applied)`` the torques."""
    nd, k = s.nd, s.k
    h = t1 - t0
    c0 = terms(s, t0, y)
    x0 = y[2 * nd:2 * nd + 2 * k]
    p0 = c0.p - c0.B @ a0
    a = a0
    y1 = y.copy()
    y1[2 * nd:2 * nd + k] = x0[:k] + h * x0[k:]  # a first guess of the modes' state
    # The joints' end state less its part in a (the linear-acceleration rule above).
    q_a0 = y[:nd] + h * y[nd:2 * nd] + h * h * (2 * a0) / 6
    v_a0 = y[nd:2 * nd] + h * a0 / 2
    for it in range(ITERATIONS):
        y1[:nd] = q_a0 + h * h * a / 6
        y1[nd:2 * nd] = v_a0 + h * a / 2
        if it:
            c1 = terms(s, t1, y1, left=True)
            Phi, G0, G1 = forcing_maps(0.5 * (c0.D + c1.D), 0.5 * (c0.K + c1.K), h)
        else:  # the step's start coefficients (the mean of c0's with itself is c0's)
            c1 = c0
            Phi, G0, G1 = forcing_maps(c0.D, c0.K, h)
        xc = Phi @ x0 + G0 @ p0 + G1 @ c1.p  # the modes at t1 without the driven part
        X = -G1 @ c1.B  # ... and their dependence on a, (2k, nd)
        KD = np.concatenate((c1.K, c1.D), axis=1)  # f_e = p - K eta - D eta'
        fe = c1.p - KD @ xc
        BT = c1.B.T
        cmd, tau = tau_of(t1, y1)
        g = _pd_slope(s, h, cmd, tau)
        lhs = c1.M - BT @ (c1.B + KD @ X)
        rhs = tau + c1.r - c1.h - BT @ fe
        if g is not None:
            lhs.flat[::nd + 1] -= g
            rhs -= g * a
        a = solve(lhs, rhs)
        y1[2 * nd:2 * nd + 2 * k] = xc + X @ a
    y1[:nd] = q_a0 + h * h * a / 6
    y1[nd:2 * nd] = v_a0 + h * a / 2
    return y1, a


def integrate_stepped(db, structure, slew, control, t: np.ndarray, loads=(), zeta: float = 0.0,
                      complete: bool = True, cubic: bool = True,
                      extra_breaks: tuple[float, ...] = (), source=None) -> DrivenRun:
    """:func:`maneuver.driven.integrate_driven` by the step of the module docstring, one
    step per sample of t and of the instants where a torque or a script jumps (the
    parameters are integrate_driven's)."""
    s = System(db, structure, slew, control, loads, zeta, complete, cubic, source)
    bounds = boundaries(s, t, extra_breaks)
    q0, v0, _ = s.script(float(t[0]), False)
    y0 = np.concatenate([q0[s.D], v0[s.D], np.zeros(2 * s.k + s.nd + 1)])
    kept = kept_inertia(s, float(t[0]), y0)
    if kept < STIFF:
        # The linear-acceleration rule is stable only below a step set by the pinned
        # structure's top frequency, which a joint keeping almost none of its inertia makes
        # far higher than the modes' (measured: the arm without rotors diverges at 2.5 ms).
        raise ScenarioError(source, "control.integrator", f"\"adaptive\" where a driven joint "
                            f"keeps {100 * kept:.2g} % of its inertia once the modes carry "
                            f"theirs (the stepped rule needs {100 * STIFF:g} %: a rotor_inertia)",
                            "stepped")
    t, bounds = merged_samples(t, bounds)
    try:
        return _march(s, t, bounds)
    except Diverged as exc:
        raise diverged(source, exc, stepped=True) from None


def _march(s: System, t: np.ndarray, bounds: np.ndarray) -> DrivenRun:
    """The steps over t (which holds every boundary in ``bounds``)."""
    nd, k = s.nd, s.k
    t0 = float(t[0])
    q0, v0, _ = s.script(t0, False)
    y = np.concatenate([q0[s.D], v0[s.D], np.zeros(2 * k + nd + 1)])
    hold, rec = Hold(s, t0, y), Recorder(s, t)
    bset = set(float(b) for b in bounds)
    s.prepare(t)  # every step's scripts from one call of the slew
    a0 = accelerations(s, t0, y, hold.at(t0, y)[1])[0]
    rec.record(0, t0, y, hold, a0)
    # Where the laws read only the joints' angles and rates (no error integral, no Python
    # law or controller state), the torque a step ends on is the next one's start torque
    # unless a law samples or a profile jumps there.
    plain = s.control.law is None and getattr(s.control, "controller", None) is None and \
        not any(w.ki for w in s.control.laws)
    # Nor has such a law's torque a left limit of its own where no torque profile is (the
    # left flag reads only a profile's): the step's end torques are then the sample's too.
    same = plain and not any(w.law == "torque" for w in s.control.laws)
    laws = _Affine(s, hold).at if same and s.sensing is None else hold.at
    tau_a = hold.at(t0, y)[1]
    ref0 = s.reference(t0)
    err0 = ref0[0] - y[:nd]  # the tracking error q_ref - q (it does not read the integral)
    for i in range(len(t) - 1):
        ta, tb = float(t[i]), float(t[i + 1])
        y1, a_left = _step(s, ta, tb, y, a0, laws)
        ends = laws(tb, y1, left=True)
        tau_b = ends[1]
        ref1 = s.reference(tb)
        err1 = ref1[0] - y1[:nd]
        h = tb - ta
        # The error integral and the work by the trapezoid rule over the step.
        y1[2 * nd + 2 * k:3 * nd + 2 * k] += 0.5 * h * (err0 + err1)
        y1[-1] = y[-1] + 0.5 * h * (tau_a @ y[nd:2 * nd] + tau_b @ y1[nd:2 * nd])
        a_right = a_left
        jump = tb in bset
        if jump:  # a sampled law takes its new sample; a profile may jump
            hold.sample(tb, y1)
            a_right = accelerations(s, tb, y1, hold.at(tb, y1)[1])[0]
        y = y1
        rec.record(i + 1, tb, y, hold, a_right, a_left,
                   torques=ends if same and not jump else None, ref=ref1)
        a0, err0 = a_right, err1
        tau_a = tau_b if plain and not jump else hold.at(tb, y)[1]
    return rec.run()
