"""The system-modes slew integrator: walk through the modal database, interpolating and
switching, in both models of ``[slew] model``: the quasistatic one (the paper's) and the
complete one (the default: the basis-motion coupling too, :mod:`maneuver.coupled_step`), and
the batch of a sweep; with the error estimate and the validity monitor.

Model (docs/slew-simulation.md; the paper's quasistatic system-mode solution):

    eta'' + 2 zeta omega(q) eta' + omega(q)^2 eta = sum_l g_l(q) p_l(t)
                                                   - L(q) q'' - q'^T H(q) q'

with, from the database at q (tracked, sign-aligned, multilinear in the grid cell):
g_l = Phi^T f_l (``load_maps``), L = Phi^T T^T M_full J (``rigid_influence``) and
H = Phi^T T^T M_full dJ/dq (``velocity_influence``), so that the right-hand side is
Phi^T (f_ext - M a_r) with a_r = J q'' + J' q'. The elastic displacement of a named point is
u_P = P(q) Phi(q) eta + eta^T S_P(q) eta (``point_maps``; ``second_order``, the beams'
foreshortening, :mod:`modal_db.second_order`, unless ``[slew] kinematics = "linear"``): the
elastic field moves with its bodies.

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

Error estimate (``/monitor/error_estimate``, a fraction of each point's peak elastic
displacement, the largest over the points), from the size of what the model leaves out
(:func:`error_estimate`): the inertial coupling of :mod:`modal_db.inertial` for the
quasistatic model (its first-order response), and the kinematics beyond what the outputs
hold. ``[slew] tolerance`` (default 1 %) decides the warning.

Validity monitor, at every step (recorded; the warning is the estimate's):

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

from modal_db.database import (
    MODE_AXIS,
    PAIR_AXES,
    Database,
    body_axes_maps,
    body_axes_pairs,
    interpolate_many,
    locate_many,
    nearest_points,
)
from modal_db.modes import DEGENERATE_GAP

from .coupled_step import affine_states, coupled_step_maps
from .integrators import ModalStep, modal_step, response_from_rest

#: Reference levels of the validity monitor's indicators (documented in
#: docs/results-format.md): drawn in monitor.png; the warning is the error estimate's.
THRESHOLDS = {"rate_ratio": 0.1, "basis_change_rate": 0.1, "transfer_loss": 0.05}

#: ``[slew] tolerance``: the estimated error, as a fraction of the peak, above which a run
#: warns (:func:`error_estimate`).
TOLERANCE = 0.01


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


def _forcing(data: dict, load_values: np.ndarray, v: np.ndarray, a: np.ndarray,
             ab: np.ndarray | None = None, wb: np.ndarray | None = None) -> np.ndarray:
    """Right-hand side of the modal equations at n instants, (n, k), from modal data with a
    leading axis n (:func:`modal_db.database.interpolate_many`), load values (n, L), rates
    and accelerations (n, nq), the base's acceleration (n, 6) or None and its angular
    velocity (n, 3) or None (a free base: the products of nu = [omega_b, q'],
    ``base_rate_influence``)."""
    p = np.einsum("tl,tlk->tk", load_values, data["load_maps"])
    p = p - np.einsum("tkj,tj->tk", data["rigid_influence"], a)
    if ab is not None:
        p = p - np.einsum("tkj,tj->tk", data["base_influence"], ab)
    if wb is not None and data["base_rate_influence"].size:
        nu = np.concatenate([wb, v], axis=1)
        p = p - np.einsum("tkij,ti,tj->tk", data["base_rate_influence"], nu, nu)
    if v.shape[1]:
        p = p - np.einsum("tkij,ti,tj->tk", data["velocity_influence"], v, v)
    return p


def excitation_shares(db: Database, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                      load_values: np.ndarray) -> np.ndarray:
    """How much the slew's forcing reaches each tracked mode, (k,): the largest over the
    samples of its quasistatic displacement at a stored point, |P_j p_j| / omega_j^2, as a
    fraction of that point's peak quasistatic displacement |sum_j P_j p_j / omega_j^2|,
    the largest over the points (the fraction the error estimate takes, of each point's
    peak). p is the modal forcing of a clamped base (:func:`_forcing`) at n samples of the
    slew, q, v, a (n, nq) rad, rad/s, rad/s^2, load values (n, L); the data are those of
    the nearest grid point (a share, not a response: no interpolation). A mode's dynamic
    response to a slow forcing is its quasistatic one: on the shipped two-link arm the
    run's own per-mode peaks are 0.82-1.0 times these shares (tests/test_time_step.py).
    Without a stored point or a forcing, 1 for each."""
    refs = nearest_points(db, q)
    data = {f: db.data[f][refs] for f in ("omega", "load_maps", "rigid_influence",
                                          "velocity_influence", "point_maps")}
    x = _forcing(data, load_values, v, a) / data["omega"] ** 2  # (n, k)
    P = data["point_maps"][:, :, :3]  # (n, points, 3, k)
    parts = np.linalg.norm(P * x[:, None, None, :], axis=2).max(axis=0)  # (points, k)
    peak = np.linalg.norm(np.einsum("tpck,tk->tpc", P, x), axis=2).max(axis=0)
    ok = peak > 0.0
    if not ok.any():  # no point, or no forcing: nothing to measure, every mode counts
        return np.ones(x.shape[1])
    return (parts[ok] / peak[ok, None]).max(axis=0)


def guard_response(wide: Database, k: int, t: np.ndarray, q: np.ndarray, v: np.ndarray,
                   a: np.ndarray, load_values: np.ndarray, zeta: float,
                   points: tuple[str, ...], frames: tuple | None = None,
                   cubic: bool = False, base_acc: np.ndarray | None = None,
                   base_rate: np.ndarray | None = None) -> dict:
    """The response of the modes beyond the k kept ones, point -> (n, 3) m: the modes
    k .. m - 1 of ``wide`` (a database opened with its guard modes tracked), each driven by
    its own modal forcing (:func:`_forcing`, the same loads and rigid motion as the run) and
    integrated alone from rest by the exact modal update (:func:`response_from_rest`), then
    seen at the points through their linear maps. Their coupling with the kept modes and
    among themselves is left out: a first-order measure of what truncating at k drops (the
    modal truncation part of the error estimate). Arguments as
    :func:`integrate_system_modes`."""
    here = interpolate_many(wide, q, frames, cubic=cubic)
    p = _forcing(here, load_values, v, a, base_acc, base_rate)[:, k:]
    w = here["omega"][:, k:]
    c = modal_step(np.sqrt(0.5 * (w[:-1] ** 2 + w[1:] ** 2)), np.full(w.shape[1], zeta),
                   np.diff(t)[:, None])
    x = response_from_rest(c, *_forced(c, p[:-1], p[1:]))[0]
    return {name: np.einsum("tck,tk->tc",
                            here["point_maps"][:, wide.point_names.index(name), :3, k:], x)
            for name in points}


def _forced(c, p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The forcing's share of every step's exact update, C p_i + D p_{i+1} and
    C' p_i + D' p_{i+1}, for all steps at once (it does not depend on the state); the step
    axis first, coefficients and forcings (nt - 1, ..., k)."""
    return c.C * p0 + c.D * p1, c.Cp * p0 + c.Dp * p1


def _advance(c, i: int, eta: np.ndarray, deta: np.ndarray, f: np.ndarray, fp: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """(eta, eta') after step i: the exact update for a forcing linear over the step
    (:func:`maneuver.integrators.modal_step`), its forcing share f, f' from :func:`_forced`.
    The step axis first: the coefficients are (nt - 1, ..., k), the states and f, f'
    (..., k), contiguous for a batch (..., = the slews). The one update of both the single
    run and the batch, so that the two agree to the last bit of each product."""
    return c.A[i] * eta + c.B[i] * deta + f, c.Ap[i] * eta + c.Bp[i] * deta + fp


def _overlap_table(db: Database) -> dict:
    """(a, b) -> tracked overlap, both directions: a dictionary, because the integrator asks
    at every step and a search over the edges would grow with the grid."""
    out = {}
    for e, (a, b) in enumerate(db.edges):
        out[(int(a), int(b))] = db.overlaps[e]
        out[(int(b), int(a))] = db.overlaps[e].T
    return out


def _basis_rate(db: Database, q: np.ndarray, v: np.ndarray, omega: np.ndarray,
                table: dict) -> np.ndarray:
    """The monitor's basis-change rate at n instants (n,): for each grid axis, the basis
    rotation per radian of the current cell, (C_ab - I) / dq off its diagonal, times the
    joint rate, over the frequency gap of each mode pair (pairs in a degenerate group, whose
    rotation the database aligns, do not count)."""
    n, k = omega.shape
    worst = np.zeros(n)
    lo, frac, _, weights = locate_many(db, q)
    # On a grid point (one corner of nonzero weight) there is no cell to rotate across.
    inside = (weights > 0.0).sum(axis=1) >= 2
    gaps = np.abs(omega[:, :, None] - omega[:, None, :])
    degenerate = gaps <= DEGENERATE_GAP * np.maximum(omega[:, :, None], omega[:, None, :])
    gaps = np.where(degenerate, np.inf, gaps)
    # The cell's reference corner on the other axes: the lower one, or the upper one where
    # q sits on it (fraction 1).
    base = [np.where(frac[:, d] >= 1.0, lo[:, d] + 1, lo[:, d]) if len(ax) > 1
            else np.zeros(n, dtype=int) for d, ax in enumerate(db.axes)]
    off = ~np.eye(k, dtype=bool)
    for d, (c, axis) in enumerate(zip(db.joint_index, db.axes)):
        if len(axis) < 2:
            continue
        i = lo[:, d]
        idx = list(base)
        idx[d] = i
        pa = np.ravel_multi_index(idx, db.shape)
        idx[d] = i + 1
        pb = np.ravel_multi_index(idx, db.shape)
        A = np.stack([table[(int(x), int(y))] for x, y in zip(pa, pb)]) - np.eye(k)
        A = A / (axis[i + 1] - axis[i])[:, None, None]
        r = np.abs(A * v[:, c, None, None]) / gaps
        worst = np.maximum(worst, np.where(off, r, 0.0).max(axis=(1, 2)))
    return np.where(inside, worst, 0.0)


def integrate_system_modes(db: Database, t: np.ndarray, q: np.ndarray, v: np.ndarray,
                           a: np.ndarray, load_values: np.ndarray, zeta: float = 0.0,
                           points: tuple[str, ...] | None = None,
                           eta0: np.ndarray | None = None,
                           deta0: np.ndarray | None = None,
                           transfer: str = "interpolate", on_step=None,
                           base_acc: np.ndarray | None = None,
                           frames: tuple | None = None,
                           a_left: np.ndarray | None = None,
                           load_left: np.ndarray | None = None,
                           orthonormal: bool = False, complete: bool = False,
                           base_rate: np.ndarray | None = None,
                           second_order: bool = True,
                           tolerance: float = TOLERANCE, cubic: bool = False,
                           monitor: bool = True) -> ModalRun:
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
        acceleration, base axes (:func:`maneuver.rigid.base_frame_motion`); its modal forcing
        is -Phi^T M R a_b (``base_influence``). Terms in the base's angular velocity are
        neglected with the other Coriolis and centrifugal terms (quasistatic).
    frames : (R_grid (P, npts, 3, 3), R_t (nt, npts, 3, 3)), the stored points' body
        rotations at the grid points and along the slew: the point maps are then carried in
        body axes (:func:`modal_db.database.interpolate_many`), so that the rigid rotation of
        a joint is exact at every q(t); None: blended in the base frame
    a_left, load_left : (nt, nq), (nt, L) the accelerations and load values as left limits
        where they jump on a sample (:meth:`maneuver.slew.Slew.left_accelerations`, the
        profiles' ``value(left=True)``): each step then ends on the value it reaches, not on
        the next step's (default: a, load_values)
    base_rate : (nt, 3) free base: its angular velocity, base axes
        (:func:`maneuver.rigid.base_angular_velocity`): the forcing of its products with
        itself and the joint rates (``base_rate_influence``)
    orthonormal : the interpolated basis made mass-orthonormal (``[slew] basis``,
        :func:`modal_db.database.gram_correction`)
    complete : the complete linear model (``[slew] model = "complete"``): the gyroscopic,
        centrifugal, Euler and geometric-stiffness maps of :mod:`modal_db.inertial` couple
        the modes, and each step is the exact update of the coupled equations with their
        coefficients at the step's midpoint (:func:`maneuver.coupled_step.coupled_step_maps`);
        with ``transfer = "interpolate"`` only; for a free base over the rates
        [omega_b, q'] and the accelerations [a_b, alpha_b, q''] (needs base_acc and
        base_rate)
    second_order : the points' displacement with the second-order kinematics of the beams
        (``[slew] kinematics``, :func:`point_displacement`)
    tolerance : the error estimate's warning level, a fraction of the peak
    monitor : False: the outputs alone (displacements, torques, modal states), without the
        validity monitor's indicators, the error estimate or warnings: a run whose outputs
        only are compared (the grid part of the estimate, :mod:`maneuver.grid_error`)
    cubic : the data interpolated by the cubic Hermite stencil of the grid
        (:func:`modal_db.database.stencil_many`, ``[slew] interpolation = "cubic"``) instead
        of multilinearly in the cell; with ``transfer = "interpolate"`` only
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
    torque = np.zeros((nt, q.shape[1]))
    mon = {"rate_ratio": np.zeros(nt), "basis_change_rate": np.zeros(nt),
           "transfer_loss": np.zeros(nt), "reference_point": np.zeros(nt, dtype=int)}
    zeta_v = np.full(k, zeta)
    eta[0] = 0.0 if eta0 is None else eta0
    deta[0] = 0.0 if deta0 is None else deta0

    # Left limits where the forcing jumps on a sample: each step ends on the value it
    # reaches (_step_data). The reference set of step i is the grid point nearest q_i.
    a_left = a if a_left is None else a_left
    load_left = load_values if load_left is None else load_left
    refs = nearest_points(db, q)
    table = _overlap_table(db)
    here, p_rec, p_end, w_end = _step_data(db, q, v, a, load_values, a_left, load_left, refs,
                                           frames, orthonormal, project, base_acc, base_rate,
                                           cubic)
    omega[:] = here["omega"]
    # omega at each step's midpoint: the mean of the ends' omega^2 (exact within a cell
    # where omega^2 is interpolated linearly; second order in the step, as the update
    # itself, with the cubic stencil).
    w_mid = np.sqrt(0.5 * (omega[:-1] ** 2 + w_end**2))
    c = modal_step(w_mid, zeta_v, np.diff(t)[:, None]) if nt > 1 else None
    p_start = p_rec[:-1]
    if nt > 1:
        f, fp = _forced(c, p_start, p_end)
    vx, ax, ax_left, grid_rates = _rates(db, v, a, a_left, base_rate, base_acc)
    if complete:
        D, K = _coupling(here, zeta_v, vx, ax, load_values, grid_rates)
        K_end = _coupling(here, zeta_v, vx, ax_left, load_left, grid_rates)[1]
        D_mid = 0.5 * (D[:-1] + D[1:])
        K_mid = 0.5 * (K[:-1] + K_end[1:])
        # The transfer interpolates (no projection changes the state at a switch), so
        # every state follows from the first: marched once, then handed to _march.
        x = _coupled_states(D_mid, K_mid, p_start, p_end, np.diff(t),
                            np.concatenate([eta[0], deta[0]]))

    def step(i: int) -> tuple[np.ndarray, np.ndarray]:
        if complete:
            return x[i + 1, :k], x[i + 1, k:]
        return _advance(c, i, eta[i], deta[i], f[i], fp[i])

    if complete:
        switches = _march_known(db, t, x, eta, deta, omega, refs, table, on_step, mon)
    else:
        switches = _march(db, t, step, eta, deta, omega, refs, table, project, on_step, mon)

    if complete:
        eta_dd[:] = p_rec - np.einsum("tkl,tl->tk", D, deta) - np.einsum("tkl,tl->tk", K, eta)
    else:
        eta_dd[:] = p_rec - 2 * zeta_v * omega * deta - omega**2 * eta
    # Each point's linear and second-order parts once: the outputs and the estimate use both.
    parts = {j: point_parts(here["point_maps"][:, j], here["second_order"][:, j], eta)
             for j in pidx}
    for name, j in zip(points, pidx):
        u1, u2 = parts[j]
        elastic[name][:] = u1 + u2 if second_order else u1
    torque[:] = np.einsum("tkj,tk->tj", here["rigid_influence"], eta_dd)
    if not monitor:
        return ModalRun(t, eta, deta, eta_dd, omega, elastic, torque, mon, switches, [])
    if nt > 1:
        missed = None if complete else _omitted_response(here, c, zeta_v, vx, ax, load_values,
                                                         eta, deta, grid_rates)
        mon.update(error_estimate(here, parts, missed, second_order))
    _indicators(mon, db, q, v, omega, table, refs)
    return ModalRun(t, eta, deta, eta_dd, omega, elastic, torque, mon, switches,
                    estimate_warnings(mon, t, tolerance))


def _march(db: Database, t: np.ndarray, step, eta: np.ndarray, deta: np.ndarray,
           omega: np.ndarray, refs: np.ndarray, table: dict, project: bool, on_step,
           mon: dict) -> list:
    """The sequential part: ``eta[i + 1], deta[i + 1] = step(i)`` for every step, and at
    each crossing of a cell midpoint the transfer to the new reference set (recorded, and
    applied with ``project``; module docstring), the monitor's transfer loss, and
    ``on_step``. Returns the switches (time, from, to, modal energy lost J, loss)."""
    switches = []
    n_max = 0.0
    if on_step is not None:
        on_step(0, eta[0])
    for i in range(len(t) - 1):
        eta[i + 1], deta[i + 1] = step(i)
        if refs[i + 1] != refs[i]:
            for x, y in _path(db, int(refs[i]), int(refs[i + 1])):
                ep, dep, lost, n0, n_max = _transfer(db, table[(x, y)], x, y, eta[i + 1],
                                                     deta[i + 1], n_max)
                frac = (n0 - (dep @ dep + db.data["omega"][x][0] ** 2 * (ep @ ep))) / n_max \
                    if n_max > 0 else 0.0
                if project:
                    eta[i + 1], deta[i + 1] = ep, dep
                switches.append((float(t[i + 1]), x, y, lost, float(frac)))
                mon["transfer_loss"][i + 1] = max(mon["transfer_loss"][i + 1], frac)
        if on_step is not None:
            on_step(i + 1, eta[i + 1])
        n_max = max(n_max, deta[i + 1] @ deta[i + 1]
                    + omega[i + 1, 0] ** 2 * (eta[i + 1] @ eta[i + 1]))
    return switches


def _march_known(db: Database, t: np.ndarray, x: np.ndarray, eta: np.ndarray,
                 deta: np.ndarray, omega: np.ndarray, refs: np.ndarray, table: dict, on_step,
                 mon: dict) -> list:
    """:func:`_march` when every state is known beforehand, x (nt, 2k) = [eta, eta'] (the
    complete model, which interpolates: no switch changes the state), without a Python turn
    a step: the states are copied at once, the largest state norm so far is a running
    maximum, and only the switches are visited, in order, each with the largest norm of the
    states before it and of the transfers before it, as :func:`_march` has it then (the same
    records, to round-off: the norms are summed in another order). ``on_step`` is still
    called for every instant, in order."""
    k = eta.shape[1]
    eta[1:], deta[1:] = x[1:, :k], x[1:, k:]
    norm = np.einsum("tk,tk->t", deta, deta) + omega[:, 0] ** 2 * np.einsum("tk,tk->t", eta, eta)
    norm[0] = 0.0  # _march starts its maximum at 0 and adds each state after its step
    before = np.maximum.accumulate(norm)  # before[i]: the largest norm of states 1 .. i
    switches, carried = [], 0.0
    for j in np.flatnonzero(refs[1:] != refs[:-1]) + 1:
        n_max = max(before[j - 1], carried)
        for a, b in _path(db, int(refs[j - 1]), int(refs[j])):
            ep, dep, lost, n0, n_max = _transfer(db, table[(a, b)], a, b, eta[j], deta[j],
                                                 n_max)
            frac = (n0 - (dep @ dep + db.data["omega"][a][0] ** 2 * (ep @ ep))) / n_max \
                if n_max > 0 else 0.0
            switches.append((float(t[j]), a, b, lost, float(frac)))
            mon["transfer_loss"][j] = max(mon["transfer_loss"][j], frac)
        carried = max(carried, n_max)
    if on_step is not None:
        for i in range(len(t)):
            on_step(i, eta[i])
    return switches


def _coupled_states(D: np.ndarray, K: np.ndarray, p0: np.ndarray, p1: np.ndarray,
                    h: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The states [eta; eta'] (n, 2k) from x0 (2k,) by the coupled update
    x_{i+1} = Phi_i x_i + g_i of :func:`maneuver.coupled_step.coupled_step_maps` (the
    uncoupled exact update times the coupling's correction, exact at every 16th step and
    interpolated between; the exact exponential of
    :func:`maneuver.integrators.coupled_maps` where the interpolation's estimate does not
    hold), with step i's midpoint coefficients D, K (n - 1, k, k) and forcing p0 -> p1
    (n - 1, k) over h (n - 1,). The maps are computed a block of steps at a time, each
    block in one batched call, so that memory stays bounded (~4M entries of 2k + 2 square
    matrices a block) on long slews with many modes; the recurrence is
    :func:`maneuver.coupled_step.affine_states`, batched over blocks of steps (a Python
    loop of one product a step cost ~3 us a step, more than the maps)."""
    k = p0.shape[1]
    size = max(1, 2**22 // (2 * k + 2) ** 2)
    x = np.empty((len(h) + 1, 2 * k))
    x[0] = x0
    for b in range(0, len(h), size):
        s = slice(b, b + size)
        Phi, g = coupled_step_maps(D[s], K[s], p0[s], p1[s], h[s])
        x[b:b + len(g) + 1] = affine_states(Phi, g, x[b])
    return x


def _rates(db: Database, v, a, a_left, base_rate, base_acc) -> tuple:
    """The rates and accelerations the coupling maps take, (n, r) each: the joints', and for
    a free base nu = [omega_b, q'] and [a_b, alpha_b, q''] (accelerations and their left
    limits); and the grid axes whose joints move the basis, with their columns among them."""
    vx, ax, ax_left = v, a, a_left
    if base_rate is not None:
        vx = np.concatenate([base_rate, v], axis=1)
        ax = np.concatenate([base_acc, a], axis=1)
        ax_left = np.concatenate([base_acc, a_left], axis=1)
    grid_rates = tuple((d, c + vx.shape[1] - v.shape[1])
                       for d, (c, axis) in enumerate(zip(db.joint_index, db.axes))
                       if len(axis) > 1)
    return vx, ax, ax_left, grid_rates


def _indicators(mon: dict, db: Database, q: np.ndarray, v: np.ndarray, omega: np.ndarray,
                table: dict, refs: np.ndarray) -> None:
    """The validity monitor's rate ratio, basis-change rate and reference point, into
    ``mon`` (the transfer loss is recorded while stepping)."""
    rate = np.max(np.abs(v), axis=1) if q.shape[1] else np.zeros(len(q))
    mon["rate_ratio"][:] = rate / omega[:, 0]
    mon["basis_change_rate"][:] = _basis_rate(db, q, v, omega, table)
    mon["reference_point"][:] = refs


def _step_data(db: Database, q, v, a, load_values, a_left, load_left, refs: np.ndarray,
               frames, orthonormal: bool, project: bool, base_acc, base_rate,
               cubic: bool = False) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """Every instant's modal data and forcing at once (only the recurrence and the
    switching are sequential): the data (name -> (nt, ...)), the forcing at each instant
    (nt, k), the forcing each step ends on (nt - 1, k; the left limit where a trapezoid's
    acceleration or a rectangular load jumps on a sample) and omega there (nt - 1, k).
    ``project``: the data of the reference set ``refs`` (the grid point nearest each q), as
    stored, at both ends of each step; otherwise interpolated at each q."""
    ab = base_acc
    if project:
        here = {f: db.data[f][refs] for f in MODE_AXIS if f != "residual"}
        for f in PAIR_AXES:  # the coupling maps (the error estimate) and the second order
            here[f] = db.data[f][refs]
        if frames is not None:  # the reference set's maps, turned to each q(t)
            for f, turn in (("point_maps", body_axes_maps), ("second_order", body_axes_pairs)):
                here[f] = turn(turn(here[f], frames[0][refs]), frames[1], True)
        ahead = {f: x[:-1] for f, x in here.items()}
        wb = base_rate
        p_rec = _forcing(here, load_values, v, a, ab, wb)
        p_end = _forcing(ahead, load_left[1:], v[1:], a_left[1:],
                         None if ab is None else ab[1:], None if wb is None else wb[1:])
        return here, p_rec, p_end, ahead["omega"]
    jumps = not (a_left is a or np.array_equal(a_left, a)) or not (
        load_left is load_values or np.array_equal(load_left, load_values))
    here = interpolate_many(db, q, frames, orthonormal, cubic)
    p_rec = _forcing(here, load_values, v, a, ab, base_rate)
    p_end = p_rec[1:] if not jumps else _forcing(here, load_left, v, a_left, ab,
                                                 base_rate)[1:]
    return here, p_rec, p_end, here["omega"][1:]


#: Instants per piece of the second-order output: a gathered (n, 3, k, k) copy of all of them
#: at once was most of a sweep's cost (11x slower than in pieces this size).
CHUNK = 8192


def point_parts(maps: np.ndarray, second: np.ndarray, eta: np.ndarray,
                rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A named point's elastic displacement at n instants in its two parts, (n, 3) each, m,
    base frame: the linear u1 = P Phi eta and the second-order u2 = eta^T S eta, from its
    point maps (n, 6, k), its second-order maps (n, 3, k, k) (:mod:`modal_db.second_order`)
    and eta (n, k). ``rows`` (n,): instant i takes row rows[i] of ``maps`` and ``second``
    (a sweep's shared configurations); None: row i."""
    n, k = eta.shape
    u1 = np.einsum("tck,tk->tc", maps[:, :3] if rows is None else maps[rows, :3], eta)
    X = (eta[:, :, None] * eta[:, None, :]).reshape(n, k * k)
    S = second.reshape(second.shape[0], 3, k * k)
    u2 = np.empty((n, 3))
    for a in range(0, n, CHUNK):
        part = slice(a, a + CHUNK)
        u2[part] = np.einsum("tcj,tj->tc", S[part] if rows is None else S[rows[part]],
                             X[part])
    return u1, u2


def point_displacement(maps: np.ndarray, second: np.ndarray | None, eta: np.ndarray,
                       rows: np.ndarray | None = None) -> np.ndarray:
    """A named point's elastic displacement, u1 + u2 of :func:`point_parts`, or u1 alone
    with ``second`` None (linear outputs): the output map of the batch, the same sums as
    the single run's."""
    if second is None:
        return np.einsum("tck,tk->tc", maps[:, :3] if rows is None else maps[rows, :3], eta)
    u1, u2 = point_parts(maps, second, eta, rows)
    return u1 + u2


def _coupling(data: dict, zeta: np.ndarray, v: np.ndarray, a: np.ndarray,
              load_values: np.ndarray, grid_rates: tuple = ()
              ) -> tuple[np.ndarray, np.ndarray]:
    """The complete model's damping and stiffness matrices at n instants, (n, k, k) each
    (:mod:`modal_db.inertial`): D = 2 Z Omega + sum_i q'_i G_i and
    K = Omega^2 + sum_i q''_i A_i + sum_ij q'_i q'_j V_ij + sum_l s_l L_l, and the motion of
    the basis itself along each grid axis d (``grid_rates``: (d, its column of v and a)),
    from the Galerkin projection of the body-axes field w = Psi(q) eta
    (docs/slews-and-sweeps.md, "The complete model"):

        D += 2 q'_d Gamma_d,   K += q''_d Gamma_d + q'_d^2 (Gamma2_d + G_d Gamma_d),

    Gamma_d = Psi^T M dPsi/dq_d and Gamma2_d = Psi^T M d2Psi/dq_d^2 from the stored
    overlaps (:func:`modal_db.database.basis_rates`). The gyroscopic term acts on the whole
    velocity of the field, Psi eta' + sum_d q'_d dPsi/dq_d eta, so every rate's G_i meets
    every grid rate's basis motion: K += (sum_i q'_i G_i) q'_d Gamma_d, dPsi/dq_d taken in
    the tracked span (Psi Gamma_d). That product of two different rates is what a slew
    moving two joints at once needs (a joint that only turns the structure has Gamma = 0
    but a gyroscopic G). Two different grid rates also meet in the acceleration of the
    field, K += sum_(d != e) q'_d q'_e Gamma2_de with Gamma2_de = Psi^T M d2Psi/dq_d dq_e
    (:func:`modal_db.database.cross_rates`, from the Gamma_d along the other axis: the
    stored overlaps give no cell diagonal)."""
    w = data["omega"]
    D = np.einsum("tk,kl->tkl", 2 * zeta * w, np.eye(w.shape[1]))
    K = np.einsum("tk,kl->tkl", w * w, np.eye(w.shape[1]))
    if v.shape[1]:
        D = D + np.einsum("ti,tikl->tkl", v, data["gyro"])
        K = K + np.einsum("ti,tikl->tkl", a, data["accel_stiffness"])
        K = K + np.einsum("ti,tj,tijkl->tkl", v, v, data["rate_stiffness"])
    if load_values.shape[1]:
        K = K + np.einsum("tl,tlkm->tkm", load_values, data["load_stiffness"])
    if "basis_rate" in data:
        G = np.einsum("ti,tikl->tkl", v, data["gyro"]) if v.shape[1] else 0.0  # sum_i q'_i G_i
        for d, col in grid_rates:
            g1, g2 = data["basis_rate"][:, d], data["basis_rate2"][:, d]
            rate, acc = v[:, col, None, None], a[:, col, None, None]
            D = D + 2 * rate * g1
            K = K + acc * g1 + rate * rate * g2 + rate * (G @ g1)
        if "basis_cross" in data:  # two different grid rates: sum_(d != e) q'_d q'_e Gamma2_de
            for d, col in grid_rates:
                for e, cole in grid_rates:
                    if d != e:
                        K = K + (v[:, col] * v[:, cole])[:, None, None] * \
                            data["basis_cross"][:, d, e]
    return D, K


def _transfer(db: Database, C: np.ndarray, x: int, y: int, e: np.ndarray, de: np.ndarray,
              n_max: float) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """The state (e, de) in set x projected onto set y across their edge (overlap C):
    (eta_y, eta'_y, modal energy lost J, the state's norm before, the largest norm so far).
    The norm is the mass norm of displacement and velocity at one frequency scale, which a
    projection cannot increase (|C^T x| <= |x|, C a block of an orthogonal matrix); the
    loss is taken relative to the largest state so far, so that switching while at rest
    reads as no loss."""
    w0, w1 = db.data["omega"][x], db.data["omega"][y]
    e0 = 0.5 * (de @ de + (w0 * e) @ (w0 * e))
    ep, dep = C.T @ e, C.T @ de
    e1 = 0.5 * (dep @ dep + (w1 * ep) @ (w1 * ep))
    n0 = de @ de + w0[0] ** 2 * (e @ e)
    return ep, dep, float(e0 - e1), n0, max(n_max, n0)


#: The parts of the error estimate, with what each says in the warning.
ESTIMATE_PARTS = (("estimate_inertial", "the inertial coupling the quasistatic model leaves out"),
                  ("estimate_kinematics", "the geometric nonlinearity beyond the outputs' "
                   "kinematics"),
                  ("estimate_grid", "the database grid's interpolation (refine it: "
                   "maneuver run --tolerance)"),
                  ("estimate_modes", "the modes left out (more [database] modes)"),
                  ("estimate_mesh", "the FE mesh (more elements)"))


def estimate_warnings(mon: dict, t: np.ndarray, tolerance: float) -> list[str]:
    """One line if the error estimate passes the tolerance: how large, from when, and
    which of its parts dominates."""
    est = mon.get("error_estimate")
    if est is None:
        return []
    over = np.flatnonzero(est > tolerance)
    if not len(over):
        return []
    part = max((p for p in ESTIMATE_PARTS if p[0] in mon),
               key=lambda p: mon[p[0]].max())[1]
    return [f"estimated error {100 * est.max():.3g} % of the peak exceeds the tolerance "
            f"{100 * tolerance:g} % from t = {t[over[0]]:.3g} s (mostly {part})"]


def _omitted_response(here: dict, c, zeta: np.ndarray, v: np.ndarray, a: np.ndarray,
                      load_values: np.ndarray, eta: np.ndarray, deta: np.ndarray,
                      grid_rates: tuple = ()) -> np.ndarray:
    """The first-order response (nt, k) of the coupling the quasistatic model leaves out:
    the complete model's D and K (:func:`_coupling`) less the quasistatic diagonal, as a
    load on the run's own state,

        d'' + 2 Z Omega d' + Omega^2 d = -(D - 2 Z Omega) eta' - (K - Omega^2) eta,

    integrated with the run's own steps (``c``, the exact modal update), from rest. One
    term of the Born series of the complete model: its size is what the quasistatic model
    misses, to first order in the coupling."""
    D, K = _coupling(here, zeta, v, a, load_values, grid_rates)
    w = here["omega"]
    idx = np.arange(w.shape[1])
    D[:, idx, idx] -= 2 * zeta * w
    K[:, idx, idx] -= w * w
    dp = -np.einsum("tkl,tl->tk", D, deta) - np.einsum("tkl,tl->tk", K, eta)
    f, fp = _forced(c, dp[:-1], dp[1:])
    return response_from_rest(c, f, fp)[0]


def error_estimate(here: dict, parts: dict, missed: np.ndarray | None,
                   second_order: bool) -> dict:
    """The monitor's error estimate and its two parts, (nt,) each, fractions of each
    point's peak elastic displacement (the largest over the points):

    * ``estimate_inertial``: |P Phi d| of the omitted coupling's response d
      (:func:`_omitted_response`; zero for the complete model, ``missed`` None);
    * ``estimate_kinematics``: with linear outputs, the second-order term they leave out,
      |eta^T S eta| (:mod:`modal_db.second_order`); with second-order outputs, the next
      term of the same expansion, |u2| r with r = max |u2| / max |u1| the expansion's
      ratio on this run (the error of a truncated series taken as its last kept term times
      the ratio of its terms; at 2.6 m of deflection on 10 m, r = 0.14);
    * ``error_estimate``: their sum (point by point, then the largest).

    ``parts``: point index -> (u1, u2) of :func:`point_parts`. Not in it: the
    interpolation between grid points (measured on the shipped unfold, <= 0.1 points
    between a 2.5 and a 10 deg grid), the basis-motion products of two different grid
    rates, and what separates the FE model from the structure (beam theory, mesh):
    docs/slews-and-sweeps.md, "The error estimate".
    """
    nt = next(iter(parts.values()))[0].shape[0] if parts else 0
    out = {"estimate_inertial": np.zeros(nt), "estimate_kinematics": np.zeros(nt),
           "error_estimate": np.zeros(nt)}
    for j, (u1, u2) in parts.items():
        P = here["point_maps"][:, j, :3]
        n1, n2 = np.linalg.norm(u1, axis=1), np.linalg.norm(u2, axis=1)
        peak = np.linalg.norm(u1 + u2 if second_order else u1, axis=1).max()
        if peak <= 0.0:
            continue
        kin = n2 * (n2.max() / n1.max()) if second_order else n2
        inert = np.linalg.norm(np.einsum("tck,tk->tc", P, missed), axis=1) \
            if missed is not None else np.zeros(nt)
        out["estimate_inertial"] = np.maximum(out["estimate_inertial"], inert / peak)
        out["estimate_kinematics"] = np.maximum(out["estimate_kinematics"], kin / peak)
        out["error_estimate"] = np.maximum(out["error_estimate"], (inert + kin) / peak)
    return out


@dataclass(frozen=True)
class BatchRun:
    """S slews integrated together (:func:`integrate_batch`), on time grids padded to one
    length n; slew s is valid up to its ``count[s]`` samples.

    t : (S, n) s; count : (S,)
    eta, deta : (S, n, k) modal coordinates in the tracked modes
    omega : (S, n, k) rad/s
    elastic : point -> (S, n, 3) elastic displacement, base frame, m
    elastic_torque : (S, n, nq) elastic reaction on the joints, N m
    rate_ratio : (S, n) the monitor's max_j |q'_j| / omega_1
    """

    t: np.ndarray
    count: np.ndarray
    eta: np.ndarray
    deta: np.ndarray
    omega: np.ndarray
    elastic: dict
    elastic_torque: np.ndarray
    rate_ratio: np.ndarray


def integrate_batch(db: Database, t: np.ndarray, q: np.ndarray, v: np.ndarray,
                    a: np.ndarray, load_values: np.ndarray, count: np.ndarray,
                    zeta: float = 0.0, points: tuple[str, ...] | None = None,
                    frames: tuple | None = None, second_order: bool = True,
                    cubic: bool = False) -> BatchRun:
    """Many slews of one database advanced together, vectorised over the slews: the same
    model, data and update as :func:`integrate_system_modes` with ``transfer =
    "interpolate"`` and a clamped base, from rest.

    Parameters
    ----------
    t : (S, n) s, each row increasing; rows shorter than n are padded past ``count[s]``
        (any positive steps: the update is causal, so padding never reaches a valid sample)
    q, v, a : (S, n, nq) rad, rad/s, rad/s^2; load_values : (S, n, L)
    count : (S,) valid samples per slew
    frames : (R_grid (P, npts, 3, 3), R_t (S, n, npts, 3, 3)) as in
        :func:`integrate_system_modes`
    """
    S, n = t.shape
    k = db.modes

    def flat(x):
        return x.reshape((S * n,) + x.shape[2:])

    here = interpolate_many(db, flat(q), None if frames is None else (frames[0],
                                                                        flat(frames[1])),
                            cubic=cubic)
    p = _forcing(here, flat(load_values), flat(v), flat(a)).reshape(S, n, k)
    rate = np.max(np.abs(v), axis=2) if q.shape[2] else np.zeros((S, n))
    return advance_batch(db, t, here, None, p, count, zeta, points, rate,
                         second_order=second_order)


def advance_batch(db: Database, t: np.ndarray, table: dict, index: np.ndarray | None,
                  p: np.ndarray, count, zeta: float = 0.0,
                  points: tuple[str, ...] | None = None,
                  rate: np.ndarray | None = None,
                  p_left: np.ndarray | None = None,
                  second_order: bool = True) -> BatchRun:
    """The recurrence and the outputs of :func:`integrate_batch`, from the modal data of
    each sample and its forcing: ``table`` holds the interpolated data of U configurations
    (name -> (U, ...)), ``index`` (S, n) the row of each sample (None: U = S n, in order),
    ``p`` (S, n, k) the forcing, ``rate`` (S, n) max_j |q'_j| for the monitor. A family whose
    slews pass through the same configurations (a sweep) interpolates each once.
    ``p_left`` (S, n, k): the forcing's left limits where it jumps on a sample (default p),
    as in :func:`integrate_system_modes`; ``second_order``: its ``second_order``."""
    S, n = t.shape
    k = db.modes
    points = db.point_names if points is None else points
    rows = np.arange(S * n) if index is None else index.reshape(-1)

    def at(name):
        x = table[name]
        return x if index is None else x[rows]
    omega = at("omega").reshape(S, n, k)
    zeta_v = np.full(k, zeta)
    # Step-major (n - 1, S, k), so that each step reads contiguous rows; the coefficients
    # of the valid steps only, the padding's an identity (its states are never read).
    w_mid = np.sqrt(0.5 * (omega[:, :-1] ** 2 + omega[:, 1:] ** 2)).swapaxes(0, 1)
    dt = np.diff(t, axis=1).T
    valid = np.nonzero(np.arange(n - 1)[:, None] < (np.asarray(count) - 1)[None, :])
    cv = modal_step(w_mid[valid], zeta_v, dt[valid][:, None])
    pt = p.swapaxes(0, 1)
    pl = pt if p_left is None else p_left.swapaxes(0, 1)
    fv, fpv = _forced(cv, pt[:-1][valid], pl[1:][valid])

    def scatter(x, fill):
        out = np.full((n - 1, S, k), fill)
        out[valid] = x
        return out
    c = ModalStep(scatter(cv.A, 1.0), scatter(cv.B, 0.0), None, None, scatter(cv.Ap, 0.0),
                  scatter(cv.Bp, 1.0), None, None)
    f, fp = scatter(fv, 0.0), scatter(fpv, 0.0)
    eta_t = np.zeros((n, S, k))
    deta_t = np.zeros((n, S, k))
    for i in range(n - 1):
        eta_t[i + 1], deta_t[i + 1] = _advance(c, i, eta_t[i], deta_t[i], f[i], fp[i])
    eta, deta = eta_t.swapaxes(0, 1), deta_t.swapaxes(0, 1)
    eta_dd = p - 2 * zeta_v * omega * deta - omega**2 * eta
    flat_eta = np.ascontiguousarray(eta).reshape(S * n, k)
    elastic = {}
    for name in points:
        j = db.point_names.index(name)
        maps = table["point_maps"][:, j]
        second = table["second_order"][:, j] if second_order else None
        elastic[name] = point_displacement(maps, second, flat_eta,
                                           None if index is None else rows).reshape(S, n, 3)
    L = at("rigid_influence")
    torque = np.einsum("tkj,tk->tj", L, eta_dd.reshape(S * n, k)).reshape(S, n, L.shape[-1])
    rate = np.zeros((S, n)) if rate is None else rate
    return BatchRun(t, np.asarray(count), eta, deta, omega, elastic, torque,
                    rate / omega[..., 0])


#: The system-modes right-hand side (:func:`_forcing`), the complete model's matrices
#: (:func:`_coupling`) and the rates they take (:func:`_rates`), under the names the
#: torque-driven integrator imports them by (:mod:`maneuver.driven`).
modal_forcing, coupling_matrices, coupling_rates = _forcing, _coupling, _rates
