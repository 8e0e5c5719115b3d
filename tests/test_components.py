"""Component modes against independent models of the same body."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import RHO, A, E, I, beam_table, cantilever, modes_of, structure_of

from modal_db.assembly import assemble
from modal_db.components import component_modes


def _l_beam(theory="euler-bernoulli", planar=True):
    return {"base": {"type": "clamped", "planar": planar},
            "bodies": {"B1": beam_table(length=1.0, elements=16, theory=theory),
                       "B2": beam_table(length=0.8, elements=12, theory=theory)},
            "joints": {"root": {"type": "fixed", "parent": "base", "child": "B1"},
                       "elbow": {"type": "revolute", "parent": "B1", "child": "B2",
                                 "at": [1.0, 0, 0], "angle_deg": 90.0}}}


def _component(data, body, interface, count=6):
    st = structure_of(data)
    asm = assemble(st, st.scenario.q0)
    return component_modes(st, asm, body, interface, count)


def test_clamped_component_is_the_body_alone_as_a_cantilever():
    cm = _component(_l_beam(), "B2", "clamped")
    alone = modes_of(cantilever(length=0.8, elements=12), 6)[2]
    assert np.allclose(cm.frequencies_hz, alone.frequencies_hz, rtol=1e-10)
    assert cm.rigid_shapes.shape[1] == 0


def test_free_component_has_rigid_modes_apart_and_free_free_frequencies():
    cm = _component(_l_beam(), "B2", "free", 4)
    assert cm.rigid_shapes.shape[1] == 3
    lam1 = 4.73004074  # free-free Euler-Bernoulli, cos l cosh l = 1
    exact = lam1**2 / (2 * np.pi * 0.8**2) * np.sqrt(E * I / (RHO * A))
    assert cm.frequencies_hz[0] == pytest.approx(exact, rel=1e-4)  # 12 elements: ~1e-5


def test_outboard_inertia_equals_a_tip_mass_with_the_inertia_about_the_joint():
    # B2 rigid about the elbow: mass m2 = rho A L2; rotational inertia about z through the
    # elbow: rho A L2^3 / 3 + rho Iz L2 (its rotary inertia, Rayleigh). Written by hand here.
    L2 = 0.8
    m2 = RHO * A * L2
    J = RHO * A * L2**3 / 3 + RHO * I * L2
    cm = _component(_l_beam(theory="rayleigh"), "B1", "clamped-outboard-inertia")
    pm = {"tip": {"body": "B", "at": [1.0, 0, 0], "mass": m2, "inertia": [J, J, J]}}
    ref = modes_of(cantilever(elements=16, theory="rayleigh", point_masses=pm), 6)[2]
    assert np.allclose(cm.frequencies_hz, ref.frequencies_hz, rtol=1e-9)


def test_outboard_rigid_coupling_moves_the_axial_mode():
    # The paper's L-beam, case 3 (B1 and B2 10 m, E = 2e7 Pa, rho = 3.75, A = 3.5, Rayleigh).
    # - "clamped-outboard-inertia": B2 lumped at the elbow, so B1's axial mode is a bar with
    #   a tip mass m2: beta L tan(beta L) = rho A L / m2 = 1, f = beta sqrt(E / rho) / 2 pi =
    #   31.622 Hz (Meirovitch, Fundamentals of Vibrations, Sec. 8.6). The FE value lies above
    #   it (Rayleigh-Ritz) by the discretisation error, O(h^2): 0.013 % with 8 elements;
    #   the bound is 0.03 %.
    # - "clamped-outboard-rigid": B2 as a rigid body with its static moment. A second method:
    #   the system modes of B1 carrying a rigid body of B2's mass, centre and inertia, typed in
    #   by hand (m2 = rho A L2, centre L2 / 2 along B2, I_c = m2 L2^2 / 12 + rho I L2). Same
    #   discrete problem, so they agree to solver round-off (1e-9); and the coupling moves the
    #   axial-like mode away from 31.6 Hz.
    from conftest import SCENARIOS
    from scipy.optimize import brentq

    from modal_db.scenario import load_scenario
    from modal_db.structure import build_structure
    s = load_scenario(SCENARIOS / "paper" / "l_beam_case3.toml")
    st = build_structure(s)
    asm = assemble(st, s.q0)
    f_in = component_modes(st, asm, "B1", "clamped-outboard-inertia", 6).frequencies_hz
    f_rg = component_modes(st, asm, "B1", "clamped-outboard-rigid", 6).frequencies_hz
    E3, rho3, A3, I3, L = 2.0e7, 3.75, 3.5, 1.0, 10.0
    x = brentq(lambda x: x * np.tan(x) - 1.0, 1e-6, np.pi / 2 - 1e-9)
    axial = x / L * np.sqrt(E3 / rho3) / (2 * np.pi)
    assert axial == pytest.approx(31.622, abs=1e-3)
    assert 0 < f_in[2] / axial - 1 < 3e-4, f_in[2] / axial - 1
    m2 = rho3 * A3 * L
    Ic = m2 * L**2 / 12 + rho3 * I3 * L
    beam = {"type": "beam", "length": L, "area": A3, "iy": I3, "iz": I3,
            "youngs_modulus": E3, "poisson_ratio": 0.3, "density": rho3,
            "elements": s.body("B1").elements, "theory": "rayleigh"}
    ref = modes_of({
        "base": {"type": "clamped", "planar": True},
        "bodies": {"B1": beam, "B2": {"type": "rigid", "mass": m2,
                                      "center_of_mass": [0.0, L / 2, 0.0],
                                      "inertia": [Ic, Ic, Ic]}},
        "joints": {"root": {"type": "fixed", "parent": "base", "child": "B1"},
                   "elbow": {"type": "fixed", "parent": "B1", "child": "B2",
                             "at": [L, 0.0, 0.0]}}}, 6)[2].frequencies_hz
    assert np.allclose(f_rg, ref, rtol=1e-9), (f_rg, ref)
    assert np.min(np.abs(f_rg - axial)) > 5.0


def test_craig_bampton_fixed_interface_modes_and_static_completeness():
    # B1 held at the root and at the elbow: clamped-clamped, lambda_1 = 4.73004.
    st = structure_of(_l_beam())
    asm = assemble(st, st.scenario.q0)
    cb = component_modes(st, asm, "B1", "craig-bampton", 4)
    exact = 4.73004074**2 / (2 * np.pi) * np.sqrt(E * I / (RHO * A))
    assert cb.frequencies_hz[0] == pytest.approx(exact, rel=1e-4)
    assert cb.constraint_modes.shape[1] == 3  # one planar interface node: u_x, u_y, theta_z
    # Constraint modes are static: K psi has no load on interior DOFs.
    r = cb.K @ cb.constraint_modes
    interior = np.abs(cb.constraint_modes).sum(axis=1) > 0
    bnd = np.isclose(np.abs(cb.constraint_modes).max(axis=1), 1.0) & \
        (np.count_nonzero(cb.constraint_modes, axis=1) == 1)
    held_root = ~interior
    free = ~bnd & ~held_root
    assert np.abs(r[free]).max() < 1e-6 * np.abs(r).max()
    # Static completeness: a tip load on the CB model gives the exact static tip deflection
    # P L^3 / (3 EI) of B1 as a cantilever (B2 ignored).
    B, Kr, _ = cb.reduced_matrices()
    keep = ~held_root
    f = np.zeros(len(cb.dofs))
    f[np.flatnonzero(bnd)[1]] = 1.0  # u_y at the elbow
    x = B[:, :][keep] @ np.linalg.lstsq(Kr, B.T @ f, rcond=None)[0]
    assert x[np.flatnonzero(bnd[keep])[1]] == pytest.approx(1.0 / (3 * E * I), rel=1e-9)
