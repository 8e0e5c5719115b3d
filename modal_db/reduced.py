"""What one grid point of the modal database holds: modes and their reduced forcing maps.

At a configuration q the system modes Phi (n x k, mass-normalised, reduced DOFs) give the
modal equations an integrator needs (docs/slew-simulation.md)::

    eta'' + 2 Z Omega eta' + Omega^2 eta = Phi^T (f_ext - T^T M_full a_r)

with a_r the rigid-motion acceleration of every full nodal DOF,
``a_r = J q'' + (dJ/dq_j q'_j) q' + R a_base``. Everything spatial in that right-hand side is
projected here once per grid point, so that the integrator's cost does not depend on n:

* ``load_maps``  Phi^T f_l for each scenario load (unit magnitude), (L, k);
* ``rigid_influence``  Phi^T T^T M_full J, (k, nq): J (6N x nq) is d(node position, node
  rotation)/dq from Pinocchio's joint Jacobians (WORLD, shifted to each node);
* ``velocity_influence``  Phi^T T^T (M_full dJ[:, i]/dq_j + g_ij), (k, nq, nq), by central
  differences of J in q (step 1e-5 rad: truncation ~1e-10 L, round-off ~1e-11 L);
  ``J' q' = sum_ij dJ[:, i]/dq_j q'_j q'_i``; g_ij is the part of a rigid inertia's
  velocity-product load that ``M_full J' q'`` leaves out (:func:`inertia_rate_load`);
* ``base_influence``  Phi^T T^T M_full R, (k, 6): R the six unit rigid motions about the
  base origin, for base accelerations;
* ``point_maps``  P Phi for every named point, (npts, 6, k) (``loads.point_map``);
* ``base_rate_influence``  for a free base, the velocity-product load of the base's own
  angular velocity omega_b (base axes) with itself and with the joint rates,
  (k, 3 + nq, 3 + nq) over the rates nu = [omega_b, q'] (:func:`free_base_jacobians`; the
  joint-joint block is ``velocity_influence``, zero here); (k, 0, 0) for a clamped base.

The inertial maps use ``T^T M_full`` on full-DOF fields, not ``M`` on reduced ones, because a
joint's motion rotates the child's root nodes relative to the parent node they are slaved to:
that field is not in the range of T, and projecting it through the reduced DOFs would drop
the root nodes' share. (For a field in the range of T, ``T^T M_full T x = M x``.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .assembly import Assembly
from .bodies import rigid_field
from .frames import skew, turn_nodal
from .kinematics import pin_configuration
from .loads import load_vector, point_map
from .structure import Structure

#: Step of the central differences of the node Jacobians, rad (see the module docstring).
FD_STEP = 1e-5


@dataclass(frozen=True)
class PointData:
    """Modal data of one grid point, modes in the solver's order (ascending frequency, each
    shape's largest component positive); tracking is applied later, over the whole grid.

    Attributes
    ----------
    omega : (k,) rad/s
    residual : (k,) per-mode relative residual of each pair (modal_db.modes.pair_residuals)
    warm : bool, the pairs come from an accepted warm start
    point_maps : (npts, 6, k) m and rad per unit modal coordinate
    load_maps : (L, k) N (or N m) per unit load, per unit modal coordinate
    rigid_influence : (k, nq) kg m / rad (generalized modal mass units)
    velocity_influence : (k, nq, nq)
    base_influence : (k, 6)
    base_rate_influence : (k, 3 + nq, 3 + nq) for a free base, (k, 0, 0) otherwise
    shapes : (n, k) or None, reduced mode shapes
    node_shapes : (N, 6, k) or None, every node's displacement and rotation
    """

    omega: np.ndarray
    residual: np.ndarray
    warm: bool
    point_maps: np.ndarray
    load_maps: np.ndarray
    rigid_influence: np.ndarray
    velocity_influence: np.ndarray
    base_influence: np.ndarray
    base_rate_influence: np.ndarray
    shapes: np.ndarray | None
    node_shapes: np.ndarray | None


def node_jacobian(structure: Structure, q: np.ndarray) -> np.ndarray:
    """d(node position, node rotation)/dq of every FE node, base frame, shape (6 N, nq).

    From Pinocchio's joint Jacobians in the WORLD frame (the velocity of the point at the
    base origin moving with the joint, and the angular velocity), shifted to each node:
    ``v_x = v_O + omega x x``.
    """
    tree = structure.tree
    model = tree.model
    data = model.createData()
    pin.computeJointJacobians(model, data, pin_configuration(tree, q))
    out = np.zeros((structure.n_nodes, 6, len(tree.v_index)))
    jac = {}
    for body, fid in tree.body_frame.items():
        jid = int(model.frames[fid].parentJoint)
        if jid == 0:
            continue  # on the universe: fixed nodes
        if jid not in jac:
            # reshape: a 6 x 1 matrix comes back from eigenpy as a 1-D array
            Jw = np.array(pin.getJointJacobian(model, data, jid, pin.WORLD)).reshape(6, -1)
            jac[jid] = Jw[:, tree.v_index]
        Jw = jac[jid]
        oMf = pin.updateFramePlacement(model, data, fid)
        x = oMf.translation + tree.node_positions[body] @ oMf.rotation.T
        sl = slice(structure.node_offset[body], structure.node_offset[body] + len(x))
        # v_x = v_O - [x]x omega, for all nodes of this body at once.
        w = Jw[3:]
        out[sl, :3, :] = Jw[:3][None] - skew(x) @ w
        out[sl, 3:, :] = w[None]
    return out.reshape(6 * structure.n_nodes, -1)


def inertia_rate_load(structure: Structure, asm: Assembly, w_a: np.ndarray,
                      w_b: np.ndarray) -> np.ndarray:
    """The velocity-product inertial load of the rigid inertias that ``M_full a`` misses.

    A rigid inertia of mass m, centre of mass at c from its node O and inertia I_C about it
    (base axes), moving with its node (acceleration a_O, angular velocity w, angular
    acceleration alpha), has the d'Alembert load (Newton-Euler about O; e.g. Shabana,
    Dynamics of Multibody Systems, Sec. 3.5)

        F = -m (a_O + alpha x c + w x (w x c)),
        M_O = -(c x m (a_O + alpha x c + w x (w x c)) + I_C alpha + w x (I_C w)).

    Its mass matrix times the node's acceleration, ``M_full a``, gives the terms linear in
    (a_O, alpha) only. The rest, quadratic in w, is returned here as the load to add to
    ``M_full a`` (the sign of an acceleration term: the inertial force is minus the sum):

        g = [m w x (w x c),  c x m w x (w x c) + w x (I_C w)],

    as the bilinear form g(w_a, w_b) (w x (w x c) -> w_a x (w_b x c), w x I w -> w_a x I w_b),
    so that sums over pairs of joint rates give the quadratic one. Without it an offset
    payload turned by a joint misses its centrifugal force: 1.2 % of the peak tip response
    of ``scenarios/arm_3d_slew.toml``'s shoulder move (tests/test_exudyn.py).

    Parameters
    ----------
    w_a, w_b : (N, 3, m) rad/s, angular velocity of every node's body, m cases

    Returns
    -------
    (6 N, m) N and N m on the full nodal DOFs, base axes
    """
    return inertia_rate_load_in(structure, asm.body_rotation, w_a, w_b)


def inertia_rate_load_in(structure: Structure, rotation, w_a: np.ndarray, w_b: np.ndarray
                         ) -> np.ndarray:
    """:func:`inertia_rate_load` with the body rotations given: ``rotation`` maps body ->
    (3, 3), the body's axes in the axes of w_a, w_b and the result. With identity rotations
    and body-axes rates it is the load in every node's own body axes (the load is a vector
    function of vectors, so turning the inputs turns it)."""
    m = w_a.shape[2]
    out = np.zeros((structure.n_nodes, 6, m))
    for body, mesh in structure.meshes.items():
        R = rotation[body]
        for ine in mesh.inertias:
            g = structure.node_offset[body] + ine.node
            c = R @ ine.offset
            Ic = R @ ine.inertia @ R.T
            wa, wb = w_a[g].T, w_b[g].T  # (m, 3)
            F = ine.mass * np.cross(wa, np.cross(wb, c))
            out[g, :3] += F.T
            out[g, 3:] += (np.cross(c, F) + np.cross(wa, wb @ Ic.T)).T
    return out.reshape(6 * structure.n_nodes, m)


def jacobians(structure: Structure, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J (6 N, nq) of :func:`node_jacobian` and dJ (6 N, nq, nq),
    ``dJ[:, i, j] = dJ[:, i] / dq_j`` by central differences (``FD_STEP``)."""
    J = node_jacobian(structure, q)
    nq = q.size
    dJ = np.zeros((J.shape[0], nq, nq))
    for j in range(nq):
        e = np.zeros(nq)
        e[j] = FD_STEP
        dJ[:, :, j] = (node_jacobian(structure, q + e)
                       - node_jacobian(structure, q - e)) / (2 * FD_STEP)
    return J, dJ


