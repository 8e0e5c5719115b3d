"""A torque-driven free base: the base's six coordinates join the driven joints' in the
coupled rigid-elastic equations of :mod:`maneuver.driven` (docs/torque-driven.md, "A free
base").

With nu = [v_b; q_D'] the free flyer's twist in its own frame (linear first; Pinocchio's
``JointModelFreeFlyer``) and the driven joints' rates, the equations are those of the clamped
base with the base rows added,

    [ M_nn   B^T ] [ nu' ]   [ tau - h_n + r ]
    [ B      I   ] [ eta'' ] = [ f_e           ],

* M_nn, h_n: the free flyer's and the driven joints' rows and columns of Pinocchio's CRBA and
  RNEA(q, nu, a) with a_b = 0 and q_D'' = 0 (the scripted joints' accelerations in h);
* the modal forcing of a free base (:mod:`maneuver.system_modes`) takes the base frame's
  classical acceleration a_F = X a_b + [omega_F x v_F; 0] (X the constant motion transform from
  the free flyer's frame to the FE base frame's) and its angular velocity omega_F: the
  columns of B for the base are (Phi^T M R + sum_i (A_i eta)) X, the database's
  ``base_influence`` (zero to round-off for system modes, mass-orthogonal to the rigid-body
  motions) and the complete model's acceleration stiffness of the base's six accelerations;
  f_e holds the rest, with the rate products of [omega_F, q'] (``base_rate_influence``, the
  gyroscopic and centrifugal maps of the complete model over those rates) and the
  omega_F x v_F part of a_F;
* r: as for the joints, the reaction that takes from the base and the driven joints the power
  every rate-dependent modal term puts into the modes, now over [omega_F, q'] and with the
  omega_F x v_F term's power (omega x v) . s = omega . (v x s), mapped to nu by X^T;
* tau = [0; tau_b; tau_D]: no force on the base, the attitude law's torque tau_b
  (:mod:`maneuver.base_control`, base axes), the joint laws' tau_D.

The base pose (position and unit quaternion) follows x' = R v, Q' = Q (0, omega) / 2. The
state [pose (7), v_b (6), q_D, q_D', eta, eta', int (q_r - q_D) dt, work] is integrated by
DOP853 between the instants where a torque or a script jumps, as the clamped one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from modal_db.database import Database
from modal_db.kinematics import pin_configuration

from .base import BaseMotion
from .base_control import base_torque, hold_still, limited_base, zero_momentum_torques
from .control import Control, Sensors, law_torques, limited
from .driven import (
    ATOL,
    RTOL,
    Diverged,
    DrivenRun,
    System,
    Terms,
    boundaries,
    diverged,
    merged_samples,
    sampled_now,
)
from .system_modes import coupling_matrices as _coupling
from .system_modes import modal_forcing as _forcing

#: The state's parts before the driven joints': the pose (xyz, quaternion xyzw) and twist.
POSE, TWIST = slice(0, 7), slice(7, 13)
NB = 13


@dataclass(frozen=True)
class FreeRun(DrivenRun):
    """A torque-driven run on a free base: the :class:`~maneuver.driven.DrivenRun` of the
    driven joints (``work`` and ``energy`` those of the whole, base included), the base's
    motion (pose (nt, 7), twist and acceleration (nt, 6), own frame; ``momentum`` (nt, 6) the
    model's linear and angular momentum about the world origin, world axes, N s, N m s), and
    the base law's commanded and applied torques (nt, 3) N m, base axes (zero without a
    law), and its attitude error log(R^T R_r) (nt, 3) rad."""

    base: BaseMotion | None = None
    base_commanded: np.ndarray | None = None
    base_applied: np.ndarray | None = None
    base_error: np.ndarray | None = None


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two (3,) vectors (numpy's cross costs ten times as much on these)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


class FreeSystem:
    """What an evaluation needs beyond :class:`~maneuver.driven.System`'s (the data, the
    scripts): the free flyer's rows, the transform to the FE base frame, the base law."""

    def __init__(self, s: System, control: Control):
        self.s, self.law = s, control.base
        model = s.model
        self.G = np.concatenate([np.arange(6), s.vi[s.D]]).astype(int)
        # The FE base frame on the free flyer: its twist (own axes) is X times the flyer's.
        self.X = model.frames[s.tree.base_frame].placement.inverse().action
        self.rotor = np.concatenate([np.zeros(6), s.rotor])
        self.grid_r = tuple((g, c + 3) for g, c in s.grid_rates)  # columns of [omega_F, q']
        self.n = 6 + s.nd
        self.held_still = self.law is not None and self.law.law == "pd"

    def split(self, y: np.ndarray):
        """(pose, v_b, q_D, q_D', eta, eta', error integral) views of the state y."""
        nd, k = self.s.nd, self.s.k
        i = NB
        return (y[POSE], y[TWIST], y[i:i + nd], y[i + nd:i + 2 * nd],
                y[i + 2 * nd:i + 2 * nd + k], y[i + 2 * nd + k:i + 2 * nd + 2 * k],
                y[i + 2 * nd + 2 * k:i + 3 * nd + 2 * k])

    def nu(self, y: np.ndarray) -> np.ndarray:
        """[v_b; q_D'] (6 + nd,)."""
        nd = self.s.nd
        return np.concatenate([y[TWIST], y[NB + nd:NB + 2 * nd]])


