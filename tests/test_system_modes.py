"""Properties every set of system modes must have, whatever the structure."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from conftest import SCENARIOS, beam_table, cantilever, modes_of

from modal_db.assembly import assemble
from modal_db.modes import DENSE_LIMIT, RESIDUAL_TOL, system_modes
from modal_db.scenario import load_scenario
from modal_db.structure import build_structure


def _l_beam_3d(rpy=(0.0, 0.0, 0.0), elbow=90.0, stiffness=None, base="clamped"):
    elbow_t = {"type": "revolute", "parent": "B1", "child": "B2", "at": [3.0, 0, 0],
               "axis": [0, 0, 1], "angle_deg": elbow}
    if stiffness:
        elbow_t["stiffness"] = stiffness
    return {
        "base": {"type": base},
        "bodies": {"B1": beam_table(length=3.0, elements=12, iy=2e-6, iz=1e-6),
                   "B2": beam_table(length=2.0, elements=10, iy=1e-6, iz=3e-6),
                   "hub": {"type": "rigid", "mass": 40.0, "center_of_mass": [0.1, 0.2, 0.0],
                           "inertia": [1.0, 2.0, 3.0, 0.1, 0.0, 0.2]}},
        "joints": {"root": {"type": "fixed", "parent": "base", "child": "hub",
                            "rpy_deg": list(rpy)},
                   "mount": {"type": "fixed", "parent": "hub", "child": "B1",
                             "at": [0.3, 0.0, 0.0]},
                   "elbow": elbow_t},
    }


@pytest.mark.parametrize("data", [_l_beam_3d(), _l_beam_3d(stiffness=2e3),
                                  _l_beam_3d(base="free")])
def test_mass_normalised_and_orthogonal(data):
    st, asm, ms = modes_of(data, 10)
    V = ms.shapes
    assert np.allclose(V.T @ (asm.M @ V), np.eye(10), atol=1e-10)
    assert np.allclose(V.T @ (asm.K @ V), np.diag(ms.omega**2),
                       atol=1e-9 * ms.omega.max() ** 2)
    # One residual per pair, each within the acceptance test (its closed form and meaning
    # are checked in test_residuals.py).
    assert ms.residuals.shape == (10,) and ms.residuals.max() <= RESIDUAL_TOL


def test_sparse_lanczos_equals_dense_eigh():
    # The sparse path (n > DENSE_LIMIT) against scipy's dense solver on the same matrices.
    for base in ("clamped", "free"):
        data = _l_beam_3d(base=base)
        data["bodies"]["B1"]["elements"] = 40
        data["bodies"]["B2"]["elements"] = 30
        st, asm, ms = modes_of(data, 8)
        assert asm.n > DENSE_LIMIT
        K, M = asm.K.toarray(), asm.M.toarray()
        # In float64 the low eigenvalues of this pencil are determined only to about
        # eps * lam_max / lam_1 ~ 2e-16 * 2e8 = 4e-8 (steel beams, 40 elements: K spans 10
        # decades); both solvers sit at that floor times a small constant, so compare at 1e-6.
        lam = sla.eigh(K, M, eigvals_only=True)
        nr = 6 if base == "free" else 0
        assert np.allclose(ms.omega**2, lam[nr:nr + 8], rtol=1e-6)


@pytest.mark.parametrize("rpy", [(30.0, -50.0, 70.0), (0.0, 90.0, 0.0)])
def test_frequencies_invariant_under_rigid_rotation(rpy):
    f0 = modes_of(_l_beam_3d(), 10)[2].frequencies_hz
    f1 = modes_of(_l_beam_3d(rpy=rpy), 10)[2].frequencies_hz
    assert np.allclose(f0, f1, rtol=1e-9)


def test_free_structure_keeps_rigid_modes_apart():
    st, asm, ms = modes_of(_l_beam_3d(base="free", stiffness=50.0), 6)
    assert ms.rigid_shapes.shape[1] == 6
    assert ms.frequencies_hz[0] > 1e-3  # the first reported mode is elastic
    lam = sla.eigh(asm.K.toarray(), asm.M.toarray(), eigvals_only=True)
    # Round-off puts dense "zero" eigenvalues at ~eps * lam_max (here ~1e-6); the first elastic
    # one (a soft joint, 0.41 rad^2/s^2) stays well above a threshold of 1e3 eps lam_max.
    noise = 1e3 * np.finfo(float).eps * lam[-1]
    assert np.sum(np.abs(lam) < noise) == 6 and lam[6] > 10 * noise
    assert np.allclose(ms.omega**2, lam[6:12], rtol=1e-6)  # same floor as above


def test_effective_masses_sum_to_the_moved_mass():
    # Completeness: over all modes, sum_i Gamma_ij^2 = r_j^T M r_j (Chopra, Dynamics of
    # Structures, Sec. 13.2). For a free-free beam r_x^T M r_x is the total mass rho A L.
    data = cantilever(planar=True, base="free", elements=12)
    st, asm, ms = modes_of(data, 3 * 13 - 3 - 1)
    from conftest import RHO, A
    total = RHO * A * 1.0
    rig = ms.rigid_shapes.T @ (asm.M @ asm.rigid)  # the rigid modes' own participation
    # Elastic modes of a free body carry no rigid participation: all mass is in rigid modes.
    assert np.abs(ms.participation[:, :3]).max() < 1e-8 * np.sqrt(total)
    assert np.sum(rig[:, 0] ** 2) == pytest.approx(total, rel=1e-12)
    # Clamped: the sum over all modes equals r^T M r on the free DOFs.
    st, asm, ms = modes_of(cantilever(planar=True, elements=12), 3 * 12 - 1)
    lam, V = sla.eigh(asm.K.toarray(), asm.M.toarray())
    G = V.T @ (asm.M.toarray() @ asm.rigid[:, 0])
    assert np.sum(G**2) == pytest.approx(asm.rigid[:, 0] @ (asm.M @ asm.rigid[:, 0]), rel=1e-10)
    assert np.sum(ms.effective_mass[:, 0]) == pytest.approx(np.sum(G[:35] ** 2), rel=1e-8)


def test_elastic_joint_softens_and_converges_to_locked():
    f_locked = modes_of(_l_beam_3d(), 6)[2].frequencies_hz
    f_soft = modes_of(_l_beam_3d(stiffness=100.0), 6)[2].frequencies_hz
    assert np.all(f_soft <= f_locked + 1e-12) and f_soft[0] < 0.9 * f_locked[0]
    # The gap to the locked joint closes like 1/k (first-order perturbation of the compliance).
    err = [np.abs(modes_of(_l_beam_3d(stiffness=k), 6)[2].frequencies_hz - f_locked).max()
           for k in (1e6, 1e7, 1e8)]
    assert 7 < err[0] / err[1] < 13 and 7 < err[1] / err[2] < 13, err


def test_one_elastic_joint_alone_closed_form():
    # A rigid body of inertia J about a revolute joint of stiffness k: omega^2 = k / J.
    J, k = 3.0, 1200.0
    data = {"base": {"type": "clamped", "planar": True},
            "bodies": {
                       "disk": {"type": "rigid", "mass": 2.0, "inertia": [1.0, 1.0, J]}},
            "joints": {
                       "spin": {"type": "revolute", "parent": "base", "child": "disk",
                                "stiffness": k}}}
    st, asm, ms = modes_of(data, 1)
    assert ms.omega[0] ** 2 == pytest.approx(k / J, rel=1e-12)


def test_paper_structure_mesh_and_dofs():
    st = build_structure(load_scenario(SCENARIOS / "paper" / "l_beam_case1.toml"))
    asm = assemble(st, st.scenario.q0)
    assert asm.n == 3 * 16  # planar: 16 free nodes (B2's root follows B1's tip) x 3 DOF
    assert system_modes(asm, 6).count == 6


def test_mirror_image_bodies_share_the_label():
    # The spacecraft's two arrays are mirror images about the boom: by symmetry every mode
    # strains both equally, and which one the label names was round-off (it flipped when
    # the assembly's summation order changed). Both are named, in scenario order.
    from modal_db.classify import label_modes

    scen = load_scenario(SCENARIOS / "spacecraft_array_slew.toml")
    st = build_structure(scen)
    asm = assemble(st, scen.q0)
    labels = label_modes(st, asm, system_modes(asm, 3).shapes)
    assert [lb.where for lb in labels] == ["array_left+array_right"] * 2 + ["boom1"]
