"""Torque-driven slews: the driven joints' angles and the locked-joint system modes integrated
together (docs/torque-driven.md has the derivation and what it neglects).

With q_D the driven joints' angles, q_S the scripted ones (known), eta the tracked system
modes of the database at q, the equations are (Lagrange's, with the rigid inertia from
Pinocchio and the coupling from the database):

    [ M_DD(q)   B(q, eta)^T ] [ q_D'' ]   [ tau - h_D(q, q', q_S'') + r ]
    [ B(q, eta)      I      ] [ eta'' ] = [ f_e(q, q', q_S'', eta, eta') ]

* M_DD, h_D: the rows and columns of the driven joints of Pinocchio's joint-space inertia
  (CRBA; plus each motor's reflected rotor inertia) and of its inverse dynamics at
  q_D'' = 0 (RNEA: Coriolis, centrifugal, gravity and the scripted joints' accelerations
  M_DS q_S'');
* f_e = p - D eta' - K eta: the system-modes right-hand side of
  :mod:`maneuver.system_modes` with the driven accelerations set to zero (the loads, the
  scripted accelerations, the rate products; with the complete model its gyroscopic,
  centrifugal and geometric-stiffness matrices D, K);
* B = L_D + sum (A_i eta) + Gamma_d eta: what the modal equations take from each driven
  acceleration, the database's rigid influence L = Phi^T M J and, with the complete model, the
  acceleration stiffness A_i and the basis motion Gamma_d of a driven grid joint; the rigid
  rows take the elastic reaction B^T eta'' (the virtual work of the elastic inertia on each
  joint's motion field), so that the mass matrix is symmetric;
* r: the reaction of the rate-dependent elastic terms on the driven joints, chosen so that
  the power they put into the modes is taken from the joints (module function
  :func:`_reaction`): with everything driven, no damping and no loads, the kinetic plus
  elastic energy E = 1/2 q_D'^T M_DD q_D' + q_D'^T B^T eta' + 1/2 |eta'|^2
  + 1/2 eta^T Omega^2(q) eta changes by exactly the work of the torques.

Elimination of eta'' gives (M_DD - B^T B) q_D'' = tau + r - h_D - B^T f_e (M_DD - B^T B is
the joints' inertia less what the tracked modes carry, positive definite), then
eta'' = f_e - B q_D''. The state [q_D, q_D', eta, eta'] (and the tracking error's
integral and the torques' work) is integrated by scipy's DOP853 or Radau (:data:`STIFF`)
between the instants where
a torque or a script jumps (a sampled law's samples, the profiles' and scripts'
breakpoints).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.linalg import lapack

from modal_db.database import Database, locate_many, stencil_many
from modal_db.errors import ScenarioError
from modal_db.kinematics import pin_configuration

from .control import (
    Control,
    Sensors,
    controller_rate,
    feedforward_torques,
    law_torques,
    limited,
    rate_limited,
)
from .controller import check_modes
from .sensing import beyond, elastic_limit, gains, readings, views
from .sensing import setup as sensing_setup

#: The fields the dynamics take at every evaluation (not the large point maps).
FIELDS = ("omega", "load_maps", "rigid_influence", "velocity_influence")
COMPLETE_FIELDS = FIELDS + ("gyro", "accel_stiffness", "rate_stiffness", "load_stiffness",
                            "basis_rate", "basis_rate2", "basis_cross")

#: A free base's fields besides (its acceleration's and rate products' modal forcing).
BASE_FIELDS = ("base_influence", "base_rate_influence")

#: The fields whose derivatives along the grid axes the equations take (B's and Omega^2's).
SLOPE_FIELDS = ("omega", "rigid_influence", "accel_stiffness", "basis_rate")

#: Instants whose scripts an adaptive integration keeps before starting over (its stages
#: ask for each instant two to four times in a row).
KEPT = 64

#: The integrators and their tolerances. With the joints free, the coupled system's top
#: frequencies are those of the pinned structure, set by the inertia a joint keeps once its
#: modes carry theirs, M_DD - B^T B (0.2 % of M_DD on the two-link arm, whose pinned top
#: frequency is then 1,005 Hz against 386 Hz locked): stiff for an explicit method. A
#: motor's reflected rotor inertia adds to it. Where that inertia is below STIFF of the
#: joint's own, Radau (implicit, order 5) steps by accuracy (slowly: ~60,000 evaluations
#: for 0.2 s of the 4-mode arm without rotors); elsewhere DOP853 (explicit, order 8) is
#: cheaper (on the arm's PD slew with a rotor of 5 % of the shoulder's inertia: 2,800
#: evaluations against Radau's 14,900). Either's error stays ~1e-9 of the motion, far below
#: the model's (the grid, the modes kept: ~1e-3).
STIFF = 0.02
RTOL = 1e-9
ATOL = 1e-12


@dataclass(frozen=True)
class DrivenRun:
    """A torque-driven slew on the output samples t (nt,); ``joints`` the driven ones.

    q, v, a : (nt, nq) every joint's angle, rate and acceleration (rad, rad/s, rad/s^2),
        the driven ones integrated, the scripted ones their scripts
    a_left : (nt, nq) the accelerations as left limits where a torque or a script jumps
    eta, deta : (nt, k) the tracked modal state
    commanded, applied : (nt, nd) the laws' torques and the limited ones, N m
    reference, rate_reference : (nt, nd) the driven joints' references, rad and rad/s
    work : (nt,) J, the work of the applied torques since t = 0
    energy : (nt,) J, the kinetic plus elastic energy of the model (module docstring)
    """

    joints: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    a_left: np.ndarray
    eta: np.ndarray
    deta: np.ndarray
    commanded: np.ndarray
    applied: np.ndarray
    reference: np.ndarray
    rate_reference: np.ndarray
    work: np.ndarray
    energy: np.ndarray


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A^-1 b for the small systems of an evaluation (n, n), (n, ...): LAPACK's gesv, as
    ``numpy.linalg.solve`` calls it, without numpy's per-call checks (1.5 against 7.6 us
    of CPU on 2 x 2, most of what the solve cost)."""
    x, info = lapack.dgesv(A, b)[2:]
    if info:
        raise np.linalg.LinAlgError("singular matrix")
    return x


class Diverged(Exception):
    """The closed loop left the database grid or its state stopped being finite."""


