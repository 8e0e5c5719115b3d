"""The motion of a free-floating base during a slew: the rigid tree's momentum balance.

A spacecraft's hub is not driven by a script: when its appendages slew, it moves so that the
linear and angular momentum of the rigid tree stays what it was, here zero (starting at
rest), unless external loads (``[slew] loads``) change it. With Pinocchio's centroidal
momentum matrix A_g(q) (Orin, Goswami & Lee, Auton. Robots 35, 2013), the momentum about the
centre of mass is h = A_g [v_b; q'], which splits with A_b, the base's six columns, as

    v_b = A_b^-1 (h - A_q q'),        a_b = A_b^-1 (w - A_q q'' - A_g' [v_b; q']),

with w the loads' wrench about the centre of mass (Newton-Euler: dh/dt = w in fixed axes,
the centre of mass being the one moving point about which this holds with no correction).
Without loads h = 0 and w = 0. v_b is the free flyer's twist in its own frame, which does not
depend on where the base is, and A_g, w and h are read in the FE base frame's axes (the
configuration with the base at rest is one where they coincide with the world's), so that in
those turning axes the balance reads

    dh/dt = w(t, q) - [omega_b x h_F; omega_b x h_M],

omega_b the base's angular velocity (base axes): an ODE in h alone, since w depends only on
the joints (a ``frame = "base"`` load turns with the base, a ``frame = "body"`` load with its
body, and the point it acts at is its rigid position: on an elastic body the load's
rigid-body effect, its wrench about the centre of mass, drives the base, and the modes take
the rest). Without loads the base pose is integrated on SE(3) with the midpoint twist of each
step (second order); with loads h is integrated by the classical Runge-Kutta rule on the
time grid (the grid holds every load and slew breakpoint) and the pose by the fourth-order
Magnus rule on the step's end and midpoint twists (Blanes, Casas, Oteo & Ros, Phys. Rep. 470,
2009, Sec. 5.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from modal_db.kinematics import pin_configuration
from modal_db.structure import Structure


@dataclass(frozen=True)
class BaseMotion:
    """Free-flyer configuration (nt, 7) (xyz, quaternion xyzw), twist (nt, 6) and spatial
    acceleration (nt, 6), both in the free flyer's own frame (linear first), at times t;
    and the rigid tree's momentum about its centre of mass (nt, 6) (N s, N m s; linear
    first, FE base axes)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    momentum: np.ndarray | None = None


def free_base_motion(structure: Structure, t: np.ndarray, q: np.ndarray, v: np.ndarray,
                     a: np.ndarray, loads=(), motion=None) -> BaseMotion:
    """Base motion along a joint slew sampled at t (q, v, a: (nt, nq)), conserving zero
    momentum or, with ``loads`` ((LoadSpec, profile) pairs), changed by their wrench
    (module docstring). ``motion``: t (m,) -> q, q', q'' (m, nq) each, the slew itself
    (a :class:`maneuver.slew.Slew`), needed with loads (their steps' midpoints)."""
    if loads:
        if motion is None:
            raise ValueError("free_base_motion: loads need the slew (motion) itself")
        return _loaded_motion(structure, t, q, v, a, loads, motion)
    vb, ab = base_rates(structure, q, v, a)
    qb = np.zeros((len(t), 7))
    qb[0] = pin.neutral(structure.tree.model)[:7]
    ff = _free_flyer()
    for i in range(len(t) - 1):
        dt = t[i + 1] - t[i]
        qb[i + 1] = pin.integrate(ff, qb[i], 0.5 * (vb[i] + vb[i + 1]) * dt)
    return BaseMotion(qb, vb, ab, np.zeros((len(t), 6)))


def _free_flyer() -> pin.Model:
    ff = pin.Model()
    ff.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    return ff