def _coupling_free(fs: FreeSystem, d: dict, eta: np.ndarray, constant: bool = True
                   ) -> np.ndarray:
    """B (k, 6 + nd): the modal equations' dependence on [a_b; q_D''] (module docstring);
    without ``constant`` its part linear in eta alone (for B' along eta')."""
    s = fs.s
    k = s.k
    Bb = d["base_influence"][0].copy() if constant and "base_influence" in d \
        else np.zeros((k, 6))
    Bj = d["rigid_influence"][0][:, s.D].copy() if constant else np.zeros((k, s.nd))
    if s.complete:
        A = d["accel_stiffness"][0] @ eta  # (6 + nq, k): the base's six, then the joints
        Bb += A[:6].T
        Bj += A[6 + s.D].T
        if "basis_rate" in d:
            for g, j in s._driven_axes:
                Bj[:, j] += d["basis_rate"][0, g] @ eta
    return np.hstack([Bb @ fs.X, Bj])


def _reaction_free(fs: FreeSystem, d: dict, v, nu_r, vF, eta, deta, Bdot, dW2) -> np.ndarray:
    """r (6 + nd,) of the module docstring: for every rate-dependent modal term c, a force on
    [omega_F, q'] whose power is eta'^T c (:func:`maneuver.driven._reaction` over the free
    base's rates), mapped to nu; less B'^T eta' and 1/2 eta^T dOmega^2/dq eta."""
    s = fs.s
    k = len(deta)
    bri = d["base_rate_influence"][0]
    rr = (deta @ bri.reshape(k, -1)).reshape(bri.shape[1:]) @ nu_r
    vi = d["velocity_influence"][0]
    rr[3:] += (deta @ vi.reshape(k, -1)).reshape(vi.shape[1:]) @ v
    s_lin = deta @ d["base_influence"][0][:, :3]  # eta'^T of the a_F terms, linear rows
    if s.complete:
        rr += (d["gyro"][0] @ deta) @ deta
        rr += ((d["rate_stiffness"][0] @ eta) @ deta) @ nu_r
        s_lin = s_lin + (d["accel_stiffness"][0][:3] @ eta) @ deta
        if "basis_rate" in d:
            G = np.tensordot(nu_r, d["gyro"][0], 1)
            for g, col in fs.grid_r:
                g1, g2 = d["basis_rate"][0, g], d["basis_rate2"][0, g]
                rr[col] += 2 * deta @ g1 @ deta + nu_r[col] * (deta @ g2 @ eta) \
                    + deta @ G @ g1 @ eta
                if "basis_cross" in d:
                    for e, cole in fs.grid_r:
                        if e != g:
                            rr[col] += nu_r[cole] * (deta @ d["basis_cross"][0, g, e] @ eta)
    # The omega_F x v_F part of the classical acceleration: (w x v) . s = w . (v x s).
    rV = np.concatenate([np.zeros(3), rr[:3] + _cross(vF, s_lin)])
    r = np.concatenate([fs.X.T @ rV, rr[3 + s.D]]) - Bdot.T @ deta
    for c, dw2 in dW2:
        where = np.flatnonzero(s.D == c)
        if len(where):
            r[6 + where[0]] -= 0.5 * eta @ (dw2 * eta)
    return r


