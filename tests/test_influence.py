"""The maps a database point stores for the slew's rigid forcing (modal_db.reduced.point_data),
against references outside the code that builds them.

* ``velocity_influence`` (Phi^T M dJ/dq, from central differences of the node Jacobians)
  contracted with q' q' is the modal load of the velocity-product acceleration J' q'. The
  reference is Pinocchio's analytic classical acceleration at (q, q', q'' = 0), through
  :func:`maneuver.rigid.rigid_motion`, a different route (no finite differences).
* ``base_influence`` (Phi^T T^T M_full R, R the six rigid motions about the base origin): the
  load it projects is the closed-form row sums of the consistent mass matrix, and over all
  modes the projections satisfy Parseval's identity; for a free structure they vanish (the
  elastic modes are mass-orthogonal to the rigid ones).
* ``rigid_influence`` (Phi^T M J) against Pinocchio's joint Jacobians of the node frames.
* The whole rigid-motion inertial load, ``M_full a + g`` (g the rigid inertias'
  velocity-product load, :func:`modal_db.reduced.inertia_rate_load`), against Newton-Euler:
  its virtual work on each joint's motion is Pinocchio's ``rnea`` torque.
"""

from __future__ import annotations

import numpy as np
from conftest import RHO, SCENARIOS, A, cantilever, structure_of

from maneuver.rigid import rigid_motion, rigid_torques
from maneuver.scenario import load_scenario
from modal_db.assembly import assemble
from modal_db.bodies import rigid_field
from modal_db.modes import system_modes
from modal_db.reduced import inertia_rate_load, node_jacobian, point_data
from modal_db.structure import build_structure


def _data(st, q, count):
    asm = assemble(st, q)
    ms = system_modes(asm, count)
    return asm, ms, point_data(st, asm, ms.omega, ms.shapes, ms.residuals, False)


def test_velocity_influence_is_pinocchios_velocity_product_acceleration():
    # Central differences of step 1e-5 rad: truncation ~ (1e-5)^2 of the third derivative,
    # round-off ~ 1e-16 / 1e-5; together ~1e-10 of the load, so 1e-8 relative is the bound.
    # (The payload's own velocity-product term, the same function on both sides, is checked
    # against Newton-Euler below.)
    scen = load_scenario(SCENARIOS / "two_link_arm.toml")
    st = build_structure(scen)
    q = np.radians([30.0, -50.0])
    asm, ms, pd = _data(st, q, 6)
    for v in (np.array([0.7, 0.0]), np.array([0.0, -1.3]), np.array([0.4, 0.9])):
        rm = rigid_motion(st, asm, q, v, np.zeros(2))
        w = np.array([rm.omega[b] for b in st.model.body_names])[asm.node_body][:, :, None]
        ref = ms.shapes.T @ (asm.T.T @ (asm.M_full @ rm.acceleration_full
                                        + inertia_rate_load(st, asm, w, w)[:, 0]))
        ours = np.einsum("kij,i,j->k", pd.velocity_influence, v, v)
        assert np.abs(ours - ref).max() <= 1e-8 * np.abs(ref).max(), (ours, ref)
        assert np.abs(ref).max() > 0  # the test sees a load


def test_rigid_influence_is_the_load_of_the_joint_acceleration():
    # Phi^T T^T M_full J q'' against Pinocchio's classical acceleration at q' = 0: both are
    # analytic, so agreement to round-off (1e-12 of the load).
    scen = load_scenario(SCENARIOS / "two_link_arm.toml")
    st = build_structure(scen)
    q = np.radians([-20.0, 65.0])
    asm, ms, pd = _data(st, q, 6)
    for a in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([-0.3, 2.0])):
        rm = rigid_motion(st, asm, q, np.zeros(2), a)
        ref = ms.shapes.T @ (asm.T.T @ (asm.M_full @ rm.acceleration_full))
        assert np.abs(pd.rigid_influence @ a - ref).max() <= 1e-12 * np.abs(ref).max()


