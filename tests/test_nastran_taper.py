"""Tapered bars and beams (modal_db/nastran_taper.py; PBEAM / PBEAML with stations) against
closed forms: the prismatic frame element of modal_db/beams.py (Przemieniecki) when the
stations are equal, the flexibilities of a linearly tapered cantilever integrated by hand,
the rigid motions (no strain energy), the masses of a linear mass per length, and a deck's
frequencies of a massless tapered cantilever with a tip mass. Milliseconds, one deck second."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers import nastran_card as card
from helpers import write_deck

from modal_db.assembly import assemble
from modal_db.beams import frame_element_matrices
from modal_db.modes import system_modes
from modal_db.nastran_taper import tapered_mass, tapered_stiffness
from modal_db.scenario import load_scenario
from modal_db.structure import build_structure

L, E, G, RHO = 0.7, 7.0e10, 2.6e10, 2700.0
A0, I10, I20, J0 = 4e-4, 3e-8, 5e-8, 6e-8


def stations(ratio: float, k=(math.nan, math.nan), nsm=(0.0, 0.0)) -> np.ndarray:
    """End A's section, end B's scaled by ``ratio`` (area, inertias, J alike)."""
    return np.array([[0.0, A0, I10, I20, J0, nsm[0], *k],
                     [1.0, A0 * ratio, I10 * ratio, I20 * ratio, J0 * ratio, nsm[1], *k]])


@pytest.mark.parametrize("k", [math.nan, 0.6])
def test_equal_stations_are_the_prismatic_frame_element(k):
    """Equal stations: the flexibility method gives Przemieniecki's frame element (Euler-
    Bernoulli, and Timoshenko with k A G) and the consistent mass of modal_db/beams.py
    without rotary inertia. Bound 1e-14 of the largest entry: two exact forms of one matrix,
    the quadrature exact for these polynomials (6e-16 seen)."""
    st = stations(1.0, (k, k))
    shear = not math.isnan(k)
    kf, _ = frame_element_matrices(L, E, G, A0, I20, I10, J0, RHO, np.array([False]),
                                   np.array([shear]), np.array([k if shear else 1.0]))
    K = tapered_stiffness(L, E, G, st)
    assert np.abs(K - kf[0]).max() <= 1e-14 * np.abs(kf[0]).max()
    # Nastran's coupled mass has no shear terms (modal_db/nastran_mesh.py): the frame
    # element's mass without them.
    _, mf = frame_element_matrices(L, E, G, A0, I20, I10, J0, RHO, np.array([False]),
                                   np.array([False]), np.array([1.0]))
    M = tapered_mass(L, RHO, 0.0, st, coupled=True, torsion=True)
    assert np.abs(M - mf[0]).max() <= 1e-14 * np.abs(mf[0]).max()


def _log_mean(a: float, b: float) -> float:
    """int_0^1 dxi / (a + (b - a) xi) = ln(b / a) / (b - a)."""
    return math.log(b / a) / (b - a)


@pytest.mark.parametrize("ratio", [0.5, 0.1])
def test_tapered_cantilever_flexibilities_closed_form(ratio):
    """The element clamped at end A: its end-B flexibility F = K_BB^-1 against the integrals
    done by hand for properties linear in x (p(x) = p_A + (p_B - p_A) x / L): axial L ln(A_B /
    A_A) / (E (A_B - A_A)); torsion the same with G J; bending with t = I(x), b = dI/dx,
    int (L - x)^2 / (E I) dx = [c^2 ln(c/a) - 2 c (c - a) + (c^2 - a^2) / 2] / (E b^3) and
    int (L - x) / (E I) dx = [c ln(c/a) - (c - a)] / (E b^2) (a = I_A, c = I_B), plus the
    shear term L ln(A_B / A_A) / (k G (A_B - A_A)); plane 2 with I2 and the opposite sign of
    the coupling (theta_y = -dw/dx). Bound 1e-12: the Gauss quadrature of rational integrands
    (9e-16 seen at both ratios; 16 points over the whole element, not in 8 parts,
    left 1e-9 at 0.1)."""
    k = 0.7
    st = stations(ratio, (k, k))
    K = tapered_stiffness(L, E, G, st)
    F = np.linalg.inv(K[6:, 6:])
    a_, b_ = A0, A0 * ratio
    want = {(0, 0): L * _log_mean(a_, b_) / E, (3, 3): L * _log_mean(J0, J0 * ratio) / G}
    for v, th, inertia, sign in ((1, 5, I10, 1.0), (2, 4, I20, -1.0)):
        a, c = inertia, inertia * ratio
        b = (c - a) / L
        want[v, v] = ((c * c * math.log(c / a) - 2 * c * (c - a) + (c * c - a * a) / 2)
                      / (E * b**3) + L * _log_mean(a_, b_) / (k * G))
        want[v, th] = sign * (c * math.log(c / a) - (c - a)) / (E * b * b)
        want[th, th] = L * _log_mean(a, c) / E
    for (i, j), value in want.items():
        assert F[i, j] == pytest.approx(value, rel=1e-12), (i, j)
        assert F[j, i] == pytest.approx(value, rel=1e-12), (j, i)


def test_rigid_motions_carry_no_force():
    """K r = 0 for the six rigid motions of the element's ends (u_B = u_A + theta x L e_x).
    Bound 1e-12 of |K| |r|: round-off of the end-A blocks built from K_BB (2e-19 seen)."""
    K = tapered_stiffness(L, E, G, stations(0.3, (0.8, 0.8)))
    for d in range(6):
        r = np.zeros(12)
        r[d] = r[6 + d] = 1.0
        if d == 4:  # theta_y moves end B by -L along z (theta x L e_x)
            r[8] = -L
        if d == 5:
            r[7] = L
        assert np.abs(K @ r).max() <= 1e-12 * np.abs(K).max() * np.abs(r).max()


def test_tapered_masses_closed_form():
    """m'(x) linear from m_A to m_B (rho A plus NSM): lumped, end A L (2 m_A + m_B) / 6 and
    end B L (m_A + 2 m_B) / 6 (the linear shapes' shares) on each translation, the
    torsional inertia rho (I1 + I2) + NSI likewise on a CBEAM's twist and not a CBAR's;
    coupled, the rigid translation's mass L (m_A + m_B) / 2 and the rigid rotation's inertia
    about end A, int m' x^2 dx = L^3 (m_A / 12 + m_B / 4), both exact for the cubic shapes.
    Bound 1e-13: polynomial integrands, exact quadrature (6e-16 seen)."""
    st = stations(0.4, nsm=(0.3, 0.1))
    mA, mB = RHO * A0 + 0.3, RHO * A0 * 0.4 + 0.1
    pA, pB = RHO * (I10 + I20) + 0.01, RHO * (I10 + I20) * 0.4 + 0.01
    lumped = tapered_mass(L, RHO, 0.01, st, coupled=False, torsion=True)
    assert np.diag(lumped)[[0, 1, 2]] == pytest.approx([L * (2 * mA + mB) / 6] * 3, rel=1e-13)
    assert np.diag(lumped)[[6, 7, 8]] == pytest.approx([L * (mA + 2 * mB) / 6] * 3, rel=1e-13)
    assert (lumped[3, 3], lumped[9, 9]) == pytest.approx((L * (2 * pA + pB) / 6,
                                                          L * (pA + 2 * pB) / 6), rel=1e-13)
    assert tapered_mass(L, RHO, 0.01, st, coupled=False, torsion=False)[3, 3] == 0.0
    M = tapered_mass(L, RHO, 0.01, st, coupled=True, torsion=True)
    r = np.zeros(12)
    r[[0, 6]] = 1.0
    assert r @ M @ r == pytest.approx(L * (mA + mB) / 2, rel=1e-13)
    rot = np.zeros(12)
    rot[[5, 11]] = 1.0
    rot[7] = L  # theta_z about end A: v = x
    assert rot @ M @ rot == pytest.approx(L**3 * (mA / 12 + mB / 4), rel=1e-13)


def _deck(folder: Path, prop: str) -> Path:
    """A massless tapered CBEAM from grid 1 (clamped) to grid 2, a CONM2 of 2 kg (no rotary
    inertia) at grid 2, along x with its y axis along basic y."""
    folder.mkdir()
    write_deck(folder / "b.bdf", [card("GRID", 1, None, 0.0, 0.0, 0.0),
                                  card("GRID", 2, None, L, 0.0, 0.0),
                                  card("CBEAM", 1, 1, 1, 2, 0.0, 1.0, 0.0), prop,
                                  card("MAT1", 1, E, G, None), card("CONM2", 9, 2, None, 2.0)])
    s = folder / "s.toml"
    s.write_text('[base]\ntype = "clamped"\n\n[bodies.B]\ntype = "nastran"\nfile = "b.bdf"\n'
                 'units = "SI"\nroot_grid = 1\n\n[joints.root]\ntype = "fixed"\n'
                 'parent = "base"\nchild = "B"\n')
    return s


@pytest.mark.parametrize("prop", ["PBEAM", "PBEAML"])
def test_a_tapered_deck_cantilever_has_its_closed_form_frequencies(tmp_path, prop):
    """A massless tapered cantilever with a 2 kg tip mass: three modes, omega^2 = 1 / (m F)
    with F the tip's flexibility under a tip force (its rotations free: massless, condensed)
    in the axial direction and in each bending plane, worked as in
    test_tapered_cantilever_flexibilities_closed_form. PBEAM: the stations' A, I1, I2, J, K1
    = K2 = 0.85 given; PBEAML: a TUBE from (20, 16) mm at end A to (12, 9) mm at end B, each
    station's area and inertia (Roark, Table A.1) varying linearly, shear factor 0.5. Bound
    1e-10: the eigen-solver on the condensed three-mass model (6e-16 seen)."""
    if prop == "PBEAM":
        a = (A0, I10, I20, J0)
        b = (A0 * 0.5, I10 * 0.3, I20 * 0.4, J0 * 0.3)
        k = 0.85
        prop_card = card("PBEAM", 1, 1, *a[:3], 0.0, a[3], 0.0, *([None] * 8), "YES", 1.0,
                         *b[:3], 0.0, b[3], 0.0, *([None] * 8), k, k)
    else:
        def tube(ro, ri):
            i = math.pi * (ro**4 - ri**4) / 4
            return (math.pi * (ro**2 - ri**2), i, i, 2 * i)
        a, b, k = tube(0.02, 0.016), tube(0.012, 0.009), 0.5
        prop_card = card("PBEAML", 1, 1, None, "TUBE", None, None, None, None, 0.02, 0.016,
                         None, "YES", 1.0, 0.012, 0.009)
    s = _deck(tmp_path / prop, prop_card)
    st = build_structure(load_scenario(s))
    m = system_modes(assemble(st, st.scenario.q0), 3)
    flex = [L * _log_mean(a[0], b[0]) / E]
    for c in (1, 2):
        lo, hi = a[c], b[c]
        slope = (hi - lo) / L
        flex.append((hi * hi * math.log(hi / lo) - 2 * hi * (hi - lo) + (hi * hi - lo * lo) / 2)
                    / (E * slope**3) + L * _log_mean(a[0], b[0]) / (k * G))
    want = sorted(math.sqrt(1.0 / (2.0 * f)) for f in flex)
    got = np.sort(m.omega)
    print(f"{prop} tapered cantilever against its closed form: "
          f"{np.max(np.abs(got - want) / want):.1e}")
    assert got == pytest.approx(want, rel=1e-10)


@pytest.mark.parametrize("coupled", [False, True])
def test_a_tapered_element_weighs_what_pynastran_says(tmp_path, coupled):
    """The mass of a tapered PBEAM (area and NSM falling along it) and of a tapered PBEAML
    TUBE, each the rigid translation's r^T m r of its element mass, lumped and coupled,
    against pyNastran 1.3.4's own CBEAM.Mass(), which integrates the stations' mass per length
    linearly (its PBEAML: the stations' areas, as here). Bound 1e-13: both integrate a linear
    function exactly (4e-16 seen)."""
    from pyNastran.bdf.bdf import BDF

    from modal_db.nastran import quiet_log
    from modal_db.nastran_mesh import deck_mesh

    props = [card("PBEAM", 1, 1, 4e-4, 3e-8, 5e-8, 0.0, 6e-8, 0.3, *([None] * 8), "YES", 1.0,
                  1.6e-4, 1e-8, 2e-8, 0.0, 2e-8, 0.1),
             card("PBEAML", 2, 1, None, "TUBE", None, None, None, None, 0.02, 0.016, 0.0,
                  "YES", 1.0, 0.012, 0.009, 0.0)]
    cards = [card("GRID", 1, None, 0.0, 0.0, 0.0), card("GRID", 2, None, L, 0.0, 0.0),
             card("CBEAM", 1, 1, 1, 2, 0.0, 1.0, 0.0), card("CBEAM", 2, 2, 1, 2, 0.0, 1.0, 0.0),
             *props, card("MAT1", 1, E, G, None, RHO)]
    if coupled:
        cards.append(card("PARAM", "COUPMASS", 1))
    tmp_path.mkdir(exist_ok=True)
    write_deck(tmp_path / "b.bdf", cards)
    s = tmp_path / "s.toml"
    s.write_text('[base]\ntype = "clamped"\n\n[bodies.B]\ntype = "nastran"\nfile = "b.bdf"\n'
                 'units = "SI"\nroot_grid = 1\n\n[joints.root]\ntype = "fixed"\n'
                 'parent = "base"\nchild = "B"\n')
    mesh = deck_mesh(load_scenario(s).bodies[0])
    model = BDF(log=quiet_log(), mode="msc")
    model.read_bdf(str(tmp_path / "b.bdf"), xref=True, punch=True)
    r = np.zeros(12)
    r[[0, 6]] = 1.0
    for i, eid in enumerate((1, 2)):
        got, want = r @ mesh.element_matrices[1][i] @ r, model.elements[eid].Mass()
        print(f"tapered element {eid} (coupled {coupled}) against pyNastran: "
              f"{abs(got / want - 1):.1e}")
        assert got == pytest.approx(want, rel=1e-13)


@pytest.mark.parametrize("k", [math.nan, 0.6])
def test_a_product_of_inertia_is_the_frame_element_in_principal_axes(k):
    """I12 = int y z dA != 0 (an L section, a PBAR's I12): the flexibility method's element
    against Przemieniecki's frame element in the section's principal axes, turned back to the
    element axes. The principal axes are the element's turned about x by theta, tan 2 theta =
    2 I12 / (I1 - I2) (where int y' z' dA = (I2 - I1) sin 2theta / 2 + I12 cos 2theta
    vanishes), with I1' = I1 c^2 + I2 s^2 + 2 I12 s c and I2' = I1 s^2 + I2 c^2 - 2 I12 s c;
    shear k1 = k2 (the same in every direction, so it turns with the axes). Bound 1e-13 of
    the largest entry: round-off of the turn and of the inverse (1e-15 seen)."""
    I1, I2, I12 = 5e-8, 2e-8, -1.5e-8
    st = np.array([[0.0, A0, I1, I2, J0, 0.0, k, k, I12], [1.0, A0, I1, I2, J0, 0.0, k, k, I12]])
    K = tapered_stiffness(L, E, G, st)
    th = 0.5 * math.atan2(2 * I12, I1 - I2)
    c, s = math.cos(th), math.sin(th)
    I1p = I1 * c * c + I2 * s * s + 2 * I12 * s * c
    I2p = I1 * s * s + I2 * c * c - 2 * I12 * s * c
    shear = not math.isnan(k)
    kp, _ = frame_element_matrices(L, E, G, A0, I2p, I1p, J0, RHO, np.array([False]),
                                   np.array([shear]), np.array([k if shear else 1.0]))
    turn = np.eye(3)
    turn[1:, 1:] = [[c, s], [-s, c]]  # element-axes components -> principal ones
    T = np.kron(np.eye(4), turn)
    want = T.T @ kp[0] @ T
    print(f"I12 element against the principal frame element: "
          f"{np.abs(K - want).max() / np.abs(want).max():.1e}")
    assert np.abs(K - want).max() <= 1e-13 * np.abs(want).max()


@pytest.mark.parametrize("coupled", [False, True])
def test_a_tapering_nsi_twists_as_its_closed_form(tmp_path, coupled):
    """A PBEAM of one section whose nonstructural inertia falls from NSI(A) = 0.03 to NSI(B) =
    0.01 kg m (linear, QRG PBEAM), on a massless CBEAM clamped at A: its one mode with mass is
    the twist of end B, omega^2 = (G J / L) / I_B with I_B the end's share of int NSI(x) N(x)
    dx: lumped, the linear shapes' L (a + 2 b) / 6; coupled, int NSI xi^2 dx = L (a / 12 +
    b / 4). The other DOFs have no mass and are condensed. Bound 1e-12: a one-DOF model
    (4e-16 seen)."""
    a, b = 0.03, 0.01
    folder = tmp_path / ("coupled" if coupled else "lumped")
    s = _deck(folder, card("PBEAM", 1, 1, A0, I10, I20, 0.0, J0, 0.0, *([None] * 8), None,
                           None, None, None, a, b))
    text = (folder / "b.bdf").read_text().replace(card("CONM2", 9, 2, None, 2.0), "")
    (folder / "b.bdf").write_text((card("PARAM", "COUPMASS", 1) if coupled else "") + text)
    st = build_structure(load_scenario(s))
    m = system_modes(assemble(st, st.scenario.q0), 1)
    inertia = L * (a / 12 + b / 4) if coupled else L * (a + 2 * b) / 6
    want = math.sqrt(G * J0 / L / inertia)
    print(f"tapering NSI twist (coupled {coupled}): {abs(m.omega[0] / want - 1):.1e}")
    assert m.omega[0] == pytest.approx(want, rel=1e-12)
