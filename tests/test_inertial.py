"""The complete model's inertial coupling maps (modal_db.inertial) and its time step
(maneuver.integrators.coupled_maps), against what does not come from them:

* the floating-frame reference's own matrices (tests/helpers.fresh_state_matrices: Pinocchio's
  frame accelerations, the operator products assembled in all DOFs), projected on the same
  modes at random rates, accelerations and load values;
* the spinning cantilever's lead-lag frequency, Southwell's relation on Wright et al.'s
  table (tests/test_stiffening.py), from the maps alone;
* the exact modal update (diagonal case) and an adaptive Runge-Kutta solution of a coupled
  gyroscopic system.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import RHO, SCENARIOS, A, E, I, beam_table, structure_of
from helpers import fresh_state_matrices as _state_matrices
from scipy.integrate import solve_ivp

from maneuver.integrators import coupled_maps, modal_step
from maneuver.scenario import load_scenario
from modal_db import assemble, build_structure, system_modes
from modal_db.inertial import inertial_maps


@pytest.mark.parametrize("name,q", [("l_beam_unfold", [0.7]), ("two_link_arm", [0.4, -0.9]),
                                    ("arm_3d_slew", [0.3, -0.8]), ("kane_spinup", [0.2])])
def test_maps_are_the_floating_frame_matrices_in_the_modes(name, q):
    # Agreement achieved: 9e-10 (unfold) to 8e-8 (3D arm) of the coupling's size (the Kane
    # beam's coupling at unit rates is 1e-9 of its Omega^2: round-off there), the
    # central differences of dJ/dq against Pinocchio's analytic accelerations (truncation
    # ~(1e-5)^2 relative); bound 1e-6. The gyroscopic matrices are equal to round-off.
    scen = load_scenario(SCENARIOS / f"{name}.toml")
    st = build_structure(scen)
    q = np.array(q)
    asm = assemble(st, q)
    modes = system_modes(asm, 6)
    P = modes.shapes
    maps = inertial_maps(st, asm, P)
    rng = np.random.default_rng(7)
    v, a = rng.normal(size=q.size), rng.normal(size=q.size)
    loads = scen.loads
    s = rng.normal(size=len(loads))
    _, R, _, Kw, G, _ = _state_matrices(st, q, v, a, list(zip(loads, s)), True, None, True)
    Pw = R.T @ P  # the modes in body axes, the floating-frame equations' coordinates
    K_ref = Pw.T @ (Kw @ Pw) - np.diag(modes.omega**2)
    K = (np.einsum("i,ikl->kl", a, maps.accel_stiffness)
         + np.einsum("i,j,ijkl->kl", v, v, maps.rate_stiffness)
         + np.einsum("l,lkm->km", s, maps.load_stiffness))
    # Plus the round-off of taking Omega^2 (up to 1e5 s^-2) off the reference's K.
    assert np.abs(K - K_ref).max() <= 1e-6 * np.abs(K_ref).max() + 1e-12 * modes.omega[-1]**2
    G_ref = Pw.T @ (G @ Pw)
    assert np.abs(np.einsum("i,ikl->kl", v, maps.gyro) - G_ref).max() <= \
        1e-12 * max(np.abs(G_ref).max(), np.abs(modes.omega).max())


def test_an_elastic_joints_angle_has_no_cross_product(tmp_path):
    # The unfold with an elastic elbow (2e5 N m/rad): its relative angle is one scalar DOF.
    # The rotation operator keeps it (a 1 on it), the [omega]x operators of the gyroscopic
    # and centrifugal terms have no entry on it (a 1 there was 2 M[:, j] omega in G; seen
    # by issue 11's helper). Then the maps in the modes are the floating-frame matrices as
    # above (achieved 1e-9 of the coupling's size; bound 1e-6).
    from modal_db.assembly import body_rotations, node_operator
    from modal_db.frames import skew
    text = (SCENARIOS / "l_beam_unfold.toml").read_text()
    old = "limits_deg = [-5.0, 95.0]\n"
    assert old in text
    p = tmp_path / "elastic.toml"
    p.write_text(text.replace(old, old + "stiffness = 2.0e5\n", 1))
    scen = load_scenario(p)
    st = build_structure(scen)
    rp = st.model.rotation
    joint_dofs = np.unique(np.repeat(np.arange(rp.shape[0]), np.diff(rp.indptr))[rp.body < 0])
    assert len(joint_dofs) == 1
    j = int(joint_dofs[0])
    q = np.array([0.7])
    asm = assemble(st, q)
    W = node_operator(st, [skew([0.1, -0.2, 0.3])] * len(st.model.body_names), joint=0.0)
    Wd = W.toarray()
    assert not Wd[:, j].any() and not Wd[j, :].any() and Wd.any()
    assert node_operator(st, body_rotations(st, asm))[j, j] == 1.0
    modes = system_modes(asm, 6)
    P = modes.shapes
    maps = inertial_maps(st, asm, P)
    v, a = np.array([0.8]), np.array([-0.6])
    _, R, _, Kw, G, _ = _state_matrices(st, q, v, a, [], True, None, True)
    Pw = R.T @ P
    K_ref = Pw.T @ (Kw @ Pw) - np.diag(modes.omega**2)
    K = a[0] * maps.accel_stiffness[0] + v[0] ** 2 * maps.rate_stiffness[0, 0]
    assert np.abs(K - K_ref).max() <= 1e-6 * np.abs(K_ref).max() + 1e-12 * modes.omega[-1]**2
    G_ref = Pw.T @ (G @ Pw)
    assert np.abs(v[0] * maps.gyro[0] - G_ref).max() <= 1e-12 * max(np.abs(G_ref).max(),
                                                                     modes.omega.max())


def test_free_base_maps_and_forcing_are_the_floating_frame_ones():
    # A free-floating spacecraft with its base turning and accelerating: the maps over
    # nu = [omega_b, q'] and [a_b, alpha_b, q''] and the base-rate forcing against the
    # floating-frame reference's matrices and load with the same base motion (Pinocchio's
    # frame velocity and classical acceleration of the FE base frame). Achieved 4.6e-8 (K,
    # the central differences), round-off (G) and 1.7e-12 (the forcing); bounds 1e-6, 1e-12,
    # 1e-10.
    import pinocchio as pin

    from maneuver.rigid import base_frame_motion
    from modal_db.reduced import point_data
    st = build_structure(load_scenario(SCENARIOS / "spacecraft_array_slew.toml"))
    q = np.array([0.3, -0.4])
    asm = assemble(st, q)
    modes = system_modes(asm, 8)
    P = modes.shapes
    maps = inertial_maps(st, asm, P)
    rng = np.random.default_rng(3)
    v, a = 0.1 * rng.normal(size=2), 0.1 * rng.normal(size=2)
    base = (pin.neutral(st.tree.model)[:7], 0.1 * rng.normal(size=6), 0.1 * rng.normal(size=6))
    acc_b, w_b = base_frame_motion(st, q, base)
    _, R, _, Kw, G, f = _state_matrices(st, q, v, a, [], True, base, True)
    Pw = R.T @ P
    K_ref = Pw.T @ (Kw @ Pw) - np.diag(modes.omega**2)
    nu, acc = np.concatenate([w_b, v]), np.concatenate([acc_b, a])
    K = (np.einsum("i,ikl->kl", acc, maps.accel_stiffness)
         + np.einsum("i,j,ijkl->kl", nu, nu, maps.rate_stiffness))
    assert np.abs(K - K_ref).max() <= 1e-6 * np.abs(K_ref).max()
    G_ref = Pw.T @ (G @ Pw)
    assert np.abs(np.einsum("i,ikl->kl", nu, maps.gyro) - G_ref).max() <= \
        1e-12 * np.abs(G_ref).max()
    pd = point_data(st, asm, modes.omega, P, np.zeros(8), False)
    p = -(pd.rigid_influence @ a + np.einsum("kij,i,j->k", pd.velocity_influence, v, v)
          + pd.base_influence @ acc_b + np.einsum("kij,i,j->k", pd.base_rate_influence, nu, nu))
    p_ref = Pw.T @ f
    assert np.abs(p - p_ref).max() <= 1e-10 * np.abs(p_ref).max()


def test_lead_lag_frequency_of_a_spinning_cantilever_from_the_maps():
    # At the dimensionless rate 1, Wright et al.'s 3.6817 with Southwell's -1 in the plane of
    # rotation: sqrt(3.6817^2 - 1) = 3.5433. 48 elements and six modes: the maps' eigenvalue
    # is the full-order one of tests/test_stiffening.py (its O(h) error, about 1e-4 at 48
    # elements) raised by the Ritz error of six non-rotating modes (an upper bound); the two
    # partly cancel: achieved -1.4e-5 (-8.8e-6 at 24 elements). Bound: the full-order error.
    st = structure_of({
        "base": {"type": "clamped", "planar": True},
        "bodies": {"B": beam_table(length=1.0, elements=48)},
        "joints": {"hub": {"type": "revolute", "parent": "base", "child": "B",
                           "axis": [0.0, 0.0, 1.0]}}})
    asm = assemble(st, np.zeros(1))
    modes = system_modes(asm, 6)
    maps = inertial_maps(st, asm, modes.shapes)
    w0 = np.sqrt(E * I / (RHO * A))
    K = np.diag(modes.omega**2) + w0**2 * maps.rate_stiffness[0, 0]
    lam = np.linalg.eigvalsh(0.5 * (K + K.T))
    assert abs(np.sqrt(lam[0]) / w0 / np.sqrt(3.6817**2 - 1.0) - 1) <= 1e-4


def coupled_step(D, K, p0, p1, h, eta, deta):
    """One step of :func:`coupled_maps` from (eta, deta): the state at its end."""
    Phi, g = coupled_maps(D[None], K[None], p0[None], p1[None], np.array([h]))
    x = Phi[0] @ np.concatenate([eta, deta]) + g[0]
    return x[:len(eta)], x[len(eta):]


def test_coupled_step_is_the_exact_modal_update_when_uncoupled():
    w, z, h = np.array([0.7, 3.0, 40.0]), np.array([0.0, 0.02, 0.1]), 0.05
    c = modal_step(w, z, h)
    eta, deta = np.array([0.3, -0.2, 0.01]), np.array([0.1, 0.5, -2.0])
    p0, p1 = np.array([1.0, -0.5, 30.0]), np.array([0.2, 0.4, -10.0])
    e1, d1 = coupled_step(np.diag(2 * z * w), np.diag(w**2), p0, p1, h, eta, deta)
    assert np.allclose(e1, c.A * eta + c.B * deta + c.C * p0 + c.D * p1, rtol=0, atol=1e-13)
    assert np.allclose(d1, c.Ap * eta + c.Bp * deta + c.Cp * p0 + c.Dp * p1, rtol=0,
                       atol=1e-12)


def test_coupled_step_against_runge_kutta_for_a_gyroscopic_pair():
    # eta'' + G eta' + K eta = p0 + (p1 - p0) s / h, G skew (Coriolis), K with an off-diagonal
    # stiffness; RK45 at rtol 1e-12 as the reference.
    G = np.array([[0.0, 1.3], [-1.3, 0.0]])
    K = np.array([[4.0, 0.6], [0.6, 9.0]])
    p0, p1, h = np.array([1.0, -2.0]), np.array([0.5, 3.0]), 0.4
    x0 = np.array([0.1, -0.3, 0.2, 0.05])

    def rhs(s, x):
        p = p0 + (p1 - p0) * s / h
        return np.concatenate([x[2:], p - G @ x[2:] - K @ x[:2]])

    ref = solve_ivp(rhs, (0.0, h), x0, rtol=1e-12, atol=1e-14).y[:, -1]
    e, d = coupled_step(G, K, p0, p1, h, x0[:2], x0[2:])
    assert np.abs(np.concatenate([e, d]) - ref).max() <= 1e-10


@pytest.mark.parametrize("scenario,edit,command,field", [
    ("l_beam_unfold", 'model = "complete"\ntransfer = "project"', "run", "slew.transfer"),
    ("l_beam_unfold", 'model = "complete"', "sweep", "slew.model"),
    ("l_beam_unfold", 'model = "full"', "run", "slew.model"),
    ("matrices_panel_drive", 'model = "complete"', "run", "slew.model"),
])
def test_complete_model_where_it_is_not_built_one_line_exit_2(tmp_path, capsys, scenario, edit,
                                                               command, field):
    from maneuver.cli import main as maneuver_main
    text = (SCENARIOS / f"{scenario}.toml").read_text().replace("[slew]\n", f"[slew]\n{edit}\n",
                                                                1)
    path = tmp_path / f"{scenario}.toml"
    path.write_text(text)
    if (SCENARIOS / "matrices").is_dir():  # the files a matrices body reads
        shutil.copytree(SCENARIOS / "matrices", tmp_path / "matrices")
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "out"
    assert maneuver_main([command, str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and len(err) <= 300 and "Traceback" not in err, err
    assert field in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