def free_terms(fs: FreeSystem, t: float, y: np.ndarray, left: bool = False) -> Terms:
    """:class:`~maneuver.driven.Terms` of the flyer and the driven joints at time t and
    state y (``left``: the scripts' and loads' left limits); the last few kept (the laws'
    sensors and the equations ask in turn)."""
    s = fs.s
    key = ("free", t, left, y[:-1].tobytes())
    hit = s._memo.get(key)
    if hit is not None:
        return hit
    pose, vb, qD, vD, eta, deta, _ = fs.split(y)
    q, v, a = s.script(t, left)
    q[s.D], v[s.D], a[s.D] = qD, vD, 0.0
    d, slopes = s.data(t, q)
    loads = s.load_values(t, left)
    VF = fs.X @ vb
    vF, wF = VF[:3], VF[3:]
    aF0 = np.concatenate([_cross(wF, vF), np.zeros(3)])
    nu_r, acc_r = np.concatenate([wF, v]), np.concatenate([aF0, a])
    p = _forcing(d, loads, v[None], a[None], aF0[None], wF[None])[0]
    if s.complete:
        Dm, K = (x[0] for x in _coupling(d, s.zeta_v, nu_r[None], acc_r[None], loads,
                                         fs.grid_r))
    else:
        w = d["omega"][0]
        Dm, K = np.diag(2 * s.zeta * w), np.diag(w * w)
    B = _coupling_free(fs, d, eta)
    Bdot = _coupling_free(fs, d, deta, constant=False)
    dW2 = []
    for c, dd in slopes:
        Bdot = Bdot + _coupling_free(fs, dd, eta) * v[c]
        dW2.append((c, dd["omega"][0]))
    r = _reaction_free(fs, d, v, nu_r, vF, eta, deta, Bdot, dW2)
    M, h = _rigid(fs, pose, q, vb, v, a)
    Ph = fs.X[3:, 3:].T @ d["base_point"][0][3:6] if "base_point" in d \
        else np.zeros((3, s.k))
    out = Terms(q, v, a, p, Dm, K, B, M, h, r, d["omega"][0] ** 2, Ph)
    if len(s._memo) >= 8:
        s._memo.clear()
    s._memo[key] = out
    return out


def _rigid(fs: FreeSystem, pose, q, vb, v, a) -> tuple[np.ndarray, np.ndarray]:
    """M_nn (with the rotors) and h_n: the free flyer's and driven joints' rows of CRBA and
    RNEA at the base pose (gravity, if any, acts in the world)."""
    s = fs.s
    qp = pin_configuration(s.tree, q)
    qp[:7] = pose
    qp[3:7] /= np.linalg.norm(pose[3:7])
    vp, ap = np.zeros(s.model.nv), np.zeros(s.model.nv)
    vp[:6], vp[s.vi], ap[s.vi] = vb, v, a
    M = pin.crba(s.model, s.pdata, qp)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(s.model, s.pdata, qp, vp, ap)
    return M[np.ix_(fs.G, fs.G)] + np.diag(fs.rotor), h[fs.G]


def free_evaluate(fs: FreeSystem, t: float, y: np.ndarray, tau: np.ndarray,
                  left: bool = False):
    """[a_b; q_D''] (6 + nd,), eta'', the terms and the energy at (t, y) under the
    generalized forces tau (6 + nd,); the base torque's modal force Ph^T tau_b where the law
    has a point (the torque acts on the base's body, which turns with the modes too)."""
    _, _, _, _, eta, deta, _ = fs.split(y)
    c = free_terms(fs, t, y, left)
    f_e = c.p - c.D @ deta - c.K @ eta + c.Ph.T @ tau[3:6]
    acc = np.linalg.solve(c.M - c.B.T @ c.B, tau + c.r - c.h - c.B.T @ f_e)
    nu = fs.nu(y)
    E = float(0.5 * nu @ c.M @ nu + nu @ c.B.T @ deta + 0.5 * deta @ deta
              + 0.5 * eta @ (c.omega2 * eta))
    return acc, f_e - c.B @ acc, c, E