def free_base_jacobians(structure: Structure, asm: Assembly, J: np.ndarray, dJ: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rigid-motion fields of a free base's own motion beside the joints', base axes.

    A node at x (base axes) of a tree whose base turns at omega_b and accelerates (classical
    a_b of its origin, alpha_b) moves, with the joints, as (e.g. Shabana, Sec. 2.7)

        a = a_b + alpha_b x x + omega_b x (omega_b x x) + 2 omega_b x (J_t q')
            + J_t q'' + J_t' q',
        alpha = alpha_b + J_r q'' + J_r' q' + omega_b x (J_r q').

    Returns
    -------
    J_acc : (6 N, 6 + nq), the field per unit [a_b, alpha_b, q'']
    J_rate : (6 N, 3 + nq), per unit rate nu = [omega_b, q']
    dJ_rate : (6 N, 3 + nq, 3 + nq), a's and alpha's velocity products,
        ``sum_ij dJ_rate[:, i, j] nu_i nu_j``: the joints' dJ, omega_b x (e_b x x) between
        base rates, and the cross terms split evenly between (a, j) and (j, a)
    """
    R6 = rigid_field(asm.positions, np.zeros(3))
    N, nq = structure.n_nodes, J.shape[1]
    nr = 3 + nq
    x = asm.positions
    Jn = J.reshape(N, 6, nq)
    d = np.zeros((N, 6, nr, nr))
    d[:, :, 3:, 3:] = dJ.reshape(N, 6, nq, nq)
    E = np.eye(3)
    for a in range(3):
        for b in range(3):
            d[:, :3, a, b] = np.cross(E[a], np.cross(E[b], x))
        for j in range(nq):
            t = np.cross(E[a], Jn[:, :3, j])  # half of 2 omega_b x J_t q'
            r = 0.5 * np.cross(E[a], Jn[:, 3:, j])  # half of omega_b x J_r q'
            d[:, :3, a, 3 + j] = d[:, :3, 3 + j, a] = t
            d[:, 3:, a, 3 + j] = d[:, 3:, 3 + j, a] = r
    return (np.column_stack([R6, J]), np.column_stack([R6[:, 3:], J]),
            d.reshape(6 * N, nr, nr))


def rate_product_loads(structure: Structure, asm: Assembly, J_rate: np.ndarray,
                       dJ_rate: np.ndarray) -> np.ndarray:
    """``M_full dJ_rate + g`` (6 N, nr, nr): the full-DOF load of every rate product, the
    rigid inertias' own velocity-product load included (:func:`inertia_rate_load`)."""
    nr = J_rate.shape[1]
    w = J_rate.reshape(structure.n_nodes, 6, nr)[:, 3:, :]
    rows = dJ_rate.shape[0]  # explicit: -1 cannot be inferred when there are no rates
    loads = asm.M_full @ dJ_rate.reshape(rows, nr * nr)
    loads += inertia_rate_load(structure, asm, np.repeat(w, nr, axis=2), np.tile(w, (1, 1, nr)))
    return loads.reshape(rows, nr, nr)


def jacobian_field(structure: Structure, asm: Assembly) -> np.ndarray:
    """``T^T M_full J``, shape (n, nq): the reduced inertial load per unit joint acceleration
    (the first block of :func:`inertial_fields`, without the finite differences)."""
    return asm.T.T @ (asm.M_full @ node_jacobian(structure, asm.q))


def inertial_fields(structure: Structure, asm: Assembly) -> np.ndarray:
    """``T^T M_full [J, dJ/dq_1, ..., dJ/dq_nq, R]``, shape (n, nq + nq^2 + 6).

    Column blocks: J (nq), then dJ[:, i]/dq_j at column ``nq + i * nq + j``, then the six
    rigid motions about the base origin.
    """
    q = asm.q
    nq = q.size
    J, dJ = jacobians(structure, q)
    R = rigid_field(asm.positions, np.zeros(3))
    # Column nq + i nq + j weighs q'_i q'_j.
    vel = rate_product_loads(structure, asm, J, dJ).reshape(J.shape[0], nq * nq)
    return asm.T.T @ np.column_stack([asm.M_full @ J, vel, asm.M_full @ R])


def point_data(structure: Structure, asm: Assembly, omega: np.ndarray, shapes: np.ndarray,
               residual: np.ndarray, warm: bool, full_shapes: bool = False,
               node_shapes: bool = False) -> PointData:
    """Project everything the integrator needs on the modes ``shapes`` (n, k) at ``asm``."""
    scen = structure.scenario
    nq = asm.q.size
    k = shapes.shape[1]
    G = shapes.T @ inertial_fields(structure, asm)
    pts = np.array([point_map(structure, asm, p.name) @ shapes for p in scen.points]) \
        if scen.points else np.zeros((0, 6, k))
    loads = scen.loads
    lm = np.array([load_vector(structure, asm, ld) @ shapes for ld in loads]) \
        if loads else np.zeros((0, k))
    ns = None
    if node_shapes:
        ns = (asm.T @ shapes).reshape(-1, 6, k)
    br = np.zeros((k, 0, 0))
    if structure.scenario.base == "free":
        J, dJ = jacobians(structure, asm.q)
        _, J_rate, dJ_rate = free_base_jacobians(structure, asm, J, dJ)
        loads_r = rate_product_loads(structure, asm, J_rate, dJ_rate)
        loads_r[:, 3:, 3:] = 0.0  # the joints' own products: velocity_influence
        nr = J_rate.shape[1]
        br = (shapes.T @ (asm.T.T @ loads_r.reshape(-1, nr * nr))).reshape(k, nr, nr)
    return PointData(
        omega=np.asarray(omega, float), residual=np.asarray(residual, float), warm=warm,
        point_maps=pts, load_maps=lm, rigid_influence=G[:, :nq],
        velocity_influence=G[:, nq:nq + nq * nq].reshape(k, nq, nq),
        base_influence=G[:, nq + nq * nq:], base_rate_influence=br,
        shapes=shapes if full_shapes else None,
        node_shapes=ns)


def body_frame_shapes(structure: Structure, asm: Assembly, shapes: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Mode shapes as every node's displacement and rotation in its own body's axes.

    Used for the overlaps between grid neighbours: with the elastic field moving with its
    bodies, a mode of a rotated subtree is the same mode, and only body-attached components
    show that (in base-frame components a 30 deg rotation alone drops the MAC to cos^2 30).
    The mass in body axes, ``M_body = L^T M_full L`` with L the nodes' body rotations, does
    not depend on q, so ``C_ab = X_a^T M_body X_b`` uses one and the same mass matrix on both
    sides.

    Returns
    -------
    X : (6 N, k) body-frame nodal shapes, ``L^T T Phi``
    MX : (6 N, k) ``M_body X = L^T M_full T Phi``
    """
    full = asm.T @ shapes
    mfull = asm.M_full @ full
    names = list(structure.meshes)
    Rn = np.array([asm.body_rotation[names[b]] for b in asm.node_body])  # (N, 3, 3)
    return turn_nodal(Rn, full, True), turn_nodal(Rn, mfull, True)
