"""The system-modes slew integrator: walk through the modal database, interpolating and
switching.

Model (ARCHITECTURE.md, "Maneuver integration"; the paper's quasistatic system-mode solution):

    eta'' + 2 zeta omega(q) eta' + omega(q)^2 eta = sum_l g_l(q) p_l(t)
                                                   - L(q) q'' - q'^T H(q) q'

with, from the database at q (tracked, sign-aligned, multilinear in the grid cell):
g_l = Phi^T f_l (``load_maps``), L = Phi^T T^T M_full J (``rigid_influence``) and
H = Phi^T T^T M_full dJ/dq (``velocity_influence``), so that the right-hand side is
Phi^T (f_ext - M a_r) with a_r = J q'' + J' q'. The elastic displacement of a named point is
u_P = P(q) Phi(q) eta (``point_maps``): the elastic field moves with its bodies.

Each step [t_i, t_{i+1}] takes omega at the step's midpoint configuration and the exact update
for a right-hand side linear over the step (:func:`maneuver.integrators.modal_step`), so the
step is set by the slew and the loads only. The cost of a step depends on the number of modes,
not on the FE model's size.

Reference set and switching (``transfer``): the reference set is the grid point nearest to
q. When the slew crosses the midpoint between two grid points a and b, the stored overlap
C_ab = Phi_a^T M Phi_b (body-frame components, see :mod:`modal_db.reduced`) gives the state
in the new set, eta_b = C_ab^T eta_a, eta'_b = C_ab^T eta'_a. Two ways to use it:

* ``"interpolate"`` (default): the tracked data are interpolated in the cell and eta stays
  continuous: the amplitudes follow the tracked modes, which is what the adiabatic theorem
  says they do when the configuration changes slowly. Interpolated shapes are continuous
  across the midpoint, so applying C there would count the basis change twice; C is used to
  measure the energy a projection would move (the monitor's transfer loss).
* ``"project"``: no interpolation; the data of the reference set are used as stored and the
  state is projected at each switch, eta_b = C_ab^T eta_a. The physical field is kept, and
  the energy change at each switch is the transfer loss.

In both, the modal energy change E = 1/2 (|eta'|^2 + |omega eta|^2) across the transfer is
recorded for every switch.

Validity monitor, at every step:

* rate ratio: max_j |q'_j| / omega_1(q) (the paper's condition, measured);
* basis-change rate: max over mode pairs of |A_ij q'| / |omega_i - omega_j|, with A the basis
  rotation per radian of the current grid cell, (C_ab - I) / dq: the adiabatic parameter of the
  modes, which must stay small for the quasistatic modes to hold;
* state-transfer loss: the part of the state a projection onto the new set drops, in the mass
  norm of displacement and velocity (|eta'|^2 + omega_1^2 |eta|^2, which a projection cannot
  increase), as a fraction of the largest state norm so far (a fraction of the state at the
  switch itself would be meaningless when the structure is nearly at rest). The modal
  energy change, which mixes frequencies, is recorded per switch but not thresholded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from modal_db.database import Database, grid_point, interpolate, locate

from .integrators import modal_step

#: Warning thresholds of the validity monitor (documented in docs/results-format.md).
THRESHOLDS = {"rate_ratio": 0.1, "basis_change_rate": 0.1, "transfer_loss": 0.05}


@dataclass(frozen=True)
class ModalRun:
    """Result of a system-modes run on the time grid t (nt,).

    eta, deta : (nt, k) modal coordinates in the tracked modes
    eta_dd : (nt, k) modal accelerations from the equations of motion
    omega : (nt, k) rad/s along the slew
    elastic : point -> (nt, 3) elastic displacement, base frame, m
    elastic_torque : (nt, nq) elastic reaction on the joints, L^T eta'', N m
    monitor : name -> (nt,) array
    switches : list of (time s, from point, to point, modal energy lost J, projection loss)
    warnings : list of str
    """

    t: np.ndarray
    eta: np.ndarray
    deta: np.ndarray
    eta_dd: np.ndarray
    omega: np.ndarray
    elastic: dict
    elastic_torque: np.ndarray
    monitor: dict
    switches: list = field(default_factory=list)
    warnings: list = field(default_factory=list)


def _nearest(db: Database, q: np.ndarray) -> int:
    idx = []
    for c, axis in zip(db.joint_index, db.axes):
        idx.append(int(np.argmin(np.abs(axis - q[c]))))
    return int(np.ravel_multi_index(idx, db.shape))


def _path(db: Database, a: int, b: int) -> list[tuple[int, int]]:
    """Grid edges from point a to point b, one axis at a time."""
    ia, ib = list(np.unravel_index(a, db.shape)), np.unravel_index(b, db.shape)
    out = []
    for d in range(len(db.shape)):
        while ia[d] != ib[d]:
            prev = int(np.ravel_multi_index(ia, db.shape))
            ia[d] += 1 if ib[d] > ia[d] else -1
            out.append((prev, int(np.ravel_multi_index(ia, db.shape))))
    return out


def _forcing(mp, load_values: np.ndarray, v: np.ndarray, a: np.ndarray,
             ab: np.ndarray | None = None) -> np.ndarray:
    """Right-hand side of the modal equations, (k,)."""
    p = load_values @ mp.load_maps if len(load_values) else np.zeros(mp.omega.shape)
    p = p - mp.rigid_influence @ a
    if ab is not None:
        p = p - mp.base_influence @ ab
    if v.size:
        p = p - np.einsum("kij,i,j->k", mp.velocity_influence, v, v)
    return p


def _overlap_table(db: Database) -> dict:
    """(a, b) -> tracked overlap, both directions: a dictionary, because the integrator asks
    at every step and a search over the edges would grow with the grid."""
    out = {}
    for e, (a, b) in enumerate(db.edges):
        out[(int(a), int(b))] = db.overlaps[e]
        out[(int(b), int(a))] = db.overlaps[e].T
    return out


def _basis_rate(db: Database, q: np.ndarray, v: np.ndarray, omega: np.ndarray,
                table: dict) -> float:
    corners, _ = locate(db, q)
    if len(corners) < 2:
        return 0.0
    worst = 0.0
    k = db.modes
    gaps = np.abs(omega[:, None] - omega[None, :])
    # Rotation inside a degenerate group is free (the database aligns those groups): only
    # pairs with a real frequency gap count.
    degenerate = gaps <= 1e-3 * np.maximum(omega[:, None], omega[None, :])
    gaps = np.where(degenerate, np.inf, gaps)
    for d, (c, axis) in enumerate(zip(db.joint_index, db.axes)):
        if len(axis) < 2:
            continue
        i = int(np.clip(np.searchsorted(axis, q[c], side="right") - 1, 0, len(axis) - 2))
        idx = list(np.unravel_index(corners[0], db.shape))
        idx[d] = i
        a = int(np.ravel_multi_index(idx, db.shape))
        idx[d] = i + 1
        b = int(np.ravel_multi_index(idx, db.shape))
        A = (table[(a, b)] - np.eye(k)) / (axis[i + 1] - axis[i])
        A = A - np.diag(np.diag(A))
        worst = max(worst, float(np.max(np.abs(A * v[c]) / gaps)))
    return worst


def integrate_system_modes(db: Database, t: np.ndarray, q: np.ndarray, v: np.ndarray,
                           a: np.ndarray, load_values: np.ndarray, zeta: float = 0.0,
                           points: tuple[str, ...] | None = None,
                           eta0: np.ndarray | None = None,
                           deta0: np.ndarray | None = None,
                           transfer: str = "interpolate", on_step=None,
                           base_acc: np.ndarray | None = None) -> ModalRun:
    """Integrate the tracked modal equations along a slew sampled on t.

    Parameters
    ----------
    t : (nt,) s, increasing; q, v, a : (nt, nq) rad, rad/s, rad/s^2 of the slew at t
    load_values : (nt, L) profile values of the database's loads (``db.load_names`` order)
    zeta : modal damping ratio, 0 <= zeta < 1
    points : named points whose elastic displacement to return (default: all stored)
    eta0, deta0 : (k,) initial modal state in the tracked modes at q[0] (default: rest)
    transfer : ``"interpolate"`` or ``"project"`` (module docstring)
    on_step : called as ``on_step(i, eta_i)`` after each step (e.g. to stream to a viewer)
    base_acc : (nt, 6) free base: classical acceleration of the base origin and angular
        acceleration, base axes (:func:`maneuver.rigid.base_acceleration`); its modal forcing
        is -Phi^T M R a_b (``base_influence``). Terms in the base's angular velocity are
        neglected with the other Coriolis and centrifugal terms (quasistatic).
    """
    if transfer not in ("interpolate", "project"):
        raise ValueError("transfer must be 'interpolate' or 'project'")
    project = transfer == "project"
    nt = len(t)
    k = db.modes
    points = db.point_names if points is None else points
    pidx = [db.point_names.index(p) for p in points]
    eta = np.zeros((nt, k))
    deta = np.zeros((nt, k))
    eta_dd = np.zeros((nt, k))
    omega = np.zeros((nt, k))
    elastic = {p: np.zeros((nt, 3)) for p in points}
    nq = q.shape[1]
    torque = np.zeros((nt, nq))
    mon = {"rate_ratio": np.zeros(nt), "basis_change_rate": np.zeros(nt),
           "transfer_loss": np.zeros(nt), "reference_point": np.zeros(nt, dtype=int)}
    switches = []
    zeta_v = np.full(k, zeta)
    if eta0 is not None:
        eta[0] = eta0
    if deta0 is not None:
        deta[0] = deta0

    ref = _nearest(db, q[0])
    table = _overlap_table(db)

    def data(qq, reference):
        return grid_point(db, reference) if project else interpolate(db, qq)

    mp = data(q[0], ref)
    bacc = (lambda i: None) if base_acc is None else (lambda i: base_acc[i])
    p0 = _forcing(mp, load_values[0], v[0], a[0], bacc(0))
    n_max = 0.0

    def record(i, mp, p):
        omega[i] = mp.omega
        eta_dd[i] = p - 2 * zeta_v * mp.omega * deta[i] - mp.omega**2 * eta[i]
        for name, j in zip(points, pidx):
            elastic[name][i] = mp.point_maps[j, :3] @ eta[i]
        torque[i] = mp.rigid_influence.T @ eta_dd[i]
        rate = np.max(np.abs(v[i])) if nq else 0.0
        mon["rate_ratio"][i] = rate / mp.omega[0]
        mon["basis_change_rate"][i] = _basis_rate(db, q[i], v[i], mp.omega, table)
        mon["reference_point"][i] = ref

    record(0, mp, p0)
    if on_step is not None:
        on_step(0, eta[0])
    for i in range(nt - 1):
        dt = t[i + 1] - t[i]
        mp1 = data(q[i + 1], ref)
        p1 = _forcing(mp1, load_values[i + 1], v[i + 1], a[i + 1], bacc(i + 1))
        # omega at the step's midpoint: omega^2 is interpolated linearly, so within a cell
        # its midpoint value is the mean of the ends'.
        w_mid = np.sqrt(0.5 * (mp.omega**2 + mp1.omega**2))
        c = modal_step(w_mid, zeta_v, dt)
        eta[i + 1] = c.A * eta[i] + c.B * deta[i] + c.C * p0 + c.D * p1
        deta[i + 1] = c.Ap * eta[i] + c.Bp * deta[i] + c.Cp * p0 + c.Dp * p1
        new = _nearest(db, q[i + 1])
        if new != ref:
            for x, y in _path(db, ref, new):
                C = table[(x, y)]
                w0, w1 = db.data["omega"][x], db.data["omega"][y]
                e, de = eta[i + 1], deta[i + 1]
                e0 = 0.5 * (de @ de + (w0 * e) @ (w0 * e))
                ep, dep = C.T @ e, C.T @ de
                e1 = 0.5 * (dep @ dep + (w1 * ep) @ (w1 * ep))
                # Projection loss in a norm that a projection cannot increase (the mass
                # norm of displacement and velocity, one frequency scale): |C^T x| <= |x| as
                # C is a block of an orthogonal matrix. Weighted by the state's size relative
                # to its largest so far, so that switching while at rest reads as no loss.
                w_ref = w0[0]
                n0 = de @ de + w_ref**2 * (e @ e)
                n1 = dep @ dep + w_ref**2 * (ep @ ep)
                n_max = max(n_max, n0)
                frac = (n0 - n1) / n_max if n_max > 0 else 0.0
                if project:
                    eta[i + 1], deta[i + 1] = ep, dep
                switches.append((float(t[i + 1]), x, y, float(e0 - e1), float(frac)))
                mon["transfer_loss"][i + 1] = max(mon["transfer_loss"][i + 1], frac)
            ref = new
            if project:
                mp1 = data(q[i + 1], ref)
                p1 = _forcing(mp1, load_values[i + 1], v[i + 1], a[i + 1], bacc(i + 1))
        record(i + 1, mp1, p1)
        if on_step is not None:
            on_step(i + 1, eta[i + 1])
        n_max = max(n_max, deta[i + 1] @ deta[i + 1]
                    + mp1.omega[0] ** 2 * (eta[i + 1] @ eta[i + 1]))
        p0, mp = p1, mp1

    warnings = []
    for name, thr in THRESHOLDS.items():
        over = np.flatnonzero(mon[name] > thr)
        if len(over):
            warnings.append(f"{name.replace('_', ' ')} {mon[name].max():.3g} exceeds "
                            f"{thr:g} from t = {t[over[0]]:.3g} s: the quasistatic system "
                            "modes may not hold")
    return ModalRun(t, eta, deta, eta_dd, omega, elastic, torque, mon, switches, warnings)