def test_base_influence_is_the_inertial_load_of_a_rigid_base_motion():
    # A clamped cantilever of n elements of length h, Euler-Bernoulli, consistent mass. A unit
    # rigid translation of the base moves every node, the clamped root included; the load it
    # puts on a free node is its row sum of the mass matrix: rho A h for an interior node and
    # rho A h / 2 for the tip, axially ((1 + 4 + 1) / 6, (1 + 2) / 6) and transversely
    # ((54 + 156 + 156 + 54) / 420, (54 + 156) / 420) alike (Przemieniecki, Theory of Matrix
    # Structural Analysis, Sec. 11.3). With all modes, the projections then satisfy
    # Parseval's identity sum_k Gamma_k^2 = b^T M^-1 b (M from a dense solve, no modes).
    n, L = 6, 1.0
    h = L / n
    st = structure_of(cantilever(planar=False, length=L, elements=n))
    asm = assemble(st, st.scenario.q0)
    _, ms, pd = _data(st, st.scenario.q0, asm.n)
    b = asm.T.T @ (asm.M_full @ rigid_field(asm.positions, np.zeros(3)))  # (n, 6)
    rows = asm.master_rows
    share = np.r_[np.ones(n - 1), 0.5] * RHO * A * h  # nodes 1..n
    for d in range(3):
        at = [np.flatnonzero(rows == 6 * node + d)[0] for node in range(1, n + 1)]
        assert np.allclose(b[at, d], share, rtol=1e-12)
    assert np.allclose(ms.shapes.T @ b, pd.base_influence, rtol=0, atol=1e-12)
    total = (pd.base_influence**2).sum(axis=0)
    parseval = np.einsum("ij,ij->j", b, np.linalg.solve(asm.M.toarray(), b))
    assert np.allclose(total, parseval, rtol=1e-10)
    assert np.all(total[:3] < RHO * A * L)  # the clamped node's own mass does not take part


def test_base_influence_of_a_free_structure_vanishes():
    # Elastic modes are M-orthogonal to the rigid ones: Phi^T M R = 0, to round-off against
    # sqrt(mass) (the size of a unit-modal-mass participation).
    st = structure_of(cantilever(planar=False, base="free", length=1.0, elements=8))
    _, ms, pd = _data(st, st.scenario.q0, 10)
    scale = np.sqrt(RHO * A * 1.0)
    assert np.abs(pd.base_influence).max() < 1e-10 * scale


def test_rigid_inertial_load_is_newton_euler(tmp_path):
    # A chain of rigid bodies only (nothing elastic: the nodal accelerations are exact), 3D,
    # with offset centres of mass and full inertias, a yaw and a pitch joint: the virtual work
    # of the inertial load on the joint motions, J^T (M_full a + g), is the joint torque of
    # recursive Newton-Euler (Pinocchio's rnea, no gravity), to round-off (1e-12 of the
    # torque). Without g (the centrifugal force of an offset centre of mass and the
    # gyroscopic moment w x I w) it is off by up to 10.6 % of the torque in these four
    # random states (1e-4 .. 0.11, smallest where the accelerations dominate the rates).
    from maneuver.scenario import parse_scenario

    data = {"scenario": {"name": "rigid chain"}, "base": {"type": "clamped", "planar": False},
            "bodies": {"A": {"type": "rigid", "mass": 3.0, "center_of_mass": [0.4, 0.1, -0.05],
                             "inertia": [0.2, 0.3, 0.25]},
                       "B": {"type": "rigid", "mass": 1.5, "center_of_mass": [0.3, -0.08, 0.12],
                             "inertia": [0.05, 0.08, 0.06]}},
            "joints": {"yaw": {"type": "revolute", "parent": "base", "child": "A",
                               "axis": [0.0, 0.0, 1.0]},
                       "pitch": {"type": "revolute", "parent": "A", "child": "B",
                                 "at": [0.8, 0.0, 0.0], "axis": [0.0, 1.0, 0.0],
                                 "rpy_deg": [10.0, 0.0, 0.0]}}}
    st = build_structure(parse_scenario(data, tmp_path / "chain.toml"))
    rng = np.random.default_rng(7)
    missed = []
    for _ in range(4):
        q, v, a = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        asm = assemble(st, q)
        rm = rigid_motion(st, asm, q, v, a)
        w = np.array([rm.omega[b] for b in st.model.body_names])[asm.node_body][:, :, None]
        J = node_jacobian(st, q)
        lin = J.T @ (asm.M_full @ rm.acceleration_full)
        ours = lin + J.T @ inertia_rate_load(st, asm, w, w)[:, 0]
        ref = rigid_torques(st, q, v, a)
        assert np.abs(ours - ref).max() <= 1e-12 * np.abs(ref).max(), (ours, ref)
        missed.append(np.abs(lin - ref).max() / np.abs(ref).max())
    assert max(missed) > 0.05  # g matters here