def pose_rate(pose: np.ndarray, vb: np.ndarray) -> np.ndarray:
    """d/dt of the pose (7,) (xyz, quaternion xyzw) under the twist vb (6,), own frame:
    x' = R v, Q' = Q (0, omega) / 2 (the quaternion's norm drifts at the integrator's error;
    the attitude is read from it normalised)."""
    x, w = pose[3:6], pose[6]
    om = vb[3:]
    R = pin.Quaternion(pose[6], *pose[3:6]).normalized().matrix()
    return np.concatenate([R @ vb[:3], 0.5 * (w * om + _cross(x, om)), [-0.5 * x @ om]])


def attitude(pose: np.ndarray) -> np.ndarray:
    """R (3, 3) of the pose's quaternion (xyzw), normalised."""
    return pin.Quaternion(pose[6], *pose[3:6]).normalized().matrix()


def gyro(fs: FreeSystem, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The attitude (3, 3) and body rate (3,) rad/s the base law reads: the free flyer's,
    and with a point, times its elastic rotation, R exp(Ph eta), and plus its rate Ph eta'."""
    pose, vb, _, _, eta, deta, _ = fs.split(y)
    if fs.law is None or fs.law.point is None:
        return attitude(pose), vb[3:].copy()
    Ph = free_terms(fs, t, y).Ph
    return attitude(pose) @ pin.exp3(Ph @ eta), vb[3:] + Ph @ deta


class FreeHold:
    """The laws' torques, the sampled ones held between their samples: :meth:`at` the
    generalized forces [0; tau_b; tau_D] and each law's (commanded, applied) at (t, y),
    :meth:`sample` the sampled laws due at t taking a new sample from y."""

    def __init__(self, fs: FreeSystem, control: Control, t0: float, y0: np.ndarray):
        self.fs, self.control, self.t0 = fs, control, t0
        self.sampled = np.array([w.sample_period is not None for w in control.laws], bool)
        law = control.base
        self.base_period = None if law is None else law.sample_period
        self.held = self._now(t0, y0)

    def _feedforward(self, t: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The base's and the joints' rigid feed-forward at t (module docstring of
        :mod:`maneuver.base_control`): the base held still where it has a PD law, else
        the joints' with the base free at zero momentum."""
        s, c = self.fs.s, self.control
        base_ff = c.base is not None and c.base.feedforward
        if not (base_ff or c.feedforward):
            return None, None
        key = ("free", t)
        if key not in s._ff:
            if len(s._ff) >= 64:
                s._ff.clear()
            q, v, a = s.script(t, False)
            if self.fs.held_still:
                tb, tj = hold_still(s.st, q, v, a)
            else:
                tb, tj = np.zeros(3), zero_momentum_torques(s.st, q, v, a)
            s._ff[key] = (tb, tj[s.D] + s.rotor * a[s.D])
        tb, tj = s._ff[key]
        return tb.copy(), tj.copy()

    def _now(self, t: float, y: np.ndarray, left: bool = False) -> tuple:
        """Every law's (commanded, applied) now: joints (nd,) each, base (3,) each."""
        fs, c = self.fs, self.control
        s = fs.s
        pose, vb, qD, vD, eta, deta, err = fs.split(y)
        q, v, _ = s.script(t, False)
        ffb, ffj = self._feedforward(t)
        if c.laws:
            cmd = law_torques(c, t, Sensors(qD.copy(), vD.copy(), q[s.D], v[s.D], err.copy(),
                                            eta.copy(), deta.copy()), ffj, left)
            app = limited(c, cmd)
        else:
            cmd = app = np.zeros(0)
        if c.base is None:
            return cmd, app, np.zeros(3), np.zeros(3)
        cb = base_torque(c.base, t, *gyro(fs, t, y), ffb, left)
        return cmd, app, cb, limited_base(c.base, cb)

    def laws(self, t: float, y: np.ndarray, left: bool = False) -> tuple:
        now = self._now(t, y, left)
        base_held = self.base_period is not None
        return (np.where(self.sampled, self.held[0], now[0]),
                np.where(self.sampled, self.held[1], now[1]),
                self.held[2] if base_held else now[2], self.held[3] if base_held else now[3])

    def at(self, t: float, y: np.ndarray, left: bool = False) -> np.ndarray:
        _, app, _, tb = self.laws(t, y, left)
        return np.concatenate([np.zeros(3), tb, app])

    def sample(self, t: float, y: np.ndarray) -> None:
        due = sampled_now(self.fs.s, self.t0, t) & self.sampled
        base_due = self.base_period is not None and abs(
            round((t - self.t0) / self.base_period) * self.base_period + self.t0 - t) \
            <= 1e-9 * max(1.0, abs(t))
        if due.any() or base_due:
            now = self._now(t, y)
            h = self.held
            self.held = (np.where(due, now[0], h[0]), np.where(due, now[1], h[1]),
                         now[2] if base_due else h[2], now[3] if base_due else h[3])


def _momentum(fs: FreeSystem, y: np.ndarray, c: Terms) -> np.ndarray:
    """The model's momentum about the world origin, world axes (6,): the base rows of
    dT/dnu, M_b nu + B_b^T eta' (the flyer's frame: force and moment about its origin),
    carried to the world by the base pose."""
    pose, _, _, _, _, deta, _ = fs.split(y)
    pb = (c.M @ fs.nu(y) + c.B.T @ deta)[:6]
    X = pin.SE3(attitude(pose), pose[:3].copy())
    return X.act(pin.Force(pb[:3], pb[3:])).vector


def integrate_free(db: Database, structure, slew, control: Control, t: np.ndarray,
                   loads=(), zeta: float = 0.0, complete: bool = True, cubic: bool = True,
                   extra_breaks: tuple[float, ...] = (), source=None,
                   rtol: float = RTOL, atol: float = ATOL) -> FreeRun:
    """Integrate a slew on a free base whose attitude (``control.base``) and driven joints
    (``control.joints``) are torque-driven (module docstring); parameters as
    :func:`maneuver.driven.integrate_driven`. The base starts at rest at the neutral pose."""
    s = System(db, structure, slew, control, loads, zeta, complete, cubic, source)
    fs = FreeSystem(s, control)
    nd, k = s.nd, s.k
    extra = tuple(extra_breaks)
    if control.base is not None and control.base.torque is not None:
        extra += tuple(control.base.torque.breakpoints)
    bounds = boundaries(s, t, extra)
    if control.base is not None and control.base.sample_period:
        T, t0_, t1_ = control.base.sample_period, float(t[0]), float(t[-1])
        n = int(math.floor((t1_ - t0_) / T + 1e-9))
        bounds = np.union1d(bounds, [t0_ + i * T for i in range(1, n + 1) if t0_ + i * T < t1_])
    t, bounds = merged_samples(t, bounds)
    t0 = float(t[0])
    q0, v0, _ = s.script(t0, False)
    y = np.concatenate([pin.neutral(s.model)[:7], np.zeros(6), q0[s.D], v0[s.D],
                        np.zeros(2 * k + nd + 1)])
    hold = FreeHold(fs, control, t0, y)

    def rhs(tt, yy):
        tau = hold.at(tt, yy)
        acc, eta_dd, c = free_evaluate(fs, tt, yy, tau)[:3]
        _, vb, qD, vD, _, deta, _ = fs.split(yy)
        q, _, _ = s.script(tt, False)
        power = tau @ fs.nu(yy) + tau[3:6] @ (c.Ph @ deta)  # the base's body turns with eta
        return np.concatenate([pose_rate(yy[POSE], vb), acc[:6], vD, acc[6:], deta, eta_dd,
                               q[s.D] - qD, [power]])

    rec = _FreeRecorder(fs, t)
    try:
        rec.record(0, t0, y, hold)
        j = 1
        for b0, b1 in zip(bounds[:-1], bounds[1:]):
            inner = t[(t > b0) & (t <= b1)]
            sol = solve_ivp(rhs, (b0, b1), y, method="DOP853", t_eval=inner, rtol=rtol,
                            atol=atol)
            if sol.status != 0:
                raise Diverged(f"the integration failed at t = {sol.t[-1]:.4g} s: "
                               f"{sol.message}")
            for m in range(len(inner) - 1):
                rec.record(j, float(inner[m]), sol.y[:, m], hold)
                j += 1
            y = sol.y[:, -1].copy()
            y[3:7] /= np.linalg.norm(y[3:7])  # the quaternion back on the unit sphere
            before = hold.at(float(b1), y, left=True)
            hold.sample(float(b1), y)
            rec.record(j, float(b1), y, hold, before)
            j += 1
    except Diverged as exc:
        raise diverged(source, exc) from None
    return rec.run(control)


class _FreeRecorder:
    """The outputs on the samples t, one sample at a time (:meth:`record`), then :meth:`run`."""

    def __init__(self, fs: FreeSystem, t: np.ndarray):
        s = fs.s
        self.fs, self.t = fs, t
        nt, nd, nq, k = len(t), s.nd, s.nq, s.k
        self.x = {n: np.zeros((nt, nq)) for n in ("q", "v", "a", "a_left")}
        self.b = {n: np.zeros((nt, m)) for n, m in (("pose", 7), ("v", 6), ("a", 6),
                                                   ("momentum", 6), ("cmd", 3), ("app", 3),
                                                   ("error", 3))}
        self.j = {n: np.zeros((nt, nd)) for n in ("cmd", "app", "ref", "vref")}
        self.eta, self.deta = np.zeros((nt, k)), np.zeros((nt, k))
        self.work, self.energy = np.zeros(nt), np.zeros(nt)

    def record(self, i: int, t: float, y: np.ndarray, hold: FreeHold,
               tau_left: np.ndarray | None = None) -> None:
        fs, s = self.fs, self.fs.s
        if not np.all(np.isfinite(y)):
            raise Diverged(f"the state stopped being finite at t = {t:.4g} s")
        cmd, app, cb, ab = hold.laws(t, y)
        tau = np.concatenate([np.zeros(3), ab, app])
        acc, _, c, E = free_evaluate(fs, t, y, tau)
        s.check(t, c.q)
        pose, vb, qD, vD, eta, deta, _ = fs.split(y)
        a = c.a.copy()
        a[s.D] = acc[6:]
        left = a.copy()
        if tau_left is not None:
            left[s.D] = free_evaluate(fs, t, y, tau_left, True)[0][6:]
        self.x["q"][i], self.x["v"][i], self.x["a"][i], self.x["a_left"][i] = c.q, c.v, a, left
        self.eta[i], self.deta[i] = eta, deta
        q, v, _ = s.script(t, False)
        for n, val in (("cmd", cmd), ("app", app), ("ref", q[s.D]), ("vref", v[s.D])):
            self.j[n][i] = val
        law = fs.law
        err = pin.log3(gyro(fs, t, y)[0].T @ law.reference) if law is not None \
            else np.zeros(3)
        for n, val in (("pose", pose), ("v", vb), ("a", acc[:6]), ("cmd", cb), ("app", ab),
                       ("error", err), ("momentum", _momentum(fs, y, c))):
            self.b[n][i] = val
        self.work[i], self.energy[i] = y[-1], E

    def run(self, control: Control) -> FreeRun:
        x, j, b = self.x, self.j, self.b
        return FreeRun(control.joints, self.t, x["q"], x["v"], x["a"], x["a_left"], self.eta,
                       self.deta, j["cmd"], j["app"], j["ref"], j["vref"], self.work,
                       self.energy, BaseMotion(b["pose"], b["v"], b["a"], b["momentum"]),
                       b["cmd"], b["app"], b["error"])
