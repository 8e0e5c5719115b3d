"""Geometric stiffness (modal_db.beams.geometric_stiffness and the floating-frame reference's
K_G) against published values.

* Euler buckling of a cantilever column, P_cr = pi^2 E I / (4 L^2) (Timoshenko & Gere,
  Theory of Elastic Stability, Sec. 2.1): the load at which K + P K_G(-1) turns singular.
* A uniform cantilever spinning about an axis through its root, normal to it: with the
  centrifugal stress state, the first flapwise frequency at the dimensionless rate
  Omega sqrt(rho A L^4 / E I) = 1 is 3.6817 (non-rotating 3.5160; Wright, Smith, Thresher &
  Wang, J. Mech. Des. 104, 1982, Table 1). In the plane of rotation the centrifugal softening
  takes Omega^2 off: omega^2 = 3.6817^2 - 1 (Southwell's relation for lead-lag).
* The axial force of that stress state against N(x) = rho A Omega^2 (L^2 - x^2) / 2.

The matrices are the ones the floating-frame reference adds at each step: the axial forces of
the quasi-static response to the rigid motion's inertial loads (Pinocchio's accelerations,
``maneuver.rigid.rigid_motion``), their geometric stiffness, and the softening ``M W^2``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from conftest import RHO, A, E, I, beam_table, structure_of

from maneuver.rigid import rigid_motion
from modal_db.assembly import (
    assemble,
    axial_forces,
    body_rotations,
    geometric_stiffness_matrix,
    node_operator,
)
from modal_db.frames import skew
from modal_db.modes import stiffness_solver


def _spinning_beam(elements: int, planar: bool):
    return structure_of({
        "base": {"type": "clamped", "planar": planar},
        "bodies": {"B": beam_table(length=1.0, elements=elements)},
        "joints": {"hub": {"type": "revolute", "parent": "base", "child": "B",
                           "axis": [0.0, 0.0, 1.0]}}})


def test_cantilever_buckles_at_eulers_load():
    # 20 cubic elements: the discretisation error of the buckling load is O(h^4), ~1e-7.
    st = _spinning_beam(20, planar=True)
    asm = assemble(st, np.zeros(1))
    N = np.full(len(st.model.axial_stiffness), -1.0)  # a unit compression everywhere
    KG = geometric_stiffness_matrix(st, asm, N)
    # -K_G phi = mu K phi (K positive definite; K_G only semi-definite): P_cr = 1 / mu_max.
    n = asm.n
    mu = sla.eigh(-KG.toarray(), asm.K.toarray(), eigvals_only=True,
                  subset_by_index=[n - 1, n - 1])
    assert abs(1.0 / mu[0] / (np.pi**2 * E * I / 4.0) - 1) < 1e-6


def _rotating_frequencies(planar: bool, elements: int = 24) -> np.ndarray:
    """The lowest frequencies of the spinning cantilever, in units of sqrt(E I / rho A L^4)."""
    st = _spinning_beam(elements, planar)
    asm = assemble(st, np.zeros(1))
    omega0 = np.sqrt(E * I / (RHO * A))  # 1 / s for L = 1 m: the dimensionless rate unit
    W = 1.0 * omega0
    rm = rigid_motion(st, asm, np.zeros(1), np.array([W]), np.zeros(1))
    f = -(asm.T.T @ (asm.M_full @ rm.acceleration_full))  # centrifugal loads
    u_s = stiffness_solver(asm.K, asm.M)(f)
    N = axial_forces(st, asm, u_s)
    # Tension from root to tip, N(x) = rho A W^2 (L^2 - x^2) / 2: nodally exact axial
    # displacements make each element's force the element average of N(x), to round-off.
    x = np.linspace(0.0, 1.0, elements + 1)
    a, b = x[:-1], x[1:]
    ref = RHO * A * W**2 / 2 * (1.0 - (b**2 + a * b + a**2) / 3)
    assert np.abs(N - ref).max() < 1e-9 * ref.max()
    KG = geometric_stiffness_matrix(st, asm, N)
    Wsq = node_operator(st, [skew(rm.omega[b]) @ skew(rm.omega[b])
                             for b in st.model.body_names], joint=0.0)
    R = node_operator(st, body_rotations(st, asm))
    K = R.T @ (asm.K + KG) @ R + R.T @ asm.M @ Wsq @ R
    M = R.T @ asm.M @ R
    lam = sla.eigh(K.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, 3])
    return np.sqrt(lam) / omega0


def _converges_to(ref: float, planar: bool, pick) -> None:
    # The softening M W^2 (and the Coriolis G) of the floating-frame equations act on DOF
    # triples, so the rotation triples of the cubic interpolation get a centrifugal term of
    # their own and the slope DOFs' share of the displacement gets none: the terms are
    # consistent only to O(h) (element-level integrals of rho N^T W^2 N would be O(h^2); the
    # geometric stiffness alone converges at O(h^2), see the buckling test). Measured: 24,
    # 48, 96 elements give errors falling by ~2.2 per halving, and the first-order Richardson
    # extrapolation of 48 and 96 meets the published value to its 5 digits.
    w = [pick(_rotating_frequencies(planar=planar, elements=n)) for n in (24, 48, 96)]
    err = [abs(x / ref - 1) for x in w]
    assert err[0] > err[1] > err[2] and err[2] < 1e-4, err
    assert abs((2 * w[2] - w[1]) / ref - 1) < 2e-5, w


def test_spinning_cantilever_flapwise_frequency_converges_to_wrights():
    # 3D: the flapwise mode, out of the rotation plane (stiffened, not softened).
    _converges_to(3.6817, False, lambda w: w[np.argmin(np.abs(w - 3.6817))])


def test_spinning_cantilever_lead_lag_frequency_converges_to_southwells():
    # Planar: the lead-lag mode, in the rotation plane (stiffened and softened).
    _converges_to(np.sqrt(3.6817**2 - 1.0), True, lambda w: w[0])