def attitude_change(t: np.ndarray, pose: np.ndarray) -> tuple[float, np.ndarray, float, float]:
    """How far a free base turned from its first pose: (the angle at the end, rad; its unit
    axis (3,) in the first pose's frame, zero if it did not turn; the largest angle along
    the run, rad; its time, s), from the poses (nt, 7) (xyz, quaternion xyzw) at t (nt,)
    (``/monitor/base_pose``)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(pose[:, 3:7])  # scalar last, as stored
    turn = (R[0].inv() * R).as_rotvec()
    angle = np.linalg.norm(turn, axis=1)
    i = int(np.argmax(angle))
    axis = turn[-1] / angle[-1] if angle[-1] > 0 else np.zeros(3)
    return float(angle[-1]), axis, float(angle[i]), float(t[i])


def base_rates(structure: Structure, q: np.ndarray, v: np.ndarray, a: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """The base's twist and spatial acceleration (n, 6) each, its own frame, at n joint
    states with zero momentum (module docstring): algebraic in (q, q', q''), so a slew run
    f times slower has them 1 / f and 1 / f^2 times as large."""
    tree = structure.tree
    model = tree.model
    data = model.createData()
    nt = len(q)
    vb = np.zeros((nt, 6))
    ab = np.zeros((nt, 6))
    for i in range(nt):
        qp = pin_configuration(tree, q[i])  # base at rest pose: v_b is frame-local
        vp = np.zeros(model.nv)
        vp[tree.v_index] = v[i]
        Ag = pin.computeCentroidalMap(model, data, qp)
        vb[i] = -np.linalg.solve(Ag[:, :6], Ag[:, tree.v_index] @ v[i])
        vp[:6] = vb[i]
        dAg = pin.computeCentroidalMapTimeVariation(model, data, qp, vp)
        ab[i] = -np.linalg.solve(Ag[:, :6], Ag[:, tree.v_index] @ a[i] + dAg @ vp)
    return vb, ab


def load_wrench(structure: Structure, q: np.ndarray, loads, values: np.ndarray) -> np.ndarray:
    """The loads' wrench about the rigid tree's centre of mass, FE base axes, (6,) (N, N m;
    force first), at joint angles q (nq,) and profile values (L,) (N or N m): a force F at
    the point x adds (x - c) x F to the moment, c the centre of mass; a ``frame = "body"``
    direction is turned by its body's rotation at q."""
    model = structure.tree.model
    data = model.createData()
    pin.computeCentroidalMap(model, data, pin_configuration(structure.tree, q))
    return _unit_wrenches(structure, data, loads) @ np.asarray(values, float)


def _unit_wrenches(structure: Structure, data: pin.Data, loads) -> np.ndarray:
    """:func:`load_wrench` of each load at unit value, (6, L), from a workspace whose joint
    placements and centre of mass (``data.com[0]``) are those of the configuration (with
    the base at rest: FE base axes), as :func:`pinocchio.computeCentroidalMap` leaves them."""
    tree = structure.tree
    pin.updateFramePlacements(tree.model, data)
    c = data.com[0]
    U = np.zeros((6, len(loads)))
    for k, (spec, _) in enumerate(loads):
        x = data.oMf[tree.point_frames[spec.point]]
        d = np.asarray(spec.direction, float)
        if spec.frame == "body":  # a point frame has its body's axes
            d = x.rotation @ d
        if spec.type == "force":
            U[:3, k] = d
            U[3:, k] = np.cross(x.translation - c, d)
        else:
            U[3:, k] = d
    return U


@dataclass(frozen=True)
class _Stage:
    """The momentum balance's pieces at m instants: v_b = B h - c (B (m, 6, 6), c (m, 6)),
    the base frame's angular velocity from v_b (R (3, 3) times its angular part) and the
    loads' wrench w (m, 6)."""

    B: np.ndarray
    c: np.ndarray
    w: np.ndarray
    R: np.ndarray

    def twist(self, h: np.ndarray) -> np.ndarray:
        return np.einsum("mij,mj->mi", self.B, h) - self.c

    def rate(self, h: np.ndarray) -> np.ndarray:
        """dh/dt (m, 6) at momenta h (m, 6) (module docstring)."""
        om = self.twist(h)[:, 3:] @ self.R.T
        return self.w - np.concatenate([np.cross(om, h[:, :3]), np.cross(om, h[:, 3:])], 1)

    def rate_at(self, i: int, h: np.ndarray, Bw: np.ndarray, cw: np.ndarray) -> np.ndarray:
        """:meth:`rate` at instant i alone, h (6,), with omega_b = Bw[i] h - cw[i]
        (:meth:`omega_maps`): the sequential steps' one evaluation, its small products
        written out (numpy's per-call cost is the step's)."""
        x, y, z = (Bw[i] @ h - cw[i]).tolist()
        p0, p1, p2, k0, k1, k2 = h.tolist()
        return self.w[i] - np.array([y * p2 - z * p1, z * p0 - x * p2, x * p1 - y * p0,
                                     y * k2 - z * k1, z * k0 - x * k2, x * k1 - y * k0])

    def omega_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """omega_b = Bw h - cw at each instant: Bw (m, 3, 6), cw (m, 3)."""
        return np.einsum("ij,mjk->mik", self.R, self.B[:, 3:]), self.c[:, 3:] @ self.R.T


@dataclass(frozen=True)
class _Tree:
    """The rigid tree at m configurations: A_b^-1 (m, 6, 6), A_b^-1 A_q q' (m, 6) and the
    loads' unit wrenches (m, 6, L) (:func:`_unit_wrenches`)."""

    B: np.ndarray
    c: np.ndarray
    U: np.ndarray

    def stage(self, values: np.ndarray, R: np.ndarray, rows=slice(None)) -> _Stage:
        """The balance with the loads at ``values`` (m', L), at the instants ``rows``."""
        return _Stage(self.B[rows], self.c[rows],
                      np.einsum("mil,ml->mi", self.U[rows], values), R)


def _tree(structure: Structure, q, v, loads) -> _Tree:
    tree = structure.tree
    model = tree.model
    data = model.createData()
    m = len(q)
    B, c, U = np.zeros((m, 6, 6)), np.zeros((m, 6)), np.zeros((m, 6, len(loads)))
    for i in range(m):
        Ag = pin.computeCentroidalMap(model, data, pin_configuration(tree, q[i]))
        B[i] = np.linalg.inv(Ag[:, :6])
        c[i] = B[i] @ (Ag[:, tree.v_index] @ v[i])
        U[i] = _unit_wrenches(structure, data, loads)
    return _Tree(B, c, U)


def _loaded_motion(structure: Structure, t, q, v, a, loads, motion) -> BaseMotion:
    """The momentum balance with loads (module docstring), on the samples t."""
    nt = len(t)
    dt = np.diff(t)
    tm = 0.5 * (t[:-1] + t[1:])
    qm, vm, _ = motion(tm)

    def values(times, left=False):
        return np.stack([prof.value(times, left=left) for _, prof in loads], axis=1)

    tree = structure.tree
    model = tree.model
    # The free flyer's axes against the FE base frame's (the root joint's placement).
    R = model.frames[tree.base_frame].placement.rotation.T
    at = _tree(structure, q, v, loads)
    here = at.stage(values(t), R)  # right limits at the samples
    ends = at.stage(values(t[1:], left=True), R, slice(1, None))  # left limits
    mid = _tree(structure, qm, vm, loads).stage(values(tm), R)
    h = np.zeros((nt, 6))
    m0, mm, m1 = here.omega_maps(), mid.omega_maps(), ends.omega_maps()
    for i in range(nt - 1):  # classical Runge-Kutta, one step at a time
        h0, d = h[i], dt[i]
        k1 = here.rate_at(i, h0, *m0)
        k2 = mid.rate_at(i, h0 + 0.5 * d * k1, *mm)
        k3 = mid.rate_at(i, h0 + 0.5 * d * k2, *mm)
        k4 = ends.rate_at(i, h0 + d * k3, *m1)
        h[i + 1] = h0 + d / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    vb = here.twist(h)
    # Cubic Hermite midpoint of h from the ends' rates: fourth order, as the steps.
    f0, f1 = here.rate(h)[:-1], ends.rate(h[1:])
    hm = 0.5 * (h[:-1] + h[1:]) + dt[:, None] / 8.0 * (f0 - f1)
    qb = _magnus_poses(dt, vb, mid.twist(hm))
    # The acceleration at a sample is its right limit, as the joints' q'' (a load may jump
    # there). Its forcing of the system modes, Phi^T M R a_b, vanishes (they are
    # mass-orthogonal to the rigid-body motions); they take it through the complete
    # model's coupling maps, and omega_b through its rate products.
    ab = np.zeros((nt, 6))
    data = model.createData()
    vp = np.zeros(model.nv)
    for i in range(nt):
        qp = pin_configuration(tree, q[i])
        vp[tree.v_index] = v[i]
        vp[:6] = vb[i]
        dAg = pin.computeCentroidalMapTimeVariation(model, data, qp, vp)
        ab[i] = at.B[i] @ (here.w[i] - data.Ag[:, tree.v_index] @ a[i] - dAg @ vp)
    return BaseMotion(qb, vb, ab, h)


def _magnus_poses(dt: np.ndarray, v: np.ndarray, vm: np.ndarray) -> np.ndarray:
    """Free-flyer poses (nt, 7) from rest at the neutral pose, X' = X v^ with the twists v
    (nt, 6) at the samples and vm (nt - 1, 6) at the steps' midpoints: the fourth-order
    Magnus step Omega = dt / 6 (v_0 + 4 v_m + v_1) + dt^2 / 12 [v_0, v_1] (Simpson's rule
    and the first commutator, for the right-multiplied form)."""
    ff = _free_flyer()
    qb = np.zeros((len(v), 7))
    qb[0] = pin.neutral(ff)
    for i in range(len(dt)):
        v0, v1 = pin.Motion(v[i]), pin.Motion(v[i + 1])
        om = dt[i] / 6.0 * (v[i] + 4.0 * vm[i] + v[i + 1]) + dt[i] ** 2 / 12.0 * (
            v0.cross(v1).vector)
        qb[i + 1] = pin.integrate(ff, qb[i], om)
    return qb