class LoopDiverged(ScenarioError):
    """A run's closed loop diverged (:func:`diverged`): one line for ``maneuver run``, a row
    marked diverged for a gain sweep (:mod:`maneuver.gain_sweep`)."""


def diverged(source, exc: Diverged, stepped: bool = False) -> ScenarioError:
    """The one-line error of a run that diverged, naming the scenario ``source``: what
    happened in full (a ScenarioError's ``got`` is cut at 60 characters). ``stepped``: the
    stepped integrator, whose own step can also diverge (a stable loop on too coarse a
    time grid for its joints), so the message cannot blame the loop alone."""
    cause = "lower the gains or widen the grid" + (", or the step: try \"adaptive\""
                                                    if stepped else "")
    return LoopDiverged(source, "control", "a closed loop that stays within the database "
                        f"grid, finite and within the structure's span ({cause}), got: {exc}")


class System:
    """What one evaluation of the equations needs, set up once per run."""

    def __init__(self, db: Database, structure, slew, control: Control, loads, zeta: float,
                 complete: bool, cubic: bool, source):
        self.db, self.st, self.slew, self.control = db, structure, slew, control
        self.loads, self.zeta, self.complete, self.cubic = loads, zeta, complete, cubic
        self.source = source
        names = [s.joint for s in slew.scripts]
        self.D = np.array([names.index(j) for j in control.joints], dtype=int)
        self.nq, self.nd, self.k = len(names), len(self.D), db.modes
        self.names = names
        self.fields = (COMPLETE_FIELDS if complete else FIELDS) + \
            (BASE_FIELDS if structure.tree.free else ())
        tree = structure.tree
        self.model, self.pdata, self.vi = tree.model, tree.model.createData(), tree.v_index
        self.tree = tree
        # The grid axes the data vary along (columns of q) and their ranges.
        self.grid = [(c, ax.min(), ax.max()) for c, ax in zip(db.joint_index, db.axes)
                     if len(ax) > 1]
        self.zeta_v = np.full(self.k, zeta)
        # What an evaluation asks for again: the scripts and the feed-forward at an instant
        # (:meth:`script`; ``_known`` filled ahead by :meth:`prepare`), the coefficients
        # at an instant and state (:func:`terms`), and the data's polynomial in each grid
        # cell (:meth:`cells`, on the first evaluation).
        self._known, self._recent, self._ff, self._memo = {}, {}, {}, {}
        self._cells = None
        # The grid axes whose joints move the basis, with their columns of q (the complete
        # model's basis motion): fixed for a clamped base.
        self.grid_rates = tuple((d, c) for d, (c, axis) in
                                enumerate(zip(db.joint_index, db.axes)) if len(axis) > 1)
        self.no_loads = np.zeros((1, len(db.load_names)))
        idx = tree.v_index[self.D]
        self._upper = (np.minimum.outer(idx, idx), np.maximum.outer(idx, idx))
        self._rotor_diag = np.diag([w.rotor_inertia for w in control.laws])
        # Each grid axis's column among the driven joints (B's basis motion), or none.
        self._driven_axes = tuple((g, int(np.flatnonzero(self.D == c)[0]))
                                  for g, c in self.grid_rates if c in self.D)
        # Each grid column's row among the driven joints (r's dOmega^2/dq term), if driven.
        self._driven_row = {c: int(np.flatnonzero(self.D == c)[0]) for c, _, _ in self.grid
                            if c in self.D}
        # Every field the dynamics take, one flat row per grid point (omega squared).
        parts, self.layout, at = [], {}, 0
        P = int(np.prod(db.shape))
        for f in self.fields:
            if f not in db.data:
                continue
            x = np.asarray(db.data[f], dtype=float)
            x = x * x if f == "omega" else x
            parts.append(x.reshape(P, -1))
            self.layout[f] = (slice(at, at + parts[-1].shape[1]), x.shape[1:])
            at += parts[-1].shape[1]
        base = getattr(control, "base", None)
        if base is not None and base.point is not None:  # a free base's torque point's maps
            x = np.asarray(db.data["point_maps"], float)[:, db.point_names.index(base.point)]
            parts.append(x.reshape(P, -1))
            self.layout["base_point"] = (slice(at, at + parts[-1].shape[1]), x.shape[1:])
        self.flat = np.concatenate(parts, axis=1)
        # The workspace of :meth:`rows` and its fields' views (an evaluation's views of a
        # fresh row cost it ~30 calls).
        self._row = np.empty((1 + len(self.grid), self.flat.shape[1]))
        self._views = (self.fields_of(self._row[0]),
                       [(c, self.fields_of(self._row[1 + j], SLOPE_FIELDS))
                        for j, (c, _, _) in enumerate(self.grid)])
        # The motors' reflected rotor inertias: with the joints free, the inertia left to a
        # joint once its modes carry theirs (M_DD - B^T B) is small (0.2 % of M_DD on the
        # two-link arm), which sets the pinned structure's top frequencies; a rotor's adds
        # to it (a real servo's, n^2 J_rotor, is often larger than the link's own).
        self.rotor = np.array([w.rotor_inertia for w in control.laws])
        # The laws' gains, and which laws' torques follow the joints' state continuously (not
        # an open-loop torque, not sampled: the stepped rule's implicit part through kp, kd,
        # maneuver.driven_step).
        self.kp = np.array([w.kp for w in control.laws])
        self.kd = np.array([w.kd for w in control.laws])
        self.follows = np.array([w.law != "torque" and not w.sample_period
                                 for w in control.laws], dtype=bool)
        self.follows_any = bool(self.follows.any())
        # What the laws read beyond the joints (None: the joints only), and when the modes
        # have grown past what they can describe (a diverged closed loop).
        self.sensing = sensing_setup(db, structure, control, cubic)
        self.limit = elastic_limit(db, structure, slew(np.zeros(1))[0][0])
        if control.controller is not None:
            check_modes(control.controller, self.k, source, "control.controller")

    # -- the scripted part and the loads --------------------------------------------------
    def script(self, t: float, left: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every joint's scripted q, q', q'' at t (copies: the caller overwrites the driven
        ones). The last instant's are kept: the laws, the feed-forward and the equations
        ask for the same t in turn."""
        key = (t, left)
        hit = self._known.get(key) or self._recent.get(key)
        if hit is None:
            if len(self._recent) >= KEPT:
                self._recent.clear()
            q, v, a = (x[0] for x in self.slew(np.array([t])))
            if left:
                a = self.slew.left_accelerations(np.array([t]), a[None])[0]
            hit = self._recent[key] = (q, v, a)
        return tuple(x.copy() for x in hit)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The driven joints' references q_r, q_r' (nd,) at t: their scripts."""
        hit = self._known.get((t, False))
        q, v, _ = hit if hit is not None else self.script(t, False)
        return q[self.D], v[self.D]

    def prepare(self, t: np.ndarray) -> None:
        """The scripts at instants t (n,) s known ahead (the output samples, the stepped
        integrator's steps), both limits, from one call of the slew on all of them."""
        t = np.asarray(t, dtype=float)
        q, v, a = self.slew(t)
        left = self.slew.left_accelerations(t, a)
        for i, x in enumerate(t.tolist()):
            self._known[(x, False)] = (q[i], v[i], a[i])
            self._known[(x, True)] = (q[i], v[i], left[i])
        if self.control.feedforward:  # their feed-forward too, from one Pinocchio workspace
            from .rigid import rigid_torques_many

            rotor = np.array([w.rotor_inertia for w in self.control.laws])
            ff = rigid_torques_many(self.st, q, v, a)[:, self.D] + rotor * a[:, self.D]
            self._ff.update(zip(t.tolist(), ff))

    def load_values(self, t: float, left: bool) -> np.ndarray:
        if not self.loads:
            return self.no_loads
        out = np.zeros((1, len(self.db.load_names)))
        for spec, prof in self.loads:
            out[0, self.db.load_names.index(spec.name)] = prof.value(np.array([t]),
                                                                     left=left)[0]
        return out

    # -- the data at q and its derivatives along the grid axes ----------------------------
    def check(self, t: float, q: np.ndarray) -> None:
        """Raise :class:`Diverged` where q has left the grid (checked on the samples the
        integrator accepted, not on its trial stages, which may overshoot)."""
        for c, lo, hi in self.grid:
            if not (lo - 1e-9 <= q[c] <= hi + 1e-9):
                raise Diverged(f"joint {self.names[c]} left the database grid "
                               f"[{math.degrees(lo):g}, {math.degrees(hi):g}] deg at "
                               f"t = {t:.4g} s ({math.degrees(q[c]):.4g} deg)")

    def rows(self, q: np.ndarray) -> np.ndarray:
        """The flat table of every field at q (the layout's rows: omega^2 for omega), held
        at the grid's edge beyond it (a trial stage of the integrator may step outside;
        :meth:`check` refuses accepted samples there), then its derivative along each grid
        axis, per rad, (1 + G, F): the interpolation's own, exact for its cubic in the cell
        (:meth:`cells`; central differences of 1e-6 rad gave them to ~1e-10). In the
        workspace the next call overwrites."""
        if self._cells is None:
            self._cells = self.cells()
        axes, strides, coef = self._cells
        cell, rows = 0, np.ones((1, 1))
        for j, (axis, stride) in enumerate(zip(axes, strides)):
            x = min(max(float(q[self.grid[j][0]]), axis[0]), axis[-1])
            i = min(max(bisect.bisect_right(axis, x) - 1, 0), len(axis) - 2)
            h = axis[i + 1] - axis[i]
            s = (x - axis[i]) / h
            m = [1.0, s, s * s, s * s * s]
            dm = [0.0, 1.0 / h, 2 * s / h, 3 * s * s / h]
            # Rows: the value, then each axis's derivative (the tensor product's factors).
            if j:
                m, dm = np.array(m), np.array(dm)
                rows = np.concatenate([rows * m[:, None, None], rows[:1] * dm[:, None, None]],
                                      axis=1).transpose(1, 2, 0).reshape(len(rows) + 1, -1)
            else:
                rows = np.array([m, dm])
            cell += i * stride
        return np.matmul(rows, coef[cell], out=self._row)

    def views(self, q: np.ndarray) -> tuple[dict, list]:
        """The fields at q and their derivatives along the grid axes, views of the workspace
        :meth:`rows` fills, made once (name -> array without the instant axis, omega holding
        omega^2; the derivatives [(column of q, the slope fields)]). Valid until the next
        call: a caller keeps copies."""
        self.rows(q)
        return self._views

    def fields_of(self, row: np.ndarray, names=None) -> dict:
        """The fields of one flat row of :meth:`rows` (name -> view, without the leading
        instant axis; omega holds omega^2), all or those ``names``."""
        return {f: row[sl].reshape(sh) for f, (sl, sh) in self.layout.items()
                if names is None or f in names}

    def data(self, t: float, q: np.ndarray) -> tuple[dict, list]:
        """The fields at q (name -> (1, ...)) as :mod:`maneuver.system_modes` takes them, and
        their derivatives along the grid axes, [(column of q, name -> (1, ...) per rad)]
        (of omega: omega^2's), from :meth:`rows`."""
        acc = self.rows(q).copy()
        here = {f: (np.sqrt(acc[:1, sl]) if f == "omega" else acc[:1, sl]).reshape((1,) + sh)
                for f, (sl, sh) in self.layout.items()}
        steps = [(c, {f: acc[1 + j:2 + j, sl].reshape((1,) + sh)
                      for f, (sl, sh) in self.layout.items() if f in SLOPE_FIELDS})
                 for j, (c, _, _) in enumerate(self.grid)]
        return here, steps

    def cells(self) -> tuple[list, list, np.ndarray]:
        """The interpolated data as a polynomial in each cell of the grid axes: a cubic in
        the fraction s across the cell on each axis (the Hermite blend of
        :func:`~modal_db.database.stencil_many`, or multilinear), so that four blends a
        cell and axis, at s = 0, 1/3, 2/3, 1, give its coefficients exactly (to round-off:
        the 4 x 4 Vandermonde matrix's condition number is ~100). Returns the grid axes,
        each one's stride among the cells, and the coefficients (cells, 4^G, F) over the
        monomials s_1^a_1 ... s_G^a_G (the last axis fastest) of the flat fields."""
        axes = [np.asarray(self.db.axes[d], float) for d, _ in self.grid_rates]
        counts = [len(a) - 1 for a in axes]
        strides = [int(np.prod(counts[j + 1:])) for j in range(len(counts))]
        nodes = np.array([0.0, 1 / 3, 2 / 3, 1.0])
        Vinv = np.linalg.inv(np.vander(nodes, 4, increasing=True))
        G, n_cells = len(axes), int(np.prod(counts))
        q0 = np.zeros(self.nq)
        for c, axis in zip(self.db.joint_index, self.db.axes):
            q0[c] = axis[0]  # a one-point axis's own angle
        Q = np.tile(q0, (n_cells * 4 ** G, 1))
        cell_index = np.array(list(np.ndindex(*counts))).reshape(n_cells, G)  # C order
        sample = np.array(list(np.ndindex(*(4,) * G))).reshape(4 ** G, G)
        for j, (axis, (_, c)) in enumerate(zip(axes, self.grid_rates)):
            i = np.repeat(cell_index[:, j], 4 ** G)
            s = np.tile(nodes[sample[:, j]], n_cells)
            Q[:, c] = axis[i] + s * (axis[i + 1] - axis[i])
            Q[:, c] = np.minimum(Q[:, c], axis[-1])
        values = self.blend(Q).reshape((n_cells,) + (4,) * G + (-1,))
        for j in range(G):  # samples -> coefficients along each axis
            values = np.moveaxis(np.tensordot(Vinv, values, axes=([1], [1 + j])), 0, 1 + j)
        # The axes as lists: a bisection on one is cheaper than numpy's on a scalar.
        return [a.tolist() for a in axes], strides, values.reshape(n_cells, 4 ** G, -1)

    def blend(self, Q: np.ndarray) -> np.ndarray:
        """The flat table of every field (omega^2 for omega) at the configurations Q
        (n, nq) inside the grid, (n, F): the weights of the database's stencil
        (:func:`modal_db.database.stencil_many`, or the cell's corners) on its rows, as
        :func:`~modal_db.database.interpolate_many` blends each field (to round-off)."""
        if self.cubic:
            corners, w = stencil_many(self.db, Q)
        else:
            corners, w = locate_many(self.db, Q)[2:]
        return np.einsum("nc,ncf->nf", w, self.flat[corners])

    def pinocchio(self, q, v, a) -> tuple[np.ndarray, np.ndarray]:
        """The driven rows of the joint-space inertia and of RNEA(q, v, a)."""
        qp = pin_configuration(self.tree, q)
        vp = np.zeros(self.model.nv)
        ap = np.zeros(self.model.nv)
        vp[self.vi], ap[self.vi] = v, a
        M = pin.crba(self.model, self.pdata, qp)
        h = pin.rnea(self.model, self.pdata, qp, vp, ap)
        lo, hi = self._upper  # CRBA fills the upper triangle: the driven block from it
        return M[lo, hi] + self._rotor_diag, h[self.vi[self.D]]


def _coupling_matrix(s: System, f: dict, eta: np.ndarray) -> np.ndarray:
    """B (k, nd) of the fields f (:meth:`System.fields_of`): the modal equations' dependence on
    the driven accelerations, L_D + sum_i (A_i eta) + Gamma_d eta (module docstring)."""
    B = f["rigid_influence"][:, s.D]  # a copy (fancy index)
    if s.complete:
        k = len(eta)
        # (A_i eta) of the driven rows i, as one product over (nd k, k).
        B += (f["accel_stiffness"][s.D].reshape(-1, k) @ eta).reshape(s.nd, k).T
        if "basis_rate" in f:
            for g, j in s._driven_axes:
                B[:, j] += f["basis_rate"][g] @ eta
    return B


def _coupling_rate(s: System, f: dict, slopes, v: np.ndarray, eta: np.ndarray,
                   deta: np.ndarray) -> np.ndarray:
    """B' (k, nd) = sum_c dB/dq_c q'_c + dB/deta eta': B is affine in eta and linear in the
    data, so dB/dq_c is B of the data's derivative along c (``slopes``: (column, fields))
    and dB/deta eta' is B's part linear in eta, at eta'."""
    Bdot = _coupling_matrix(s, f, deta) - f["rigid_influence"][:, s.D]
    for c, dd in slopes:
        Bdot += _coupling_matrix(s, dd, eta) * v[c]
    return Bdot


def _forcing_one(s: System, f: dict, loads: np.ndarray, v: np.ndarray, a: np.ndarray,
                 vv: np.ndarray) -> np.ndarray:
    """p (k,): :func:`maneuver.system_modes.modal_forcing` at one instant (the same sums as
    matrix products: its einsums' set-up was most of their cost on these sizes); loads
    (L,), v, a (nq,), vv the flat outer product v v^T (nq^2,)."""
    k = len(f["omega"])
    p = loads @ f["load_maps"] if len(loads) else np.zeros(k)
    return p - f["rigid_influence"] @ a - f["velocity_influence"].reshape(k, -1) @ vv


def _damping_stiffness(s: System, f: dict, loads: np.ndarray, v: np.ndarray, a: np.ndarray,
                       vv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """D, K (k, k) of the modal equations at one instant (the complete model's:
    :func:`maneuver.system_modes.coupling_matrices`, the same sums as matrix products;
    else 2 Z Omega and Omega^2), and sum_i q'_i G_i (k, k) (None without the complete
    model)."""
    w2 = f["omega"]
    k = len(w2)
    if not s.complete:
        w = np.sqrt(w2)
        return np.diag(2 * s.zeta * w), np.diag(w * w), None
    kk, nq = k * k, len(v)
    G = (v @ f["gyro"].reshape(nq, kk)).reshape(k, k)
    D = np.diag(2 * s.zeta * np.sqrt(w2)) + G
    K = a @ f["accel_stiffness"].reshape(nq, kk) + vv @ f["rate_stiffness"].reshape(-1, kk)
    if len(loads):
        K += loads @ f["load_stiffness"].reshape(len(loads), kk)
    K = K.reshape(k, k)
    K.flat[::k + 1] += w2
    if "basis_rate" in f:
        for d, col in s.grid_rates:
            g1, g2 = f["basis_rate"][d], f["basis_rate2"][d]
            D += 2 * v[col] * g1
            K += a[col] * g1 + v[col] * v[col] * g2 + v[col] * (G @ g1)
        if "basis_cross" in f:  # two different grid rates: sum_(d != e) q'_d q'_e Gamma2_de
            for d, col in s.grid_rates:
                for e, cole in s.grid_rates:
                    if d != e:
                        K += (v[col] * v[cole]) * f["basis_cross"][d, e]
    return D, K, G


def _reaction(s: System, f: dict, v: np.ndarray, eta, deta, G, Bdot, dW2) -> np.ndarray:
    """r (nd,) of the module docstring: for every rate-dependent term c of the modal
    equations (c in eta'' = ... - c), a joint-space force whose power q'^T r equals the
    power eta'^T c it puts into the modes, so that the energy exchange between the joints
    and the modes balances; and - B'^T eta' - 1/2 eta^T dOmega^2/dq eta, the parts of
    dE/dt that the coupling and the stiffness's change with q bring. Only the driven rows
    are used (a scripted joint's actuator supplies its own power). G: sum_i q'_i G_i."""
    # The contractions as products of small 2-D matrices (an einsum's set-up, or a stack of
    # matrix products, was most of their cost).
    k, nq = len(deta), len(v)
    r = (deta @ f["velocity_influence"].reshape(k, -1)).reshape(nq, nq) @ v
    if s.complete:
        r += (f["gyro"].reshape(-1, k) @ deta).reshape(nq, k) @ deta
        r += ((f["rate_stiffness"].reshape(-1, k) @ eta).reshape(-1, k) @ deta).reshape(
            nq, nq) @ v
        if "basis_rate" in f:
            for g, col in s.grid_rates:
                g1, g2 = f["basis_rate"][g], f["basis_rate2"][g]
                r[col] += 2 * deta @ g1 @ deta + v[col] * (deta @ g2 @ eta) \
                    + deta @ G @ g1 @ eta
                if "basis_cross" in f:
                    for e, cole in s.grid_rates:
                        if e != g:
                            r[col] += v[cole] * (deta @ f["basis_cross"][g, e] @ eta)
    r = r[s.D] - Bdot.T @ deta
    for c, dw2 in dW2:
        if c in s._driven_row:
            r[s._driven_row[c]] -= 0.5 * eta @ (dw2 * eta)
    return r


@dataclass(frozen=True)
class Terms:
    """The equations' coefficients at one instant and state (module docstring), of a clamped
    base's driven joints (n = nd rigid coordinates) or of a free base's flyer and driven
    joints (n = 6 + nd, :mod:`maneuver.driven_free`): every joint's q, q' and the scripted
    q'' (driven ones 0) (nq,); the modal right-hand side without the driven accelerations,
    f_e = p - D eta' - K eta, as p (k,), D, K (k, k); B (k, n); the rigid equations' rows
    M (n, n) and h (n,); the reaction r (n,); Omega^2 (k,); Ph (3, k) a free base's
    elastic rotation per unit eta at its law's point, the flyer's axes (zero without one;
    None on a clamped base)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    p: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray
    M: np.ndarray
    h: np.ndarray
    r: np.ndarray
    omega2: np.ndarray
    Ph: np.ndarray | None = None


def terms(s: System, t: float, y: np.ndarray, left: bool = False) -> Terms:
    """:class:`Terms` at time t and state y (``left``: the scripts' and loads' left
    limits). The last few are kept by (t, left, the joints' and modes' state): a recorded
    sample and the step that starts from it ask for the same ones."""
    nd, k = s.nd, s.k
    key = (t, left, y[:2 * nd + 2 * k].tobytes())
    hit = s._memo.get(key)
    if hit is not None:
        return hit
    qD, vD, eta, deta = y[:nd], y[nd:2 * nd], y[2 * nd:2 * nd + k], y[2 * nd + k:2 * nd + 2 * k]
    q, v, a = s.script(t, left)
    q[s.D], v[s.D], a[s.D] = qD, vD, 0.0
    f, slopes = s.views(q)
    loads = s.load_values(t, left)[0]
    vv = np.multiply.outer(v, v).ravel()
    p = _forcing_one(s, f, loads, v, a, vv)
    Dm, K, G = _damping_stiffness(s, f, loads, v, a, vv)
    B = _coupling_matrix(s, f, eta)
    Bdot = _coupling_rate(s, f, slopes, v, eta, deta)
    dW2 = [(c, dd["omega"]) for c, dd in slopes]  # dOmega^2/dq_c
    r = _reaction(s, f, v, eta, deta, G, Bdot, dW2)
    M, h_D = s.pinocchio(q, v, a)
    out = Terms(q, v, a, p, Dm, K, B, M, h_D, r, f["omega"].copy())
    if len(s._memo) >= 8:
        s._memo.clear()
    s._memo[key] = out
    return out


def accelerations(s: System, t: float, y: np.ndarray, tau: np.ndarray, left: bool = False
                  ) -> tuple[np.ndarray, np.ndarray, Terms]:
    """q_D'' (nd,), eta'' (k,) and the terms at time t and state y, torques tau (nd,)."""
    nd, k = s.nd, s.k
    c = terms(s, t, y, left)
    f_e = c.p - c.D @ y[2 * nd + k:2 * nd + 2 * k] - c.K @ y[2 * nd:2 * nd + k]
    aD = solve(c.M - c.B.T @ c.B, tau + c.r - c.h - c.B.T @ f_e)
    return aD, f_e - c.B @ aD, c


def evaluate(s: System, t: float, y: np.ndarray, tau: np.ndarray, left: bool = False):
    """q_D'', eta'' and what the outputs need, at time t and state y, torques tau (nd,):
    (q_D'', eta'', every joint's q, q', q'' (nq,), the energy)."""
    nd, k = s.nd, s.k
    aD, eta_dd, c = accelerations(s, t, y, tau, left)
    a = c.a.copy()
    a[s.D] = aD
    return aD, eta_dd, c.q, c.v, a, energy(c, y[nd:2 * nd], y[2 * nd:2 * nd + k],
                                         y[2 * nd + k:2 * nd + 2 * k])


def energy(c: Terms, vD: np.ndarray, eta: np.ndarray, deta: np.ndarray) -> float:
    """The model's kinetic plus elastic energy (module docstring), J."""
    return float(0.5 * vD @ c.M @ vD + vD @ c.B.T @ deta + 0.5 * deta @ deta
                 + 0.5 * eta @ (c.omega2 * eta))


def sensors(s: System, t: float, y: np.ndarray, xc: np.ndarray | None = None) -> Sensors:
    """What the laws see at (t, y); ``xc`` a discrete controller's state (a continuous one's
    is in y, after the error integral)."""
    nd, k = s.nd, s.k
    q, v, _ = s.script(t, False)
    i = 3 * nd + 2 * k
    if s.control.continuous_states:
        xc = y[i:i + s.control.continuous_states].copy()
    return Sensors(y[:nd].copy(), y[nd:2 * nd].copy(), q[s.D], v[s.D],
                   y[2 * nd + 2 * k:i].copy(), y[2 * nd:2 * nd + k].copy(),
                   y[2 * nd + k:2 * nd + 2 * k].copy(), xc)


def deflection(s: System, t: float, y: np.ndarray, q: np.ndarray | None = None,
               stop: bool = False) -> float:
    """The span less the largest named point's elastic deflection at (t, y), m
    (:func:`maneuver.sensing.beyond`); raises :class:`Diverged` where it is negative (or
    with ``stop``, the runaway event's root): a closed loop whose modes have grown past
    what they describe. ``q`` every joint's angle (default: the scripts with y's driven
    angles)."""
    if s.limit is None:
        return math.inf
    if q is None:
        q = s.script(t, False)[0]
        q[s.D] = y[:s.nd]
    name, u = beyond(s.limit, s.db, q, y[2 * s.nd:2 * s.nd + s.k], stop)
    if u > s.limit.span or stop:
        raise Diverged(f"point {name} deflected {u:.3g} m (span {s.limit.span:.3g} m) at "
                       f"t = {t:.4g} s: {gains(s.control)}")
    return s.limit.span - u


def runaway(s: System) -> dict:
    """solve_ivp's terminal event where a point's deflection passes the span (none without
    point maps), so that a diverging interval stops there rather than at its end."""
    if s.limit is None:
        return {}

    def event(t, y):  # raises Diverged itself where a step ends beyond the span
        return deflection(s, t, y)
    event.terminal = True
    return {"events": event}


def sensed(s: System, t: float, y: np.ndarray, sen: Sensors,
           held: np.ndarray | None = None) -> Sensors:
    """``sen`` with the points and bodies the laws read (:mod:`maneuver.sensing`) and what
    each law measures; the accelerations where ``held``, the torques held until a sampled
    law's sample at t, gives them (the left limit, before the new torque)."""
    if s.sensing is None:
        return sen
    nd, k = s.nd, s.k
    q, v, a = s.script(t, False)
    q[s.D], v[s.D] = y[:nd], y[nd:2 * nd]
    eta, deta = y[2 * nd:2 * nd + k], y[2 * nd + k:2 * nd + 2 * k]
    eta_dd = None
    if held is not None:
        aD, eta_dd = accelerations(s, t, y, held, True)[:2]
        a[s.D] = aD
    points, bodies, rigid, kin = readings(s.sensing, s.db, s.tree, q, v, a, eta, deta,
                                          eta_dd)
    qm, vm = views(s.sensing, kin, q, v, points, s.D, rigid)
    return replace(sen, measured=qm, measured_rate=vm, points=points, bodies=bodies)


def _feedforward(s: System, t: float) -> np.ndarray | None:
    """The feed-forward torque of the reference at t (:func:`~maneuver.control.
    feedforward_torques`)."""
    if not s.control.feedforward:
        return None
    if t not in s._ff:  # a function of t alone, asked for at every evaluation
        if len(s._ff) >= KEPT and (t, False) not in s._known:
            s._ff.clear()
        s._ff[t] = feedforward_torques(s.st, s.control, s.D, *s.script(t, False))
    return s._ff[t].copy()


def law_outputs(s: System, t: float, y: np.ndarray, left: bool = False,
                xc: np.ndarray | None = None, held: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(commanded, applied) torques at t from the state y (``left``: an open-loop profile's
    left limit; ``xc`` a discrete controller's state; ``held``: the torques held until a
    sampled law's sample at t, which give the sensors' accelerations, :func:`sensed`)."""
    cmd = law_torques(s.control, t, sensed(s, t, y, sensors(s, t, y, xc), held),
                      _feedforward(s, t), left)
    return cmd, limited(s.control, cmd)


def boundaries(s: System, t_out: np.ndarray, extra: tuple[float, ...]) -> np.ndarray:
    """The instants the integration stops at: the ends, the scripts' and profiles'
    breakpoints, and every sampled law's samples (each law holds its torque between its own
    samples)."""
    t0, t1 = float(t_out[0]), float(t_out[-1])
    b = {t0, t1} | {x for x in s.slew.breakpoints if t0 < x < t1} | \
        {x for x in extra if t0 < x < t1}
    for w in s.control.laws:
        if w.sample_period:
            n = int(math.floor((t1 - t0) / w.sample_period + 1e-9))
            b |= {t0 + i * w.sample_period for i in range(1, n + 1)
                  if t0 + i * w.sample_period < t1}
    return np.array(sorted(b))


def merged_samples(t: np.ndarray, bounds) -> tuple[np.ndarray, np.ndarray]:
    """The output samples t (nt,) s with the integration's boundaries added, and the
    boundaries: one within round-off (1e-9 relative) of an output sample is that sample
    (6 x 0.05 s against linspace's 0.3 s: no step of 5e-17 s), and of two boundaries as close
    the first is kept. The one merge of every torque-driven integrator's time grid."""
    t = np.asarray(t, dtype=float)
    b = np.unique(np.asarray(bounds, dtype=float))
    if len(b) and len(t):
        i = np.clip(np.searchsorted(t, b), 1, len(t) - 1) if len(t) > 1 else np.zeros(
            len(b), dtype=int)
        lo, hi = t[np.maximum(i - 1, 0)], t[i]
        nearest = np.where(np.abs(b - lo) <= np.abs(hi - b), lo, hi)
        b = np.unique(np.where(np.abs(nearest - b) <= 1e-9 * np.maximum(1.0, np.abs(b)),
                               nearest, b))
    if len(b) > 1:
        b = b[np.concatenate([[True], np.diff(b) > 1e-9 * np.maximum(1.0, np.abs(b[1:]))])]
    out = np.union1d(t, b)
    if len(out) > 1:
        out = out[np.concatenate([[True], np.diff(out) > 1e-9 * np.maximum(1.0, np.abs(
            out[1:]))]) | np.isin(out, b)]
    return out, b


def _jacobian(rhs, t: float, y: np.ndarray, active: int, nd: int) -> np.ndarray:
    """The right-hand side's Jacobian at (t, y) by forward differences over the ``active``
    states it depends on (Radau asks for it where its Newton iteration slows: a constant one,
taken once per interval, failed on the arm without rotors). The work (and an unused error
    integral) drive nothing, and scipy's own difference Jacobian grows its step without
    bound on such a column (to inf, then NaN)."""
    f0 = rhs(t, y)
    J = np.zeros((len(y), len(y)))
    for c in range(active):
        h = 1e-7 * max(abs(y[c]), 1e-3 if c < 2 * nd else 1e-6)
        y1 = y.copy()
        y1[c] += h
        J[:, c] = (rhs(t, y1) - f0) / h
    return J


#: Below this share of their own inertia left to the joints once the modes carry theirs, a
#: failed integration is put down to it (measured: 7e-5 where the 3D test arm without rotors
#: failed, from 2.5e-3 at its start).
KEPT_FLOOR = 1e-3


def _failure(s: System, t: float, y: np.ndarray, message: str) -> str:
    """Why the integrator stopped at (t, y). With the complete model the coupling B grows
    with the modal deflection (its A_i eta terms) while M_DD does not: on joints that keep
    little of their inertia M_DD - B^T B can reach zero, the equations' mass matrix turns
    singular and no step is small enough. Raised as such (:class:`LoopDiverged`, one line)
    where that is what happened: the model's first order in eta outgrowing the joints'
    inertia, not the loop's gains."""
    kept = kept_inertia(s, t, y)
    if kept < KEPT_FLOOR:
        raise LoopDiverged(s.source, "control", "driven joints that keep some of their "
                           "inertia once the modes carry theirs (M - B^T B; a rotor_inertia, "
                           "or [slew] model = \"quasistatic\")",
                           f"{kept:.2g} of it at t = {t:.4g} s")
    return f"the integration failed at t = {t:.4g} s: {message}"


def kept_inertia(s: System, t: float, y: np.ndarray) -> float:
    """The smallest eigenvalue of M_DD^-1/2 (M_DD - B^T B) M_DD^-1/2 at t: the share of
    its inertia a driven joint keeps once the tracked modes carry theirs (1: none carried)."""
    c = terms(s, t, y)
    M, B = c.M, c.B
    L = np.linalg.cholesky(M)
    X = np.linalg.solve(L, np.linalg.solve(L, (M - B.T @ B).T).T)
    return float(np.linalg.eigvalsh(0.5 * (X + X.T)).min())


def sampled_now(s: System, t0: float, t: float) -> np.ndarray:
    """Which sampled laws take a sample at t (nd,) bool."""
    out = np.zeros(s.nd, dtype=bool)
    for i, w in enumerate(s.control.laws):
        if w.sample_period:
            n = round((t - t0) / w.sample_period)
            out[i] = abs(t0 + n * w.sample_period - t) <= 1e-9 * max(1.0, abs(t))
    return out


class Hold:
    """The laws' torques with the sampled ones held between their samples (a zero-order
    hold): :meth:`at` the (commanded, applied) torques at (t, y), :meth:`sample` the sampled
    laws due at t taking their new sample from y."""

    def __init__(self, s: System, t0: float, y0: np.ndarray):
        self.s, self.t0 = s, t0
        self.sampled = np.array([w.sample_period is not None for w in s.control.laws],
                                dtype=bool)
        self._any_sampled = bool(self.sampled.any())
        c = s.control.controller
        self._controlled = np.array([w.law == "controller" for w in s.control.laws],
                                    dtype=bool)
        # A discrete controller's state x_c[n], advanced at each of its samples.
        self.xc = np.zeros(c.states) if c is not None and c.discrete else None
        cmd, app = law_outputs(s, t0, y0, xc=self.xc)
        # The first sample: a rate-limited actuator starts from no torque.
        self.held = (cmd, rate_limited(s.control, app, np.zeros_like(app),
                                       np.ones(len(app), dtype=bool)))
        self._advance(t0, y0)

    def _advance(self, t: float, y: np.ndarray) -> None:
        """x_c[n+1] = A x_c[n] + B u[n] at a discrete controller's sample t."""
        if self.xc is not None:
            self.xc = controller_rate(self.s.control, sensors(self.s, t, y, self.xc))

    def at(self, t: float, y: np.ndarray, left: bool = False
           ) -> tuple[np.ndarray, np.ndarray]:
        if self.s.control.law is None and self.sampled.all():
            return self.held
        cmd, app = law_outputs(self.s, t, y, left, self.xc)
        if not self._any_sampled:
            return cmd, app
        return (np.where(self.sampled, self.held[0], cmd),
                np.where(self.sampled, self.held[1], app))

    def sample(self, t: float, y: np.ndarray) -> None:
        due = sampled_now(self.s, self.t0, t) & self.sampled
        if due.any():
            cmd, app = law_outputs(self.s, t, y, xc=self.xc, held=self.held[1])
            self.held = (np.where(due, cmd, self.held[0]),
                         rate_limited(self.s.control, app, self.held[1], due))
            if self.xc is not None and due[self._controlled].all():
                self._advance(t, y)


class Recorder:
    """The outputs of a run on its samples t, filled one sample at a time
    (:meth:`record`), then :meth:`run`."""

    def __init__(self, s: System, t: np.ndarray):
        self.s, self.t = s, t
        nt, nd, k, nq = len(t), s.nd, s.k, s.nq
        self.out = {n: np.zeros((nt, nq)) for n in ("q", "v", "a", "a_left")}
        self.eta, self.deta = np.zeros((nt, k)), np.zeros((nt, k))
        self.torque = {n: np.zeros((nt, nd)) for n in ("cmd", "app", "ref", "vref")}
        self.work, self.energy = np.zeros(nt), np.zeros(nt)

    def record(self, i: int, t: float, y: np.ndarray, hold: Hold,
               a_right: np.ndarray | None = None, a_left: np.ndarray | None = None,
               tau_left: np.ndarray | None = None,
               torques: tuple[np.ndarray, np.ndarray] | None = None,
               ref: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Sample i at (t, y): ``a_right`` the driven accelerations there (None: the
        equations' with the torques now); their left limit ``a_left``, or the equations'
        with the torques the step ended on, ``tau_left``, or (both None) no jump.
        ``torques`` (commanded, applied) and ``ref`` the references (q_r, q_r') at (t, y)
        where the caller has them (a step's end where nothing jumps): not asked again."""
        s, nd, k = self.s, self.s.nd, self.s.k
        if not np.isfinite(y).all():
            raise Diverged(f"the state stopped being finite at t = {t:.4g} s")
        cmd, tau = hold.at(t, y) if torques is None else torques
        if a_right is None:
            _, _, q, v, a, e = evaluate(s, t, y, tau)
        else:  # the accelerations are known: the coefficients (kept by terms) and energy
            c = terms(s, t, y)
            q, v, a = c.q, c.v, c.a
            e = energy(c, y[nd:2 * nd], y[2 * nd:2 * nd + k], y[2 * nd + k:2 * nd + 2 * k])
        s.check(t, q)
        deflection(s, t, y, q)
        o = self.out
        o["q"][i], o["v"][i], o["a"][i] = q, v, a
        if a_right is not None:
            o["a"][i, s.D] = a_right
        o["a_left"][i] = o["a"][i]
        if a_left is not None:
            o["a_left"][i, s.D] = a_left
        elif tau_left is not None:
            o["a_left"][i] = evaluate(s, t, y, tau_left, True)[4]
        self.eta[i], self.deta[i] = y[2 * nd:2 * nd + k], y[2 * nd + k:2 * nd + 2 * k]
        q_ref, v_ref = s.reference(t) if ref is None else ref
        c = self.torque
        c["cmd"][i], c["app"][i], c["ref"][i], c["vref"][i] = cmd, tau, q_ref, v_ref
        self.work[i], self.energy[i] = y[-1], e

    def run(self) -> DrivenRun:
        o, c = self.out, self.torque
        return DrivenRun(self.s.control.joints, self.t, o["q"], o["v"], o["a"], o["a_left"],
                         self.eta, self.deta, c["cmd"], c["app"], c["ref"], c["vref"],
                         self.work, self.energy)


def integrate_driven(db: Database, structure, slew, control: Control, t: np.ndarray,
                     loads=(), zeta: float = 0.0, complete: bool = True, cubic: bool = True,
                     extra_breaks: tuple[float, ...] = (), source=None,
                     rtol: float = RTOL, atol: float = ATOL,
                     method: str | None = None) -> DrivenRun:
    """Integrate a slew whose ``control.joints`` are torque-driven (module docstring).

    Parameters
    ----------
    db : the modal database (its grid must hold the driven motion)
    structure : the scenario's :class:`~modal_db.structure.Structure` (Pinocchio's tree)
    slew : the :class:`~maneuver.slew.Slew`: the scripted joints' motion and the driven
        joints' references
    control : the laws (:func:`maneuver.control.parse_control`, or built in code)
    t : (nt,) s, the output samples (increasing); the run's samples are these and the
        instants the integration stops at (:func:`_boundaries`: where a torque or a script
        jumps, and every sampled law's samples), so that the outputs see each jump
    loads : (LoadSpec, profile) pairs of the database's loads
    zeta : modal damping ratio; complete : the complete model's couplings
    cubic : the database's cubic stencil (else multilinear)
    extra_breaks : further instants where a torque jumps (open-loop profiles)
    rtol, atol, method : the integrator (scipy.integrate.solve_ivp) and its tolerances;
        method None: Radau or DOP853 as the system's stiffness asks (:data:`STIFF`); the
        stepped integrator is :func:`maneuver.driven_step.integrate_stepped`

    Raises
    ------
    ScenarioError
        (naming ``source``, field ``control``) where the loop leaves the grid or diverges.
    """
    s = System(db, structure, slew, control, loads, zeta, complete, cubic, source)
    nd, k = s.nd, s.k
    t, bounds = merged_samples(t, boundaries(s, t, extra_breaks))
    t0 = float(t[0])
    q0, v0, _ = s.script(t0, False)
    nc = control.continuous_states  # a continuous controller's states, after the integral
    y = np.concatenate([q0[s.D], v0[s.D], np.zeros(2 * k + nd + nc + 1)])
    hold, rec = Hold(s, t0, y), Recorder(s, t)

    def rhs(tt, yy):
        tau = hold.at(tt, yy)[1]
        aD, eta_dd = accelerations(s, tt, yy, tau)[:2]
        rate = controller_rate(control, sensors(s, tt, yy)) if nc else ()
        return np.concatenate([yy[nd:2 * nd], aD, yy[2 * nd + k:2 * nd + 2 * k], eta_dd,
                               s.reference(tt)[0] - yy[:nd], rate, [tau @ yy[nd:2 * nd]]])

    active = 2 * nd + 2 * k + (nd + nc if nc or any(w.ki for w in control.laws) else 0)
    if method is None:
        method = "Radau" if kept_inertia(s, t0, y) < STIFF else "DOP853"
    jac = {"jac": lambda tt, yy: _jacobian(rhs, tt, yy, active, nd)} \
        if method in ("Radau", "BDF") else {}
    try:
        rec.record(0, t0, y, hold)
        j = 1
        for b0, b1 in zip(bounds[:-1], bounds[1:]):
            inner = t[(t > b0) & (t <= b1)]  # ends on b1 (t holds every boundary)
            sol = solve_ivp(rhs, (b0, b1), y, method=method, t_eval=inner, rtol=rtol,
                            atol=atol, **jac, **runaway(s))
            if sol.status == 1:  # the runaway event: the deflection passed the span
                deflection(s, float(sol.t_events[0][0]), sol.y_events[0][0], stop=True)
            if sol.status != 0:
                raise Diverged(_failure(s, float(sol.t[-1]), sol.y[:, -1], sol.message))
            for m in range(len(inner) - 1):
                rec.record(j, float(inner[m]), sol.y[:, m], hold)
                j += 1
            y = sol.y[:, -1]
            before = hold.at(b1, y, left=True)[1]  # the torques the step ended on
            hold.sample(float(b1), y)  # the sampled laws due here take their new sample
            rec.record(j, float(b1), y, hold, tau_left=before)
            j += 1
    except Diverged as exc:
        raise diverged(source, exc) from None
    return rec.run()
