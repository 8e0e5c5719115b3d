"""The inertial coupling of a moving structure, in the modes of one grid point.

The floating-frame equations of :mod:`maneuver.fullorder` (Shabana, Dynamics of Multibody
Systems, Ch. 5, linearised in the elastic DOFs w, u = R w) are

    M_w w'' + G w' + (K_w + K_inertial + K_G) w = R^T f,
    G = 2 R^T M Omega R,   K_inertial = R^T M (Alpha + Omega^2) R,

with Omega = [omega_b]x and Alpha = [alpha_b]x of each node's body and K_G the geometric
stiffness of the stress state that the rigid-motion inertial loads and the external loads set
up (their quasi-static response). In the mass-normalised modes Phi of a grid point (w =
R^T Phi eta, R R^T = I) they become

    eta'' + (2 Z Omega_m + sum_i q'_i G_i) eta'
          + (Omega_m^2 + sum_i q''_i A_i + sum_ij q'_i q'_j V_ij + sum_l s_l(t) L_l) eta
          = Phi^T f,

because the body rates are linear in the joint rates and the accelerations in q'' and in
the rate products: omega_b = J_b q', alpha_b = J_b q'' + sum_ij dJ_b[:, i]/dq_j q'_i q'_j
(J_b a body's angular-velocity Jacobian), and f(q', q'') is the d'Alembert load
-T^T (M_full a_rigid + g) of :mod:`modal_db.reduced` plus the loads. Per grid point, in the
stored modes (k of them):

* ``gyro``  G_i = 2 Phi^T M W_i Phi, (nq, k, k), W_i the operator of [J_b[:, i]]x;
* ``accel_stiffness``  A_i = Phi^T (M [J_b[:, i]]x + K_G(f_i)) Phi, f_i = -T^T M_full J_i
  the load of a unit q''_i, (nq, k, k);
* ``rate_stiffness``  V_ij = Phi^T (M ([dJ_b[:, i]/dq_j]x + W_i W_j) + K_G(f_ij)) Phi,
  symmetrised in (i, j), f_ij = -T^T (M_full dJ[:, i]/dq_j + g(w_i, w_j)), (nq, nq, k, k):
  the centrifugal softening and the centrifugal stiffening together;
* ``load_stiffness``  L_l = Phi^T K_G(f_l) Phi, (L, k, k): the stiffening of each unit load.

K_G(f) is linear in f (K u_s = f, the axial forces of u_s, their geometric matrix), so these
few matrices give the complete linear model at any rates. They are cheap: one factorization
of K per point and one solve per rate product, acceleration and load.

For a free base the rates are nu = [omega_b, q'] and the accelerations [a_b, alpha_b, q'']
(the base's angular velocity, the classical acceleration of its origin and its angular
acceleration, base axes; :func:`modal_db.reduced.free_base_jacobians`): the same formulas
over 3 + nq rates and 6 + nq accelerations, the stress states those of inertia relief
(:func:`modal_db.modes.stiffness_solver` with the rigid modes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import Assembly, axial_forces, modal_geometric_stiffness, node_operator
from .frames import skew
from .loads import load_vector
from .modes import stiffness_solver
from .reduced import free_base_jacobians, jacobians, rate_product_loads
from .structure import Structure


@dataclass(frozen=True)
class InertialMaps:
    """The maps of the module docstring at one configuration, in the given modes."""

    gyro: np.ndarray
    accel_stiffness: np.ndarray
    rate_stiffness: np.ndarray
    load_stiffness: np.ndarray


def _body_operator(structure: Structure, field: np.ndarray):
    """node_operator of [x_b]x, x_b the rotation rows of a node field (6 N,) read on each
    body's first node (every node of a body turns with it)."""
    rows = field.reshape(-1, 6)[:, 3:]
    blocks = [skew(rows[structure.node_offset[b]]) for b in structure.model.body_names]
    return node_operator(structure, np.array(blocks), joint=0.0)


def inertial_maps(structure: Structure, asm: Assembly, shapes: np.ndarray,
                  solve=None) -> InertialMaps:
    """The maps of the module docstring in the modes ``shapes`` (n, k) at ``asm``: over the
    joints' rates and accelerations, or for a free base over [omega_b, q'] and
    [a_b, alpha_b, q'']. ``solve``: the ``b -> K^+ b`` of
    :func:`modal_db.modes.stiffness_solver` at ``asm`` if the caller has factored K
    already (a cold eigen-solve), else K is factored here."""
    k = shapes.shape[1]
    J, dJ = jacobians(structure, asm.q)
    J_acc, J_rate = J, J
    if structure.scenario.base == "free":
        J_acc, J_rate, dJ = free_base_jacobians(structure, asm, J, dJ)
    nr, na = J_rate.shape[1], J_acc.shape[1]
    M = asm.M
    W = [_body_operator(structure, J_rate[:, i]) for i in range(nr)]
    WP = [w @ shapes for w in W]
    gyro = np.array([2.0 * (shapes.T @ (M @ wp)) for wp in WP]).reshape(nr, k, k)
    # The stress states: every unit acceleration, rate product and load at once.
    pairs = [(i, j) for i in range(nr) for j in range(nr)]
    f_acc = -(asm.T.T @ (asm.M_full @ J_acc))
    f_rate = -(asm.T.T @ rate_product_loads(structure, asm, J_rate, dJ).reshape(J.shape[0],
                                                                                nr * nr))
    loads = structure.scenario.loads
    f_load = np.array([load_vector(structure, asm, ld) for ld in loads]).T \
        if loads else np.zeros((asm.n, 0))
    f_all = np.column_stack([f_acc, f_rate, f_load]).reshape(asm.n, -1)
    rigid = asm.rigid[:, list(asm.rigid_dirs)] if asm.free else None
    if solve is None:
        solve = stiffness_solver(asm.K, asm.M, rigid, asm.reference_dofs)
    u_s = solve(f_all)
    u_s = u_s.reshape(asm.n, -1)
    # Phi^T K_G(N) Phi = sum_e N_e B_e for all the stress states at once.
    KG = np.einsum("ec,ekl->ckl", axial_forces(structure, asm, u_s),
                   modal_geometric_stiffness(structure, asm, shapes), optimize=True)

    def kg(c: int) -> np.ndarray:
        return KG[c]

    acc = np.array([shapes.T @ (M @ (_body_operator(structure, J_acc[:, i]) @ shapes)) + kg(i)
                    for i in range(na)]).reshape(na, k, k)
    rate = np.zeros((nr, nr, k, k))
    for c, (i, j) in enumerate(pairs):
        A = _body_operator(structure, dJ[:, i, j])
        rate[i, j] = shapes.T @ (M @ (A @ shapes + W[i] @ WP[j])) + kg(na + c)
    rate = 0.5 * (rate + np.swapaxes(rate, 0, 1))
    lk = np.array([kg(na + nr * nr + l) for l in range(len(loads))]).reshape(len(loads), k, k)
    return InertialMaps(gyro, acc, rate, lk)
