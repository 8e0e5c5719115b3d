"""Full-order references for a slew: every FE DOF, no modal truncation, no database.

The elastic DOFs are held in body-attached axes, w, with u = R(q) w in the base frame (R rotates
each node's translation and rotation triples with its body; an elastic joint's rotation is a
scalar). A material point is at x = x_rigid(q) + R w, so

    x'' = a_rigid + R w'' + 2 R' w' + R'' w,   R' = Omega R,  R'' = (Alpha + Omega^2) R,

with Omega = [omega_b]x and Alpha = [alpha_b]x of each node's body. Projecting
M x'' + K(q) u = f on the body axes gives (e.g. Shabana, Dynamics of Multibody Systems,
Ch. 5, linearised in w):

    M_w w'' + G w' + (K_w + K_inertial + K_G) w = R^T f,   f = f_ext - T^T (M_full a_full + g)
    M_w = R^T M R,  K_w = R^T K(q) R,  G = 2 R^T M Omega R,  K_inertial = R^T M (Alpha + Omega^2) R

g is the rigid inertias' velocity-product load (:func:`modal_db.reduced.inertia_rate_load`).
K_G is the geometric stiffness of the stress state that the rigid-motion inertial loads and
the external loads set up, their quasi-static response ``K u_s = f``: each element's axial
force ``N = EA/L e_x . (u_2 - u_1)`` times its geometric matrix
(:func:`modal_db.beams.geometric_stiffness`). It is the centrifugal stiffening of a spinning
or swinging beam, which the softening in K_inertial alone turns into the wrong sign
(w^2 = w0^2 - W^2 instead of about w0^2 + 0.19 W^2 for a cantilever turning about a transverse
axis: Kane, Ryan & Banerjee, J. Guid. Control Dyn. 10, 1987).

* ``direct``: G = K_inertial = K_G = 0. The same physics as the system-modes model
  (quasistatic, the configuration updated every step), without truncation, interpolation or
  switching: it isolates those errors.
* ``floating-frame``: with G, K_inertial and K_G, the Coriolis, centrifugal and Euler coupling
  of the elastic DOFs and their stiffening: it measures the quasistatic assumption itself.

On a free base the rigid-body directions of w are not held by K, and with the base's motion
prescribed from the rigid tree's momentum (:mod:`maneuver.base`) nothing in these linearised
equations determines them correctly: whatever part of the load on them is left unbalanced
(``direct`` has none of the elastic field's inertial coupling, ``floating-frame`` not all of
its first-order share of the momentum balance) accumulates as a rigid drift of the whole
elastic field against the base frame, and keeps drifting after the slew. On a free hub turning
one beam (tests/test_exudyn.py) it was 8.8 % (direct) and 6.8 % (floating-frame) of the
peak tip response, and it follows neither the other nor the base pose that the Exudyn run's
fit gives. That rigid part is not elastic displacement: the outputs, the drawn field, the
energy and the elastic joint reaction are taken in the mean-axis frame,

    u_e = P u,   P = I - Phi_r (Phi_r^T M Phi_r)^-1 Phi_r^T M,

(Phi_r the rigid-body modes at q, M the mass at q), the frame in which the system modes hold
the elastic field (they are mass-orthogonal to Phi_r) and in which the Exudyn run's outputs
are fitted (:mod:`maneuver.exudyn_engine`). With it both references are 0.43 % from Exudyn on
that case. The integration itself is unchanged: the rigid part (a few microradians there)
feeds back into the elastic one only through its products with the rates; direct and
floating-frame, whose rigid parts differ, agree to 2e-5 of the peak after the projection.

Both are integrated by Newmark's average-acceleration rule (the HHT step of
:func:`maneuver.integrators.hht_step` at alpha = 0) with the matrices of the new time level,
re-assembled and re-factored at every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from modal_db.assembly import (
    assemble,
    axial_forces,
    body_rotations,
    geometric_stiffness_matrix,
    node_operator,
)
from modal_db.frames import skew
from modal_db.loads import LoadSpec, load_vector, point_map
from modal_db.modes import rigid_projector, stiffness_solver
from modal_db.reduced import inertia_rate_load, jacobian_field
from modal_db.second_order import path_elements, second_order_displacement
from modal_db.structure import Structure

from .integrators import hht_matrix, hht_step
from .rigid import rigid_motion


@dataclass(frozen=True)
class FullRun:
    """elastic: point -> (nt, 3) m, base frame; elastic_torque: (nt, nq) N m; energy: (nt,)
    J, 1/2 w'^T M_w w' + 1/2 w^T K_w w; u_record: (len(record), 6 N) full nodal elastic DOFs
    (base frame) at the requested steps, for drawing."""

    t: np.ndarray
    elastic: dict
    elastic_torque: np.ndarray
    energy: np.ndarray
    u_record: np.ndarray | None = None


def _state_matrices(structure, q, v, a, loads, floating, base=None, geometric=False):
    asm = assemble(structure, q)
    rm = rigid_motion(structure, asm, q, v, a, base)
    names = structure.model.body_names
    R = node_operator(structure, body_rotations(structure, asm))
    M, K = asm.M, asm.K
    Mw = (R.T @ M @ R).tocsc()
    Kw = (R.T @ K @ R).tocsc()
    G = None
    if floating:
        W = node_operator(structure, [skew(rm.omega[b]) for b in names])
        A = node_operator(structure, [skew(rm.alpha[b]) for b in names])
        G = (2.0 * (R.T @ M @ W @ R)).tocsc()
        Kw = (Kw + R.T @ M @ (A + W @ W) @ R).tocsc()
    w = np.array([rm.omega[names[b]] for b in asm.node_body])[:, :, None]  # (N, 3, 1)
    f = -(asm.T.T @ (asm.M_full @ rm.acceleration_full
                     + inertia_rate_load(structure, asm, w, w)[:, 0]))
    for spec, value in loads:
        if value != 0.0:
            f = f + value * load_vector(structure, asm, spec)
    if geometric:
        # The stress state of the rigid-motion inertial loads and the external loads (their
        # quasi-static response), and the geometric stiffness of its axial forces.
        rigid = asm.rigid[:, list(asm.rigid_dirs)] if asm.free else None
        u_s = stiffness_solver(asm.K, asm.M, rigid, asm.reference_dofs)(f)
        KG = geometric_stiffness_matrix(structure, asm, axial_forces(structure, asm, u_s))
        Kw = (Kw + R.T @ KG @ R).tocsc()
    return asm, R, Mw, Kw, G, R.T @ f


def mean_axis_projector(asm):
    """x -> P x, the reduced base-frame field x (n,) without its rigid-body part,
    ``P = I - Phi_r (Phi_r^T M Phi_r)^-1 Phi_r^T M`` (module docstring): P x is
    mass-orthogonal to the rigid-body modes at ``asm.q``. The identity on a clamped base."""
    if not asm.free:
        return lambda x: x
    return rigid_projector(asm.M, asm.rigid[:, list(asm.rigid_dirs)])[1]


def integrate_full_order(structure: Structure, t: np.ndarray, q: np.ndarray, v: np.ndarray,
                         a: np.ndarray, loads: list[tuple[LoadSpec, np.ndarray]],
                         method: str = "direct", points: tuple[str, ...] = (),
                         torques: bool = True, record: np.ndarray | None = None,
                         on_record=None, base=None, geometric: bool | None = None,
                         second_order: bool = True) -> FullRun:
    """Newmark average acceleration with the matrices at each new time level.

    Parameters
    ----------
    t : (nt,) s; q, v, a : (nt, nq) the slew at t
    loads : (spec, values (nt,)) for each external load
    method : ``"direct"`` or ``"floating-frame"``
    points : named points whose elastic displacement to return
    torques : also compute the elastic joint reaction (costs a Jacobian per step)
    record : step indices at which to keep the full nodal elastic field
    on_record : called as ``on_record(i, u_full)`` at those steps, during the integration
    base : :class:`maneuver.base.BaseMotion` of a free base (the equations are then written in
        the moving base frame's axes, with the bodies' absolute angular velocities)
    geometric : include K_G (default: with floating-frame only); False measures what the
        stiffening contributes
    second_order : the points' displacement with the beams' second-order kinematics
        (``[slew] kinematics``, :func:`modal_db.second_order.second_order_displacement`)
    """
    floating = method == "floating-frame"
    geometric = floating if geometric is None else geometric
    nt = len(t)
    nq = q.shape[1]
    elastic = {p: np.zeros((nt, 3)) for p in points}
    torque = np.zeros((nt, nq))
    energy = np.zeros(nt)
    record = np.zeros(0, dtype=int) if record is None else np.asarray(record, dtype=int)
    slot = {int(k): j for j, k in enumerate(record)}
    u_rec = np.zeros((len(record), 6 * structure.n_nodes))

    def at(i):
        b = None if base is None else (base.q[i], base.v[i], base.a[i])
        out = _state_matrices(structure, q[i], v[i], a[i],
                              [(s, vals[i]) for s, vals in loads], floating, b, geometric)
        return (*out, mean_axis_projector(out[0]))

    path = path_elements(structure)
    index = [[pt.name for pt in structure.scenario.points].index(p) for p in points]
    asm, R, Mw, Kw, G, F, P = at(0)
    w = np.zeros(asm.n)
    wd = np.zeros(asm.n)
    wdd = spla.splu(Mw).solve(F)

    def record(i, asm, R, Mw, Kw, P):
        # The mean-axis elastic field (identity on a clamped base); R is orthogonal, so
        # R^T P R w is the same field in body axes.
        u = P(R @ w)
        u2 = second_order_displacement(structure, asm, u, path) if second_order else None
        for p, j in zip(points, index):
            elastic[p][i] = point_map(structure, asm, p)[:3] @ u
            if u2 is not None:
                elastic[p][i] += u2[j]
        if nq and torques:
            L = jacobian_field(structure, asm)  # T^T M_full J, (n, nq)
            torque[i] = L.T @ P(R @ wdd)
        we, wde = R.T @ u, R.T @ P(R @ wd)
        energy[i] = 0.5 * wde @ (Mw @ wde) + 0.5 * we @ (Kw @ we)
        if i in slot:
            u_rec[slot[i]] = asm.T @ u
            if on_record is not None:
                on_record(i, u_rec[slot[i]])

    record(0, asm, R, Mw, Kw, P)
    restoring = Kw @ w if G is None else G @ wd + Kw @ w
    for i in range(nt - 1):
        dt = t[i + 1] - t[i]
        asm, R, Mw, Kw, G, F1, P = at(i + 1)
        # Trapezoidal rule (HHT, alpha = 0) with the matrices of the new time level; the
        # restoring force of the old level does not enter at alpha = 0.
        solve = spla.splu(sp.csc_matrix(hht_matrix(Mw, G, Kw, dt))).solve
        w, wd, wdd, restoring = hht_step(w, wd, wdd, dt, solve, G, Kw, F1, F, restoring)
        F = F1
        record(i + 1, asm, R, Mw, Kw, P)
    return FullRun(t, elastic, torque, energy, u_rec)
