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
    # With the static moment kept, B1's axial motion drags B2's rotation about the elbow: the
    # axial-like mode of the paper's L-beam moves from 31.6 Hz to about 43 Hz (module docs).
    from conftest import SCENARIOS

    from modal_db.scenario import load_scenario
    from modal_db.structure import build_structure
    s = load_scenario(SCENARIOS / "paper" / "l_beam_case3.toml")
    st = build_structure(s)
    asm = assemble(st, s.q0)
    f_in = component_modes(st, asm, "B1", "clamped-outboard-inertia", 6).frequencies_hz
    f_rg = component_modes(st, asm, "B1", "clamped-outboard-rigid", 6).frequencies_hz
    assert f_in[2] == pytest.approx(31.63, abs=0.05)
    assert np.min(np.abs(f_rg - 31.63)) > 5.0
    assert np.min(np.abs(f_rg - 43.3)) < 0.5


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
